"""How good a shipped expert is, from its card: its returns at the paper's preferences against the paper's
expert, the bar it must meet, its front's response to ω, how each objective's return follows its weight
(controllability), its hypervolume beside PEDA's, and an ARS population.

The experts chapter and the README's expert table are built from these (``trexbook.generated`` in the checkout).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .. import envs, paper, sampling


def quality(cards: dict[str, dict]) -> pd.DataFrame:
    """Our experts' returns at the paper's preferences against the paper's expert rows (w·R and % of it)."""
    rows = []
    for env, card in cards.items():
        ev = pd.DataFrame(card["evaluation"])
        table = paper.table(env)
        for _, r in ev[ev.paper].iterrows():
            pref = f"{r.w1:g};{r.w2:g}"
            p = table[(table.preference == pref) & (table.policy == "expert")].iloc[0]
            paper_wr = float(np.array([r.w1, r.w2]) @ [p.R1, p.R2])
            rows.append(
                {
                    "env": envs.display_name(env),
                    "preference": pref,
                    "R1": r.R1,
                    "R2": r.R2,
                    "paper R1": p.R1,
                    "paper R2": p.R2,
                    "w·R": r["w.R"],
                    "paper w·R": paper_wr,
                    "% of paper": 100 * r["w.R"] / paper_wr,
                }
            )
    return pd.DataFrame(rows)


#: the bar a shipped expert meets at each of the paper's preferences: w·R and R1 (speed) as shares of the
#: paper's expert's
BAR_WR, BAR_R1 = 0.90, 0.80


def overview(cards: dict[str, dict]) -> pd.DataFrame:
    """One row per expert card: its behaviour learner and budget, the body it was trained on, its hypervolume (and
    its behaviour policy's) beside PEDA's MODT(P), and the recipe's wall times."""
    from ..behaviour import learner_label

    rows = []
    for env, card in cards.items():
        wall = card.get("training", {}).get("wall_s", {})
        body = card.get("body")
        gears = " ".join(f"{g:g}" for g in body["actuator_gear"]) if body else ""
        rows.append(
            {
                "env": envs.display_name(env),
                "behaviour learner": learner_label(card),
                "behaviour steps": card.get("training", {}).get("behaviour_steps"),
                "body: gear, reset noise": f"gear {gears}, noise {body['reset_noise_scale']:g}"
                if body
                else "not recorded",
                "hypervolume": card["hypervolume"]["expert"],
                "behaviour policy": card["hypervolume"].get("behaviour", np.nan),
                "PEDA's MODT(P)": paper.PEDA_HYPERVOLUME.get(env, np.nan),
                "behaviour, dataset, MODT(P) (min)": ", ".join(
                    f"{wall[k] / 60:.1f}" for k in ("behaviour_s", "dataset_s", "modt_s") if k in wall
                ),
            }
        )
    return pd.DataFrame(rows)


def bar(cards: dict[str, dict]) -> pd.DataFrame:
    """the :func:`quality` table with the shares of the paper's expert's w·R and R1 and whether each row meets the bar
    (w·R >= BAR_WR and R1 >= BAR_R1 of the paper's expert's, and the front moves monotonically with ω: R1 rises and
    R2 falls across the paper's three preferences by more than 2 standard errors, :func:`preference_response` without
    its size threshold :data:`RESPONSE`)."""
    q = quality(cards)
    q = q.assign(w1=q.preference.str.split(";").str[0].astype(float)).sort_values(["env", "w1"]).drop(columns="w1")
    q = q.reset_index(drop=True)
    q["% of paper w·R"] = q["% of paper"]
    q["% of paper R1"] = 100 * q.R1 / q["paper R1"]
    monotone = preference_response(cards).set_index("env")["front monotone in ω"]
    q["front monotone in ω"] = q.env.map(monotone)
    q["meets bar"] = (
        (q["% of paper w·R"] >= 100 * BAR_WR) & (q["% of paper R1"] >= 100 * BAR_R1) & q["front monotone in ω"]
    )
    return q


#: the smallest change of an objective across the paper's preferences, as a share of its size, that counts as a
#: response to ω (:func:`preference_response`)
RESPONSE = 0.1


