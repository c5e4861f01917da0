"""Each stage of a cell on a fixed recorded input, its output compared with the output recorded for the stage's
version (``cache.VERSIONS``, ``tests/data/recorded/``), on any CPU.

What it is for: a code change that changes a stage's results fails here until the stage's version is bumped,
which invalidates the caches and the book's notebooks that depend on it (:mod:`trex_core.cache`). After a bump,
re-record with ``TREX_RECORD_FINGERPRINTS=1 pytest tests/test_fingerprints.py``.

Why it holds on another CPU (or another torch thread count): every stage's input is a recorded file, never the
recomputed output of the stage before it, so no chaotic dynamics sit between a recorded input and a compared
output beyond the stage's own few steps: the model is a recorded checkpoint (not a seeded initialisation, whose
normal draws torch vectorises by CPU), segments read recorded episodes, encoding recorded segments, clustering
recorded embeddings, training recorded segments. What is exact on every machine (shapes, integers, labels, seeds,
the jobs' masks, the chosen checkpoint's step) is compared exactly; floats within :data:`TOL`, whose margin
``test_the_tolerance_covers_rounding`` measures: a relative perturbation of :data:`PERTURB` of the stage's float
input (1e-6: ten times float32's unit roundoff, more than another reduction order gives a float32 result) moves
every output by less than a tenth of its tolerance. ``test_a_changed_stage_is_noticed`` shows that the comparison
fails when a stage computes something else (a changed setting stands in for a changed code path).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from trex_core import (
    artifacts,
    attribution,
    cache,
    clustering,
    encoding,
    envs,
    evaluation,
    proxies,
    sampling,
    segments,
    training,
)
from trex_core.modt import MODT, ModelConfig, MODTActor

DATA = Path(__file__).with_name("data") / "recorded"
RECORD = bool(os.environ.get("TREX_RECORD_FINGERPRINTS"))
W = np.array([0.5, 0.5], np.float32)
ENV = "halfcheetah"

#: (rtol, atol) of each stage's float outputs; their margin is measured by test_the_tolerance_covers_rounding
TOL = {
    "sampling": (1e-4, 1e-4),
    "segments": (0.0, 0.0),
    "encoding": (1e-4, 1e-5),
    "clustering": (1e-4, 1e-5),
    "evaluation": (1e-4, 1e-5),
    "policies": (1e-4, 1e-4),
    "policies-common": (1e-4, 1e-4),
    "warm-start": (1e-4, 1e-4),
    "attribution": (1e-9, 1e-12),
}
#: relative size of the perturbation of a stage's float input that stands in for another CPU's rounding
PERTURB = 1e-6


def _model_config() -> ModelConfig:
    spec = envs.spec(ENV)
    return ModelConfig(spec.obs_dim, spec.act_dim, spec.n_obj, context=10, n_layer=1, n_embd=16)


def _train_config() -> training.TrainConfig:
    """A large learning rate, so that the two checkpoint candidates score clearly apart (the choice is compared
    exactly)."""
    return training.TrainConfig(
        n_layer=1, n_embd=16, context=10, steps=6, eval_every=3, select_episodes=1, warmup=2, lr=1e-2
    )


def _perturbed(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return (x * (1 + PERTURB * rng.standard_normal(x.shape))).astype(x.dtype)


# one function per stage: (recorded inputs, options) -> a flat dict of arrays (what is compared)


def run_sampling(inp, perturb=None, m=3):
    model = inp.model(perturb)
    eps = sampling.sample(MODTActor(model), ENV, W, sampling.SampleConfig(m=m, T=40, seed=7), progress=False)
    return _flat(eps)


def run_segments(inp, perturb=None, alpha=2):
    return _flat(segments.split(inp.episodes(perturb), segments.SegmentConfig(l=10, alpha=alpha)))


def run_encoding(inp, perturb=None, features=False):
    seg, model = inp.segments(perturb), inp.model(perturb)
    enc = encoding.FeatureEncoder() if features else encoding.TransformerEncoder(model)
    return {"vectors": encoding.encode(seg, enc).vectors}


def run_clustering(inp, perturb=None, k_max=3):
    vectors = inp.arrays("encoding")["vectors"]
    if perturb is not None:
        vectors = _perturbed(vectors, perturb)
    return _flat(clustering.cluster(vectors, clustering.ClusterConfig(k_min=2, k_max=k_max, n_init=2)))


def run_evaluation(inp, perturb=None, T=30):
    r = evaluation.evaluate(inp.model(perturb), ENV, W, [200_000, 200_001], T=T)
    return _flat(r)


def run_policies(inp, perturb=None, steps=6):
    seg = inp.segments(perturb)
    labels = inp.arrays("clustering")["labels"]
    jobs, _ = proxies.plan(labels, seeds=2, controls=1, cell_seed=0, min_train=2)
    cfg = dataclasses.replace(_train_config(), steps=steps)
    data = training.Trajectories.from_segments(seg)
    shared = training.Conditioning.fit(data)
    pi, log = training.train(
        training.Trajectories.from_segments(seg.subset(jobs[-1].keep)),
        ENV,
        cfg,
        [W],
        T=30,
        progress=False,
        conditioning=shared,
    )
    out = {f"state.{k}": v.numpy() for k, v in pi.state_dict().items()}
    out |= {f"keep.{j.name}": j.keep for j in jobs}
    out["best_step"] = np.asarray(log["best_step"])
    out["scores"] = np.asarray([e["score"] for e in log["evals"]])
    return out


def run_policies_common(inp, perturb=None, steps=6):
    """The same control as :func:`run_policies` trained with common random numbers: on all of D_k, its windows
    from the stream common to its seed (``keep``: its mask)."""
    seg = inp.segments(perturb)
    labels = inp.arrays("clustering")["labels"]
    jobs, _ = proxies.plan(labels, seeds=2, controls=1, cell_seed=0, min_train=2)
    data = training.Trajectories.from_segments(seg)
    cfg = dataclasses.replace(_train_config(), steps=steps)
    pi, log = training.train(
        data, ENV, cfg, [W], T=30, progress=False, conditioning=training.Conditioning.fit(data), keep=jobs[-1].keep
    )
    out = {f"state.{k}": v.numpy() for k, v in pi.state_dict().items()}
    out["best_step"] = np.asarray(log["best_step"])
    out["scores"] = np.asarray([e["score"] for e in log["evals"]])
    return out


def run_warm_start(inp, perturb=None, steps=3):
    """A warm-started π_c: the recorded π of the policies stage fine-tuned on D_k without a cluster."""
    seg = inp.segments(perturb)
    labels = inp.arrays("clustering")["labels"]
    start = {
        k.removeprefix("state."): torch.from_numpy(v)
        for k, v in inp.arrays("policies").items()
        if k.startswith("state.")
    }
    shared = training.Conditioning.fit(training.Trajectories.from_segments(seg))
    pi, _ = training.train(
        training.Trajectories.from_segments(seg.subset(labels != 0)),
        ENV,
        proxies.warm_start_config(_train_config(), steps),
        [W],
        T=30,
        progress=False,
        conditioning=shared,
        init=start,
    )
    return {f"state.{k}": v.numpy() for k, v in pi.state_dict().items()}


def run_attribution(inp, perturb=None, seed=0):
    base = {
        "original.s0": [1000, 800],
        "original.s1": [1005, 795],
        "c0.s0": [900, 850],
        "c0.s1": [910, 845],
        "c0.control0": [990, 805],
    }
    wiggle = np.array([[0.0, 1.5], [-2.0, 0.5], [1.0, -1.0], [0.5, 2.0], [-1.5, -0.5]])  # fixed, no generator
    returns = {n: evaluation.Returns(np.asarray(m) + wiggle, np.arange(5), W) for n, m in base.items()}
    table = attribution.attribute(W, returns["original.s0"], returns, k=1, seed=seed)
    cols = [c for c in table.columns if c not in ("preference", "policy")]
    return {
        c: table[c].to_numpy(float) if table[c].dtype.kind in "biuf" else np.array([str(x) for x in table[c]])
        for c in cols
    }


STAGES = {
    "sampling": run_sampling,
    "segments": run_segments,
    "encoding": run_encoding,
    "clustering": run_clustering,
    "evaluation": run_evaluation,
    "policies": run_policies,
    "policies-common": run_policies_common,
    "warm-start": run_warm_start,
    "attribution": run_attribution,
}
#: a changed setting per stage, standing in for a code change that changes its results
MUTANTS = {
    "sampling": {"m": 2},
    "segments": {"alpha": 3},
    "encoding": {"features": True},
    "clustering": {"k_max": 2},
    "evaluation": {"T": 29},
    "policies": {"steps": 5},
    "policies-common": {"steps": 5},
    "warm-start": {"steps": 2},
    "attribution": {"seed": 1},
}
#: stages whose float input a perturbation can reach (segments copies, attribution is fixed arithmetic)
PERTURBABLE = ["sampling", "encoding", "clustering", "evaluation", "policies", "policies-common", "warm-start"]


def _flat(obj) -> dict[str, np.ndarray]:
    return {f.name: np.asarray(getattr(obj, f.name)) for f in dataclasses.fields(obj)}


class Recorded:
    """The recorded inputs: a checkpoint and each stage's recorded output (``DATA/<stage>.npz``)."""

    def model(self, perturb=None) -> MODT:
        ckpt = artifacts.load_checkpoint(DATA / "model.pt")
        model = MODT(ModelConfig(**ckpt["config"]))
        state = ckpt["model"]
        if perturb is not None:
            state = {k: torch.from_numpy(_perturbed(v.numpy(), perturb)) for k, v in state.items()}
        model.load_state_dict(state)
        return model.eval()

    def arrays(self, stage: str) -> dict[str, np.ndarray]:
        with np.load(DATA / f"{stage}.npz", allow_pickle=False) as z:
            return dict(z)

    def episodes(self, perturb=None) -> sampling.Episodes:
        a = self.arrays("sampling")
        if perturb is not None:
            a = {**a, "obs": _perturbed(a["obs"], perturb), "actions": _perturbed(a["actions"], perturb)}
        return sampling.Episodes(**{k: (v.item() if v.ndim == 0 else v) for k, v in a.items()})

    def segments(self, perturb=None) -> segments.Segments:
        a = self.arrays("segments")
        if perturb is not None:
            a = {**a, "obs": _perturbed(a["obs"], perturb)}
        return segments.Segments(**a)


