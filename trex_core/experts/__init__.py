"""Experts from scratch: behaviour policy (CAPQL, ARS or PPO) -> D4MORL-style dataset -> MODT(P).

The paper's expert is PEDA's MODT(P) trained on D4MORL, which cannot be
obtained; this recipe rebuilds one (SPEC section 4):

1. a preference-conditioned behaviour policy trained online with CAPQL
   (HalfCheetah, Ant), a population of linear ARS policies on a preference grid
   (Swimmer), or PPO on the preference-augmented observation
   (:mod:`trex_core.behaviour`);
2. a dataset of trajectories collected with it at preferences drawn uniformly
   on the simplex, written in the D4MORL layout (a pickled list of dicts of
   numpy arrays: observations, actions, next_observations, raw_rewards,
   preference, terminals), so PEDA's real files can be used instead;
3. MODT(P) trained on it with the pipeline's trainer; the preference ->
   return regression of the target returns is fitted on the dataset;
4. an evaluation at 11 evenly spaced preferences and the paper's three.

The experts shipped with the package sit beside this file as ``<env>.pt``
(loaded with torch alone) and ``<env>.json`` (their card).
"""

from __future__ import annotations

import pickle
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from .. import artifacts, envs, paper
from .. import behaviour as _behaviour
from ..behaviour import BehaviourConfig, BehaviourPolicy, GaussianPolicy, PopulationPolicy, collector, train_behaviour
from ..modt import MODT
from ..policies import TrainConfig, Trajectories, evaluate, train
from ..sampling import FunctionActor, check_preference, rollout, simplex_grid

HERE = Path(__file__).parent
D4MORL_KEYS = ("observations", "actions", "next_observations", "raw_rewards", "preference", "terminals")


def default_path(env: str) -> Path:
    """The shipped expert of a paper environment."""
    name = envs.short_name(env)
    p = HERE / f"{name}.pt"
    if not p.exists():
        shipped = sorted(q.stem for q in HERE.glob("*.pt"))
        raise FileNotFoundError(f"no expert is shipped for {env!r} (shipped: {shipped}); pass --expert PATH")
    return p


def recorded_body(path: Path, ckpt: dict | None = None) -> dict | None:
    """The body an expert checkpoint was trained on: its own ``body`` entry, else its card's (``<stem>.json``
    beside it); None when neither records one."""
    path = Path(path)
    ckpt = artifacts.load_checkpoint(path) if ckpt is None else ckpt
    if "body" in ckpt:
        return ckpt["body"]
    card_path = path.with_suffix(".json")
    return artifacts.load_json(card_path).get("body") if card_path.exists() else None


def load(path: Path, env: str | None = None, check_body: bool = True) -> MODT:
    """Load an expert checkpoint; with ``env``, check its sizes match the environment's and (``check_body``)
    that it was trained on the environment's body (:func:`envs.check_body`): a clear error otherwise."""
    ckpt = artifacts.load_checkpoint(path)
    model = MODT.from_checkpoint(ckpt)
    if env is not None:
        s = envs.spec(env)
        have = (model.cfg.state_dim, model.cfg.act_dim, model.cfg.n_obj)
        want = (s["obs_dim"], s["act_dim"], s["n_obj"])
        if have != want:
            raise ValueError(
                f"checkpoint {path} has (state, action, objective) sizes {have}; environment {s['env_id']} has {want}"
            )
        if check_body:
            envs.check_body(recorded_body(path, ckpt), env, f"expert {path}")
    return model


def card(env: str) -> dict:
    return artifacts.load_json(HERE / f"{envs.short_name(env)}.json")


# -- the recipe --------------------------------------------------------------------------------


