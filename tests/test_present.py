"""How the book shows a table: bold where it should be, sentences computed from the table."""

import numpy as np
import pandas as pd
import pytest

from trex_core import attribution
from trexbook import present, styles


def _table(pref, rows, std=1.0):
    """rows: {policy: (R1, R2)} -> an attribution table as the pipeline writes it."""
    w = np.array([float(x) for x in pref.split(";")])
    comp = {int(k[1:]): np.array(v, float) for k, v in rows.items() if k.startswith("c")}
    stds = {k: np.array([std, std]) for k in rows}
    return attribution.table(w, np.array(rows["expert"], float), np.array(rows["original"], float), comp, None, stds)


def test_beyond_noise_names_the_moved_objectives():
    t = _table("0.5;0.5", {"expert": (100, 100), "original": (100, 100), "c0": (130, 100), "c1": (100, 80)})
    assert (
        present.beyond_noise(t, n_episodes=10)
        == "Beyond noise (|R_k − R_c| > 2 standard errors): c0 on R^1, c1 on R^2."
    )
    quiet = _table("0.5;0.5", {"expert": (100, 100), "original": (100, 100), "c0": (101, 99)}, std=20.0)
    assert present.beyond_noise(quiet, n_episodes=10).endswith(": none.")


def test_interval_table_and_control_sentences():
    import numpy as np

    from trex_core import attribution
    from trex_core.evaluation import Returns

    rng = np.random.default_rng(0)

    def ret(m):
        return Returns(np.asarray(m) + rng.standard_normal((8, 2)), np.arange(8), np.array([0.5, 0.5]))

    returns = {f"original.s{s}": ret([100.0, 80.0]) for s in range(2)} | {
        f"c0.s{s}": ret([60.0, 90.0]) for s in range(2)
    }
    returns |= {f"c0.control{r}": ret([99.0 + r, 80.0]) for r in range(3)}
    t = attribution.attribute([0.5, 0.5], ret([100.0, 80.0]), returns, k=1)
    t.insert(2, "size", [np.nan, 20, 5])
    shown = attribution.interval_table(t)
    assert shown.loc[2, "R1"].startswith("60 [") and shown.loc[2, "findings"].startswith("R^1 down, R^2 up")
    assert shown.loc[2, "RAS"].count(".") == 3  # three decimals, with its interval
    named = attribution.interval_table(t, names=("speed", "energy"))
    assert named.loc[2, "findings"].startswith("speed down, energy up") and named.drop(columns="findings").equals(
        shown.drop(columns="findings")
    )
    with pytest.raises(ValueError, match="expected one per objective"):
        attribution.interval_table(t, names=("speed",))
    assert "c0 (5 sub-trajectories, speed down, energy up): ΔR" in present.describe_control(t, ("speed", "energy"))
    assert present.describe(t, ("speed", "energy")).startswith("Removing c0 moves speed down (ΔR^1")
    said = present.describe_control(t)
    assert said.startswith("Against random removals of the same size, 1 of the 1 clusters moves an objective: ")
    assert "c0 (5 sub-trajectories, R^1 down, R^2 up): ΔR" in said
    for i in (1, 2):
        t.loc[2, f"dR{i} verdict"] = "undetermined"
    assert (
        present.describe_control(t)
        == "Against random removals of the same size, 0 of the 1 clusters move an objective."
    )
    styled = styles.bold_beyond_control(shown, t).to_html()
    assert "font-weight: bold" in styled and "font-size: 0.8em" in styled  # the full table: smaller type
    verdicts = styles.bold_beyond_control(attribution.verdict_table(t), t, wide=False).to_html()
    assert "font-size" not in verdicts and "nowrap" in verdicts  # the verdict table keeps the book's type


