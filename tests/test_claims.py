"""The paper's claims, judged on synthetic tables: reproduced, not, inconclusive; the control decides."""

import numpy as np
import pandas as pd
import pytest

from trex_core import attribution
from trexbook import claims


def _table(pref, rows, std=1.0):
    """rows: {policy: (R1, R2)} -> an attribution table as the pipeline writes it."""
    w = np.array([float(x) for x in pref.split(";")])
    comp = {int(k[1:]): np.array(v, float) for k, v in rows.items() if k.startswith("c")}
    stds = {k: np.array([std, std]) for k in rows}
    return attribution.table(w, np.array(rows["expert"], float), np.array(rows["original"], float), comp, None, stds)


def _results(hc_mid, swim_energy=(100, 100), ant_both=False):
    base = {"expert": (100, 100), "original": (100, 100), "c0": (100, 100), "c1": (100, 100)}
    res = {}
    for env in ("halfcheetah", "ant", "swimmer"):
        for pref in ("0.25;0.75", "0.5;0.5", "0.75;0.25"):
            rows = dict(base)
            if env == "halfcheetah" and pref == "0.5;0.5":
                rows["c0"] = hc_mid
            if env == "swimmer":
                rows["c1"] = (100, swim_energy[1])
            if env == "ant" and ant_both:
                rows["c1"] = (80, 80)
            res[(env, pref)] = _table(pref, rows)
    return res


def test_claims_reproduced_and_not():
    v = {c.text[:20]: c.verdict for c in claims.check(_results(hc_mid=(130, 85), ant_both=True), n_episodes=10)}
    assert list(v.values()) == ["reproduced", "reproduced", "reproduced", "reproduced"]
    v = [c.verdict for c in claims.check(_results(hc_mid=(100, 100), swim_energy=(100, 80)), n_episodes=10)]
    # Swimmer's energy now moves by 20%: claim 3 fails, and so does claim 2 (Swimmer at (0.75,0.25) deviates)
    assert v == ["not reproduced", "not reproduced", "not reproduced", "not reproduced"]


def test_claims_are_not_fooled_by_noise():
    """The same contrary deviation inside the evaluation noise does not count."""
    res = _results(hc_mid=(103, 98))
    res[("halfcheetah", "0.5;0.5")] = _table(
        "0.5;0.5", {"expert": (100, 100), "original": (100, 100), "c0": (103, 98), "c1": (100, 100)}, std=20.0
    )
    assert claims.check(res, n_episodes=5)[0].verdict == "not reproduced"


def test_missing_cells_are_inconclusive():
    res = _results(hc_mid=(130, 85))
    del res[("ant", "0.5;0.5")]
    assert claims.check(res, 10)[3].verdict == "inconclusive"


def _interval_results(effect, control_effect):
    """Nine interval tables: HalfCheetah (0.5, 0.5)'s c0 moves R1 up and R2 down by ``effect``, its random removals
    by ``control_effect``; everything else moves nothing."""
    from trex_core.evaluation import Returns

    rng = np.random.default_rng(0)

    def ret(m):
        return Returns(np.asarray(m, float) + rng.standard_normal((10, 2)), np.arange(10), np.array([0.5, 0.5]))

    res = {}
    for env in ("halfcheetah", "ant", "swimmer"):
        for pref in ("0.25;0.75", "0.5;0.5", "0.75;0.25"):
            hit = (env, pref) == ("halfcheetah", "0.5;0.5")
            e, ce = (effect, control_effect) if hit else (0.0, 0.0)
            r = {f"original.s{s}": ret([100, 100]) for s in range(3)}
            r |= {f"c0.s{s}": ret([100 + e, 100 - e]) for s in range(3)} | {
                f"c1.s{s}": ret([100, 100]) for s in range(3)
            }
            r |= {f"c{c}.control{j}": ret([100 + ce, 100 - ce]) for c in (0, 1) for j in range(3)}
            w = [float(x) for x in pref.split(";")]
            res[(env, pref)] = attribution.attribute(w, ret([100, 100]), r, k=2)
    return res


def test_claims_on_interval_tables_need_the_control():
    first = claims.check(_interval_results(effect=20, control_effect=0), n_episodes=10)[0]
    assert first.verdict == "reproduced"
    # the same move, but removing as much random data moves the objectives as much: not a behaviour's effect
    assert claims.check(_interval_results(effect=20, control_effect=20), n_episodes=10)[0].verdict == "not reproduced"