def _expert_train_config() -> TrainConfig:
    """MODT(P) of the shipped experts: 3 layers as PEDA, width 64 (PEDA: 512). On the first Ant dataset, width 64
    selected at w·R 781 against 759 for width 128, in a third of the time; a 4x cheaper forward pass is what
    makes sampling D_k and encoding fast on a CPU."""
    return TrainConfig(n_layer=3, n_embd=64, steps=3000, eval_every=500, select_episodes=1, warmup=150, lr=3e-4)


@dataclass
class ExpertConfig:
    """The whole recipe for one environment."""

    env: str = "halfcheetah"
    """Short name or gymnasium id."""
    behaviour: BehaviourConfig = field(default_factory=BehaviourConfig)
    """Behaviour-policy settings (env is copied from above)."""
    n_trajectories: int = 200
    """Trajectories in the dataset."""
    T: int = 500
    """Episode length of the dataset and of evaluations."""
    dataset_seed: int = 1
    """Seed of the dataset's preferences, resets and action noise."""
    modt: TrainConfig = field(default_factory=_expert_train_config)
    """MODT(P) size and budget."""
    eval_points: int = 11
    """Evenly spaced preferences of the evaluation (plus the paper's three)."""
    eval_episodes: int = 5
    """Episodes per evaluated preference."""
    eval_seed: int = 300_000
    """First seed of the evaluation episodes."""

    def __post_init__(self):
        if isinstance(self.behaviour, dict):
            self.behaviour = BehaviourConfig(**{**self.behaviour, "net_arch": tuple(self.behaviour["net_arch"])})
        if isinstance(self.modt, dict):
            self.modt = TrainConfig(**self.modt)
        self.behaviour.env = self.env


def default_config(env: str) -> ExpertConfig:
    name = envs.short_name(env)
    behaviour = BehaviourConfig(
        env=env, learner=_behaviour.DEFAULT_LEARNER.get(name, "capql"), gamma=_behaviour.DEFAULT_GAMMA.get(name, 0.99),
        alpha=_behaviour.DEFAULT_ALPHA.get(name, BehaviourConfig.alpha),
        steps=_behaviour.DEFAULT_STEPS.get(name, BehaviourConfig.steps),
    )  # fmt: skip
    return ExpertConfig(env=env, behaviour=behaviour)


def collect_dataset(policy: BehaviourPolicy | PopulationPolicy | GaussianPolicy, cfg: ExpertConfig, path: Path) -> list[dict]:
    """Roll the (stochastic) behaviour policy out at ω ~ Uniform(simplex); write the D4MORL layout."""
    import torch

    n_obj = envs.spec(cfg.env)["n_obj"]
    rng = np.random.default_rng(cfg.dataset_seed)
    gen = torch.Generator().manual_seed(cfg.dataset_seed)
    prefs = rng.dirichlet(np.ones(n_obj), size=cfg.n_trajectories).astype(np.float32)
    prefs /= prefs.sum(1, keepdims=True)
    actor = FunctionActor(lambda o, w: policy(o, w, stochastic=True, generator=gen))
    data = []
    for i, w in enumerate(tqdm(prefs, desc="collecting dataset")):
        ep = rollout(actor, envs.resolve(cfg.env), w, [cfg.dataset_seed * 100_000 + i], T=cfg.T)
        n = int(ep.lengths[0])
        obs = ep.obs[0, :n]
        # next observation of the last step is not kept by the rollout: repeat the last one (D4MORL marks it terminal)
        data.append({
            "observations": obs, "actions": ep.actions[0, :n], "next_observations": np.concatenate([obs[1:], obs[-1:]]),
            "raw_rewards": ep.rewards[0, :n], "preference": np.tile(w, (n, 1)),
            "terminals": np.arange(n) == n - 1,
        })  # fmt: skip
    artifacts.atomic_write(Path(path), lambda f: pickle.dump(data, f))
    return data


#: what a D4MORL pickle may contain: numpy arrays, their dtypes and scalars (plus lists, dicts, numbers and
#: strings, which pickle builds without a global)
_D4MORL_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
}