def preference_response(cards: dict[str, dict], z: float = 2.0, min_change: float = RESPONSE) -> pd.DataFrame:
    """Does each expert's behaviour change with ω? Its returns at the paper's three preferences (by w_1), judged
    by one rule at two sizes:

    * "R1 rises" / "R2 falls": monotone across the three, and the change from the first to the last larger than z
      standard errors of the difference (the card's evaluation episodes) and than ``min_change`` of |R^i|;
      "responds to ω": both;
    * "front monotone in ω": the same without the size threshold (beyond noise only): the bar's condition
      (:func:`bar`).
    """
    rows = []
    for env, card in cards.items():
        ev = pd.DataFrame(card["evaluation"])
        ev = ev[ev.paper].sort_values("w1")
        n = card.get("recipe", {}).get("eval_episodes", 1)
        row = {"env": envs.display_name(env)}
        monotone = []
        for i, sign in ((1, 1), (2, -1)):
            r, sd = ev[f"R{i}"].to_numpy(), ev[f"R{i} std"].to_numpy()
            for w1, v in zip(ev.w1, r):
                row[f"R{i} at w1={w1:g}"] = v
            se = np.sqrt((sd[0] ** 2 + sd[-1] ** 2) / n)
            beyond_noise = bool(np.all(sign * np.diff(r) > 0) and sign * (r[-1] - r[0]) > max(z * se, 1e-9))
            monotone.append(beyond_noise)
            row[f"R{i} {'rises' if sign > 0 else 'falls'}"] = beyond_noise and bool(
                sign * (r[-1] - r[0]) > min_change * np.abs(r).mean()
            )
        row["responds to ω"] = row["R1 rises"] and row["R2 falls"]
        row["front monotone in ω"] = all(monotone)
        rows.append(row)
    return pd.DataFrame(rows)


def describe_response(resp: pd.DataFrame) -> str:
    """One sentence per expert from :func:`preference_response` (Markdown: the symbols in ``$...$``)."""
    out = []
    for _, r in resp.iterrows():
        r1 = [v for k, v in r.items() if str(k).startswith("R1 at")]
        if r["responds to ω"]:
            out.append(
                f"the {r.env} expert trades objective 2 for objective 1 as $w_1$ grows "
                f"($R^1$ {r1[0]:.0f} → {r1[-1]:.0f})"
            )
        elif r.get("front monotone in ω"):
            out.append(
                f"the {r.env} expert's front moves the right way beyond noise (the bar's condition), but by less than "
                f"{RESPONSE:.0%} of its returns ($R^1$ {r1[0]:.0f} → {r1[-1]:.0f}): it barely responds to ω"
            )
        else:
            checks = (("$R^1$ does not rise", r["R1 rises"]), ("$R^2$ does not fall", r["R2 falls"]))
            what = [w for w, ok in checks if not ok]
            what[-1] += f" by {RESPONSE:.0%} beyond noise"
            why = " and ".join(what)
            how = "does not respond to ω" if len(what) == 2 else "responds to ω on one objective only"
            out.append(f"the {r.env} expert {how} ({why}; $R^1$ {r1[0]:.0f} → {r1[-1]:.0f})")
    return "Across ω = (0.25, 0.75), (0.5, 0.5), (0.75, 0.25): " + "; ".join(out) + "."


#: the least rank correlation of w_i with R^i over an expert's evaluation grid for objective i to count as
#: controllable (:func:`controllability`)
CONTROL = 0.8


def controllability(cards: dict[str, dict]) -> pd.DataFrame:
    """Does each objective's return rise with its weight? Per expert and objective i, Spearman's rank correlation
    of w_i with R^i over the card's evaluation grid (the Das-Dennis preferences; the paper's three left out, so no
    preference counts twice), and whether it reaches :data:`CONTROL`; beside it the same correlation for the
    behaviour policy the expert was distilled from, over the same grid (``behaviour_evaluation``; NaN where the card
    has none): an expert is not expected to follow a weight that its data does not follow."""
    rows = []
    for env, card in cards.items():
        n, rhos = _rank_correlations(card["evaluation"])
        beh = _rank_correlations(card["behaviour_evaluation"])[1] if card.get("behaviour_evaluation") else None
        for i, rho in enumerate(rhos, 1):
            rows.append(
                {
                    "env": envs.display_name(env),
                    "objective": i,
                    "preferences": n,
                    "rank correlation of w_i and R^i": rho,
                    f"at least {CONTROL:g}": rho >= CONTROL,
                    "its behaviour policy's ρ": np.nan if beh is None else beh[i - 1],
                }
            )
    return pd.DataFrame(rows)


def _rank_correlations(evaluation) -> tuple[int, list[float]]:
    """An evaluation's grid (its rows without the paper's three preferences) and, per objective i, Spearman's ρ of
    w_i with R^i over it: (the grid's size, [ρ_1, ..])."""
    from scipy.stats import spearmanr

    ev = pd.DataFrame(evaluation)
    ev = ev[~ev.paper.astype(bool)]
    n_obj = sum(1 for c in ev.columns if c.startswith("w") and c[1:].isdigit())
    return len(ev), [float(spearmanr(ev[f"w{i}"], ev[f"R{i}"]).statistic) for i in range(1, n_obj + 1)]


