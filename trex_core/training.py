"""Behaviour cloning of MODT(P): the trainer of the experts and of PLA step 4's proxies.

One trainer serves the expert (trajectories across preferences) and the
proxies of PLA: the original policy pi_k trained on all sub-trajectories of
D_k and the complementary policies pi_c trained on D_k without cluster c.
Windows of min(K, l) steps are drawn uniformly from the training data; the
loss is the mean squared error of the predicted actions against the executed
ones (or against ``Trajectories.labels``, DAgger's: :mod:`trex_core.experts.dagger`); AdamW with a linear
warm-up (then constant, or a cosine decay: ``TrainConfig.lr_final``). Every
``eval_every`` steps the policy is rolled out at ω on the *selection* seeds and
the weights with the best scalarised return ω·R are kept (or, for an expert,
those whose returns follow the weights best: ``TrainConfig.select``); returns
are then reported on separate *report* seeds (the paper selects and reports on
the same single episode, which is optimistic).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from . import artifacts, checks, envs, seeding, windows
from .evaluation import evaluate
from .modt import MODT, ModelConfig, Size, safe_std
from .sampling import Episodes
from .seeding import seed_everything
from .segments import Segments

#: what a checkpoint selection can maximise (:attr:`TrainConfig.select`)
SELECT = ("utility", "controllability")
#: the number formats a gradient step may compute in (:attr:`TrainConfig.precision`)
PRECISIONS = ("float32", "bfloat16")


@dataclass
class TrainConfig(Size):
    """Model size (:class:`trex_core.modt.Size`) and budget of one MODT(P) training (expert or proxy)."""

    lr: float = 3e-4
    """AdamW peak learning rate."""
    weight_decay: float = 1e-3
    """AdamW weight decay."""
    warmup: int = 200
    """Steps of linear learning-rate warm-up."""
    batch: int = 64
    """Windows per gradient step."""
    steps: int = 1000
    """Gradient steps (the paper's reference trains 200k on a GPU; see the book's proxy-gap column)."""
    eval_every: int = 250
    """Steps between evaluations for checkpoint selection (0: keep the last weights)."""
    select_episodes: int = 3
    """Episodes per selection evaluation (seeds select_seed, select_seed+1, ...)."""
    select_seed: int = 100_000
    """First seed of the selection episodes; keep it apart from the report seeds."""
    seed: int = 0
    """Seed of initialisation, window sampling and dropout (a cell's proxies derive theirs from it, their replicate
    among the N and the cell's seed: :func:`trex_core.seeding.derive`)."""
    lr_final: float = field(default=1.0, metadata=artifacts.ADDED_LATER)
    """The learning rate at the last step, as a fraction of ``lr``, reached by a cosine decay after the warm-up
    (1: constant after the warm-up, as PEDA trains MODT(P)). A decay ends on weights that change little from one
    evaluation to the next, so the selection chooses among settled policies."""
    select: str = field(default="utility", metadata=artifacts.ADDED_LATER)
    """What the checkpoint selection maximises over the selection preferences: ``'utility'``, the mean ω·R;
    ``'controllability'``, the smallest over objectives i of Spearman's rank correlation of w_i with R^i across
    them (ties broken by the utility), for an expert whose returns must follow each weight (it needs at least
    three selection preferences that vary every weight)."""

    precision: str = field(default="float32", metadata=artifacts.ADDED_LATER)
    """The number format of a gradient step's forward and backward passes: ``'float32'``, or ``'bfloat16'``
    (mixed precision, torch's CPU autocast: matrix products in bfloat16, weights, optimiser and loss in float32).
    bfloat16 is faster only on CPUs with AVX512-BF16 and much slower without it (emulated): measure it with
    ``benchmarks/proxy.py --compare``. Acting and evaluation are always float32."""

    final_rows: str = field(default="all", metadata=artifacts.ADDED_LATER)
    """Where a gradient step computes the final transformer block: ``'all'``, at every token, the state tokens'
    outputs read by the loss (as every record so far was trained); ``'states'``, at the state tokens alone, which
    is all the loss reads (the same function and the same distribution of dropout masks, a third of the final
    block's work; the masks are drawn for fewer rows, so the same seed gives another random stream and other
    weights than ``'all'``)."""

    def check(self, prefix: str = "proxy.") -> None:
        """Every setting in its range (:mod:`trex_core.checks`), named ``prefix + field``."""
        self.check_size(
            prefix,
            lr=checks.at_least(0),
            weight_decay=checks.at_least(0),
            warmup=checks.at_least(0),
            batch=checks.at_least(1),
            steps=checks.at_least(1),
            eval_every=checks.at_least(0),
            select_episodes=checks.at_least(1),
            select_seed=checks.SEED,
            seed=checks.SEED,
            lr_final=checks.within(0, 1, open_lo=True),
            select=checks.one_of(*SELECT),
            precision=checks.one_of(*PRECISIONS),
            final_rows=checks.one_of("all", "states"),
        )


@dataclass
class Trajectories:
    """Training data for behaviour cloning, padded to a common length L."""

    obs: np.ndarray  # (N, L, obs_dim)
    actions: np.ndarray  # (N, L, act_dim)
    rtg: np.ndarray  # (N, L, n_obj) weighted returns-to-go
    timesteps: np.ndarray  # (N, L)
    preference: np.ndarray  # (N, n_obj)
    lengths: np.ndarray  # (N,)
    returns: np.ndarray  # (N, n_obj) cumulative return R of the episode each row comes from
    labels: np.ndarray | None = None  # (N, L, act_dim) the loss's target actions where they are not the executed ones

    @property
    def targets(self) -> np.ndarray:
        """The actions the loss asks for: ``labels`` (DAgger's relabelled rollouts, :mod:`trex_core.experts.dagger`)
        where given, else the executed ``actions`` (behaviour cloning)."""
        return self.actions if self.labels is None else self.labels

    @classmethod
    def concat(cls, parts: list[Trajectories]) -> Trajectories:
        """The rows of every part, padded to the longest L; each keeps its own targets."""
        L = max(p.obs.shape[1] for p in parts)

        def cat(get):
            return np.concatenate(
                [np.pad(a, [(0, 0), (0, L - a.shape[1])] + [(0, 0)] * (a.ndim - 2)) for a in map(get, parts)]
            )

        return cls(
            cat(lambda p: p.obs),
            cat(lambda p: p.actions),
            cat(lambda p: p.rtg),
            cat(lambda p: p.timesteps),
            np.concatenate([p.preference for p in parts]),
            np.concatenate([p.lengths for p in parts]),
            np.concatenate([p.returns for p in parts]),
            cat(lambda p: p.targets),
        )

    @classmethod
    def from_segments(cls, seg: Segments) -> Trajectories:
        n, L = len(seg), seg.obs.shape[1]
        w = np.tile(seg.preference, (n, 1))
        return cls(seg.obs, seg.actions, seg.rtg, seg.timesteps, w, np.full(n, L), seg.episode_return)

    @classmethod
    def from_episodes(cls, ep: Episodes) -> Trajectories:
        n = len(ep.lengths)
        return cls(
            ep.obs, ep.actions, ep.rtg(), np.array(ep.timesteps), np.tile(ep.preference, (n, 1)), ep.lengths, ep.returns
        )


@dataclass
class Conditioning:
    """What a MODT(P) is conditioned with besides its weights: the state normalisation and the preference -> return
    regression of its target returns, as in PEDA's MODT(P).

    The paper's reference code fits both once per cell, on all of D_k, for π_k and every π_c; refitting them on
    each π_c's subset would make removing a cluster also change the proxy's conditioning (its target return is
    the subset's mean return at a single preference). :func:`trex_core.proxies` therefore fits one and passes it
    to every proxy of a cell."""

    state_mean: np.ndarray  # (obs_dim,)
    state_std: np.ndarray  # (obs_dim,)
    return_coef: np.ndarray  # (n_obj, n_obj)
    return_intercept: np.ndarray  # (n_obj,)

    @classmethod
    def fit(cls, data: Trajectories) -> Conditioning:
        valid = np.arange(data.obs.shape[1])[None] < data.lengths[:, None]
        states = data.obs[valid]
        coef, intercept = fit_return_regression(data.preference, data.returns)
        return cls(states.mean(0).astype(np.float32), safe_std(states).astype(np.float32), coef, intercept)

    @classmethod
    def of(cls, model: MODT) -> Conditioning:
        """The conditioning a model carries in its buffers (a model trained on from it keeps its target returns)."""
        b = {k: v.numpy() for k, v in model.state_dict().items()}
        return cls(b["state_mean"], b["state_std"], b["return_coef"], b["return_intercept"])


def build_model(
    cfg: TrainConfig, data: Trajectories, env_spec: envs.EnvSpec, conditioning: Conditioning | None = None
) -> MODT:
    """A fresh MODT(P) sized for the environment, conditioned with ``conditioning`` (default: fitted on data)."""
    sizes = (data.obs.shape[-1], data.actions.shape[-1], data.rtg.shape[-1])
    want = (env_spec.obs_dim, env_spec.act_dim, env_spec.n_obj)
    if sizes != want:
        raise ValueError(f"training data has (obs, act, obj) sizes {sizes}; environment {env_spec.env_id} has {want}")
    mcfg = ModelConfig(
        state_dim=sizes[0], act_dim=sizes[1], n_obj=sizes[2], max_ep_len=max(env_spec.max_steps, 1), **cfg.size()
    )
    model = MODT(mcfg)
    c = Conditioning.fit(data) if conditioning is None else conditioning
    model.state_mean.copy_(torch.as_tensor(c.state_mean))
    model.state_std.copy_(torch.as_tensor(c.state_std))
    model.return_coef.copy_(torch.as_tensor(c.return_coef))
    model.return_intercept.copy_(torch.as_tensor(c.return_intercept))
    return model


def lr_factor(cfg: TrainConfig, step: int) -> float:
    """The learning rate of ``step`` as a fraction of ``cfg.lr``: a linear warm-up, then constant or (``lr_final``
    below 1) a cosine decay to ``lr_final`` at the last step."""
    warm = min(1.0, (step + 1) / max(cfg.warmup, 1))
    if cfg.lr_final == 1 or step < cfg.warmup:
        return warm
    p = min((step - cfg.warmup) / max(cfg.steps - cfg.warmup, 1), 1.0)
    return cfg.lr_final + (1 - cfg.lr_final) * 0.5 * (1 + math.cos(math.pi * p))


def selection_rank(entry: dict) -> list[float]:
    """What checkpoint selection ranks a candidate by, from its ``evals`` entry (higher is better):
    ``[min_i ρ_i, utility]`` under ``select='controllability'``, else ``[utility]``."""
    return [min(entry["rho"]), entry["score"]] if "rho" in entry else [entry["score"]]


def controllability(preferences, returns) -> list[float]:
    """Per objective i, Spearman's rank correlation of w_i with R^i over the rows of ``preferences`` and
    ``returns``; 0 where R^i does not vary (it does not follow the weight)."""
    from scipy.stats import spearmanr

    W, R = np.asarray(preferences, float), np.asarray(returns, float)
    rho = [spearmanr(W[:, i], R[:, i]).statistic if np.ptp(R[:, i]) > 0 else 0.0 for i in range(W.shape[1])]
    return [float(r) for r in rho]


def fit_return_regression(prefs: np.ndarray, returns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear regression ω -> R (per objective). With a single preference it is the mean return."""
    if np.ptp(prefs, axis=0).max() < 1e-8:
        return np.zeros((returns.shape[1], prefs.shape[1]), np.float32), returns.mean(0).astype(np.float32)
    from sklearn.linear_model import LinearRegression

    reg = LinearRegression().fit(prefs, returns)
    return reg.coef_.astype(np.float32), reg.intercept_.astype(np.float32)


def train(
    data: Trajectories,
    env: str,
    cfg: TrainConfig,
    eval_preferences=None,
    T: int = 500,
    resume_path: Path | None = None,
    desc: str = "training",
    save_every_s: float = 300.0,
    progress: bool = True,
    conditioning: Conditioning | None = None,
    init: dict | None = None,
    keep: np.ndarray | None = None,
    on_steps=None,
) -> tuple[MODT, dict]:
    """Behaviour-clone MODT(P) on ``data``; returns the selected model and a training log.

    ``eval_preferences`` (list of ω) are the preferences of the selection
    evaluations; the score is the mean over them of ω·R. With
    ``resume_path`` the optimiser, step and best weights are saved there every
    ``save_every_s`` seconds and a run with the same configuration continues
    from it (another configuration is an error). ``conditioning``: the state normalisation and target-return
    regression to use (default: fitted on ``data``). ``init``: a state dict to start from instead of a fresh
    initialisation (a warm-started proxy: :mod:`trex_core.proxies`). ``keep`` (a bool per row of ``data``): train
    on the kept rows with the window stream common to every proxy of ``cfg.seed`` (:func:`trex_core.windows.common`), so
    that proxies trained on parts of one ``data`` share their batches where their data agree; None: windows
    from ``data``'s own stream. ``on_steps(n)``: told of every ``n`` gradient steps done (the steps a resumed run
    starts from among them), for a progress bar that spans several processes.
    """
    cfg.check("")
    spec = envs.spec(env)
    W = min(cfg.context, int(data.lengths.max()))
    if (data.lengths >= W).sum() == 0 or len(data.lengths) == 0:
        raise ValueError(f"no training trajectory is at least {W} steps long ({len(data.lengths)} given)")
    seed_everything(cfg.seed)
    model = build_model(cfg, data, spec, conditioning)
    if init is not None:
        model.load_state_dict(init)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(cfg, s))
    rng = np.random.default_rng(cfg.seed)
    log = {"config": asdict(cfg), "loss": [], "evals": [], "best_step": None, "best_score": -np.inf, "wall_s": 0.0}
    best_state, step = None, 0
    if resume_path is not None and Path(resume_path).exists():
        state = artifacts.load_checkpoint(resume_path)
        if state["train_config"] != artifacts.key_dict(cfg):
            raise ValueError(
                f"resume checkpoint {resume_path} was written with {state['train_config']}; "
                f"this run asks for {artifacts.key_dict(cfg)}"
            )
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        step, best_state = state["step"], state["best_model"]
        log = {**log, **artifacts.load_json(Path(resume_path).with_suffix(".json"))}
        rng = seeding.generator("resumed", cfg.seed, step)
        torch.manual_seed(seeding.derive("resumed", cfg.seed, step))
    prefs = [np.asarray(w, np.float32) for w in (eval_preferences or [data.preference[0]])]
    if cfg.select == "controllability" and cfg.eval_every:
        P = np.array(prefs)
        if len(P) < 3 or min(len(np.unique(P[:, i])) for i in range(P.shape[1])) < 2:
            raise ValueError(
                f"select='controllability' with selection preferences {P.tolist()}: expected at least three that "
                "vary every weight"
            )
    sel_seeds = seeding.episode_seeds(cfg.select_seed, cfg.select_episodes)

    def save():
        if resume_path is None:
            return
        artifacts.save_json(Path(resume_path).with_suffix(".json"), log)
        artifacts.save_checkpoint(
            resume_path,
            {
                "model": model.state_dict(),
                "config": asdict(model.cfg),
                "optimizer": opt.state_dict(),
                "scheduler": sched.state_dict(),
                "step": step,
                "best_model": best_state,
                "train_config": artifacts.key_dict(cfg),
            },
        )

    t0, last_save = time.time() - log["wall_s"], time.time()
    bar = tqdm(total=cfg.steps, initial=step, desc=desc, leave=False, disable=not progress)
    told = 0

    def tell():
        nonlocal told
        if on_steps is not None and step > told:
            on_steps(step - told)
            told = step

    tell()
    while step < cfg.steps:
        model.train()
        if keep is None:
            s, a, g, ts, w, target = windows.draw(data, W, rng, cfg.batch)
        else:
            s, a, g, ts, w, target = windows.common(data, W, cfg.seed, step, cfg.batch, keep)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.precision == "bfloat16"):
            predicted = model(s, a, g, ts, w, rows=cfg.final_rows)
        loss = torch.mean((predicted.float() - target) ** 2)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 0.25)
        opt.step()
        sched.step()
        step += 1
        bar.update(1)
        if step % 10 == 0:
            tell()
        if step % 50 == 0 or step == cfg.steps:
            log["loss"].append([step, loss.item()])
            bar.set_postfix(loss=f"{loss.item():.4f}")
        if cfg.eval_every and (step % cfg.eval_every == 0 or step == cfg.steps):
            model.eval()
            rets = [evaluate(model, env, w_, sel_seeds, T) for w_ in prefs]
            score = float(np.mean([r.scalarised.mean() for r in rets]))
            entry = {"step": step, "score": score, "returns": [r.mean.tolist() for r in rets]}
            if cfg.select == "controllability":
                entry["rho"] = controllability(prefs, [r.mean for r in rets])
            rank = selection_rank(entry)
            log["evals"].append(entry)
            if rank > log.get("best_rank", [log["best_score"]]):
                log["best_score"], log["best_step"] = score, step
                if cfg.select != "utility":
                    log["best_rank"] = rank
                best_state = {k: v.clone() for k, v in model.state_dict().items()}
        log["wall_s"] = time.time() - t0
        if time.time() - last_save > save_every_s:
            save()
            last_save = time.time()
    bar.close()
    tell()
    if best_state is not None:
        model.load_state_dict(best_state)
    else:
        log["best_step"] = step
    log["wall_s"] = time.time() - t0
    save()
    return model.eval(), log
