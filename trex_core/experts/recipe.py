"""Experts from scratch: behaviour policy (CAPQL, ARS or PPO) -> D4MORL-style dataset -> MODT(P).

The paper's expert is PEDA's MODT(P) trained on D4MORL, which cannot be obtained; this recipe rebuilds one:

1. a preference-conditioned behaviour policy trained online (:mod:`trex_core.behaviour`);
2. a dataset of trajectories collected with it, stochastically, at preferences drawn uniformly on the simplex,
   written in the D4MORL layout (:mod:`.d4morl`), so PEDA's real files can be used instead;
3. MODT(P) trained on it with the pipeline's trainer; the preference -> return regression of the target returns
   is fitted on the dataset; optionally rounds of DAgger on MODT(P)'s own states (:mod:`.dagger`, not in the
   paper);
4. an evaluation across the simplex and at the paper's three preferences (:mod:`.evaluation`).

:data:`RECIPES` is the recipe of each shipped expert (what differs from the settings' defaults); the command
line starts from it (``trex expert train --env ant``) and changes only what it is given.
"""

from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .. import artifacts, cache, checks, envs, paper
from ..behaviour import BehaviourConfig, collector
from ..behaviour import train as train_behaviour
from ..environments import DECLARED
from ..modt import MODT
from ..sampling import FunctionActor, SampleConfig, probe_preferences, rollout, simplex_grid
from ..seeding import STRIDE, seeds
from ..training import TrainConfig, train
from . import d4morl, dagger, targets
from .evaluation import evaluate_behaviour, evaluate_expert, hypervolume, objectives, reference_point, sampling_falls


def _modt() -> TrainConfig:
    """MODT(P) of the shipped experts: 3 layers as PEDA, width 64 (PEDA: 512; the narrow model is what makes
    sampling D_k and encoding fast on a CPU)."""
    return TrainConfig(n_layer=3, n_embd=64, steps=3000, eval_every=500, select_episodes=1, warmup=150, lr=3e-4)