class _D4MORLUnpickler(pickle.Unpickler):
    """Unpickles only the layout's own types: a crafted file that names any other callable is refused before it
    runs (``pickle.load`` would call it)."""

    def find_class(self, module: str, name: str):
        if (module, name) in _D4MORL_GLOBALS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(
            f"refused global {module}.{name}: a D4MORL dataset holds only numpy arrays, lists, dicts, numbers and strings"
        )


def load_d4morl(path_or_data) -> Trajectories:
    """Read a D4MORL-layout dataset (file or list of dicts) into :class:`Trajectories`, checking keys and shapes.

    A file is read with a restricted unpickler (numpy arrays and dtypes, lists, dicts, scalars, strings), so a
    crafted pickle cannot run code."""
    if isinstance(path_or_data, (str, Path)):
        try:
            with open(path_or_data, "rb") as f:
                data = _D4MORLUnpickler(f).load()
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError) as e:
            raise artifacts.ArtifactError(f"cannot read dataset {path_or_data}: {e}") from e
    else:
        data = path_or_data
    if not isinstance(data, list) or not data:
        raise ValueError(f"a D4MORL dataset is a non-empty list of trajectories; got {type(data).__name__}")
    for i, tr in enumerate(data):
        missing = [k for k in D4MORL_KEYS if k not in tr]
        if missing:
            raise ValueError(f"trajectory {i} lacks key(s) {missing}; the D4MORL layout has {list(D4MORL_KEYS)}")
        n = len(tr["observations"])
        for k in D4MORL_KEYS:
            if len(tr[k]) != n:
                raise ValueError(f"trajectory {i}: {k} has {len(tr[k])} rows, observations has {n}")
        if np.ndim(tr["raw_rewards"]) != 2 or np.shape(tr["preference"]) != np.shape(tr["raw_rewards"]):
            raise ValueError(
                f"trajectory {i}: raw_rewards {np.shape(tr['raw_rewards'])} and preference {np.shape(tr['preference'])} "
                "must both be (T, n_obj)"
            )
    L = max(len(tr["observations"]) for tr in data)
    N = len(data)

    def pad(key, dtype=np.float32):
        first = np.asarray(data[0][key])
        out = np.zeros((N, L, *first.shape[1:]), dtype)
        for i, tr in enumerate(data):
            out[i, : len(tr[key])] = tr[key]
        return out

    obs, act, rew = pad("observations"), pad("actions"), pad("raw_rewards")
    w = np.stack([np.asarray(tr["preference"][0], np.float32) for tr in data])
    suffix = np.flip(np.cumsum(np.flip(rew, 1), 1), 1)
    lengths = np.array([len(tr["observations"]) for tr in data])
    ts = np.broadcast_to(np.arange(L), (N, L)).copy()
    return Trajectories(obs, act, suffix * w[:, None, :], ts, w, lengths, rew.sum(1))


def eval_grid(cfg: ExpertConfig, preferences=None) -> list[tuple[float, ...]]:
    """The evaluated preferences: ``preferences`` (each checked to lie on the simplex), else the evenly spaced
    grid of ``cfg.eval_points``; the paper's three are always added."""
    n_obj = envs.spec(cfg.env)["n_obj"]
    base = [check_preference(w, n_obj) for w in preferences] if preferences else simplex_grid(cfg.eval_points)
    grid = [tuple(round(float(x), 6) for x in w) for w in base]
    return grid + [w for w in paper.PREFERENCES if w not in grid]


def evaluate_expert(model: MODT, cfg: ExpertConfig, progress: bool = True, preferences=None) -> pd.DataFrame:
    """Returns at the evaluation grid and the paper's preferences, ``eval_episodes`` each."""
    grid = eval_grid(cfg, preferences)
    seeds = [cfg.eval_seed + j for j in range(cfg.eval_episodes)]
    rows = []
    for w in tqdm(grid, desc="evaluating expert", disable=not progress):
        r = evaluate(model, cfg.env, w, seeds, cfg.T)
        rows.append({"w1": w[0], "w2": w[1], "R1": r.mean[0], "R2": r.mean[1], "R1 std": r.std[0], "R2 std": r.std[1],
                     "w.R": float(r.scalarised.mean()), "paper": w in paper.PREFERENCES})  # fmt: skip
    return pd.DataFrame(rows)


