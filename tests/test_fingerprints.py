"""Each stage of a cell on a small fixed input, its output digested and compared with the digest recorded for
the stage's version (``cache.VERSIONS``, ``tests/fingerprints.json``).

A change to the code that changes a stage's results fails here until the stage's version is bumped, which
invalidates the caches and the book's notebooks that depend on it (:mod:`trex_core.cache`). After a bump,
re-record with ``TREX_RECORD_FINGERPRINTS=1 pytest tests/test_fingerprints.py``. Floats are rounded to 4
significant digits before digesting, so floating-point noise does not count as a change of results.
"""

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from trex_core import attribution, cache, clustering, encoding, envs, policies, proxies, sampling, segments
from trex_core.modt import MODT, ModelConfig, MODTActor

RECORD = Path(__file__).with_name("fingerprints.json")
W = np.array([0.5, 0.5], np.float32)


def _digest(x) -> str:
    def encode(v):
        if dataclasses.is_dataclass(v):
            return {f.name: encode(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, dict):
            return {str(k): encode(u) for k, u in sorted(v.items())}
        if isinstance(v, (list, tuple)):
            return [encode(u) for u in v]
        if isinstance(v, torch.Tensor):
            v = v.detach().numpy()
        a = np.asarray(v)
        if a.dtype.kind == "f":
            return [float(f"{x:.4g}") for x in a.astype(np.float64).ravel()] + [list(a.shape)]
        return a.tolist()

    return hashlib.sha256(json.dumps(encode(x), sort_keys=True).encode()).hexdigest()[:16]


@pytest.fixture(scope="module")
def outputs():
    """Every stage once, on a fixed untrained MODT(P) (seeded initialisation) and tiny budgets."""
    torch.manual_seed(0)
    spec = envs.spec("halfcheetah")
    model = MODT(ModelConfig(spec.obs_dim, spec.act_dim, spec.n_obj, context=10, n_layer=1, n_embd=16)).eval()
    out = {}
    eps = sampling.sample(MODTActor(model), "halfcheetah", W, sampling.SampleConfig(m=3, T=40, seed=7), progress=False)
    out["sampling"] = eps
    seg = segments.split(eps, segments.SegmentConfig(l=10, alpha=2))
    out["segments"] = seg
    emb = encoding.encode(seg, encoding.TransformerEncoder(model))
    out["encoding"] = {"transformer": emb, "features": encoding.encode(seg, encoding.FeatureEncoder())}
    cl = clustering.cluster(emb.vectors, clustering.ClusterConfig(k_min=2, k_max=3, n_init=2))
    out["clustering"] = cl
    out["evaluation"] = policies.evaluate(model, "halfcheetah", W, [200_000, 200_001], T=30)
    cfg = policies.TrainConfig(n_layer=1, n_embd=16, context=10, steps=6, eval_every=3, select_episodes=1, warmup=2)
    data = policies.Trajectories.from_segments(seg)
    jobs, _ = proxies.plan(cl.labels, seeds=2, controls=1, cell_seed=0, min_train=2)
    shared = policies.Conditioning.fit(data)
    pi, log = policies.train(
        policies.Trajectories.from_segments(seg.subset(jobs[-1].keep)),
        "halfcheetah",
        cfg,
        [W],
        T=30,
        progress=False,
        conditioning=shared,
    )
    out["policies"] = {
        "jobs": [(j.name, j.keep) for j in jobs],
        "state": pi.state_dict(),
        "best_step": log["best_step"],
    }
    rng = np.random.default_rng(0)
    returns = {
        name: policies.Returns(np.asarray(m) + rng.standard_normal((5, 2)), np.arange(5), W)
        for name, m in [
            ("original.s0", [1000, 800]),
            ("original.s1", [1005, 795]),
            ("c0.s0", [900, 850]),
            ("c0.s1", [910, 845]),
            ("c0.control0", [990, 805]),
        ]
    }
    table = attribution.attribute(W, returns["original.s0"], returns, k=1, seed=0)
    out["attribution"] = table.drop(columns=["preference", "policy"]).to_dict("list")
    return {name: _digest(v) for name, v in out.items()}


def test_every_stage_has_a_fingerprint(outputs):
    assert set(outputs) == set(cache.VERSIONS)


@pytest.mark.parametrize("stage", sorted(cache.VERSIONS))
def test_results_change_only_with_a_version_bump(outputs, stage):
    recorded = json.loads(RECORD.read_text()) if RECORD.exists() else {}
    if os.environ.get("TREX_RECORD_FINGERPRINTS"):
        recorded[stage] = {"version": cache.VERSIONS[stage], "digest": outputs[stage]}
        RECORD.write_text(json.dumps(recorded, indent=1, sort_keys=True) + "\n")
        pytest.skip("recorded")
    assert stage in recorded, f"no fingerprint for stage {stage!r}: record it (see this module's docstring)"
    if recorded[stage]["version"] != cache.VERSIONS[stage]:
        pytest.fail(
            f"stage {stage!r} is at version {cache.VERSIONS[stage]}, its fingerprint at {recorded[stage]['version']}: "
            "re-record the fingerprints (see this module's docstring)"
        )
    assert outputs[stage] == recorded[stage]["digest"], (
        f"the results of stage {stage!r} changed without a version bump: bump cache.VERSIONS[{stage!r}] "
        "(the caches and the book's notebooks that depend on it become stale) and re-record the fingerprints"
    )
