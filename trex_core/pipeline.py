"""One PLA cell (one environment, one preference, one seed), stage by stage, cached on disk.

Each stage writes under ``runs/<env>/<preference>/seed<n>/<stage>/`` together
with ``key.json``, a hash of its version and of everything its output depends
on (:mod:`trex_core.cache`). A stage whose key matches is loaded instead of
recomputed; every item is written atomically with its digest beside it, and
the proxies are cached one by one, so a cell killed at any moment resumes
where it stopped and a damaged file is computed again.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import asdict, dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from . import (
    actors,
    artifacts,
    attribution,
    backends,
    cache,
    checks,
    clustering,
    encoding,
    envs,
    evaluation,
    experts,
    proxies,
    runs,
    sampling,
    seeding,
    segments,
    training,
)
from .clustering import ClusterConfig, Clusters
from .encoding import Embeddings
from .evaluation import Returns
from .modt import MODTActor
from .sampling import Episodes, SampleConfig
from .seeding import seed_everything
from .segments import SegmentConfig, Segments
from .training import TrainConfig


@dataclass
class CellConfig:
    """Everything one PLA cell depends on (the notebook's parameters cell lists the same fields)."""

    env: str = "halfcheetah"
    """Short name (halfcheetah, ant, swimmer) or a gymnasium / MO-Gymnasium id."""
    preference: tuple[float, ...] = (0.5, 0.5)
    """ω_k: non-negative, one entry per objective, summing to 1."""
    seed: int = 0
    """Replication seed, the sample of D_k (the run folder's ``seed<n>``): seeds sampling, clustering and every
    proxy training. Not ``proxy.seed`` (the proxies' base training seed) nor ``proxy_seeds`` (N, how many)."""
    expert: str | None = None
    """Path of an expert checkpoint; None: the expert shipped for env."""
    policy: str | None = None
    """``MODULE:FACTORY``: explain a policy that is not a MODT(P) instead of the expert (:mod:`trex_core.actors`;
    its cell encodes with the model-free features)."""
    sample: SampleConfig = field(default_factory=SampleConfig)
    """m, ε, T of D_k."""
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    """l and α of the sub-trajectories."""
    encoder: str = "transformer"
    """'transformer' (the expert's own embedding, the paper's) or 'features' (model-free)."""
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    """k range and K-means settings."""
    proxy: TrainConfig | None = None
    """Size and budget of pi_k and every pi_c (identical for all); None: the environment's
    (:func:`trex_core.proxies.proxy_config`)."""
    report_episodes: int = 10
    """Evaluation episodes per policy for the reported returns."""
    proxy_seeds: int = 3
    """N: how many training seeds pi_k and every pi_c get, each derived from ``proxy.seed``, the replicate and
    ``seed`` (the table's intervals are over them and the report episodes)."""
    controls: int = 3
    """R: size-matched random removals per cluster, each a proxy trained on the rest (0: no control)."""
    proxy_method: str = "retrain"
    """How π_c and each control are trained: 'retrain' (from a fresh initialisation, the paper's; the reference)
    or 'warm-start' (from π_k's weights of the same seed, fine-tuned on their part of D_k for ``warm_fraction``
    steps; :mod:`trex_core.proxies`)."""
    warm_fraction: float = 0.4
    """Fine-tuning steps of a warm-started π_c or control, as a fraction of the proxy's steps."""
    coupling: str = field(default="independent", metadata=artifacts.ADDED_LATER)
    """How the proxies of one training seed draw their batches: 'independent' (each from its own data's stream,
    as the paper and every record before the option); 'common' (common random numbers: π_k, every π_c and every
    control of seed s share one window stream, a removal taking its windows out of it, meant to share their noise
    so that it cancels in ΔR^i; :func:`trex_core.windows.common`; whether it does on real cells,
    ``benchmarks/coupling.py``). 'common' retrains every proxy (its own stage, ``policies-common``)."""

    @property
    def warm_steps(self) -> int:
        """The fine-tuning steps of a warm start (:attr:`warm_fraction` of the proxy's steps, at least 1)."""
        return max(1, round(self.warm_fraction * self.proxy.steps))

    report_seed: int = 200_000
    """First seed of the report episodes (disjoint from the selection seeds)."""
    min_train_segments: int = 10
    """A pi_c whose training set would be smaller than this is reported as not trainable."""
    runs: str = "runs"
    """Root of the run directories."""

    def __post_init__(self):
        for name, cls in (
            ("sample", SampleConfig),
            ("segment", SegmentConfig),
            ("cluster", ClusterConfig),
            ("proxy", TrainConfig),
        ):
            v = getattr(self, name)
            if isinstance(v, dict):
                setattr(self, name, cls(**v))
        if self.proxy is None:
            self.proxy = proxies.proxy_config(self.spec)
        self.preference = tuple(float(x) for x in self.preference)

    @cached_property
    def spec(self) -> envs.EnvSpec:
        """The environment, resolved once per cell (and passed along to every stage)."""
        return envs.spec(self.env)

    @property
    def directory(self) -> Path:
        pref = "-".join(f"{x:g}" for x in self.preference)
        return Path(self.runs) / envs.short_name(self.spec) / pref / f"seed{self.seed}"

    def validate(self) -> dict:
        """Check every setting before any work starts (:mod:`trex_core.checks`: each settings dataclass's
        ``check``, named as ``sample.epsilon``, ``proxy.steps``, ..., then the combinations); returns the
        environment resolved once (:class:`envs.EnvSpec`)."""
        checks.fields(
            self,
            "",
            seed=checks.SEED,
            report_episodes=checks.at_least(1),
            proxy_seeds=checks.at_least(1),
            controls=checks.at_least(0),
            warm_fraction=checks.within(0, 1, open_lo=True),
            report_seed=checks.SEED,
            min_train_segments=checks.at_least(1),
            encoder=checks.one_of(*sorted(ENCODERS)),
            proxy_method=checks.one_of(*proxies.METHODS),
            coupling=checks.one_of(*COUPLINGS),
        )
        if self.policy and self.expert:
            raise ValueError(
                f"policy={self.policy!r} with expert={self.expert!r}: a policy cell explains that policy, not an "
                "expert; expected one of them"
            )
        if self.coupling != "independent" and self.proxy_method != "retrain":
            raise ValueError(
                f"coupling={self.coupling!r} with proxy_method={self.proxy_method!r}: expected proxy_method='retrain' "
                "(a warm start already couples π_c to π_k through its weights)"
            )
        for name in NESTED:
            getattr(self, name).check(f"{name}.")
        spec = self.spec
        sampling.check_preference(self.preference, spec.n_obj)
        segments.check_config(self.segment, self.sample.T)
        n_max = self.sample.m * ((self.sample.T - self.segment.l) // (self.segment.l - self.segment.alpha) + 1)
        clustering.check_config(self.cluster, n_max)
        seeding.check_disjoint(seeding.cell_ranges(self))
        return spec


ENCODERS = {"transformer", "features"}
#: how the proxies of one seed draw their batches (:attr:`CellConfig.coupling`)
COUPLINGS = ("independent", "common")
#: the nested settings of a cell, by the prefix of their names in :func:`resolved`
NESTED = ("sample", "segment", "cluster", "proxy")


@dataclass
class CellResult:
    config: CellConfig
    episodes: Episodes
    segments: Segments
    embeddings: Embeddings
    clusters: Clusters
    returns: dict[str, Returns]
    table: pd.DataFrame
    timings: dict[str, float]
    skipped: dict[int, str]
    directory: Path
    #: what this call loaded from the run folder instead of computing: a stage's name, or for the proxies
    #: ``"proxies"`` with how many of how many (a fresh run: empty)
    reused: dict[str, str] = field(default_factory=dict)


@artifacts.releases_holds
def run_cell(
    cfg: CellConfig,
    progress: bool = True,
    workers: int = 1,
    sample_workers: int = 1,
    readonly: bool = False,
    until: str | None = None,
    backend: str = "process",
    ray_address: str | None = None,
    actor=None,
    actor_id: str | None = None,
) -> CellResult:
    """PLA at one preference: sample D_k, split, encode, cluster, train pi_k and every pi_c, attribute.

    ``workers`` > 1 trains that many proxies at once in separate processes (one torch thread each by
    default); every proxy is seeded by itself, so ``workers`` changes nothing but floating-point noise.
    ``backend="ray"`` trains them as Ray tasks instead (:mod:`trex_core.proxies`; ``ray_address``: a running
    cluster, default ``RAY_ADDRESS`` or a local Ray with ``workers`` CPUs).
    ``sample_workers`` > 1 samples D_k in that many processes (:func:`sampling.sample`); D_k is the
    same up to floating-point noise, which the dynamics can grow, and a cached D_k is kept either way.
    ``readonly=True`` only loads a cell that was run: nothing is computed or written, and a missing stage
    raises :class:`cache.NotComputed` naming it (see :func:`load_cell`). ``until="clustering"`` stops after
    step 3 (D_k, its sub-trajectories, embeddings and clusters; no proxies, ``table`` is None); ``until="proxies"``
    (read only) checks that every proxy is cached, loading none: whether a cell is finished (``table`` None).
    ``actor`` (with ``actor_id``, a name of the policy and its weights that keys the cache) explains a policy that
    is not a MODT(P): an actor of the sampler's protocol or a function ``(obs, ω) -> action``, as
    ``cfg.policy`` does from the command line (:mod:`trex_core.actors`); its cell encodes with the model-free
    features, since there is no transformer to encode with.
    """
    if backend not in backends.BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {backends.BACKENDS}")
    if until not in (None, "clustering", "proxies") or (until == "proxies" and not readonly):
        raise ValueError(f"until={until!r}; expected None, 'clustering' or (read only) 'proxies'")
    if workers < 1 or sample_workers < 1:
        raise ValueError(f"workers={workers}, sample_workers={sample_workers}; expected at least 1 each")
    spec = cfg.validate()
    if backend == "ray" and not readonly:
        backends.check_address(ray_address or os.environ.get("RAY_ADDRESS"))
    if actor is None and cfg.policy:
        actor, actor_id = actors.load(cfg.policy, spec)
    if actor is not None:
        if not actor_id:
            raise ValueError(
                "run_cell(actor=...) needs actor_id: a name of the policy and its weights (it keys the cache)"
            )
        actor = actors.as_actor(actor, f"actor {actor_id!r}")
        actors.check(actor, spec, f"actor {actor_id!r}")
        actor = actors.Checked(actor, spec, f"actor {actor_id!r}")
        cfg = replace(cfg, encoder="features")  # no transformer to encode with: what config.json records
        expert, expert_path, expert_id = None, None, actor_id
    else:
        expert_path = Path(cfg.expert) if cfg.expert else experts.default_path(cfg.env)
        expert = experts.load(expert_path, spec)
        expert_id, actor = artifacts.file_digest(expert_path), MODTActor(expert)
    encoder, w = cfg.encoder, np.asarray(cfg.preference, np.float32)
    root = runs.folder(cfg, None if expert is not None else expert_id)
    if not readonly:
        artifacts.check_room(root, runs.room(cfg, spec, workers))
        root.mkdir(parents=True, exist_ok=True)
        artifacts.hold(root / "run.lock")  # a second run of this cell at once is refused, naming this process
        artifacts.save_json(root / "config.json", {**asdict(cfg), "expert_path": str(expert_path), "actor": expert_id})
    timings: dict[str, float] = {}
    done: dict[str, tuple[int, int]] = {}  # per proxy stage: proxies found finished, proxies planned
    seed_everything(cfg.seed)

    def timed(name, compute):
        """``compute`` that records its wall time when it runs (a stage loaded from the cache keeps its old time)."""

        def run():
            t0 = time.time()
            out = compute()
            timings[name] = time.time() - t0
            return out

        return run

    # 1. sampling
    seeds = seeding.cell_ranges(cfg)
    s_cfg = SampleConfig(**{**asdict(cfg.sample), "seed": seeds["D_k"].start})
    st = cache.Stage(root, "sampling", expert_id, spec.env_id, cfg.preference, s_cfg, readonly=readonly)
    sample = timed(
        "sampling",
        lambda: sampling.sample(actor, spec, w, s_cfg, progress=progress, workers=sample_workers),
    )
    episodes = st.arrays("episodes.npz", Episodes, sample)
    if isinstance(actor, actors.Checked) and actor.out_of_range:
        warnings.warn(
            f"{actor.what}: {actor.out_of_range} of {actor.actions} actions had an entry outside the action space "
            f"[{actor.low.min():g}, {actor.high.max():g}]; the sampler clipped them",
            stacklevel=2,
        )
    # 2. segmentation
    sg = cache.Stage(root, "segments", st.key, cfg.segment, readonly=readonly)
    seg = sg.arrays("segments.npz", Segments, timed("segments", lambda: segments.split(episodes, cfg.segment)))
    # 3. encoding
    en = cache.Stage(
        root, "encoding", sg.key, encoder, expert_id if encoder == "transformer" else None, readonly=readonly
    )
    enc = encoding.TransformerEncoder(expert) if encoder == "transformer" else encoding.FeatureEncoder()
    emb = en.arrays("embeddings.npz", Embeddings, timed("encoding", lambda: encoding.encode(seg, enc)))
    # 4. clustering
    c_cfg = ClusterConfig(
        **{**asdict(cfg.cluster), "random_state": seeding.derive("cell", cfg.cluster.random_state, cfg.seed)}
    )
    cs = cache.Stage(root, "clustering", en.key, c_cfg, readonly=readonly)
    cl = cs.arrays("clusters.npz", Clusters, timed("clustering", lambda: clustering.cluster(emb.vectors, c_cfg)))
    if until == "clustering":
        return CellResult(cfg, episodes, seg, emb, cl, {}, None, timings, {}, root)
    # 5. the expert, pi_k and every pi_c, evaluated on the report seeds
    report = list(seeds["report"])
    ev = cache.Stage(
        root, "evaluation", expert_id, spec.env_id, cfg.preference, report, cfg.sample.T, readonly=readonly
    )
    evaluate_expert = timed(
        "expert evaluation",
        lambda: evaluation.evaluate(
            actor if expert is None else expert,
            spec,
            w,
            report,
            cfg.sample.T,
            progress=progress and "evaluating the expert",
        ),
    )
    returns = {"expert": ev.arrays("expert.npz", Returns, evaluate_expert)}
    p_cfg = TrainConfig(**{**asdict(cfg.proxy), "seed": seeding.derive("cell", cfg.proxy.seed, cfg.seed)})
    jobs, skipped = proxies.plan(cl.labels, cfg.proxy_seeds, cfg.controls, cfg.seed, cfg.min_train_segments)
    common = cfg.coupling == "common"
    stage_name = "policies-common" if common else "policies"
    po = cache.Stage(root, stage_name, cs.key, p_cfg, report, cfg.min_train_segments, readonly=readonly)
    conditioning = training.Conditioning.fit(training.Trajectories.from_segments(seg))  # shared by every proxy

    def run(jobs_, stage, p_cfg_, init):
        return backends.train_all(
            jobs_,
            stage.dir,
            seg,
            spec,
            w,
            p_cfg_,
            cfg.sample.T,
            report,
            conditioning,
            workers,
            progress,
            backend,
            ray_address,
            init,
            common,
        )

    warm = cfg.proxy_method == "warm-start"
    first = [j for j in jobs if j.policy == "original"] if warm else jobs  # retraining: every proxy from scratch
    ws = cache.Stage(root, "warm-start", po.key, cfg.warm_steps, readonly=readonly) if warm else po
    if until == "proxies":  # every proxy's files cached and sealed, none loaded
        for stage, some in ((po, first), (ws, [j for j in jobs if j not in first])):
            proxies.require(some, stage)
        return CellResult(cfg, episodes, seg, emb, cl, returns, None, timings, skipped, root)
    models, proxy_returns = _proxies(first, po, stage_name, p_cfg, None, timings, done, readonly, run)
    if warm:  # π_c and the controls from π_k of the same seed
        rest = [j for j in jobs if j.policy != "original"]
        init = {j.name: po.path(proxies.warm_start_of(j, cfg.proxy_seeds) + ".pt").read_bytes() for j in rest}
        more = _proxies(
            rest, ws, "warm-start", proxies.warm_start_config(p_cfg, cfg.warm_steps), init, timings, done, readonly, run
        )
        models, proxy_returns = models | more[0], proxy_returns | more[1]
    returns |= proxy_returns
    # 6. attribution
    t0 = time.time()
    df = attribution.cell_table(w, returns["expert"], proxy_returns, models, seg, cl, skipped, cfg.seed)
    if readonly:
        timings = runs.own_timings(artifacts.load_json(root / "timings.json"), cfg)
        return CellResult(cfg, episodes, seg, emb, cl, returns, df, timings, skipped, root)
    runs.write_csv(df, root / "attribution" / runs.table_name(cfg))
    timings["attribution"] = time.time() - t0
    new = set(timings)
    timings = runs.save_timings(root, timings)
    reused = {n: "all" for n in ("sampling", "segments", "encoding", "clustering", "expert evaluation") if n not in new}
    reused |= {n: f"{d} of {t}" for n, (d, t) in done.items() if d}
    own = runs.own_timings(timings, cfg)
    return CellResult(cfg, episodes, seg, emb, cl, returns, df, own, skipped, root, reused)


def _proxies(jobs, stage, name, p_cfg, init, timings, done, readonly, run):
    """Train (or load) ``jobs`` in ``stage`` (``run``: the cell's backend call), recording the stage's wall time
    under ``name`` when anything was trained, and in ``done[name]`` how many of the jobs were already finished."""
    t0, finished = time.time(), sum(proxies.done(stage, j.name) for j in jobs)
    done[name], trained = (finished, len(jobs)), finished < len(jobs)
    if readonly:
        proxies.require(jobs, stage)
    out = run(jobs, stage, p_cfg, init)
    if trained:
        timings[name] = time.time() - t0
    return out


def load_cell(cfg: CellConfig) -> CellResult:
    """A cell that was run, loaded without computing anything; :class:`cache.NotComputed` names what is missing."""
    try:
        return run_cell(cfg, progress=False, readonly=True)
    except cache.NotComputed as e:
        raise cache.NotComputed(f"cell {cfg.env} at ω = {cfg.preference} (seed {cfg.seed}) was not run: {e}") from e
