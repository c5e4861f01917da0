"""The findings computed from recorded evidence (trex_core.evidence, trex_core.findings, trexbook.records)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from trex_core import evidence, findings
from trex_core import nulls as nulls_
from trexbook import batch, records

RECORD = "halfcheetah/0.5-0.5/seed0/retrain-N3-R3"
#: a prior that borrows everything: every pair's variance is the trend's, on (practically) infinite dof
EXACT = findings.Prior(a=np.log(0.01**2), b=0.0, d0=np.inf)


def exact_model(levels=None) -> findings.NullModel:
    priors = {("e/w", i, s): EXACT for i in (1, 2) for s in findings.SPREADS}
    return findings.NullModel(priors, levels or {})


def pair(x, y, q=(0.0, 0.0, 0.0), fraction=0.2) -> dict:
    return {"env": "e", "cell": "e/w", "objective": 1, "fraction": fraction, "x": np.array(x), "y": np.array(y),
            "q": np.array(q)}  # fmt: skip


@pytest.mark.parametrize(
    "args, expected",
    [
        ((True, True, False, 0.1), "down"),
        ((True, True, False, -0.1), "up"),
        ((True, True, True, 0.01), "down"),  # a move outranks a negligible one
        ((False, True, True, 0.01), "no effect"),
        ((False, False, True, 0.01), "no effect"),
        ((True, False, False, 0.3), "like random removal"),
        ((True, None, False, 0.3), "undetermined"),  # no controls: nothing is like them
        ((False, True, False, 0.3), "undetermined"),  # beyond, but ΔR^i's interval holds 0
        ((False, False, False, 0.3), "undetermined"),
    ],
)
def test_every_label_follows_its_rule(args, expected):
    assert findings.label(*args) == expected


def test_judge_with_a_known_noise_gives_the_analytic_interval_and_test():
    # every variance is 0.01², the dof practically infinite: the t's are normal quantiles
    out = findings.judge(pair([0.10, 0.10, 0.10], [0.0, 0.0, 0.0]), exact_model(), alpha=0.05)
    sd_dr = np.sqrt(0.01**2 / 3 + 0.01**2 / 3)
    assert out["lo"] == pytest.approx(0.10 - 1.96 * sd_dr, abs=1e-4)
    assert out["hi"] == pytest.approx(0.10 + 1.96 * sd_dr, abs=1e-4)
    # Var(d) = max(a removal's variance, π_c's over N) + the controls' mean's
    assert out["sd"] == pytest.approx(np.sqrt(0.01**2 + 0.01**2 / 3), rel=1e-6)
    assert out["beyond"] and out["label"] == "down"
    assert out["mde"] == pytest.approx((1.96 + stats.norm.ppf(0.8)) * out["sd"], rel=1e-3)


def test_the_test_against_the_controls_has_its_level_at_the_boundary():
    sd = np.sqrt(0.01**2 + 0.01**2 / 3)
    just_in = findings.judge(pair([0.0] * 3, [-1.9 * sd] * 3), exact_model(), alpha=0.05)
    just_out = findings.judge(pair([0.0] * 3, [-2.0 * sd] * 3), exact_model(), alpha=0.05)
    assert just_in["beyond"] is False and just_out["beyond"] is True
    # a stricter calibrated level for the environment: the same pair is no longer beyond
    assert findings.judge(pair([0.0] * 3, [-2.0 * sd] * 3), exact_model({"e": 0.01}))["beyond"] is False


def test_no_effect_is_an_equivalence_test_on_dr_itself():
    half = stats.norm.ppf(0.95) * np.sqrt(2 * 0.01**2 / 3)
    inside = findings.judge(pair([0.05 - half - 1e-3] * 3, [0.0] * 3), exact_model())
    outside = findings.judge(pair([0.05 - half + 1e-3] * 3, [0.0] * 3), exact_model())
    assert inside["no effect"] and not outside["no effect"]
    # the same on the other side
    assert findings.judge(pair([-(0.05 - half - 1e-3)] * 3, [0.0] * 3), exact_model())["no effect"]


def test_the_prior_recovers_a_known_trend_and_borrows_everything_from_one_noise():
    rng = np.random.default_rng(0)
    f = rng.uniform(0.05, 0.8, 400)
    true = np.exp(np.log(0.02**2) + 2.0 * f)
    s2 = true * rng.chisquare(2, 400) / 2
    prior = findings.fit_prior(s2, np.full(400, 2.0), f, np.array(["c"] * 400))["c"]
    assert prior.b == pytest.approx(2.0, abs=0.5)
    assert np.sqrt(prior.s0(0.4)) == pytest.approx(np.sqrt(true[0] / np.exp(2.0 * f[0]) * np.exp(0.8)), rel=0.15)
    assert prior.d0 > 20  # one noise: the spread of the variances is sampling's alone


def test_variances_that_differ_truly_borrow_little():
    rng = np.random.default_rng(1)
    true = np.exp(rng.normal(np.log(0.02**2), 1.5, 400))  # a wide spread of true variances
    s2 = true * rng.chisquare(2, 400) / 2
    prior = findings.fit_prior(s2, np.full(400, 2.0), np.zeros(400), np.array(["c"] * 400))["c"]
    assert prior.d0 < 3


def test_too_few_variances_borrow_nothing():
    prior = findings.fit_prior([1e-4, 2e-4], [2, 2], [0.1, 0.2], ["c", "c"])["c"]
    assert prior.d0 == 0
    s2, dof = prior.moderate(3e-4, 2, 0.1)
    assert s2 == pytest.approx(3e-4) and dof == 2


def test_calibrate_takes_the_level_quantile_and_never_exceeds_the_nominal():
    nulls = pd.DataFrame(
        {"env": ["a"] * 100 + ["b"] * 100, "p": np.r_[np.linspace(0, 0.5, 100), np.linspace(0, 1, 100)]}
    )
    levels = findings.calibrate(nulls)
    assert levels["a"] == pytest.approx(np.quantile(np.linspace(0, 0.5, 100), 0.05))
    assert levels["b"] == pytest.approx(0.05)


def synthetic(rng, cells=3, records_=3, clusters=3, effect=0.0, noise=0.03) -> dict[str, evidence.Evidence]:
    """Attributions whose clusters are random removals (plus ``effect`` on R^1 of c0)."""
    out = {}
    for c_ in range(cells):
        for s in range(records_):
            names, means = [], []
            for rep in range(3):
                names.append(f"original.s{rep}")
                means.append(1000 + rng.normal(0, 1000 * noise, 2))
            for c in range(clusters):
                for rep in range(3):
                    names.append(f"c{c}.s{rep}")
                    shift = np.array([effect * 1000 if c == 0 else 0.0, 0.0])
                    means.append(1000 - shift + rng.normal(0, 1000 * noise, 2))
                    names.append(f"c{c}.control{rep}")
                    means.append(1000 + rng.normal(0, 1000 * noise, 2))
            order = np.argsort(names)
            out[f"e/w{c_}/seed{s}/m"] = evidence.Evidence(
                preference=[0.5, 0.5],
                n_segments=300,
                sizes={f"c{c}": 100 for c in range(clusters)},
                names=[names[i] for i in order],
                means=np.array(means)[order],
                expert_mean=np.array([1000.0, 1000.0]),
                expert_std=np.array([1.0, 1.0]),
                expert_episodes=10,
            )
    return out


@pytest.mark.slow
def test_on_exchangeable_nulls_the_rule_rarely_calls_a_move():
    pairs = findings.pairs(synthetic(np.random.default_rng(2)))
    nulls = nulls_.real_nulls(pairs)
    assert len(nulls) == len(pairs) * 3
    assert nulls.fires.mean() <= 0.05
    assert nulls.beyond.mean() <= 0.1


def test_power_grows_with_the_effect_and_its_false_alarms_are_the_level():
    pairs = findings.pairs(synthetic(np.random.default_rng(5)))
    grid = nulls_.power_grid(pairs, findings.fit(pairs), effects=(0.0, 0.05, 0.3), reps=200)
    assert len(grid) == pairs.groupby(["cell", "objective"]).ngroups
    assert (grid[0.0] <= 0.1).all()  # 200 draws at a level of at most 5%: above 10% is 3 standard errors off
    assert (grid[0.3] >= 0.8).all() and (grid[0.3] >= grid[0.05]).all()  # 0.3 is 10 noise SDs: always found


def test_the_false_alarm_intervals_resample_whole_attributions():
    played = pd.DataFrame(
        {"record": ["a"] * 10 + ["b"] * 10, "fires": [True] * 10 + [False] * 10, "env": "e", "fraction": 0.2}
    )
    played["beyond"] = played["beyond nominal"] = played.fires
    rates = nulls_.false_alarms(played, {"all": played.env.notna(), "a": played.record == "a"})
    assert rates.set_index("nulls").loc["all", "fires"] == 0.5
    # two attributions, all or nothing: a resample is 0, 0.5 or 1, so the interval spans [0, 1]
    assert rates.loc[0, ["fires lo", "fires hi"]].tolist() == [0.0, 1.0]
    assert rates.loc[1, ["fires", "fires lo", "fires hi"]].tolist() == [1.0, 1.0, 1.0]


def test_a_large_effect_is_found_and_a_null_cluster_is_not():
    pairs = findings.pairs(synthetic(np.random.default_rng(3), effect=0.3))
    judged = findings.decide(pairs)
    c0 = judged[(judged.cluster == 0) & (judged.objective == 1)]
    assert (c0.label == "down").mean() >= 0.8
    others = judged[judged.cluster > 0]  # random removals: called at most at the test's 5%
    assert others.label.isin(["up", "down"]).mean() <= 0.05


def test_converted_evidence_gives_back_each_controls_effect():
    t = records.recorded_table("full", RECORD)
    ev = evidence.load(records.RECORDS / "full" / RECORD / "evidence.json")
    p = ev.proxies
    Rk = p[p.kind == "original"][["R1", "R2"]].mean().to_numpy()
    c0 = t[t.policy == "c0"].iloc[0]
    for r in range(3):
        m = p[p.name == f"c0.control{r}"][["R1", "R2"]].to_numpy()[0]
        assert (Rk - m) / abs(Rk) == pytest.approx([c0[f"dR1 control{r}"], c0[f"dR2 control{r}"]], abs=1e-6)
    assert [c0[f"R1 s{s}"] for s in range(3)] == pytest.approx(p[p.name.str.match(r"c0\.s")].R1.to_list())


def test_evidence_saves_and_loads_unchanged(tmp_path):
    ev = next(iter(synthetic(np.random.default_rng(4), 1, 1).values()))
    ev.per_episode = np.ones((len(ev.names), 2, 2))
    back = evidence.load(evidence.save(tmp_path / "evidence.json", ev))
    assert back.names == ev.names and np.array_equal(back.means, ev.means)
    assert np.array_equal(back.per_episode, ev.per_episode)


def test_the_norm_flag_needs_the_interval_above_every_control():
    ev = next(iter(synthetic(np.random.default_rng(5), 1, 1, effect=0.3, noise=0.005).values()))
    pairs = findings.pairs({"e/w0/seed0/m": ev})
    judged = findings.decide(pairs, exact_model_for(pairs))
    t = findings.table(ev, judged).set_index("policy")
    assert t.loc["c0", "dR1 verdict"] == "down" and bool(t.loc["c0", "beyond control"])
    # the controls' largest norm moved just above the cluster's lower end: no longer beyond every control
    p = ev.proxies
    Rk = p[p.kind == "original"][["R1", "R2"]].mean().to_numpy()
    i = ev.names.index("c0.control2")
    ev.means[i] = Rk * (1 - (t.loc["c0", "dR lo"] + 0.01) / np.sqrt(2))  # norm just above dR lo
    t2 = findings.table(ev, judged).set_index("policy")
    assert not bool(t2.loc["c0", "beyond control"])


def exact_model_for(pairs) -> findings.NullModel:
    priors = {(c, int(i), s): findings.Prior(np.log(0.005**2), 0.0, np.inf) for c in pairs.cell.unique()
              for i in (1, 2) for s in findings.SPREADS}  # fmt: skip
    return findings.NullModel(priors)


def test_a_recorded_table_is_computed_from_its_evidence_with_the_environments_model():
    rec = records.judged("full", "retrain-N3-R3")
    assert RECORD in rec and set(rec[RECORD].label) <= set(findings.LABELS)
    ev = evidence.load(records.RECORDS / "full" / RECORD / "evidence.json")
    t = findings.table(ev, rec[RECORD])
    old = records._table(records.RECORDS / "full" / RECORD / "table.json")
    # what was measured is the record's: the per-seed returns and ΔR^i agree to float32 rounding (returns of
    # about 2e3 kept to about 7 digits: 1e-6 of ΔR^i absolutely)
    for col in ("R1 s0", "R2 s1", "dR1", "dR2", "dR1 control0"):
        assert t[col].astype(float).to_numpy() == pytest.approx(
            old[col].astype(float).to_numpy(), rel=1e-6, abs=1e-6, nan_ok=True
        )


def test_changing_the_rule_changes_no_record_and_stales_the_chapters(monkeypatch):
    files = sorted((records.RECORDS / "full").rglob("*"))
    before = {f: f.stat().st_mtime_ns for f in files if f.is_file()}
    records.judged.cache_clear()
    records.judged("full", "retrain-N3-R3")
    assert {f: f.stat().st_mtime_ns for f in files if f.is_file()} == before
    keys = dict(zip([str(r) for _, r, _ in batch.jobs()], batch.keys("full")))
    monkeypatch.setattr(batch, "RULE", ("statistics.py",))  # another rule
    changed = dict(zip([str(r) for _, r, _ in batch.jobs()], batch.keys("full")))
    for name in keys:
        assert (keys[name] != changed[name]) == (not name.startswith("cells/")), name


def test_a_cell_without_any_usable_variance_shares_the_others_level():
    s2 = [1e-4, 2e-4, 1.5e-4, 1e-4, np.nan]
    priors = findings.fit_prior(s2, [2, 2, 2, 2, 0], [0.1] * 5, ["a", "a", "a", "a", "b"])
    assert set(priors) == {"a", "b"} and priors["a"] == priors["b"]
    assert findings.fit_prior([np.nan] * 3, [0] * 3, [0.1] * 3, ["a", "b", "b"])["b"].d0 == 0


def test_the_report_episodes_share_of_a_seed_means_variance():
    """episode_share on returns built to have a known answer: every seed plays the same episode pattern shifted
    by its seed's offset, so the episodes' variance within a seed is the pattern's and the seed means' variance is
    the offsets'; the controls (one seed each) and a record without episodes give nothing."""
    from trex_core import evidence

    pattern = np.array([-2.0, 0.0, 2.0, 4.0])  # E = 4 episodes, variance 20/3
    offsets = {"original": [0.0, 1.0, 2.0], "c0": [0.0, 3.0, 6.0]}  # seed means' variance 1 and 9
    names, per = [], []
    for group, off in offsets.items():
        for s, o in enumerate(off):
            names.append(f"{group}.s{s}")
            per.append(np.stack([pattern + o, 2 * pattern + o], axis=1))  # objective 2: four times the variance
    names.append("c0.control0")
    per.append(np.zeros((4, 2)))
    per = np.array(per)
    ev = evidence.Evidence([0.5, 0.5], 100, {"c0": 10}, names, per.mean(1), np.ones(2), np.ones(2), 4, per, per[0])
    got = evidence.episode_share(ev).set_index(["group", "objective"]).share
    within = pattern.var(ddof=1) / 4
    assert got[("original", 1)] == pytest.approx(within / 1.0) and got[("c0", 1)] == pytest.approx(within / 9.0)
    assert got[("original", 2)] == pytest.approx(4 * within / 1.0) and len(got) == 4  # no control group
    assert evidence.episode_share(
        evidence.Evidence([0.5, 0.5], 100, {"c0": 10}, names, per.mean(1), np.ones(2), np.ones(2), 4)
    ).empty