def _record() -> None:
    """Write the checkpoint and every stage's output, in order (each stage reads what the one before wrote)."""
    DATA.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    model = MODT(_model_config())
    artifacts.save_checkpoint(DATA / "model.pt", model.checkpoint())
    inp = Recorded()
    for stage, run in STAGES.items():
        np.savez(DATA / f"{stage}.npz", **run(inp))
    versions = {"versions": cache.VERSIONS, "recorded with": {"torch": torch.__version__, "numpy": np.__version__}}
    (DATA / "versions.json").write_text(json.dumps(versions, indent=1, sort_keys=True) + "\n")


@pytest.fixture(scope="module")
def recorded() -> Recorded:
    if RECORD:
        _record()
    if not (DATA / "versions.json").exists():
        pytest.fail(f"no recorded results in {DATA}: record them (see this module's docstring)")
    return Recorded()


def _mismatches(got: dict, want: dict, stage: str, margin: float = 1.0) -> list[str]:
    """What differs: a missing or extra output, another shape or dtype kind, an exact value, or a float beyond
    ``margin`` x the stage's tolerance."""
    rtol, atol = TOL[stage]
    out = [f"{k}: missing" for k in want.keys() - got.keys()] + [f"{k}: not recorded" for k in got.keys() - want]
    for k in sorted(want.keys() & got.keys()):
        g, w = np.asarray(got[k]), np.asarray(want[k])
        if g.shape != w.shape or g.dtype.kind != w.dtype.kind:
            out.append(f"{k}: {g.dtype}{g.shape} against recorded {w.dtype}{w.shape}")
        elif g.dtype.kind == "f":
            excess = np.abs(g - w) - margin * (atol + rtol * np.abs(w))
            if np.nanmax(excess, initial=-1) > 0 or (np.isnan(g) != np.isnan(w)).any():
                out.append(f"{k}: largest difference {np.nanmax(np.abs(g - w)):.3g} (rtol {rtol}, atol {atol})")
        elif not np.array_equal(g, w):
            out.append(f"{k}: {g.ravel()[:6]} against recorded {w.ravel()[:6]}")
    return out