def test_claims_per_sample_of_d_k():
    seed0 = _interval_results(effect=20, control_effect=0)
    other = {
        **seed0,
        ("halfcheetah", "0.5;0.5"): _interval_results(effect=0, control_effect=0)[("halfcheetah", "0.5;0.5")],
    }
    t = claims.per_sample({0: seed0, 1: seed0, 2: other}, n_episodes=10)
    first = t.iloc[0]
    assert first["claim"].startswith("HalfCheetah at (0.5, 0.5)")
    assert (first["seed 0"], first["seed 1"], first["seed 2"]) == ("reproduced", "reproduced", "not reproduced")
    assert (first["verdict"], first["samples"]) == ("unstable", "2 of 3")
    ant = t[t["claim"].str.startswith("Ant")].iloc[0]  # the Ant cell is the same in every sample
    assert ant["verdict"] == ant["seed 0"] and ant["samples"] in ("3 of 3", "0 of 3")
    with pytest.raises(ValueError, match="at least one sample"):
        claims.per_sample({}, n_episodes=10)
    # a sample without the cells a claim reads: the claim is not judged there
    part = claims.per_sample({0: seed0, 1: {("halfcheetah", "0.5;0.5"): seed0[("halfcheetah", "0.5;0.5")]}}, 10)
    ant = part[part["claim"].str.startswith("Ant")].iloc[0]
    assert ant["seed 1"] == "not sampled" and ant["samples"].endswith("of 1")
    assert part.iloc[0]["seed 1"] == "reproduced" and part.iloc[0]["samples"] == "2 of 2"


def test_absence_is_reproduced_only_on_evidence_of_no_effect():
    """At (0.75, 0.25) nothing moves: with controls of spread 1% the equivalence test shows no effect, with noisy
    controls nothing is shown either way and the claim of absence is inconclusive, naming what it could detect."""
    quiet = claims.check(_interval_results(effect=0, control_effect=0), n_episodes=10)[1]
    assert quiet.verdict == "reproduced", quiet.why
    noisy = _interval_results(effect=0, control_effect=0)
    for key in (("halfcheetah", "0.75;0.25"), ("swimmer", "0.75;0.25")):
        t = noisy[key]
        for i in (1, 2):
            t[f"dR{i} verdict"] = t[f"dR{i} verdict"].replace("no effect", "undetermined")
    absent = claims.check(noisy, n_episodes=10)[1]
    assert absent.verdict == "inconclusive" and "detectable" in absent.why


def test_a_far_proxy_makes_any_verdict_inconclusive():
    res = _interval_results(effect=20, control_effect=0)
    assert claims.check(res, n_episodes=10, gap_limit=0.5)[0].verdict == "reproduced"
    res[("halfcheetah", "0.5;0.5")].loc[0, "R1"] = 10_000.0  # the expert far above π_k: a gap of ~0.9
    assert claims.check(res, n_episodes=10, gap_limit=0.5)[0].verdict == "inconclusive"


@pytest.mark.parametrize(
    ("verdicts", "expected"),
    [
        (["reproduced"] * 3, ("reproduced", "3 of 3")),
        (["not reproduced"] * 3, ("not reproduced", "0 of 3")),
        (["not reproduced", "reproduced", "reproduced"], ("unstable", "2 of 3")),
        (["reproduced", "inconclusive", "reproduced"], ("inconclusive", "2 of 3")),
        (["not reproduced", "inconclusive", "not reproduced"], ("inconclusive", "0 of 3")),
        (["inconclusive"] * 3, ("inconclusive", "0 of 3")),
    ],
)
def test_a_claim_over_samples_of_d_k(verdicts, expected):
    assert claims.over_samples(verdicts) == expected


def test_each_reason_is_a_sentence_that_names_cells_as_a_reader_does():
    """The reasons read as prose: cells named by body and ω, no preference written as a table key, no raw
    notation other than the tables' (typeset where shown), each a sentence."""
    for c in claims.check(_interval_results(effect=0, control_effect=0), n_episodes=10):
        assert (c.why[0].isupper() or c.why[0].isdigit()) and c.why.endswith("."), c.why
        assert ";" not in c.why.replace("; ", ""), c.why  # 0.75;0.25 is a key, not prose
    missing = claims.check({}, n_episodes=10)[0]
    assert missing.why == "Not run: MO-HalfCheetah (0.5, 0.5)."


def test_changes_sets_two_sets_of_verdicts_side_by_side_in_the_claims_order():
    before = pd.DataFrame(
        {"claim": ["b", "a"], "verdict": ["reproduced", "inconclusive"], "samples": ["3 of 3", "0 of 3"]}
    )
    after = pd.DataFrame(
        {"claim": ["a", "b"], "verdict": ["inconclusive", "not reproduced"], "samples": ["0 of 3"] * 2}
    )
    t = claims.changes(before, after, ("first", "now"))
    assert list(t.claim) == ["b", "a"] and list(t.changed) == ["yes", "no"]
    assert (
        list(t["verdict (first)"]) == ["reproduced", "inconclusive"] and t.loc[0, "verdict (now)"] == "not reproduced"
    )
