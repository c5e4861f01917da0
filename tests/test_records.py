"""A cell's record (trexbook.records) reads back as what the summary chapters read of the cell itself."""

import dataclasses
import re
import shutil

import numpy as np
import pandas as pd
import pytest
from test_pipeline import RIGOUR, _cfg

from trex_core import attribution, cache, findings, pipeline
from trexbook import claims, records


@pytest.fixture(scope="module")
def computed(tmp_path_factory, tiny_expert):
    """One cell computed and recorded for the whole module (the longest part of these tests): (the cell, its
    records folder, the record's path in it)."""
    root = tmp_path_factory.mktemp("recorded")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(records, "RECORDS", root / "records")
        mp.delenv("TREX_SCRATCH", raising=False)
        res = pipeline.run_cell(_cfg(root, tiny_expert, **RIGOUR), progress=False)
        folder = records.save(res, "smoke")
    return res, root / "records", folder.relative_to(root / "records")


@pytest.fixture()
def recorded(computed, tmp_path, monkeypatch):
    """The module's cell and a copy of its records, the test's own (a test may damage it)."""
    res, base, rel = computed
    shutil.copytree(base, tmp_path / "records")
    monkeypatch.setattr(records, "RECORDS", tmp_path / "records")
    monkeypatch.delenv("TREX_SCRATCH", raising=False)
    return res, tmp_path / "records" / rel


@pytest.mark.slow
def test_a_record_reads_back_as_the_cell(recorded):
    res, folder = recorded
    assert folder.name == "retrain-N2-R1" and folder.parent.name == "seed0"
    rec = records.load(res.config, "smoke")
    # the evidence is what the cell measured: every proxy's report returns, per episode
    for name, r in res.returns.items():
        if name != "expert":
            np.testing.assert_array_equal(rec.evidence.per_episode[rec.evidence.names.index(name)], r.per_episode)
    np.testing.assert_array_equal(rec.evidence.expert_per_episode, res.returns["expert"].per_episode)
    # the table is computed from it: what was measured is the cell's table's, the verdicts are the rule's
    measured = [c for c in res.table.columns if re.fullmatch(r"(R\d+( s\d+)?|dR\d*|RAS|dR\d+ control\d*|size|ΔA.*)", c)]
    pd.testing.assert_frame_equal(
        rec.table[measured], res.table[measured], check_dtype=False, atol=1e-6
    )  # float32 returns
    assert set(rec.table["dR1 verdict"].dropna()) <= set(findings.LABELS)
    pd.testing.assert_frame_equal(rec.single_run_table, attribution.single_run_table(res))
    for f in dataclasses.fields(res.clusters):
        np.testing.assert_array_equal(getattr(rec.clusters, f.name), getattr(res.clusters, f.name))
    assert rec.n_segments == len(res.segments) and rec.proxy_gap == pytest.approx(attribution.proxy_gap(res))
    assert rec.training_seconds["retrain"] > 0
    # the claims read a record's table as they read the cell's
    key = ("halfcheetah", "0.5;0.5")
    assert [c.text for c in claims.check({key: rec.table}, res.config.report_episodes)] == [
        c.text for c in claims.check({key: res.table}, res.config.report_episodes)
    ]


@pytest.mark.slow
def test_a_missing_or_stale_record_is_named(recorded):
    res, _ = recorded
    other = dataclasses.replace(res.config, controls=2)
    with pytest.raises(cache.NotComputed, match="no record of halfcheetah"):
        records.load(other, "smoke")
    changed = dataclasses.replace(res.config, min_train_segments=3)  # same folder, other settings
    assert records.folder(changed, "smoke") == records.folder(res.config, "smoke")
    assert records.current(res.config, "smoke") and not records.current(changed, "smoke")
    with pytest.raises(cache.NotComputed, match="other settings or code versions"):
        records.load(changed, "smoke")


@pytest.mark.slow
def test_the_key_ignores_where_the_caches_go(recorded):
    res, _ = recorded
    assert records.key(dataclasses.replace(res.config, runs="/elsewhere")) == records.key(res.config)