def test_every_stage_is_recorded_at_its_version(recorded):
    assert set(STAGES) == set(cache.VERSIONS)
    versions = json.loads((DATA / "versions.json").read_text())["versions"]
    stale = {s: (versions.get(s), v) for s, v in cache.VERSIONS.items() if versions.get(s) != v}
    assert not stale, f"stages at another version than recorded (recorded, now): {stale}; re-record (see docstring)"


@pytest.mark.parametrize("stage", list(STAGES))
def test_results_change_only_with_a_version_bump(recorded, stage):
    bad = _mismatches(STAGES[stage](recorded), recorded.arrays(stage), stage)
    assert not bad, (
        f"the results of stage {stage!r} changed without a version bump: {bad}; bump cache.VERSIONS[{stage!r}] "
        "(the caches and the book's notebooks that depend on it become stale) and re-record the results"
    )


@pytest.mark.parametrize("stage", PERTURBABLE)
def test_the_tolerance_covers_rounding(recorded, stage):
    """Another CPU's rounding, magnified: a 1e-6 relative perturbation of the input stays within TOL / 10."""
    bad = _mismatches(STAGES[stage](recorded, perturb=np.random.default_rng(0)), recorded.arrays(stage), stage, 0.1)
    assert not bad, f"stage {stage!r} amplifies a {PERTURB:g} perturbation beyond a tenth of its tolerance: {bad}"


def test_the_selection_is_decided_beyond_the_tolerance(recorded):
    """The chosen checkpoint is compared exactly: the recorded best score beats the others by more than TOL."""
    scores = recorded.arrays("policies")["scores"]
    rtol, atol = TOL["policies"]
    gap = np.sort(scores)[-1] - np.sort(scores)[-2]
    assert gap > 10 * (atol + rtol * np.abs(scores).max()), f"selection scores {scores} too close to compare"


@pytest.mark.parametrize("stage", list(STAGES))
def test_a_changed_stage_is_noticed(recorded, stage):
    assert _mismatches(STAGES[stage](recorded, **MUTANTS[stage]), recorded.arrays(stage), stage)