def repeatability(evaluations: dict[str, object], trained_again=()) -> pd.DataFrame:
    """Does an expert's controllability hold when its evaluation, or its training, is repeated? One row per
    evaluation (``{label: evaluation}``, a card's ``evaluation`` records or the frame ``trex expert eval`` writes;
    the labels in ``trained_again`` are the same recipe trained again, the others the expert evaluated again):
    Spearman's ρ of w_i with R^i over its grid (the paper's three left out, as :func:`controllability`), their
    minimum, and whether every ρ reaches :data:`CONTROL`."""
    unknown = set(trained_again) - set(evaluations)
    if unknown:
        raise ValueError(f"trained_again={sorted(unknown)}: expected labels of evaluations, {list(evaluations)}")
    rows = []
    for label, evaluation in evaluations.items():
        n, rho = _rank_correlations(evaluation)
        rows.append(
            {
                "evaluation": label,
                "repeat": "training" if label in trained_again else "evaluation",
                "preferences": n,
                **{f"ρ{i + 1}": r for i, r in enumerate(rho)},
                "min ρ": min(rho),
                f"every ρ ≥ {CONTROL:g}": min(rho) >= CONTROL,
            }
        )
    return pd.DataFrame(rows)


def describe_repeatability(table: pd.DataFrame, teacher=None) -> str:
    """The sentences under :func:`repeatability`'s table: over the evaluations of the expert itself, the range of
    its smallest ρ and whether it clears :data:`CONTROL` on all, some or none; over the training runs (the expert's
    own, the first evaluation row, and those trained again), how many meet the bar; and, given ``teacher`` (the
    behaviour policy's ρ per objective, :func:`controllability`), where the policy the runs were distilled from
    stands: a teacher at the bar gives students on both sides of it."""
    ok = table[f"every ρ ≥ {CONTROL:g}"]
    own = table.repeat == "evaluation"
    lo, hi, n = table[own]["min ρ"].min(), table[own]["min ρ"].max(), int(own.sum())
    if ok[own].all():
        where = "clears the bar on every one"
    elif ok[own].any():
        where = f"sits on the bar rather than clear of it ({int(ok[own].sum())} of {n} at or above it)"
    else:
        where = "misses it on every one"
    out = f"Over {n} evaluation seeds the expert's smallest ρ runs from {lo:.3f} to {hi:.3f}: it {where}."
    again = table[~own]
    if len(again):
        runs, met = 1 + len(again), int(ok.iloc[0]) + int(ok[~own].sum())
        out += (
            f" Trained again, the recipe gives smallest ρ {', '.join(f'{r:.3f}' for r in again['min ρ'])}: it met "
            f"the bar in {met} of {runs} training runs"
            + (
                ", so the shipped expert is the run that did, not what the recipe gives every time."
                if met < runs
                else "."
            )
        )
    if teacher is not None:
        rho = ", ".join(f"{r:.2f}" for r in teacher)
        below = sum(r < CONTROL for r in teacher)
        if below:
            objectives_ = "one objective" if below == 1 else f"{below} objectives"
            out += (
                f" The behaviour policy every run was distilled from has ρ {rho}, itself below the bar on "
                f"{objectives_}: a run clears the bar only where it follows the weights better than its teacher, "
                "which no recipe that imitates that teacher can promise."
            )
        else:
            out += f" The behaviour policy every run was distilled from has ρ {rho}."
    return out


def describe_controllability(control: pd.DataFrame) -> str:
    """The sentences under the controllability table (:func:`controllability`): which objectives are below the
    bar, and for each whether its behaviour policy was below it too (its data did not follow the weight) or not
    (the distillation into MODT(P) lost it)."""
    rho, ok, beh = "rank correlation of w_i and R^i", f"at least {CONTROL:g}", "its behaviour policy's ρ"
    short = control[~control[ok]]
    if short.empty:
        return "Every objective of every expert follows its weight."

    def name(r):
        return f"{r.env} objective {r.objective}"

    out = "Below the bar: " + "; ".join(
        f"{name(r)} (ρ = {r[rho]:.2f}" + ("" if np.isnan(r[beh]) else f"; its behaviour policy {r[beh]:.2f}") + ")"
        for _, r in short.iterrows()
    )
    data = [name(r) for _, r in short.iterrows() if r[beh] < CONTROL]
    lost = [name(r) for _, r in short.iterrows() if r[beh] >= CONTROL]
    if data:
        out += (
            f". The behaviour policy is below the bar too for {', '.join(data)}: the data the expert was distilled "
            "from does not follow that weight either"
        )
    if lost:
        out += f". For {', '.join(lost)} the behaviour policy follows its weight and the distilled expert does not"
    return out + "."


