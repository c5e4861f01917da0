"""The behaviour learners by name, the settings that pick one, and what an expert card says about them.

A :class:`BehaviourConfig` names the environment, the learner and its training seed, and holds each learner's
own settings (:class:`~.capql.CAPQLConfig`, :class:`~.ars.ARSConfig`, :class:`~.ppo.PPOConfig`); only the
chosen learner's enter the run's key (:meth:`BehaviourConfig.key`), with the body it trains on. A run is the
``behaviour`` stage of its work directory (:class:`trex_core.cache.Stage`): other settings empty it; a larger budget
of a learner in :data:`EXTENDABLE` trains on from where the run stopped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .. import artifacts, cache, checks, envs
from . import ars, capql, population, ppo

#: each learner's module: its settings, its exported policy and its ``train``
LEARNERS = {"capql": capql, "ars": ars, "ppo": ppo}
#: short names of the learners, as the cards and the book print them
LABELS = {"capql": "CAPQL", "ars": "ARS population", "ppo": "PPO"}
#: learners whose run trains on when its budget ``steps`` grows (so the budget is not in the stage's key); an ARS
#: run splits its budget over its grid policies, so there the budget is part of the key
EXTENDABLE = ("capql", "ppo")


@dataclass
class BehaviourConfig:
    """Behaviour-policy settings for one environment: which learner, its seed, and every learner's settings."""

    env: str = "halfcheetah"
    """Short name or gymnasium id."""
    learner: str = "ppo"
    """'capql' (one preference-conditioned SAC), 'ars' (one linear ARS policy per grid preference) or
    'ppo' (one preference-conditioned PPO policy)."""
    seed: int = 0
    """Seed of networks, environment and preference sampling."""
    capql: capql.CAPQLConfig = field(default_factory=capql.CAPQLConfig)
    """CAPQL's settings."""
    ars: ars.ARSConfig = field(default_factory=ars.ARSConfig)
    """ARS's settings."""
    ppo: ppo.PPOConfig = field(default_factory=ppo.PPOConfig)
    """PPO's settings."""

    def __post_init__(self):
        for name, cls in (("capql", capql.CAPQLConfig), ("ars", ars.ARSConfig), ("ppo", ppo.PPOConfig)):
            v = getattr(self, name)
            if isinstance(v, dict):
                v = cls(**v)
            if hasattr(v, "net_arch"):
                v.net_arch = tuple(v.net_arch)
            setattr(self, name, v)

    def check(self, prefix: str = "behaviour.") -> None:
        """Every setting in its range (:mod:`trex_core.checks`), each learner's named ``prefix + learner + "."``."""
        checks.fields(self, prefix, learner=checks.one_of(*LEARNERS), seed=checks.SEED)
        for name in LEARNERS:
            getattr(self, name).check(f"{prefix}{name}.")

    @property
    def settings(self):
        """The chosen learner's settings."""
        return getattr(self, self.learner)

    def key(self) -> dict:
        """What defines the run: the environment, the learner, its seed and settings, and the body."""
        # settings added after runs were cached stay out of the key at their defaults (artifacts.ADDED_LATER)
        s = {k: list(v) if isinstance(v, tuple) else v for k, v in artifacts.key_dict(self.settings).items()}
        return {
            "env": self.env,
            "learner": self.learner,
            "seed": self.seed,
            self.learner: s,
            "body": envs.body(self.env),
        }

    def stage_key(self) -> dict:
        """The key of the run's ``behaviour`` stage: :meth:`key`, without the budget where the learner trains on
        when it grows (:data:`EXTENDABLE`)."""
        key = self.key()
        if self.learner not in EXTENDABLE:
            return key
        return {**key, self.learner: {k: v for k, v in key[self.learner].items() if k != "steps"}}


def train(cfg: BehaviourConfig, workdir: Path, jobs: int = 1):
    """Train (or resume) the behaviour policy of ``cfg.learner`` in ``workdir/behaviour``; returns the exported
    policy. The folder is a :class:`~trex_core.cache.Stage` keyed by the settings (without the budget where the
    learner can train on). ``jobs``: members of a PPO population trained at a time (not part of the key; other
    learners train in one process)."""
    cfg.check()
    key = cfg.key()
    stage = cache.Stage(Path(workdir), "behaviour", cfg.stage_key())
    if cfg.learner == "ppo" and cfg.settings.grid:
        return population.train(cfg.env, cfg.settings, cfg.seed, key, stage.dir, jobs=jobs)
    return LEARNERS[cfg.learner].train(cfg.env, cfg.settings, cfg.seed, key, stage.dir)


def load_policy(ckpt: dict) -> capql.CAPQLPolicy | ars.PopulationPolicy | ppo.GaussianPolicy | population.PPOPopulation:
    """Rebuild an exported behaviour policy of any learner from its checkpoint (``config["kind"]``; none: CAPQL)."""
    kind = ckpt["config"].get("kind", "capql")
    cls = {
        "capql": capql.CAPQLPolicy,
        "ars": ars.PopulationPolicy,
        "ppo": ppo.GaussianPolicy,
        "ppo-population": population.PPOPopulation,
    }[kind]
    return cls.from_checkpoint(ckpt)


def learner_label(card: dict) -> str:
    """Short name of the learner of an expert card's behaviour policy (cards before the ARS learner: CAPQL)."""
    b = card.get("recipe", {}).get("behaviour", {})
    learner = b.get("learner", "capql")
    return "PPO population" if learner == "ppo" and b.get("ppo", {}).get("grid") else LABELS[learner]


def collector(meta: dict) -> str:
    """How the behaviour policy logged in ``meta`` (a behaviour.json) collected its data (CAPQL runs that predate
    trex's own collection loop have no probes)."""
    learner = meta.get("config", {}).get("learner", "capql")
    if learner == "ppo" and meta["config"].get("ppo", {}).get("grid"):
        return population.population_collector(meta["config"]["ppo"])
    if learner in ("ars", "ppo"):
        return LEARNERS[learner].COLLECTOR
    return capql.COLLECTOR if any("probe_R" in c for c in meta.get("chunks", [])) else capql.LEGACY_COLLECTOR