@dataclass
class ExpertConfig:
    """The whole recipe for one environment."""

    env: str = "halfcheetah"
    """Short name or gymnasium id."""
    behaviour: BehaviourConfig = field(default_factory=BehaviourConfig)
    """Behaviour-policy settings (env is copied from above)."""
    n_trajectories: int = 200
    """Trajectories in the dataset (at most 1000: the stride of the ``dataset`` reset seeds, so that two dataset
    seeds never share an episode)."""
    T: int = 500
    """Episode length of the dataset and of evaluations."""
    dataset_seed: int = 1
    """Seed of the dataset's preferences, action noise and reset seeds (:mod:`trex_core.seeding`)."""
    modt: TrainConfig = field(default_factory=_modt)
    """MODT(P) size and budget."""
    select_points: int = 0
    """The preferences of MODT(P)'s checkpoint selection: 0, the probe preferences (two objectives: the paper's
    three; more: the centre and three points near the corners); n >= 2, the simplex grid with n points along each
    edge (:func:`trex_core.sampling.simplex_grid`), which a selection by controllability
    (``modt.select``) needs to see each weight vary."""
    dagger_rounds: int = 0
    """Rounds of DAgger after MODT(P)'s behaviour cloning (:mod:`.dagger`): MODT(P) rolled out, its states labelled
    with the behaviour policy's actions, trained on. 0: behaviour cloning alone, as PEDA and the paper. More rounds
    later go on from the last one kept."""
    dagger_trajectories: int = 100
    """Rollouts of MODT(P) per DAgger round, one episode of ``T`` steps each at a preference drawn uniformly on the
    simplex, or on its boundary or vertices (``dagger_boundary``, ``dagger_vertices``) (at most 1000: the stride of
    the ``dagger`` reset seeds)."""
    dagger_steps: int = 3000
    """Gradient steps of each DAgger round, from the previous round's weights, on the dataset plus every round's
    relabelled rollouts (MODT(P)'s other settings, its selection included, are ``modt``'s)."""
    dagger_boundary: float = field(default=0.0, metadata=artifacts.ADDED_LATER)
    """Fraction of each DAgger round's preferences drawn on the simplex's boundary (one weight 0) instead of inside
    it, where a uniform draw never lands (:mod:`.dagger`). 0: all uniform, as before the option existed."""
    dagger_vertices: float = field(default=0.0, metadata=artifacts.ADDED_LATER)
    """Fraction of each DAgger round's preferences put on a vertex of the simplex (one weight 1), where neither a
    uniform nor a boundary draw lands with three or more objectives (:mod:`.dagger`). 0: none, as before the option
    existed. With ``dagger_boundary`` at most 1."""
    dagger_keep: str = field(default="last", metadata=artifacts.ADDED_LATER)
    """Which DAgger round is the expert: ``'last'``, the last round, as before the option existed; ``'best'``, the
    round whose checkpoint selection ranked highest (``modt.select`` on the selection preferences, the same
    preferences and episodes in every round, so the scores compare; ties go to the later round). Rounds go on from
    the last round either way (:mod:`.dagger`)."""
    behaviour_map: str = field(default="", metadata=artifacts.ADDED_LATER)
    """Which behaviour the expert plays at ω (:mod:`.targets`): ``""``, the behaviour policy's at ω itself (as
    before the option existed); ``"paper"``, the behaviour of the body's front nearest the paper's expert at each of
    the paper's preferences, linear in w_1 between them (the paper's environments, two objectives)."""
    map_points: int = field(default=41, metadata=artifacts.ADDED_LATER)
    """With ``behaviour_map``: evenly spaced preferences on which the behaviour policy's front is evaluated."""
    map_episodes: int = field(default=3, metadata=artifacts.ADDED_LATER)
    """With ``behaviour_map``: deterministic episodes per preference of that front."""
    eval_points: int = 11
    """Evenly spaced preferences of the evaluation (plus the paper's three)."""
    eval_episodes: int = 5
    """Episodes per evaluated preference."""
    eval_seed: int = 300_000
    """First seed of the evaluation episodes."""

    def __post_init__(self):
        if isinstance(self.behaviour, dict):
            self.behaviour = BehaviourConfig(**self.behaviour)
        if isinstance(self.modt, dict):
            self.modt = TrainConfig(**self.modt)
        self.behaviour.env = self.env

    def check(self, prefix: str = "") -> None:
        """Every setting in its range (:mod:`trex_core.checks`), named ``prefix + field`` (the behaviour policy's
        ``behaviour.*``, MODT(P)'s ``modt.*``), then the combinations; called before any work."""
        checks.fields(
            self,
            prefix,
            n_trajectories=checks.within(1, STRIDE),
            T=checks.at_least(1),
            dataset_seed=checks.SEED,
            select_points=checks.at_least(0),
            dagger_rounds=checks.at_least(0),
            dagger_trajectories=checks.within(1, 1000),
            dagger_steps=checks.at_least(1),
            dagger_boundary=checks.within(0, 1),
            dagger_vertices=checks.within(0, 1),
            dagger_keep=checks.one_of(*dagger.KEEP),
            behaviour_map=checks.one_of(*targets.RULES),
            map_points=checks.at_least(3),
            map_episodes=checks.at_least(1),
            eval_points=checks.at_least(2),
            eval_episodes=checks.at_least(1),
            eval_seed=checks.SEED,
        )
        self.behaviour.check(prefix + "behaviour.")
        self.modt.check(prefix + "modt.")
        # the sum, not 1 - dagger_boundary: in floats 1 - 0.9 < 0.1
        if self.dagger_boundary + self.dagger_vertices > 1 + 1e-9:
            raise ValueError(
                f"{prefix}dagger_vertices={self.dagger_vertices}: expected a fraction in [0, 1 - dagger_boundary = "
                f"{1 - self.dagger_boundary:g}]"
            )
        if self.select_points == 1:
            raise ValueError(f"{prefix}select_points=1: expected 0 (the probe preferences) or at least 2")
        if self.modt.select == "controllability" and self.select_points == 2:
            raise ValueError(
                f"{prefix}select_points=2 with modt.select='controllability': expected a grid of at least 3 points "
                "per edge (two preferences per weight give no rank correlation), or 0"
            )
        if self.behaviour_map and (envs.short_name(self.env) not in paper.ENVS or envs.spec(self.env).n_obj != 2):
            raise ValueError(
                f"{prefix}behaviour_map={self.behaviour_map!r} with env={self.env!r}: expected one of the paper's "
                f"two-objective environments {paper.ENVS} (the rule reads the paper's expert returns)"
            )


#: each shipped expert's recipe: what differs from the settings' defaults, for its behaviour policy (the learner
#: and its settings), its dataset and its MODT(P) (each environment's declaration, :mod:`trex_core.environments`)
RECIPES: dict[str, dict] = {name: d.recipe for name, d in DECLARED.items() if d.recipe is not None}
#: the recipe of an environment without a shipped expert
DEFAULT_RECIPE: dict = {"behaviour": {"learner": "ppo"}}


def default_config(env: str) -> ExpertConfig:
    """The recipe of ``env``'s shipped expert (:data:`RECIPES`), else :data:`DEFAULT_RECIPE`."""
    recipe = copy.deepcopy(RECIPES.get(envs.short_name(env), DEFAULT_RECIPE))
    behaviour = BehaviourConfig(env=env, **recipe.pop("behaviour"))
    return ExpertConfig(env=env, behaviour=behaviour, modt=replace(_modt(), **recipe.pop("modt", {})), **recipe)


