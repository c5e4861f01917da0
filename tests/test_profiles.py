"""The book's profiles: each cell's settings, overrides by flat name, workers."""

import numpy as np
import pytest

from trexbook import profiles


def test_cell_config_profiles_and_overrides():
    full = profiles.cell_config("swimmer", (0.25, 0.75), "full")
    assert (full.sample.m, full.sample.epsilon, full.sample.T, full.segment.l, full.segment.alpha) == (
        25,
        0.05,
        500,
        20,
        5,
    )
    smoke = profiles.cell_config("swimmer", (0.25, 0.75), "smoke", m=4, proxy_steps=3, l=None)
    assert smoke.sample.m == 4 and smoke.proxy.steps == 3 and smoke.segment.l == 10
    with pytest.raises(ValueError, match="unknown cell setting 'mm'"):
        profiles.cell_config("swimmer", (0.5, 0.5), "smoke", mm=3)
    with pytest.raises(ValueError, match="unknown profile 'huge'"):
        profiles.cell_config("swimmer", (0.5, 0.5), "huge")


def test_proxy_workers(monkeypatch):
    monkeypatch.delenv("TREX_PROXY_WORKERS", raising=False)
    assert profiles.proxy_workers("smoke") == 1
    assert profiles.proxy_workers("full") >= 1
    assert profiles.proxy_workers("full", 3) == 3
    monkeypatch.setenv("TREX_PROXY_WORKERS", "1")
    assert profiles.proxy_workers("full") == 1


def test_cell_workers_per_profile(monkeypatch):
    monkeypatch.setattr(profiles.os, "cpu_count", lambda: 4)
    assert (
        profiles.cell_workers("quick") == 4
        and profiles.cell_workers("full") == 1
        and profiles.cell_workers("smoke") == 4
    )
    assert profiles.cell_workers("full", 3) == 3


def test_settings_say_where_each_came_from():
    """Full: the environment's proxy and the defaults; quick: the profile's whole proxy; overrides: the notebook."""
    full = profiles.settings("halfcheetah", (0.5, 0.5), "full").set_index("setting")["from"]
    assert full["proxy.eval_every"].startswith("environment") and full["sample.m"] == "default"
    quick = profiles.settings("halfcheetah", (0.5, 0.5), "quick", m=4).set_index("setting")
    assert quick.loc["proxy.eval_every", "from"] == "profile quick" and quick.loc["proxy.steps", "value"] == 50
    assert quick.loc["sample.m", "from"] == "notebook override" and quick.loc["sample.m", "value"] == 4
    assert quick.loc["runs", "from"] == "profile quick"


def test_the_samples_of_d_k_per_profile():
    from trex_core import paper
    from trexbook import batch

    assert len(profiles.sampled("full", 0)) == len(profiles.sampled("full", 2)) == 9
    assert profiles.sampled("full", 3) == [] and profiles.sampled("full", -1) == []
    assert [w for _, w in profiles.sampled("smoke", 1)] == [(0.5, 0.5)] * len(paper.ENVS)
    assert len(batch.samples("full")) == 27 and len(batch.samples("smoke")) == 9 + 3


def test_recorded_cells_says_what_is_missing(tmp_path, monkeypatch):
    from trexbook import records

    monkeypatch.setattr(records, "RECORDS", tmp_path)
    monkeypatch.delenv("TREX_SCRATCH", raising=False)
    have, missing = profiles.recorded_cells("full", 0)
    assert have == {} and len(missing) == 9 and ("halfcheetah", "0.5;0.5") in missing
    recorded = profiles.recorded_samples("full")
    assert sorted(recorded) == [0, 1, 2] and all(len(m) == 9 for _, m in recorded.values())
    from trexbook import results

    assert results.stability_results("full") == {"timings": {}}  # what is not recorded yet is left out


def test_the_validation_compares_two_methods_on_the_same_evidence():
    cfgs = profiles.validation_configs("ant", (0.5, 0.5), "full")
    assert {m: c.proxy_method for m, c in cfgs.items()} == {"retrain": "retrain", "warm-start": "warm-start"}
    assert {(c.proxy_seeds, c.controls) for c in cfgs.values()} == {(3, 3)}
    a, b = cfgs["retrain"], cfgs["warm-start"]
    assert a.proxy == b.proxy and a.directory == b.directory