def test_resample_sentence_counts_k_and_ari():

    rows = pd.DataFrame(
        {
            "env": ["a"] * 3 + ["b"] * 3,
            "preference": ["p"] * 6,
            "seed": [0, 1, 2] * 2,
            "k": [3, 3, 4, 5, 4, 4],
            "ARI vs seed 0": [1.0, 0.8, 0.4, 1.0, 0.9, 0.3],
        }
    )
    text = present.resample_sentence(rows)
    assert "Over 4 re-samplings (2 cells, 2 seeds each)" in text and "k again 1 times" in text
    assert "median 0.60 (range 0.30 to 0.90; lowest: b p, seed 2)" in text


def test_attribution_sentence_names_what_changes():

    verdicts = pd.DataFrame(
        {
            "top cluster persists": [True, False, True],
            "top by RAS persists": [False, False, True],
            "verdicts persist": [4, 3, 6],
            "verdicts compared": [6, 6, 6],
        }
    )
    per_sample = pd.DataFrame(
        {
            "claim": ["x holds.", "y holds."],
            "seed 0": ["reproduced", "not reproduced"],
            "seed 1": ["reproduced", "reproduced"],
            "seed 2": ["reproduced", "not reproduced"],
            "seed 3": ["not sampled", "not sampled"],
        }
    )
    text = present.attribution_sentence(verdicts, per_sample)
    assert "largest in 2 of 3 repeated attributions, its cluster of largest RAS" in text and "in 1 of 3" in text
    assert "13 of 18 are the same as seed 0's" in text
    assert "seed 0's in 3 of 4 (claim, sample) pairs; they change for “y holds” at seed 1" in text
    assert "(not reproduced at seed 0, reproduced there)" in text
    assert "change for" not in present.attribution_sentence(verdicts, per_sample.iloc[:1])


def _one_cluster_table():
    """A cell with one cluster whose removal moves R^1 down by about 40%, and its three controls."""
    from trex_core.evaluation import Returns

    rng = np.random.default_rng(0)

    def ret(m):
        return Returns(np.asarray(m, float) + rng.standard_normal((8, 2)), np.arange(8), np.array([0.5, 0.5]))

    returns = {f"original.s{s}": ret([100.0, 80.0]) for s in range(3)} | {
        f"c0.s{s}": ret([60.0, 80.0]) for s in range(3)
    }
    returns |= {f"c0.control{r}": ret([99.0 + r, 80.0]) for r in range(3)}
    return attribution.attribute([0.5, 0.5], ret([100.0, 80.0]), returns, k=1)


def test_describe_leads_with_the_findings():
    text = present.describe(_one_cluster_table())
    assert text.startswith("Removing c0 moves R^1 down (ΔR^1 +0.39")
    assert "Of 2 (cluster, objective) pairs, 1 moves, " in text
    assert " is shown to have no effect and " in text or " is undetermined." in text  # one pair left: singular
    assert "Descriptive, as in the paper: largest RAS: c0 (R^1 down 39" in text


def test_the_dataset_sentence_says_why_episodes_end(random_episodes):
    import dataclasses

    import numpy as np

    from trex_core.evaluation import Returns
    from trex_core.pipeline import CellConfig

    cfg = CellConfig(env="halfcheetah", preference=(0.5, 0.5))
    ep = dataclasses.replace(random_episodes, lengths=np.array([60, 60, 30, 60]))
    cfg.sample = dataclasses.replace(cfg.sample, T=60)
    expert = Returns(np.tile(random_episodes.returns.mean(0) * 2, (3, 1)), np.arange(3), np.array([0.5, 0.5]))
    text = present.dataset_sentence(ep, cfg, expert.mean)
    assert "4 episodes of at most T = 60 steps" in text and "1 of them ends early" in text
    assert "pitched 50°" in text and "shortest 30" in text and "50% of the expert's own" in text
    full = dataclasses.replace(random_episodes, lengths=np.array([60] * 4))
    assert "Every episode runs to the step limit" in present.dataset_sentence(full, cfg)


