import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from trex_core import artifacts, cache, experts, pipeline
from trex_core.clustering import ClusterConfig
from trex_core.pipeline import CellConfig
from trex_core.sampling import SampleConfig
from trex_core.segments import SegmentConfig
from trex_core.training import TrainConfig

PROXY = TrainConfig(n_layer=1, n_embd=16, context=10, steps=10, eval_every=5, select_episodes=1, warmup=2)


def _cfg(tmp_path, expert, **kw):
    base = dict(
        env="halfcheetah",
        preference=(0.5, 0.5),
        expert=str(expert),
        runs=str(tmp_path / "runs"),
        sample=SampleConfig(m=3, T=40),
        segment=SegmentConfig(l=10, alpha=2),
        cluster=ClusterConfig(k_min=2, k_max=3, n_init=2),
        proxy=PROXY,
        report_episodes=2,
        min_train_segments=2,
        proxy_seeds=1,
        controls=0,
    )
    return CellConfig(**{**base, **kw})


RIGOUR = dict(proxy_seeds=2, controls=1)  # the tests that need seed replicates and controls


@pytest.mark.slow
def test_cell_end_to_end_and_resume(tmp_path, tiny_expert):
    cfg = _cfg(tmp_path, tiny_expert, **RIGOUR)
    res = pipeline.run_cell(cfg, progress=False)
    k = res.clusters.k
    assert list(res.table.policy) == ["expert", "original"] + [f"c{c}" for c in range(k)]
    table = pd.read_csv(res.directory / "attribution" / "table.csv")
    np.testing.assert_allclose(table.dR.values[2:], np.hypot(table.dR1, table.dR2).values[2:], rtol=1e-6)
    assert res.directory == tmp_path / "runs" / "halfcheetah" / "0.5-0.5" / "seed0"
    assert len(res.segments) == 3 * ((40 - 10) // 8 + 1)
    # the reported returns come from the report seeds, distinct from the selection seeds
    assert set(res.returns["original.s0"].seeds) == set(res.returns["c0.control0"].seeds) == {200_000, 200_001}
    # a rerun loads every stage: nothing is retrained (the checkpoint files are untouched)
    stamps = {p: p.stat().st_mtime_ns for p in res.directory.rglob("*.pt")}
    again = pipeline.run_cell(cfg, progress=False)
    assert {p: p.stat().st_mtime_ns for p in res.directory.rglob("*.pt")} == stamps
    pd.testing.assert_frame_equal(again.table, res.table)
    # the recorded wall times are those of the computation, not of loading the cache
    for stage in ("sampling", "encoding", "policies"):
        assert again.timings[stage] == res.timings[stage] > 0


@pytest.mark.slow
def test_parallel_proxies_match_serial(tmp_path, tiny_expert, capsys):
    """Training the proxies in two worker processes gives the serial run's table (seeds are per proxy); the
    progress bar counts the gradient steps of every worker."""
    serial = pipeline.run_cell(_cfg(tmp_path / "a", tiny_expert), progress=False)
    capsys.readouterr()
    parallel = pipeline.run_cell(_cfg(tmp_path / "b", tiny_expert), progress=True, workers=2)
    total = (len(parallel.table) - 1) * PROXY.steps  # π_k and every π_c of one seed, no controls
    assert f"{total}/{total}" in capsys.readouterr().err.split("training ")[-1]
    cols = ["R1", "R2", "dR1", "dR2", "dR", "RAS"]
    np.testing.assert_allclose(parallel.table[cols].values, serial.table[cols].values, rtol=1e-3, atol=1e-3)
    with pytest.raises(ValueError, match="workers=0"):
        pipeline.run_cell(_cfg(tmp_path / "c", tiny_expert), progress=False, workers=0)


@pytest.mark.slow
def test_interrupted_cell_resumes(tmp_path, tiny_expert):
    cfg = _cfg(tmp_path, tiny_expert)
    res = pipeline.run_cell(cfg, progress=False)
    pol = res.directory / "policies"
    # simulate a kill during the last complementary policy: its files are gone, and a stage output is truncated
    last = f"c{res.clusters.k - 1}.s0"
    (pol / f"{last}.pt").unlink()
    (pol / f"{last}_returns.npz").unlink()
    keep = {p: p.stat().st_mtime_ns for p in pol.glob("*.pt")}
    seg = res.directory / "segments" / "segments.npz"
    seg.write_bytes(seg.read_bytes()[:100])
    with pytest.warns(UserWarning, match="segments.npz does not match its recorded digest"):
        again = pipeline.run_cell(cfg, progress=False)
    assert (pol / f"{last}.pt").exists()
    assert all(p.stat().st_mtime_ns == t for p, t in keep.items())
    pd.testing.assert_frame_equal(again.table, res.table)


@pytest.mark.slow
def test_changed_setting_recomputes_downstream_only(tmp_path, tiny_expert):
    res = pipeline.run_cell(_cfg(tmp_path, tiny_expert), progress=False)
    sampled = (res.directory / "sampling" / "episodes.npz").stat().st_mtime_ns
    res2 = pipeline.run_cell(_cfg(tmp_path, tiny_expert, segment=SegmentConfig(l=8, alpha=2)), progress=False)
    assert (res2.directory / "sampling" / "episodes.npz").stat().st_mtime_ns == sampled
    assert len(res2.segments) != len(res.segments)


def test_feature_encoder_and_seed_directory(tmp_path, tiny_expert):
    res = pipeline.run_cell(_cfg(tmp_path, tiny_expert, encoder="features", seed=3), progress=False)
    assert res.embeddings.encoder == "features" and res.directory.name == "seed3"


def test_small_cluster_is_reported(tmp_path, tiny_expert):
    res = pipeline.run_cell(_cfg(tmp_path, tiny_expert, min_train_segments=12), progress=False)
    notes = res.table[res.table.note.fillna("") != ""]
    assert len(notes) == res.clusters.k and notes.note.str.contains("sub-trajector(?:y|ies) left").all()


@pytest.mark.parametrize(
    "kw,msg",
    [
        ({"preference": (0.5, 0.6)}, "sums to"),
        ({"env": "walker"}, "unknown environment 'walker'"),
        ({"segment": SegmentConfig(l=5, alpha=5)}, "l=5 <= overlap"),
        ({"segment": SegmentConfig(l=50, alpha=5)}, "l=50 > episode length T=40"),
        ({"cluster": ClusterConfig(k_min=5, k_max=3)}, "empty"),
        ({"cluster": ClusterConfig(k_min=2, k_max=40)}, "only 12 sub-trajectories"),
        ({"encoder": "lstm"}, "encoder='lstm': expected one of"),
    ],
)
def test_bad_input_fails_before_work(tmp_path, tiny_expert, kw, msg):
    with pytest.raises(ValueError, match=msg):
        pipeline.run_cell(_cfg(tmp_path, tiny_expert, **kw), progress=False)
    assert not (tmp_path / "runs").exists()


def test_expert_of_another_env_is_rejected(tmp_path, tiny_expert):
    with pytest.raises(ValueError, match=r"sizes \(17, 6, 2\); environment trex/MO-Swimmer-v0 has \(8, 2, 2\)"):
        experts.load(tiny_expert, "swimmer")


def test_corrupted_expert(tmp_path):
    p = tmp_path / "bad.pt"
    p.write_bytes(b"not a checkpoint")
    with pytest.raises(artifacts.ArtifactError, match="corrupted or not a trex checkpoint") as err:
        experts.load(p, "halfcheetah")
    assert str(p) in str(err.value) and "weights_only" not in str(err.value)


@pytest.mark.slow
def test_config_json_written(tmp_path, tiny_expert):
    res = pipeline.run_cell(_cfg(tmp_path, tiny_expert), progress=False)
    cfg = json.loads((res.directory / "config.json").read_text())
    assert cfg["sample"]["m"] == 3 and cfg["preference"] == [0.5, 0.5]


# -- a cell killed with SIGKILL in each stage of its first run (issue: finished proxies were lost) ---------------

_KILLER = """
import os, signal, sys
import torch
torch.set_num_threads(int(os.environ.get("TREX_TEST_THREADS", "1")))  # as the test process (conftest)
sys.path.insert(0, {tests!r})
from test_pipeline import _cfg
from trex_core import pipeline, {module}
calls = [0]
original = {module}.{function}

def killing(*args, **kwargs):
    calls[0] += 1
    if calls[0] == {after}:
        os.kill(os.getpid(), signal.SIGKILL)
    return original(*args, **kwargs)

{module}.{function} = killing
pipeline.run_cell(_cfg(__import__("pathlib").Path({tmp!r}), {expert!r}), progress=False)
"""


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, tiny_expert):
    return pipeline.run_cell(_cfg(tmp_path_factory.mktemp("fresh"), tiny_expert), progress=False).table