def test_the_full_profile_uses_the_rounds_design_and_the_validation_its_first_rounds():
    """The book's cells: N = 6, R = 3, 30 report episodes, the cheaper proxy, the shipped experts; the validation
    keeps the settings and the first experts it was computed with, so its records stay current."""
    from trexbook import records

    cell = profiles.cell_config("halfcheetah", (0.5, 0.5), "full")
    assert (cell.proxy_seeds, cell.controls, cell.report_episodes) == (6, 3, 30) and cell.expert is None
    assert (cell.proxy.final_rows, cell.proxy.precision) == ("states", "bfloat16")
    assert records.label(cell) == "retrain-N6-R3" != profiles.FIRST_ROUND
    for env in ("halfcheetah", "swimmer", "ant"):
        ref = profiles.validation_configs(env, (0.5, 0.5), "full")["retrain"]
        assert (ref.proxy_seeds, ref.controls, ref.report_episodes) == (3, 3, 10)
        assert (ref.proxy.final_rows, ref.proxy.precision) == ("all", "float32")
        assert records.label(ref) == profiles.FIRST_ROUND
        assert ref.expert == (str(profiles.FIRST_EXPERTS[env]) if env in profiles.FIRST_EXPERTS else None)
    for env, first in profiles.FIRST_EXPERTS.items():  # kept beside the records, and not the shipped one
        from trex_core import artifacts, experts

        assert first.exists() and artifacts.file_digest(first) != artifacts.file_digest(experts.default_path(env))


def test_the_batch_computes_a_shared_record_once(monkeypatch, tmp_path):
    """Where a profile's validation has its headline's design (the quick profile's), the retrained cells of seed 0
    are both the headline's samples and the validation's reference: the batch computes each once."""
    from trexbook import batch, records

    monkeypatch.setattr(records, "RECORDS", tmp_path)
    monkeypatch.delenv("TREX_SCRATCH", raising=False)
    jobs = batch.record_jobs("quick", ["claims.ipynb", "validation.ipynb"])
    folders = {records.folder(c, "quick") for c in jobs}
    assert len(jobs) == 18 + 18 and len(folders) < len(jobs)  # the quick headline is the validation's reference
    ran = []
    monkeypatch.setattr(
        batch, "_records", lambda cfgs, profile, env: ran.extend(records.folder(c, profile) for c in cfgs)
    )
    monkeypatch.setattr(batch, "_execute", lambda *a: None)
    monkeypatch.setattr(batch, "record", lambda *a: 0)
    batch.run("quick", only=["validation.ipynb", "claims.ipynb"], book_dir=tmp_path / "book", force=True)
    assert len(ran) == len(set(ran)) == len(folders)


def test_the_batch_computes_records_asked_for_without_a_notebook(monkeypatch, tmp_path):
    """``--only validation-records`` computes the validation's records and runs no notebook."""
    from trexbook import batch, records

    monkeypatch.setattr(records, "RECORDS", tmp_path)
    monkeypatch.delenv("TREX_SCRATCH", raising=False)
    ran, executed = [], []
    monkeypatch.setattr(batch, "_records", lambda cfgs, profile, env: ran.extend(cfgs))
    monkeypatch.setattr(batch, "_execute", lambda *a: executed.append(a))
    monkeypatch.setattr(batch, "record", lambda *a: 0)
    batch.run("full", only=["validation-records"], book_dir=tmp_path / "book")
    assert len(ran) == 18 and {c.proxy_method for c in ran} == {"retrain", "warm-start"} and executed == []


def test_a_new_record_makes_the_chapters_that_show_the_records_stale(monkeypatch):
    from trexbook import batch

    names = [t for t, _, _ in batch.jobs()]
    monkeypatch.setattr(batch, "recorded", lambda profile=None: [])
    before = dict(zip(names, batch.keys("full")))
    monkeypatch.setattr(batch, "recorded", lambda profile=None: ["halfcheetah/0.5-0.5/seed1/retrain-N3-R3"])
    after = dict(zip(names, batch.keys("full")))
    changed = {n for n in before if before[n] != after[n]}
    assert {"intro.ipynb", "validation.ipynb", "claims.ipynb", "stability.ipynb"} <= changed
    assert "experts.ipynb" not in changed and "pla.ipynb" not in changed


def test_a_preference_reads_as_a_reader_writes_it():
    """The cell pages' ω: thirds as 1/3 (a parameter of 1/3 printed 0.3333333333333333 on the Hopper pages), the
    paper's quarters and tenths as decimals, in the cell titles too."""
    assert profiles.omega([1 / 3, 1 / 3, 1 / 3]) == "(1/3, 1/3, 1/3)"
    assert profiles.omega((0.25, 0.75)) == "(0.25, 0.75)" and profiles.omega([0.6, 0.2, 0.2]) == "(0.6, 0.2, 0.2)"
    assert profiles.omega(np.array([1.0, 0.0])) == "(1, 0)"
    assert profiles.cell_title("mo-hopper-v5", [1 / 3] * 3).endswith("ω = (1/3, 1/3, 1/3)")


def test_the_round_computes_every_cell_the_pages_read_and_the_own_policy_chapters_last():
    from trexbook import round as round_

    cfgs = round_.configs()
    assert len(cfgs) == 27 + len(profiles.BEYOND["mo-hopper-v5"]) + 1
    assert cfgs[-1] == profiles.own_policy_config("full") and cfgs[-1].policy == profiles.OWN_POLICY
    assert all(c.policy is None for c in round_.configs(["halfcheetah"]))  # another environment's is left out