def _mapped(behaviour, cfg: ExpertConfig, workdir: Path) -> tuple[targets.Mapped, dict]:
    """The behaviour policy under ``cfg.behaviour_map`` (:mod:`.targets`), its front evaluated once (stage
    ``behaviour_map/``, keyed by the behaviour's key and the front's settings); the map and the front as the card
    keeps them."""
    st = cache.Stage(workdir, "behaviour_map", cfg.behaviour.key(), cfg.behaviour_map, cfg.map_points, cfg.map_episodes)

    def evaluate() -> dict:
        t0 = time.time()
        front = evaluate_behaviour(behaviour, replace(cfg, eval_points=cfg.map_points, eval_episodes=cfg.map_episodes))
        pmap, anchors = targets.paper_map(front, cfg.env)
        return {
            "rule": cfg.behaviour_map,
            "map": asdict(pmap),
            "anchors": anchors.to_dict(orient="records"),
            "front": front.to_dict(orient="records"),
            "wall_s": time.time() - t0,
        }

    mapping = st.item("map.json", artifacts.load_json, evaluate, artifacts.save_json)
    return targets.Mapped(behaviour, targets.PreferenceMap(**mapping["map"])), mapping


def collect_dataset(policy, cfg: ExpertConfig) -> list[dict]:
    """Roll the (stochastic) behaviour policy out at ω ~ Uniform(simplex); the trajectories in the D4MORL layout."""
    import torch

    n_obj = envs.spec(cfg.env).n_obj
    rng = np.random.default_rng(cfg.dataset_seed)
    gen = torch.Generator().manual_seed(cfg.dataset_seed)
    prefs = rng.dirichlet(np.ones(n_obj), size=cfg.n_trajectories).astype(np.float32)
    prefs /= prefs.sum(1, keepdims=True)
    actor = FunctionActor(lambda o, w: policy(o, w, stochastic=True, generator=gen))
    first, data = seeds("dataset", cfg.dataset_seed), []
    for i, w in enumerate(tqdm(prefs, desc="collecting dataset")):
        ep = rollout(actor, envs.resolve(cfg.env), w, [first + i], T=cfg.T)
        n = int(ep.lengths[0])
        data.append(d4morl.trajectory(ep.obs[0, :n], ep.actions[0, :n], ep.rewards[0, :n], w))
    return data