def evaluate_behaviour(policy: BehaviourPolicy | PopulationPolicy | GaussianPolicy, cfg: ExpertConfig) -> pd.DataFrame:
    grid = eval_grid(cfg)
    seeds = [cfg.eval_seed + j for j in range(cfg.eval_episodes)]
    actor = FunctionActor(lambda o, w: policy(o, w))
    rows = []
    for w in grid:
        ep = rollout(actor, envs.resolve(cfg.env), w, seeds, cfg.T)
        R = ep.returns
        rows.append({"w1": w[0], "w2": w[1], "R1": R[:, 0].mean(), "R2": R[:, 1].mean(),
                     "w.R": float((R @ np.asarray(w)).mean()), "paper": w in paper.PREFERENCES})  # fmt: skip
    return pd.DataFrame(rows)


def reference_point(env: str, points: np.ndarray) -> np.ndarray:
    """The documented default reference point of the hypervolume: the origin for the paper's environments (PEDA's
    choice, so our numbers compare with its), else each objective's minimum over ``points`` minus 10% of its range
    (MO-Gymnasium's energy objectives are negative, where the origin would give a hypervolume of 0)."""
    P = np.asarray(points, float)
    if envs.short_name(env) in envs.PAPER_ENVS:
        return np.zeros(P.shape[1])
    lo, hi = P.min(0), P.max(0)
    return lo - 0.1 * np.maximum(hi - lo, 1e-9)


def hypervolume(points: np.ndarray, ref=None) -> float:
    """Hypervolume dominated by ``points`` (maximisation, any number of objectives; moocore) above ``ref``
    (default: the origin). A reference point of another dimension than the points is an error."""
    import moocore

    P = np.asarray(points, float)
    if P.ndim != 2 or len(P) == 0:
        raise ValueError(f"hypervolume needs a (points, objectives) array; got shape {P.shape}")
    ref = np.zeros(P.shape[1]) if ref is None else np.asarray(ref, float)
    if ref.shape != (P.shape[1],):
        raise ValueError(f"reference point {ref.tolist()} has {ref.size} entries; the points have {P.shape[1]} objectives")
    P = P[(P > ref).all(1)]
    return float(moocore.hypervolume(P, ref=ref, maximise=True)) if len(P) else 0.0