def population_choice(card: dict) -> str:
    """Which member of a population card's behaviour acts at ω: "nearest" (the PPO population's ``choice``) or
    "best" (the member of best ω·R_j: ARS populations, and PPO populations before ``choice`` existed)."""
    behaviour = card.get("recipe", {}).get("behaviour", {})
    return behaviour.get("ppo", {}).get("choice", "best") if behaviour.get("learner") == "ppo" else "best"


def population(card: dict, preferences=None) -> pd.DataFrame | None:
    """A population expert's behaviour policies (ARS or PPO), one row per grid policy π_j: the preference ω_j it
    was trained at, its return R_j (its probe, or its mean over ``member_episodes``), ω_j·R_j, the chunk that was
    kept, and the preferences (``preferences``; default the paper's) at which the population acts with π_j (by the
    card's rule: its best ω·R_j, or ω·(R_j/s) on the card's common scale s; under the PPO choice "nearest" the π_j
    of nearest ω_j); None for one conditioned policy."""
    pop = card.get("training", {}).get("behaviour_population")
    if not pop:
        return None
    R = np.array([p["best_R"] for p in pop])
    scale = np.asarray(card["training"].get("behaviour_scale") or np.ones(R.shape[1]))
    prefs = paper.PREFERENCES if preferences is None else [tuple(float(x) for x in w) for w in preferences]
    members = np.array([p["w"] for p in pop]) if population_choice(card) == "nearest" else None
    acts = acting_members(np.array(prefs, float), R, scale, members)
    chosen = {j: [] for j in range(len(pop))}
    for w, j in zip(prefs, acts):
        chosen[int(j)].append("(" + ", ".join(f"{x:.2g}" for x in w) + ")")
    where = "the paper's ω" if preferences is None else "ω"
    return pd.DataFrame(
        {
            **(
                {"trained at w1": [p["w"][0] for p in pop]}
                if R.shape[1] == 2
                else {"trained at ω_j": ["(" + ", ".join(f"{x:.2g}" for x in p["w"]) + ")" for p in pop]}
            ),
            **{f"R{i + 1}": R[:, i] for i in range(R.shape[1])},
            "ω_j·R_j": [p["best_score"] for p in pop],
            "kept step": [p["best_step"] for p in pop],
            f"acts at {where}": [", ".join(chosen[j]) for j in range(len(pop))],
        }
    )


def population_controllability(returns, preferences, scale=None, members=None) -> list[float]:
    """The controllability a population would have, before any simulation: at each preference ω of
    ``preferences`` (rows) the population acts with its member of best ω·R_j (ω·(R_j/s) with ``scale`` s,
    :class:`~trex_core.behaviour.ppo.PPOPopulation`), or, given ``members`` (each member's own preference ω_j,
    rows), with the member of nearest ω_j (choice "nearest"), so its return there is that member's R_j
    (``returns``, one
    row per member, e.g. the probe returns of a card's ``behaviour_population``); per objective i, Spearman's ρ of
    w_i with that R^i. It is what the behaviour policy's evaluation measures when the returns rank the members as the
    evaluation's episodes do; probe returns (one episode of T = 1000 at ω_j) need not: a member that falls in some
    episodes, or whose return comes late, changes places at the evaluation's T = 500 over five episodes. Given
    returns measured as the evaluation measures, it decides whether a population is worth distilling into
    MODT(P) (an hour) before it is."""
    from scipy.stats import spearmanr

    R, W = np.asarray(returns, float), np.asarray(preferences, float)
    if R.ndim != 2 or W.ndim != 2 or R.shape[1] != W.shape[1]:
        raise ValueError(f"returns {R.shape} and preferences {W.shape}: expected (members, n) and (points, n)")
    s = np.ones(R.shape[1]) if scale is None else np.asarray(scale, float)
    if s.shape != (R.shape[1],) or (s <= 0).any():
        raise ValueError(f"scale {s.tolist()}: expected {R.shape[1]} positive numbers")
    if members is not None and np.shape(members) != R.shape:
        raise ValueError(f"members {np.shape(members)}: expected one preference per member, {R.shape}")
    chosen = R[acting_members(W, R, s, members)]
    return [float(spearmanr(W[:, i], chosen[:, i]).statistic) for i in range(W.shape[1])]


def acting_members(preferences, returns, scale, members=None) -> np.ndarray:
    """The member a population acts with at each preference ω (rows of ``preferences``): the member of best
    ω·(R_j/s) (``returns`` R_j one row per member, ``scale`` s), or, given ``members`` (each member's own ω_j), the
    member of nearest ω_j (:func:`trex_core.sampling.nearest`, the PPO choice "nearest")."""
    W = np.asarray(preferences, float)
    if members is not None:
        return sampling.nearest(W, np.asarray(members, float))
    return (W @ (np.asarray(returns, float) / np.asarray(scale, float)).T).argmax(1)
