import re

import numpy as np
import pandas as pd
import pytest

from trex_core import attribution, audit, book, claims, paper, report
from trex_core.experts import quality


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


def test_audit_finds_the_halfcheetah_ras_unweighted():
    a = audit.audit()
    hc = a[a.env == "MO-HalfCheetah"]
    assert (hc["dR1 ok"] & hc["dR2 ok"] & hc["dR ok"]).all()
    assert hc["RAS matches"].str.contains("unweighted").all()
    assert (a[a.env == "MO-Swimmer"]["RAS ok"]).all()


def test_cell_config_profiles_and_overrides():
    full = book.cell_config("swimmer", (0.25, 0.75), "full")
    assert (full.sample.m, full.sample.epsilon, full.sample.T, full.segment.l, full.segment.alpha) == (
        25,
        0.05,
        500,
        20,
        5,
    )
    smoke = book.cell_config("swimmer", (0.25, 0.75), "smoke", m=4, proxy_steps=3, l=None)
    assert smoke.sample.m == 4 and smoke.proxy.steps == 3 and smoke.segment.l == 10
    with pytest.raises(ValueError, match="unknown cell setting 'mm'"):
        book.cell_config("swimmer", (0.5, 0.5), "smoke", mm=3)
    with pytest.raises(ValueError, match="unknown profile 'huge'"):
        book.cell_config("swimmer", (0.5, 0.5), "huge")


def test_bold_max_marks_the_largest_per_preference():
    t = pd.concat([_table("0.5;0.5", {"expert": (1, 1), "original": (10, 10), "c0": (5, 10), "c1": (9, 10)})])
    html = report.bold_max(t).to_html()
    # c0 (row 2) has the largest dR and RAS: both of its cells, and nothing else, are bold
    assert re.search(r"#T_\w+_row2_col\d+, #T_\w+_row2_col\d+ \{\s*font-weight: bold", html)
    assert html.count("font-weight: bold") == 1


def test_expert_quality_against_the_paper():
    card = {
        "evaluation": [
            {"w1": 0.5, "w2": 0.5, "R1": 1975.156, "R2": 2237.225, "w.R": 2106.1905, "paper": True},
            {"w1": 0.0, "w2": 1.0, "R1": 0.0, "R2": 1.0, "w.R": 1.0, "paper": False},
        ]
    }
    q = quality.quality({"halfcheetah": card})
    assert len(q) == 1 and q["% of paper"].iloc[0] == pytest.approx(100.0, abs=1e-3)  # the paper's own expert row


def test_beyond_noise_names_the_moved_objectives():
    t = _table("0.5;0.5", {"expert": (100, 100), "original": (100, 100), "c0": (130, 100), "c1": (100, 80)})
    assert (
        report.beyond_noise(t, n_episodes=10) == "Beyond noise (|R_k − R_c| > 2 standard errors): c0 on R^1, c1 on R^2."
    )
    quiet = _table("0.5;0.5", {"expert": (100, 100), "original": (100, 100), "c0": (101, 99)}, std=20.0)
    assert report.beyond_noise(quiet, n_episodes=10).endswith(": none.")


def test_proxy_workers(monkeypatch):
    monkeypatch.delenv("TREX_PROXY_WORKERS", raising=False)
    assert book.proxy_workers("smoke") == 1
    assert book.proxy_workers("full") >= 1
    assert book.proxy_workers("full", 3) == 3
    monkeypatch.setenv("TREX_PROXY_WORKERS", "1")
    assert book.proxy_workers("full") == 1


def _card(r1, r2, std=10.0):
    ev = [
        {"w1": w, "w2": 1 - w, "R1": a, "R2": b, "R1 std": std, "R2 std": std, "paper": True}
        for w, a, b in zip((0.75, 0.25, 0.5), r1, r2)
    ]
    return {"evaluation": ev, "recipe": {"eval_episodes": 5}}


def test_preference_response():
    cards = {
        "halfcheetah": _card((2400, 900, 1900), (1700, 2400, 2100)),
        "swimmer": _card((34, 30, 29), (142, 146, 146)),
    }
    resp = quality.preference_response(cards).set_index("env")
    assert resp.loc["MO-HalfCheetah", "responds to ω"]
    assert list(resp.filter(like="R1 at").loc["MO-HalfCheetah"]) == [900, 1900, 2400]
    assert not resp.loc["MO-Swimmer", "R1 rises"]  # not monotone, and the change is inside the noise
    text = quality.describe_response(quality.preference_response(cards))
    assert "HalfCheetah expert trades" in text and "Swimmer expert does not respond" in text


def test_cell_workers_per_profile(monkeypatch):
    monkeypatch.setattr(book.os, "cpu_count", lambda: 4)
    assert book.cell_workers("quick") == 4 and book.cell_workers("full") == 1 and book.cell_workers("smoke") == 1
    assert book.cell_workers("full", 3) == 3


def test_population_table_names_the_policy_used_at_each_paper_preference():
    pop = [
        {"w": [0.0, 1.0], "best_R": [0.0, 150.0], "best_score": 150.0, "best_step": 0},
        {"w": [0.5, 0.5], "best_R": [90.0, 130.0], "best_score": 110.0, "best_step": 20000},
        {"w": [1.0, 0.0], "best_R": [60.0, 30.0], "best_score": 60.0, "best_step": 5000},
    ]
    t = quality.population({"training": {"behaviour_population": pop}})
    # (0.25, 0.75): 112.5 vs 120 -> the ω=(0.5, 0.5) policy; the one trained at (1, 0) is never used
    assert list(t["acts at the paper's ω"]) == ["", "(0.25, 0.75), (0.5, 0.5), (0.75, 0.25)", ""]
    assert quality.population({"training": {"behaviour_population": None}}) is None