def test_the_state_sentence_names_the_clusters_beyond_control():

    t = pd.DataFrame(
        {
            "cluster": ["c0", "c1", "c2"],
            "ΔA": [0.9, 0.1, 0.2],
            "ΔA lo": [0.7, 0.0, 0.1],
            "ΔA hi": [1.1, 0.2, 0.3],
            "ΔA control": [0.2, 0.1, 0.2],
            "beyond control": [True, False, False],
            "in cluster": [True, False, False],
        }
    )
    text = present.state_sentence(t, 3, 120)
    assert text.startswith("Episode 3, step 120: removing c0 changes the action by 0.90 [0.70, 1.10] against 0.20")
    assert "inside c0's sub-trajectories" in text and "the other 2 clusters' removals stay within" in text
    t["beyond control"] = False
    assert "no cluster's removal changes the action" in present.state_sentence(t, 3, 120)


def test_the_cluster_sentence_reads_the_descriptors():

    row = pd.Series(
        {
            "cluster": "c1",
            "size": 63,
            "R^1 per step": 3.214,
            "R^2 per step": 4.05,
            "action energy": 0.93,
            "pitch (°)": 12.3,
            "mean first step": 250.4,
            "random actions": 0.05,
            "ends its episode": 0.03,
        }
    )
    text = present.cluster_sentence(row)
    assert text.startswith("**Cluster c1** (63 sub-trajectories): per step R^1 3.21, R^2 4.05, action energy 0.93")
    assert "; pitch 12°; first step 250 on average; 5% random actions; 3% hold" in text


def test_the_validation_leads_with_its_finding_and_its_cost():
    from trexbook import present

    few = {"moving": {"retrain": 2, "new": 2, "both": 0}, "recall": 0.0, "precision": 0.0, "opposite": 0}
    few |= {"spearman": 0.68, "spearman_ceiling": 0.68, "pairs": 56, "within_noise": 0.82}
    text = present.validation_sentences(few, 0.41, 9)
    assert text.startswith("The validation **cannot judge detection**")
    assert "**0.41** of retraining's, misses the target of 1/3. The book's headline numbers stay" in text
    assert "Over the 9 cells' 56 (cluster, objective) pairs, retraining finds 2 moving" in text
    good = few | {"moving": {"retrain": 5, "new": 5, "both": 5}, "recall": 1.0, "precision": 1.0}
    assert present.validation_sentences(good, 0.3, 9).startswith("The warm start **passes** the validation; its cost")
    assert "may use warm starts" in present.validation_sentences(good, 0.3, 9)
    assert "stay with retraining" in present.validation_sentences(good, 0.5, 9)  # passes, but too dear
    assert present.validation_sentences(few | {"pairs": 0}, float("nan"), 0).startswith("No cell is recorded")


def test_the_banner_counts_the_attributions_not_recorded_yet():
    done = {0: ({("ant", "0.5;0.5"): object()}, []), 1: ({}, [])}
    assert present.not_yet_complete(done) == ""
    partial = {0: ({"a": 1, "b": 2}, []), 1: ({"a": 1}, [("swimmer", "0.5;0.5")]), 2: ({}, [("x", "y"), ("z", "w")])}
    text = present.not_yet_complete(partial)
    assert text.startswith("**Not yet complete**: 3 of the 6 attributions") and "on 3 samples of $D_k$" in text


def test_the_motion_sentence_reads_pace_air_and_falls():
    m = {"velocity": 2.08, "height": 1.26, "height max": 1.58, "ended early": 0.76, "episodes": 25, "length": 325.0}
    text = present.motion_sentence(m, start=1.25, horizon=500)
    assert text.startswith("travels forward at 2.08 per second, leaving the ground (torso up to 1.58")
    assert "19 of 25 episodes end before 500 steps (mean length 325)" in text
    still = {**m, "velocity": 0.02, "height max": 1.25}
    assert present.motion_sentence(still, 1.25, 500).startswith("moves forward slowly at 0.02 per second, without")


def test_describe_names_the_pairs_that_move_like_random_removals():
    table = _one_cluster_table()
    table.loc[table.policy == "c0", "dR1 verdict"] = "like random removal"
    text = present.describe(table)
    assert "0 move, " in text and ", 1 moves as random removals of its size do, and " in text