def test_the_hopper_experts_repeats_are_of_the_shipped_expert(monkeypatch):
    """The recorded repeats belong to the shipped Hopper expert (its record's evaluation is its card's), each is a
    card-grid evaluation of 66 preferences, and the first row is the card's own controllability; an expert with no
    repeats, or a record that is another expert's, is named."""
    from trex_core import experts
    from trex_core.experts import quality

    t = records.expert_repeats("mo-hopper-v5")
    assert list(t.repeat) == ["evaluation"] * 3 + ["training"] * 2 and set(t.preferences) == {66}
    own = quality.controllability({"h": experts.card("mo-hopper-v5")})["rank correlation of w_i and R^i"]
    np.testing.assert_allclose(t.loc[0, ["ρ1", "ρ2", "ρ3"]].astype(float), own)
    with pytest.raises(ValueError, match="env='mo-hopper-v9': expected one with recorded repeats"):
        records.expert_repeats("mo-hopper-v9")
    card = experts.card("mo-hopper-v5")
    monkeypatch.setattr(experts, "card", lambda env: {**card, "evaluation": card["evaluation"][1:]})
    with pytest.raises(ValueError, match="not the shipped mo-hopper-v5 expert's card's"):
        records.expert_repeats("mo-hopper-v5")


def test_the_ant_expert_s_likeness_is_read_on_each_of_its_evaluation_seeds():
    """The Ant repeats are the shipped expert's (its card's evaluation first), each evaluation seed's R^1 and R^2 at
    the paper's three preferences are its share of the paper's expert's, and the mean rows are their mean."""
    from trex_core import experts, paper

    like = records.expert_likeness("ant")
    single = like[like.evaluation != "mean"]
    assert single.evaluation.nunique() == 3 and len(like) == 12
    card = pd.DataFrame(experts.card("ant")["evaluation"]).query("paper and w1 == 0.25").iloc[0]
    expert = paper.table("ant").query("policy == 'expert' and preference == '0.25;0.75'").iloc[0]
    first = like.iloc[0]
    assert first.preference == "0.25;0.75" and first["% of paper R1"] == pytest.approx(100 * card.R1 / expert.R1)
    mean = like[like.evaluation == "mean"].set_index("preference")["% of paper R2"]
    np.testing.assert_allclose(mean["0.5;0.5"], single[single.preference == "0.5;0.5"]["% of paper R2"].mean())


@pytest.mark.slow
def test_the_key_names_the_expert_by_its_file_not_its_path(recorded, tmp_path):
    """A candidate expert given by its path and the same bytes elsewhere (shipped) key alike; other bytes do not."""
    res, _ = recorded
    copy = tmp_path / "elsewhere" / "expert.pt"
    copy.parent.mkdir()
    shutil.copy(res.config.expert, copy)
    assert records.key(dataclasses.replace(res.config, expert=str(copy))) == records.key(res.config)
    other = tmp_path / "other.pt"
    other.write_bytes(copy.read_bytes() + b"\0")
    assert records.key(dataclasses.replace(res.config, expert=str(other))) != records.key(res.config)


@pytest.mark.slow
def test_the_first_samples_page_is_drawn_from_its_record(recorded):
    """A cell's first sample keeps D_k, its representatives, the browser's members and the per-state results, so
    that its page (trexbook.page) re-executes without the cell's caches: what the page reads back is the cell's."""
    from trex_core import clustering, explain
    from trexbook import browser, page

    res, folder = recorded
    assert (folder / "episodes.npz").exists() and (folder / "page.json").exists()
    cell = page.load(res.config, "smoke")
    for f in dataclasses.fields(res.episodes):
        np.testing.assert_array_equal(getattr(cell.episodes, f.name), getattr(res.episodes, f.name))
    np.testing.assert_array_equal(cell.segments.obs, res.segments.obs)
    np.testing.assert_array_equal(cell.segments.start, res.segments.start)
    vectors = res.embeddings.vectors
    assert cell.nearest == [clustering.nearest(vectors, res.clusters, c).tolist() for c in range(res.clusters.k)]
    assert cell.shown == browser.spread(vectors, res.clusters, browser.PER_CLUSTER).tolist()
    assert cell.proxy_gap == pytest.approx(attribution.proxy_gap(res)["gap"])
    np.testing.assert_allclose(cell.expert_mean, res.returns["expert"].mean, rtol=1e-6)
    pd.testing.assert_frame_equal(cell.table, records.load(res.config, "smoke").table)
    dep = explain.dependence(res)
    if dep.empty:
        assert cell.dependence is None and cell.top_states == []
    else:
        assert len(cell.dependence) == res.clusters.k
        assert [(e, t) for e, t, _ in cell.top_states] == [
            (int(t.episode), int(t.step)) for t in explain.top_states(dep).itertuples()
        ]
        e, t, state = cell.top_states[0]
        pd.testing.assert_frame_equal(state, explain.explain_state(res, e, t), check_dtype=False)
    # the browser draws the same members' frames from the page as from the cell (its element ids are random)
    frames = re.compile(r"data:image/jpeg;base64,[A-Za-z0-9+/=]+")
    shown = [frames.findall(browser.browser(c, body="halfcheetah")) for c in (cell, res)]
    assert shown[0] == shown[1] and len(shown[0]) == len(cell.shown)