def train_expert(
    cfg: ExpertConfig, workdir: Path, progress: bool = True, dataset: str | None = None, jobs: int = 1
) -> tuple[MODT, dict]:
    """Run (or resume) the whole recipe in ``workdir``; returns the expert and its card.

    Each step is a stage of ``workdir`` (:class:`trex_core.cache.Stage`, the cells' caching): ``behaviour/``,
    ``dataset/dataset.pkl``, ``modt/expert.pt`` (with its training's resume files), with ``dagger_rounds``
    ``dagger/round_<r>.pt`` (the card's ``expert_checkpoint`` names the last), each keyed by its settings
    and the key of the step before; the card (``card.json``) and the evaluations (CSV) beside them. With
    ``dataset`` (a D4MORL-layout file, e.g. PEDA's own) steps 1-2 are skipped. ``jobs``: members of a PPO
    population trained at a time (:func:`trex_core.behaviour.population.train`).
    """
    cfg.check()
    workdir = Path(workdir)
    if cfg.dagger_rounds and dataset is not None:
        raise ValueError("dagger_rounds needs the recipe's behaviour policy to label states; not with --dataset")
    wall, behaviour, blog = {}, None, {}
    if dataset is None:
        behaviour = train_behaviour(cfg.behaviour, workdir, jobs)
        blog = artifacts.load_json(workdir / "behaviour" / "behaviour.json")
        wall["behaviour_s"] = blog["wall_s"]
        mapped = []
        if cfg.behaviour_map:
            behaviour, mapping = _mapped(behaviour, cfg, workdir)
            mapped = [mapping["map"]]
        ds = cache.Stage(workdir, "dataset", cfg.behaviour.key(), cfg.n_trajectories, cfg.T, cfg.dataset_seed, *mapped)

        def collect() -> dict:
            t0 = time.time()
            d4morl.save(collect_dataset(behaviour, cfg), ds.path("dataset.pkl"))
            ds.seal("dataset.pkl")
            return {"wall_s": time.time() - t0}

        if not ds.valid("dataset.pkl"):
            ds.forget("collected.json")
        wall["dataset_s"] = ds.item("collected.json", artifacts.load_json, collect, artifacts.save_json)["wall_s"]
        data, ds_key = d4morl.load(ds.path("dataset.pkl")), ds.key
    else:
        data, ds_key = d4morl.load(dataset), artifacts.file_digest(dataset)
    n_obj = envs.spec(cfg.env).n_obj
    select = probe_preferences(n_obj)
    if cfg.select_points:
        select = [tuple(map(float, w)) for w in simplex_grid(cfg.select_points, n_obj)]
    # the selection grid is part of the key where it is not the probe preferences (cached experts keep theirs)
    st = cache.Stage(workdir, "modt", ds_key, cfg.modt, envs.body(cfg.env), *([select] if cfg.select_points else []))

    def fit() -> dict:
        model, log = train(data, cfg.env, cfg.modt, select, cfg.T, st.path("resume.pt"), desc="training MODT(P)")
        log = {k: log[k] for k in ("best_step", "best_score", "wall_s", "evals")}
        return model.checkpoint(train_log=log, body=envs.body(cfg.env))

    ckpt = st.item("expert.pt", artifacts.load_checkpoint, fit, artifacts.save_checkpoint)
    model, log = MODT.from_checkpoint(ckpt), ckpt["train_log"]
    wall["modt_s"] = log["wall_s"]
    expert_file, rounds = "modt/expert.pt", []
    if cfg.dagger_rounds:
        # each option at 0 keeps the key the stage had before it (vertices named, so never read as a boundary)
        boundary = [cfg.dagger_boundary] if cfg.dagger_boundary else []
        vertices = [{"vertices": cfg.dagger_vertices}] if cfg.dagger_vertices else []
        dg = cache.Stage(workdir, "dagger", st.key, cfg.dagger_trajectories, cfg.dagger_steps, *boundary, *vertices)
        model, rounds = dagger.run(model, behaviour, data, cfg, select, dg, progress)
        expert_file = f"dagger/round_{next(r['round'] for r in rounds if r['kept'])}.pt"
        wall["dagger_s"] = sum(r["train_wall_s"] for r in rounds)
    table = evaluate_expert(model, cfg, progress)
    table.to_csv(workdir / "evaluation.csv", index=False)
    falls = sampling_falls(model, cfg.env, replace(SampleConfig(), T=cfg.T))
    falls.to_csv(workdir / "sampling_falls.csv", index=False)
    front = table[~table.paper][objectives(table)].values
    ref = reference_point(cfg.env, front)
    first = seeds("dataset", cfg.dataset_seed)
    info = {
        "env": envs.resolve(cfg.env),
        "body": envs.body(cfg.env),
        "recipe": asdict(cfg),
        "dataset_file": str(dataset) if dataset else "collected by the recipe",
        "expert_checkpoint": expert_file,
        "model": asdict(model.cfg),
        "n_params": model.n_params(),
        "dataset": {
            "trajectories": int(len(data.lengths)),
            "transitions": int(data.lengths.sum()),
            "reset_seeds": [first, first + cfg.n_trajectories - 1] if dataset is None else None,
            "returns": data.returns.tolist(),
            "preferences": data.preference.tolist(),
        },
        "training": {
            "behaviour_steps": cfg.behaviour.settings.steps if dataset is None else None,
            "behaviour_collector": collector(blog) if dataset is None else None,
            "behaviour_exported_step": blog.get("exported_step", blog.get("step")) if dataset is None else None,
            "behaviour_probes": [
                {k: c[k] for k in ("step", "probe_R", "probe_score")} for c in blog.get("chunks", []) if "probe_R" in c
            ],
            # a population (ARS or PPO): each grid policy's preference, kept chunk and probe return R_j
            "behaviour_population": blog.get("policies"),
            # a population on a common scale: each objective's s_i (ω then weighs R^i / s_i)
            "behaviour_scale": blog.get("scale"),
            "modt_steps": cfg.modt.steps,
            "modt_best_step": log["best_step"],
            "modt_evals": log["evals"],
            # DAgger's rounds (dagger_rounds > 0): each round's rollouts, their distance to the labels, its training
            "dagger": rounds,
            "wall_s": wall,
        },
        "hypervolume": {"expert": hypervolume(front, ref)},
        "hypervolume_reference": [float(x) for x in ref],
        "evaluation": table.to_dict(orient="records"),
        "sampling_falls": falls.to_dict(orient="records"),
    }
    if cfg.behaviour_map and dataset is None:
        info["behaviour_map"] = mapping
    if behaviour is not None:
        btable = evaluate_behaviour(behaviour, cfg)
        btable.to_csv(workdir / "behaviour_evaluation.csv", index=False)
        info["hypervolume"]["behaviour"] = hypervolume(btable[~btable.paper][objectives(btable)].values, ref)
        info["behaviour_evaluation"] = btable.to_dict(orient="records")
        bfalls = sampling_falls(behaviour, cfg.env, replace(SampleConfig(), T=cfg.T))
        info["behaviour_sampling_falls"] = bfalls.to_dict(orient="records")
    artifacts.save_json(workdir / "card.json", info)
    return model, info
