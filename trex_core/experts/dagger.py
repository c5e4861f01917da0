"""DAgger for MODT(P) (Ross, Gordon & Bagnell, 2011): the expert's own states, labelled by the behaviour policy.

Behaviour cloning trains MODT(P) on the states the behaviour policy visits. Rolled out, MODT(P)'s small errors
take it to states the dataset never showed, where it errs more: the Hopper's expert, handed over from its
standing population member after 100 steps, falls 145-200 steps later, although its cloning error on the
standing windows is at the level the dataset's action noise sets (#26). A round of DAgger

1. rolls the current MODT(P) out, deterministically, for one episode at each of ``dagger_trajectories``
   preferences drawn as the dataset's (uniformly on the simplex; generator ``dagger`` [dataset seed, round], reset
   seeds of kind ``dagger``: :mod:`trex_core.seeding`), a fraction ``dagger_boundary`` of them moved to the
   simplex's boundary and a fraction ``dagger_vertices`` to its vertices (below);
2. labels every state it visited with the behaviour policy's deterministic action at that ω (for a population,
   the member that acts at ω);
3. trains MODT(P) on the dataset plus every round's relabelled rollouts for ``dagger_steps`` steps, from the
   previous round's weights, with the recipe's checkpoint selection.

A relabelled rollout's context is what MODT(P) saw while acting: its own executed actions and the return-to-go
it was conditioned on (the target return minus the weighted rewards so far), not the hindsight return-to-go of
the dataset's trajectories; only the loss's targets (:attr:`trex_core.training.Trajectories.labels`) are the
behaviour policy's actions. The state normalisation and the preference -> return regression stay those fitted on
the dataset, so the target returns do not move.

The boundary. A uniform draw never lands on the simplex's boundary (a weight exactly 0), yet users ask for such
preferences (the paper's corners; 30 of the 66 Das-Dennis points of a three-objective card), and there MODT(P)
conditions on a ω it has only seen approached. The Hopper's experts fell there: every MODT(P) of the grid-5
population after 3 to 10 rounds fell within about 40 steps at ω = (0.4 to 0.6, 0, 0.6 to 0.4) while the ω with
w2 = 0.1 beside them ran (records/experts). With ``dagger_boundary`` > 0 that fraction of a round's preferences
(rows chosen by generator ``dagger boundary`` [dataset seed, round]) has one weight, chosen uniformly, set to 0
and the rest renormalised: uniform on that face, since the other weights of a flat Dirichlet, renormalised, are
a flat Dirichlet. With two objectives the faces are the corners.

The vertices. With three or more objectives a face's draw never lands on a vertex (two weights 0), where users
ask too (the paper's "only this objective"): the Hopper's MODT(P)s at ω = (1, 0, 0) ran as fast as their teacher
and fell, after uniform and after boundary draws alike (the cards in records/experts). ``dagger_vertices`` puts
that fraction of a round's preferences on a vertex (which one uniform), the rows following the boundary's in the
same shuffle.

The kept round. Each round's checkpoint selection ranks its candidates on the same selection preferences and
episodes, so the ranks of different rounds compare; a round's selection never sees the card's grid, and from one
round to the next the Hopper's experts gained at some preferences and fell at others (the per-round evaluations in
records/experts). ``dagger_keep='best'`` makes the expert the round its selection ranked highest instead of the
last (the rounds themselves, and so their cache, are the same either way).

Deviation from the paper: PEDA and the paper train MODT(P) by behaviour cloning alone; a shipped expert whose
recipe sets ``dagger_rounds`` says so in its card.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from tqdm import tqdm

from .. import artifacts, envs, seeding, training
from ..modt import MODT, MODTActor
from ..sampling import rollout
from ..training import Conditioning, Trajectories, train

#: which round a recipe keeps as its expert (:attr:`trex_core.experts.ExpertConfig.dagger_keep`)
KEEP = ("last", "best")


def preferences(
    n: int, n_obj: int, dataset_seed: int, round_: int, boundary: float = 0.0, vertices: float = 0.0
) -> np.ndarray:
    """The ``n`` preferences of round ``round_``'s rollouts, uniform on the simplex; ``round(boundary * n)`` of them
    uniform on a face of it instead (one weight 0, which one uniform), the next ``round(vertices * n)`` of the same
    shuffled rows on a vertex (one weight 1, which one uniform). At 0 each option draws what was drawn before it
    existed."""
    w = seeding.generator("dagger", dataset_seed, round_).dirichlet(np.ones(n_obj), size=n).astype(np.float32)
    if boundary or vertices:
        on = seeding.generator("dagger boundary", dataset_seed, round_)
        order = on.permutation(n)
        rows = order[: round(boundary * n)]
        w[rows, on.integers(n_obj, size=len(rows))] = 0
        corners = order[len(rows) : len(rows) + round(vertices * n)]
        w[corners] = np.eye(n_obj, dtype=np.float32)[on.integers(n_obj, size=len(corners))]
    return w / w.sum(1, keepdims=True)


def relabel(model: MODT, policy, env: str, prefs: np.ndarray, first_seed: int, T: int, progress=True) -> Trajectories:
    """One deterministic episode of ``model`` at each ω of ``prefs`` (reset seeds first_seed, first_seed + 1, ...),
    every visited state labelled with ``policy(obs, ω)``, the behaviour policy's deterministic action."""
    spec, N = envs.spec(env), len(prefs)
    n_obj = spec.n_obj
    obs, act = np.zeros((N, T, spec.obs_dim), np.float32), np.zeros((N, T, spec.act_dim), np.float32)
    rtg, labels = np.zeros((N, T, n_obj), np.float32), np.zeros((N, T, spec.act_dim), np.float32)
    lengths, returns = np.zeros(N, np.int64), np.zeros((N, n_obj), np.float32)
    for i, w in enumerate(tqdm(prefs, desc="DAgger rollouts", leave=False, disable=not progress)):
        ep = rollout(MODTActor(model), envs.resolve(env), w, [first_seed + i], T=T)
        n = int(ep.lengths[0])
        seen = np.cumsum(ep.rewards[0, :n] * w, 0)  # what MODTActor subtracted from its target, step by step
        rtg[i, :n] = model.target_return(w) - np.concatenate([np.zeros((1, n_obj)), seen[:-1]])
        obs[i, :n], act[i, :n] = ep.obs[0, :n], ep.actions[0, :n]
        labels[i, :n] = policy(ep.obs[0, :n], w)
        lengths[i], returns[i] = n, ep.returns[0]
    ts = np.broadcast_to(np.arange(T), (N, T)).copy()
    return Trajectories(obs, act, rtg, ts, prefs.astype(np.float32), lengths, returns, labels)