@pytest.mark.slow
def test_a_page_needs_a_record_that_keeps_one(recorded):
    from trexbook import page

    res, folder = recorded
    (folder / "page.json").unlink()
    with pytest.raises(cache.NotComputed, match="keeps no page"):
        page.load(res.config, "smoke")


def test_a_policys_cell_is_judged_beside_the_experts_and_moves_none_of_their_verdicts(tmp_path, monkeypatch):
    """On the committed Ant records: a policy's record (here a copy of one of them, so its pairs are known) is judged
    under the null fitted on the expert's cells, with the verdicts its twin gets, and leaves theirs unchanged."""
    import shutil

    from trexbook.profiles import cell_config

    method = "retrain-N6-R3"
    src = records.RECORDS / "full" / "ant"
    cells = sorted(p for p in src.glob(f"*/seed0/{method}") if (p / "record.json").exists())
    if len(cells) < 2:
        pytest.skip("needs two committed Ant records of the round")
    monkeypatch.setattr(records, "RECORDS", tmp_path)
    for p in cells:
        shutil.copytree(p, tmp_path / "full" / p.relative_to(src.parent))
    records.judged.cache_clear()
    before = records.judged("full", method)
    cfg = cell_config("ant", (0.5, 0.5), "full", policy="mine:make", encoder="features", proxy_seeds=6, controls=3)
    twin = tmp_path / "full" / "ant" / "0.5-0.5" / "seed0" / method
    own = records.folder(cfg, "full")
    assert own.parent.name.startswith("seed0-mine-make-") and own.parent.parent == twin.parent.parent
    shutil.copytree(twin, own)
    after = records.judged("full", method)  # not cleared: a record written since (by any process) is judged too
    assert set(after) == set(before) | {str(own.relative_to(tmp_path / "full"))}
    for rec, g in before.items():
        pd.testing.assert_frame_equal(after[rec], g)
    mine = after[str(own.relative_to(tmp_path / "full"))].drop(columns="record").reset_index(drop=True)
    pd.testing.assert_frame_equal(
        mine, before["ant/0.5-0.5/seed0/" + method].drop(columns="record").reset_index(drop=True)
    )
    assert set(records.evidences("full", method, policies=True)) == {str(own.relative_to(tmp_path / "full"))}
    records.judged.cache_clear()


def test_a_designs_records_read_without_its_settings_are_what_load_reads():
    """records.tables reads every record of a label without the cell's settings (the first experts' records
    after the profile has moved on): a committed record of the round reads as records.load reads it."""
    from trex_core import paper
    from trexbook import round as round_

    cfg = next(c for c in round_.configs(["ant"]) if records.current(c, "full"))
    read = records.tables("full", records.label(cfg))[cfg.seed][(cfg.env, paper.tag(cfg.preference))]
    pd.testing.assert_frame_equal(read, records.load(cfg, "full").table)


@pytest.mark.parametrize(
    ("cells", "expected"),
    [
        ("[{'env': 'ant'}", "not JSON"),
        ('{"env": "ant", "preference": [0.5, 0.5]}', "expected a JSON list of objects, each with env and preference"),
        ('[{"env": "ant", "preference": [0.5, 0.5], "proxy_steps": 3}]', "unknown field(s) ['proxy_steps']"),
        (
            '[{"env": "ant", "preference": [0.5, 0.5]}, {"env": "ant", "preference": [0.5, 0.5], "proxy_seeds": 0}]',
            "proxy_seeds=0",
        ),
    ],
)
def test_records_command_checks_every_cell_before_computing_any(cells, expected, tmp_path, monkeypatch, capsys):
    """``python -m trexbook.records --cells``: a bad list, or one bad cell among good ones, is one line and rc 2
    before the first cell is computed (nothing recorded)."""
    monkeypatch.setattr(records, "RECORDS", tmp_path / "records")
    with pytest.raises(SystemExit) as e:
        records.main(["--profile", "smoke", "--cells", cells])
    assert e.value.code == 2 and expected in capsys.readouterr().err
    assert not (tmp_path / "records").exists()