def train_expert(cfg: ExpertConfig, workdir: Path, progress: bool = True, dataset: str | None = None) -> tuple[MODT, dict]:
    """Run (or resume) the whole recipe in ``workdir``; returns the expert and its card.

    With ``dataset`` (a D4MORL-layout file, e.g. PEDA's own) steps 1-2 are skipped.
    """
    workdir = Path(workdir)
    wall, behaviour, blog = {}, None, {}
    if dataset is None:
        behaviour = train_behaviour(cfg.behaviour, workdir / "behaviour")
        blog = artifacts.load_json(workdir / "behaviour" / "behaviour.json")
        wall["behaviour_s"] = blog["wall_s"]
        ds_path = workdir / "dataset.pkl"
        ds_key = artifacts.digest(cfg.behaviour.key(), cfg.n_trajectories, cfg.T, cfg.dataset_seed)  # key has the body
        key_file = workdir / "dataset.key.json"
        if ds_path.exists() and key_file.exists() and artifacts.load_json(key_file).get("key") == ds_key:
            data = load_d4morl(ds_path)
        else:
            t0 = time.time()
            data = load_d4morl(collect_dataset(behaviour, cfg, ds_path))
            artifacts.save_json(key_file, {"key": ds_key, "wall_s": time.time() - t0})
        wall["dataset_s"] = artifacts.load_json(key_file)["wall_s"]
    else:
        data, ds_key = load_d4morl(dataset), artifacts.file_digest(dataset)
    model_path = workdir / "expert.pt"
    modt_key = artifacts.digest(ds_key, cfg.modt, envs.body(cfg.env))
    ckpt = artifacts.load_checkpoint(model_path) if model_path.exists() else {}
    if ckpt.get("recipe_key") == modt_key:
        model, log = MODT.from_checkpoint(ckpt), ckpt["train_log"]
    else:
        model, log = train(data, cfg.env, cfg.modt, paper.PREFERENCES, cfg.T, workdir / "modt_resume.pt", desc="training MODT(P)")
        log = {k: log[k] for k in ("best_step", "best_score", "wall_s", "evals")}
        artifacts.save_checkpoint(model_path, model.checkpoint(recipe_key=modt_key, train_log=log, body=envs.body(cfg.env)))
    wall["modt_s"] = log["wall_s"]
    table = evaluate_expert(model, cfg, progress)
    table.to_csv(workdir / "evaluation.csv", index=False)
    front = table[~table.paper][["R1", "R2"]].values
    ref = reference_point(cfg.env, front)
    info = {
        "env": envs.resolve(cfg.env),
        "body": envs.body(cfg.env),
        "recipe": {**asdict(cfg), "behaviour": {**asdict(cfg.behaviour), "net_arch": list(cfg.behaviour.net_arch)}},
        "dataset_file": str(dataset) if dataset else "collected by the recipe",
        "model": asdict(model.cfg),
        "n_params": model.n_params(),
        "dataset": {
            "trajectories": int(len(data.lengths)),
            "transitions": int(data.lengths.sum()),
            "returns": data.returns.tolist(),
            "preferences": data.preference.tolist(),
        },  # fmt: skip
        "training": {
            "behaviour_steps": cfg.behaviour.steps if dataset is None else None,
            "behaviour_collector": collector(blog) if dataset is None else None,
            "behaviour_exported_step": blog.get("exported_step", blog.get("step")) if dataset is None else None,
            "behaviour_probes": [
                {k: c[k] for k in ("step", "probe_R", "probe_score")} for c in blog.get("chunks", []) if "probe_R" in c
            ],
            # an ARS population: each grid policy's preference, kept chunk and probe return R_j
            "behaviour_population": blog.get("policies"),
            "modt_steps": cfg.modt.steps,
            "modt_best_step": log["best_step"],
            "modt_evals": log["evals"],
            "wall_s": wall,
        },  # fmt: skip
        "hypervolume": {"expert": hypervolume(front, ref)},
        "hypervolume_reference": [float(x) for x in ref],
        "evaluation": table.to_dict(orient="records"),
    }
    if behaviour is not None:
        btable = evaluate_behaviour(behaviour, cfg)
        btable.to_csv(workdir / "behaviour_evaluation.csv", index=False)
        info["hypervolume"]["behaviour"] = hypervolume(btable[~btable.paper][["R1", "R2"]].values, ref)
        info["behaviour_evaluation"] = btable.to_dict(orient="records")
    artifacts.save_json(workdir / "card.json", info)
    return model, info


def ship(workdir: Path, env: str) -> Path:
    """Copy a trained expert and its card next to this file, making it the default for env."""
    name = envs.short_name(env)
    ckpt = artifacts.load_checkpoint(Path(workdir) / "expert.pt")
    ckpt = {"model": ckpt["model"], "config": ckpt["config"], "body": ckpt["body"]}
    artifacts.save_checkpoint(HERE / f"{name}.pt", ckpt)
    artifacts.save_json(HERE / f"{name}.json", artifacts.load_json(Path(workdir) / "card.json"))
    return HERE / f"{name}.pt"
