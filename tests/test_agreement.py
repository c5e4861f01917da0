"""A cheaper proxy method against retraining: recall, precision, opposite directions, rank correlation."""

import numpy as np
import pytest

from trex_core import agreement, attribution
from trex_core.evaluation import Returns


def _tables(effects, seed, noise=1.0):
    """Two cells; cluster c moves R1 by effects[c] (and R2 the other way); controls move nothing."""
    rng = np.random.default_rng(seed)

    def ret(m):
        return Returns(np.asarray(m, float) + noise * rng.standard_normal((10, 2)), np.arange(10), np.array([0.5, 0.5]))

    out = {}
    for cell in ("a", "b"):
        r = {f"original.s{s}": ret([100, 100]) for s in range(3)}
        for c, e in enumerate(effects):
            r |= {f"c{c}.s{s}": ret([100 - e, 100 + e / 2]) for s in range(3)}
            r |= {f"c{c}.control{j}": ret([100, 100]) for j in range(3)}
        out[cell] = attribution.attribute([0.5, 0.5], ret([100, 100]), r, k=len(effects), seed=seed)
    return out


def test_the_same_effects_agree():
    ref, new = _tables([30, 0, 10], seed=0), _tables([30, 0, 10], seed=1)
    a = agreement.agreement(ref, new)
    assert a["recall"] == 1.0 and a["precision"] == 1.0 and a["opposite"] == 0
    assert a["moving"]["retrain"] >= 4 and a["spearman"] > 0.8 and a["pairs"] == 12
    assert 0.5 < a["spearman_ceiling"] <= 1.0
    assert a["within_noise"] >= 0.75  # 12 pairs, each within its 95% bound with probability 0.95


def test_a_shrunken_effect_is_outside_the_noise():
    """A method that finds every effect at a third of its size agrees in rank, and is told apart by within_noise."""
    ref, new = _tables([30, 0, 10], seed=0, noise=0.2), _tables([10, 0, 10 / 3], seed=1, noise=0.2)
    a = agreement.agreement(ref, new)
    assert a["spearman"] > 0.8 and a["within_noise"] <= 0.5


def test_opposite_directions_and_missed_effects_are_counted():
    ref, new = _tables([30, 0, 10], seed=0), _tables([-30, 0, 0], seed=1)
    a = agreement.agreement(ref, new)
    assert a["opposite"] >= 2 and a["recall"] == 0.0 and a["precision"] == 0.0
    assert a["spearman"] < 0.5


def test_halves_need_two_seeds():
    t = _tables([30], seed=0)
    h = agreement.halves(t)
    assert len(h) == 4 and {"half 0", "half 1"} <= set(h.columns)
    assert h["half 0"].to_numpy() == pytest.approx(h["half 1"].to_numpy(), abs=0.05)


def test_the_outcome_passes_fails_or_cannot_judge():
    ok = {"moving": {"retrain": 4, "new": 4}, "spearman": 0.9, "spearman_ceiling": 0.95, "opposite": 0}
    assert agreement.outcome(ok | {"recall": 1.0, "precision": 0.8}) == "passes"
    assert agreement.outcome(ok | {"recall": 0.5, "precision": 1.0}) == "fails"  # testable, misses recall
    assert agreement.outcome(ok | {"recall": 1.0, "precision": 1.0, "opposite": 1}) == "fails"
    assert agreement.outcome(ok | {"recall": 1.0, "precision": 1.0, "spearman": 0.8}) == "fails"  # 0.84 < 0.855
    few = ok | {"moving": {"retrain": 2, "new": 5}, "recall": 0.0, "precision": 0.0}
    assert agreement.outcome(few) == "cannot judge detection"
    assert agreement.outcome(few | {"spearman": 0.5}) == "fails"  # the ranks alone can fail it


def test_disagreements_list_the_moving_pairs_first():
    ref, new = _tables([30, 0, 10], seed=0, noise=0.2), _tables([10, 0, 10 / 3], seed=1, noise=0.2)
    d = agreement.disagreements(ref, new)
    moving = d["verdict retrain"].isin({"up", "down"}) | d["verdict new"].isin({"up", "down"})
    assert moving.any() and list(moving) == sorted(moving, reverse=True)  # the moving pairs first
    assert np.allclose(d["difference"], d["dR new"] - d["dR retrain"])
    assert (d[~moving]["difference"].abs() > 0.1).all()  # then only the pairs far apart
    same = agreement.disagreements(ref, ref)  # one method against itself: only its moving pairs, no difference
    assert same["verdict retrain"].isin({"up", "down"}).all() and (same["difference"] == 0).all()