def test_interval_table_and_control_sentences():
    import numpy as np

    from trex_core import attribution
    from trex_core.policies import Returns

    rng = np.random.default_rng(0)

    def ret(m):
        return Returns(np.asarray(m) + rng.standard_normal((8, 2)), np.arange(8), np.array([0.5, 0.5]))

    returns = {f"original.s{s}": ret([100.0, 80.0]) for s in range(2)} | {
        f"c0.s{s}": ret([60.0, 90.0]) for s in range(2)
    }
    returns |= {"c0.control0": ret([99.0, 80.0])}
    t = attribution.attribute([0.5, 0.5], ret([100.0, 80.0]), returns, k=1)
    t.insert(2, "size", [np.nan, 20, 5])
    shown = report.interval_table(t)
    assert shown.loc[2, "R1"].startswith("60 [") and shown.loc[2, "beyond control"].startswith("ΔR")
    assert shown.loc[2, "RAS"].count(".") == 3  # three decimals, with its interval
    assert "c0 (5 sub-trajectories): ΔR" in report.describe_control(t) and "beyond control" in report.describe_control(
        t
    )
    styled = report.bold_beyond_control(shown, t).to_html()
    assert "font-weight: bold" in styled


def _interval_results(effect, control_effect):
    """Nine interval tables: HalfCheetah (0.5, 0.5)'s c0 moves R1 up and R2 down by ``effect``, its random removals
    by ``control_effect``; everything else moves nothing."""
    from trex_core.policies import Returns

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


def test_no_effect_is_rarely_called_a_deviation():
    """Pure noise: the fraction of (cluster, objective) pairs called deviations stays under the 5% of one interval."""
    from trex_core.policies import Returns

    rng = np.random.default_rng(3)

    def ret():
        return Returns(100 + rng.standard_normal((10, 2)), np.arange(10), np.array([0.5, 0.5]))

    flagged, total = 0, 0
    for _ in range(150):
        r = {f"original.s{s}": ret() for s in range(3)} | {f"c0.s{s}": ret() for s in range(3)}
        r |= {f"c0.control{j}": ret() for j in range(3)}
        dev = report.deviations(attribution.attribute([0.5, 0.5], ret(), r, k=1, seed=int(rng.integers(1 << 20))), 10)
        flagged += int(dev[["sig1", "sig2"]].values.sum())
        total += 2
    assert flagged / total < 0.05


def test_the_gap_limit_is_the_papers_largest_gap():
    assert 0.10 < paper.proxy_gap_limit() < 0.11


def test_the_papers_tables_are_package_data():
    """A non-editable install finds the tables: they lie inside the package and pyproject ships them."""
    import fnmatch
    import tomllib
    from pathlib import Path

    import trex_core

    pkg = Path(trex_core.__file__).parent
    rel = Path(str(paper.tables_path())).relative_to(pkg).as_posix()
    shipped = tomllib.loads((pkg.parent / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"][
        "trex_core"
    ]
    assert any(fnmatch.fnmatch(rel, pattern) for pattern in shipped)
    t = paper.table("ant")
    assert set(t.preference) == {paper.tag(w) for w in paper.PREFERENCES} and (t.env == paper.NAMES["ant"]).all()


def test_proxy_gap_with_its_interval():
    from types import SimpleNamespace

    from trex_core.policies import Returns

    rng = np.random.default_rng(0)
    w = np.array([0.5, 0.5])

    def ret(m, sd=1.0):
        return Returns(np.asarray(m, float) + sd * rng.standard_normal((10, 2)), np.arange(10), w)

    returns = {"expert": ret([100.0, 100.0])} | {f"original.s{s}": ret([90.0 + s, 90.0]) for s in range(3)}
    episodes = SimpleNamespace(returns=np.array([[50.0, 50.0], [80.0, 90.0], [60.0, 40.0]]))  # D_k: w·R 50, 85, 50
    cell = SimpleNamespace(config=SimpleNamespace(preference=(0.5, 0.5)), returns=returns, episodes=episodes)
    g = report.proxy_gap(cell)
    assert g["gap"] == pytest.approx((g["π_k w·R"] - g["expert w·R"]) / g["expert w·R"])
    e = g["expert w·R"]
    assert g["D_k best gap"] == pytest.approx((85 - e) / e) and g["D_k mean gap"] == pytest.approx((185 / 3 - e) / e)
    assert g["gap lo"] < g["gap"] < g["gap hi"] < 0 and g["gap"] == pytest.approx(-0.095, abs=0.01)


def test_motion_reads_only_the_steps_alive():
    from types import SimpleNamespace

    obs = np.zeros((2, 4, 3))
    obs[0, :, 0], obs[1, :2, 0], obs[1, 2:, 0] = 1.0, 2.0, 9.0  # episode 1 ends after 2 steps: 9 is padding
    obs[..., 2] = 0.5
    m = report.motion(SimpleNamespace(obs=obs, lengths=np.array([4, 2])), height=0, velocity=2)
    assert m == {"length": 3.0, "height": pytest.approx(8 / 6), "height max": 2.0, "velocity": 0.5}