@pytest.mark.slow
@pytest.mark.parametrize(
    "module, function, after",
    [
        ("sampling", "sample", 1),  # killed in sampling
        ("segments", "split", 1),
        ("encoding", "encode", 1),
        ("clustering", "cluster", 1),
        ("evaluation", "evaluate", 1),  # the expert's evaluation
        ("training", "train", 2),  # pi_k finished, the first pi_c killed
        ("evaluation", "evaluate", 3),  # pi_k and its returns finished, a pi_c's evaluation killed
    ],
)
def test_a_killed_cell_resumes_with_what_it_finished(tmp_path, tiny_expert, uninterrupted, module, function, after):
    import subprocess
    import sys
    from pathlib import Path

    code = _KILLER.format(
        tests=str(Path(__file__).parent),
        module=module,
        function=function,
        after=after,
        tmp=str(tmp_path / "killed"),
        expert=str(tiny_expert),
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == -9, proc.stderr[-2000:]
    root = _cfg(tmp_path / "killed", tiny_expert).directory
    finished = {p: p.stat().st_mtime_ns for p in root.rglob("*.sha256")}
    if (module, function, after) == ("training", "train", 2):
        assert root / "policies" / "original.s0.pt.sha256" in finished
    resumed = pipeline.run_cell(_cfg(tmp_path / "killed", tiny_expert), progress=False)
    assert {p: p.stat().st_mtime_ns for p in finished} == finished  # nothing finished was computed again
    _same_table(resumed.table, uninterrupted)


def _same_table(got: pd.DataFrame, want: pd.DataFrame) -> None:
    """``got`` is ``want`` up to float32 rounding: returns computed in another process (the killed run's) may
    differ in their last bits, which the means hold to rtol 1e-5. A standard deviation is 1-Lipschitz in the
    largest change of its values, so its columns are held to that much in absolute terms (1e-5 of the largest
    |R|), not relative to themselves: a spread of 0.01 among returns of 10 is known to 1e-4, not to 1e-7.
    ΔR^i = (R^i_k - R^i_c)/|R^i_k| (and ΔR, RAS, built from it) is a difference of two such returns: it is
    known to 1e-5 (|R^i_k| + |R^i_c|)/|R^i_k| absolutely, however small it is (a ΔR of 0.002 is not known to
    rtol 1e-5), so those columns are held to that bound, taken at its largest over the table."""
    returns = [c for c in want.columns if c[:1] == "R" and c[1:].isdigit()]
    spread = [c for c in want.columns if c.endswith(" std")]
    delta = [c for c in want.columns if c.split(" ")[0].startswith(("dR", "RAS")) and c not in spread]
    delta = [c for c in delta if pd.api.types.is_float_dtype(want[c])]
    R = want[returns].abs().to_numpy(float)
    R_k = R[list(want.policy).index("original")]
    pd.testing.assert_frame_equal(got.drop(columns=spread + delta), want.drop(columns=spread + delta))
    np.testing.assert_allclose(got[spread].to_numpy(float), want[spread].to_numpy(float), rtol=0, atol=1e-5 * R.max())
    bound = 1e-5 * np.sqrt(len(returns)) * (1 + np.nanmax(R / R_k))  # ΔR's norm: √n times one objective's bound
    np.testing.assert_allclose(got[delta].to_numpy(float), want[delta].to_numpy(float), rtol=0, atol=bound)


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_damaged_artifacts_are_detected_and_recomputed(tmp_path, tiny_expert, damage):
    cfg = _cfg(tmp_path, tiny_expert, **RIGOUR)
    res = pipeline.run_cell(cfg, progress=False)
    items = [
        "sampling/episodes.npz",
        "clustering/clusters.npz",
        "policies/original.s0.pt",
        "policies/c0.control0_returns.npz",
    ]
    for item in items:
        path = res.directory / item
        data = bytearray(path.read_bytes())
        if damage == "truncate":
            data = data[: len(data) // 2]
        else:  # one flipped bit in the middle: the file may still load; its digest no longer matches
            data[len(data) // 2] ^= 0x01
        path.write_bytes(bytes(data))
    with pytest.warns(UserWarning) as caught:
        again = pipeline.run_cell(cfg, progress=False)
    for item in items:
        name = item.split("/")[1]
        assert any(f"{name} does not match its recorded digest" in str(w.message) for w in caught), name
        path = res.directory / item
        assert (path.parent / (path.name + ".sha256")).read_text() == cache.sha256(path)
    pd.testing.assert_frame_equal(again.table, res.table)


@pytest.mark.slow
def test_a_damaged_key_file_reopens_the_stage(tmp_path, tiny_expert, monkeypatch):
    """The stage is computed again (not reused on a key it cannot read), and its key is whole again."""
    cfg = _cfg(tmp_path, tiny_expert)
    res = pipeline.run_cell(cfg, progress=False)
    key = res.directory / "clustering" / "key.json"
    recorded = json.loads(key.read_text())
    key.write_text("{not json")
    calls = []
    real = pipeline.clustering.cluster
    monkeypatch.setattr(pipeline.clustering, "cluster", lambda *a, **kw: calls.append(1) or real(*a, **kw))
    with pytest.warns(UserWarning, match=r"clustering holds results whose key \(key.json\) cannot be read"):
        again = pipeline.run_cell(cfg, progress=False)
    assert calls == [1] and json.loads(key.read_text()) == recorded
    pd.testing.assert_frame_equal(again.table, res.table)
    pipeline.run_cell(cfg, progress=False)
    assert calls == [1]  # with its key whole, the stage is reused


def test_a_cell_resolves_its_environment_once(tmp_path, tiny_expert, monkeypatch):
    """One resolution of the environment's name per cell; every stage gets the spec."""
    from trex_core import envs

    calls = []
    real = envs._resolve_name
    monkeypatch.setattr(envs, "_resolve_name", lambda name: calls.append(name) or real(name))
    pipeline.run_cell(_cfg(tmp_path, tiny_expert), progress=False)
    assert calls == ["halfcheetah"]


@pytest.mark.slow
def test_selection_report_and_sampling_seeds_never_overlap(tmp_path, tiny_expert, monkeypatch):
    """Every rollout of a cell is on its own seeds: D_k, each proxy's selection episodes and the report episodes."""
    from trex_core import evaluation, sampling

    calls = []

    def spy(module):
        original = module.rollout

        def rollout(actor, env_id, preference, seeds, *a, **kw):
            calls.append(tuple(int(s) for s in seeds))
            return original(actor, env_id, preference, seeds, *a, **kw)

        monkeypatch.setattr(module, "rollout", rollout)

    spy(evaluation)
    spy(sampling)
    cfg = _cfg(tmp_path, tiny_expert, proxy=dataclasses.replace(PROXY, select_episodes=2))
    pipeline.run_cell(cfg, progress=False)
    report = tuple(cfg.report_seed + j for j in range(cfg.report_episodes))
    groups = {c for c in calls}
    assert report in groups and len(groups) >= 3  # D_k, selection and report at least
    for g in groups:
        for h in groups:
            assert g == h or not set(g) & set(h), f"seed lists {g} and {h} overlap"


@pytest.mark.slow
def test_load_cell_reads_a_run_cell_and_names_a_missing_one(tmp_path, tiny_expert):
    cfg = _cfg(tmp_path, tiny_expert)
    with pytest.raises(
        cache.NotComputed, match=r"cell halfcheetah at ω = \(0.5, 0.5\) \(seed 0\) was not run: .*sampling"
    ):
        pipeline.load_cell(cfg)
    assert not (tmp_path / "runs").exists()  # nothing written
    res = pipeline.run_cell(cfg, progress=False)
    pd.testing.assert_frame_equal(pipeline.load_cell(cfg).table, res.table)
    (res.directory / "policies" / "c0.s0.pt").unlink()
    with pytest.raises(cache.NotComputed, match="c0.s0.pt was not computed"):
        pipeline.load_cell(cfg)
    assert not (res.directory / "policies" / "c0.s0.pt").exists()  # not retrained


@pytest.mark.slow
def test_ray_backend_gives_the_process_pool_table(tmp_path, tiny_expert):
    """A smoke cell with a local Ray (2 CPUs) equals the process pool's, up to floating-point noise."""
    ray = pytest.importorskip("ray")
    pool = pipeline.run_cell(_cfg(tmp_path / "pool", tiny_expert, **RIGOUR), progress=False, workers=2)
    try:
        on_ray = pipeline.run_cell(
            _cfg(tmp_path / "ray", tiny_expert, **RIGOUR), progress=False, workers=2, backend="ray"
        )
    finally:
        ray.shutdown()
    cols = ["R1", "R2", "dR1", "dR2", "dR", "RAS", "dR control"]
    np.testing.assert_allclose(on_ray.table[cols].values, pool.table[cols].values, rtol=1e-3, atol=1e-3)
    assert (
        tmp_path / "ray" / "runs" / "halfcheetah" / "0.5-0.5" / "seed0" / "policies" / "original.s1.pt.sha256"
    ).exists()
    with pytest.raises(ValueError, match="unknown backend 'spark'"):
        pipeline.run_cell(_cfg(tmp_path / "x", tiny_expert), progress=False, backend="spark")


@pytest.mark.slow
def test_warm_started_proxies_start_from_pi_k_of_their_seed_and_keep_the_retrained_ones(tmp_path, tiny_expert):
    """π_c and each control start from π_k's weights of the same seed (at learning rate 0 they stay there), in
    their own stage: the retrained proxies of the same cell, the reference, are kept beside them."""
    import torch

    cfg = _cfg(tmp_path, tiny_expert, proxy_seeds=2, controls=2, proxy=dataclasses.replace(PROXY, lr=0.0))
    ref = pipeline.run_cell(cfg, progress=False)
    warm_cfg = dataclasses.replace(cfg, proxy_method="warm-start", warm_fraction=0.3)
    warm = pipeline.run_cell(warm_cfg, progress=False)
    d = ref.directory
    assert (d / "attribution" / "table.csv").exists() and (d / "attribution" / "table-warm-start.csv").exists()
    assert (d / "policies" / "c0.s1.pt").exists() and (d / "warm-start" / "c0.s1.pt").exists()
    np.testing.assert_array_equal(warm.returns["original.s1"].per_episode, ref.returns["original.s1"].per_episode)
    k1, c1 = (
        artifacts.load_checkpoint(d / stage / f"{n}.pt")["model"]
        for stage, n in [("policies", "original.s1"), ("warm-start", "c0.s1")]
    )
    assert all(torch.equal(k1[name], c1[name]) for name in k1)
    log = json.loads((d / "warm-start" / "c0.control1.json").read_text())
    assert (log["config"]["steps"], log["config"]["eval_every"], log["config"]["warmup"]) == (3, 0, 0)
    again = pipeline.load_cell(warm_cfg)  # read only, from the caches
    pd.testing.assert_frame_equal(again.table, warm.table)
    # the folder's timings hold both methods' stages; a retrained cell's result leaves the warm starts' out
    assert "warm-start" in warm.timings and "warm-start" in json.loads((d / "timings.json").read_text())
    for retrained in (pipeline.run_cell(cfg, progress=False), pipeline.load_cell(cfg)):
        assert "warm-start" not in retrained.timings and "policies" in retrained.timings
    with pytest.raises(ValueError, match="proxy_method='refit'"):
        pipeline.run_cell(dataclasses.replace(cfg, proxy_method="refit"), progress=False)


def test_a_runs_folder_that_cannot_hold_the_run_is_named_before_any_work(tmp_path, tiny_expert, monkeypatch):
    import shutil

    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match=r"file is a file: expected a folder"):
        pipeline.run_cell(_cfg(tmp_path / "file" / "runs", tiny_expert), progress=False)
    monkeypatch.setattr(artifacts.os, "access", lambda *a: False)  # as root every folder is writable: pretend
    with pytest.raises(ValueError, match="is not writable by this user"):
        pipeline.run_cell(_cfg(tmp_path / "ro", tiny_expert), progress=False)
    monkeypatch.undo()
    full = shutil.disk_usage(tmp_path)._replace(free=10)
    monkeypatch.setattr(artifacts.shutil, "disk_usage", lambda p: full)
    with pytest.raises(ValueError, match=r"disk has 0.0 MB free: this run needs about [\d.]+ MB"):
        pipeline.run_cell(_cfg(tmp_path / "full", tiny_expert), progress=False)
    assert not (tmp_path / "ro").exists() and not (tmp_path / "full").exists()


@pytest.mark.slow
def test_a_second_run_of_a_cell_at_once_is_refused_and_the_lock_goes_with_the_run(tmp_path, tiny_expert):
    import subprocess
    import sys

    cfg = _cfg(tmp_path, tiny_expert)
    cfg.directory.mkdir(parents=True)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"from trex_core import artifacts; import time; artifacts.hold(__import__('pathlib')"
            f".Path({str(cfg.directory / 'run.lock')!r})); print('held', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ValueError, match=rf"in use by process {holder.pid}"):
            pipeline.run_cell(cfg, progress=False)
    finally:
        holder.kill()
        holder.wait()
    pipeline.run_cell(cfg, progress=False)  # the holder's end released it
    pipeline.run_cell(cfg, progress=False)  # and so did this process's own run


@pytest.mark.slow
def test_a_cell_whose_proxies_are_cached_needs_no_ray(tmp_path, tiny_expert, monkeypatch):
    import sys

    cfg = _cfg(tmp_path, tiny_expert)
    first = pipeline.run_cell(cfg, progress=False)
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed: importing it fails
    again = pipeline.run_cell(cfg, progress=False, backend="ray")
    pd.testing.assert_frame_equal(again.table, first.table)
    with pytest.raises(ValueError, match="needs Ray, which is not installed"):
        pipeline.run_cell(_cfg(tmp_path / "other", tiny_expert), progress=False, backend="ray")


def test_an_unreachable_ray_address_is_one_line_before_any_work(tmp_path, tiny_expert):
    import socket

    with socket.socket() as s:  # a port nothing listens on once closed
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cfg = _cfg(tmp_path, tiny_expert)
    with pytest.raises(ValueError, match=rf"Ray address '127.0.0.1:{port}': nothing answers there"):
        pipeline.run_cell(cfg, progress=False, backend="ray", ray_address=f"127.0.0.1:{port}")
    with pytest.raises(ValueError, match="expected host:port"):
        pipeline.run_cell(cfg, progress=False, backend="ray", ray_address="nowhere")
    assert not cfg.directory.exists()