def selection_rank(train_log: dict) -> list[float]:
    """What a training's checkpoint selection ranked its kept checkpoint by (:func:`trex_core.training.train`):
    ``[min_i ρ_i, utility]`` under ``select='controllability'``, ``[utility]`` under ``'utility'``, ``[]`` without
    selection (the last weights kept)."""
    entry = next((e for e in train_log["evals"] if e["step"] == train_log["best_step"]), None)
    return [] if entry is None else training.selection_rank(entry)


def run(model: MODT, policy, data: Trajectories, cfg, select, stage, progress: bool = True) -> tuple[MODT, list]:
    """``cfg.dagger_rounds`` rounds from ``model`` (MODT(P) cloned on ``data``) in ``stage`` (a
    :class:`trex_core.cache.Stage`): round r's rollouts are ``round_<r>.npz`` and its model ``round_<r>.pt`` (with
    its training's resume files), so an interrupted run resumes and more rounds go on from the last. Returns the
    kept round's model (``cfg.dagger_keep``: the last, or the one its checkpoint selection ranked highest) and one log
    entry per round, ``kept`` true for that round."""
    parts, log, models, cond = [data], [], [], Conditioning.of(model)
    for r in range(1, cfg.dagger_rounds + 1):
        n_obj, rows = data.preference.shape[1], cfg.dagger_trajectories
        prefs = preferences(rows, n_obj, cfg.dataset_seed, r, cfg.dagger_boundary, cfg.dagger_vertices)

        def roll(m=model, prefs=prefs, r=r) -> Trajectories:
            return relabel(m, policy, cfg.env, prefs, seeding.seeds("dagger", r), cfg.T, progress)

        new = stage.arrays(f"round_{r}.npz", Trajectories, roll)
        parts.append(new)

        def fit(m=model, r=r) -> dict:
            tc = replace(cfg.modt, steps=cfg.dagger_steps)
            agg, resume = Trajectories.concat(parts), stage.path(f"round_{r}_resume.pt")
            fitted, tlog = train(
                agg,
                cfg.env,
                tc,
                select,
                cfg.T,
                resume,
                f"DAgger round {r}",
                progress=progress,
                conditioning=cond,
                init=m.state_dict(),
            )
            tlog = {k: tlog[k] for k in ("best_step", "best_score", "wall_s", "evals")}
            return fitted.checkpoint(train_log=tlog, body=envs.body(cfg.env))

        ckpt = stage.item(f"round_{r}.pt", artifacts.load_checkpoint, fit, artifacts.save_checkpoint)
        model = MODT.from_checkpoint(ckpt)
        models.append(model)
        valid = np.arange(new.obs.shape[1])[None] < new.lengths[:, None]
        gap = np.sqrt(((new.actions - new.labels) ** 2)[valid].mean())
        log.append(
            {
                "round": r,
                "trajectories": int(len(new.lengths)),
                "transitions": int(new.lengths.sum()),
                "rollout_mean_length": float(new.lengths.mean()),
                "rollout_returns": new.returns.mean(0).tolist(),
                "action_rms_to_labels": float(gap),
                "best_step": ckpt["train_log"]["best_step"],
                "selection": selection_rank(ckpt["train_log"]),
                "train_wall_s": ckpt["train_log"]["wall_s"],
            }
        )
    kept = kept_round(log, cfg.dagger_keep)
    for e in log:
        e["kept"] = e["round"] == kept
    return models[kept - 1], log


def kept_round(log: list[dict], keep: str) -> int:
    """The round :func:`run` keeps from its log: the last (``keep='last'``), or the one whose ``selection`` rank
    is highest (``'best'``; ties go to the later round)."""
    if keep == "last":
        return log[-1]["round"]
    return max(log, key=lambda e: (e["selection"], e["round"]))["round"]
