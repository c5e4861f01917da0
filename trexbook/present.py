"""The few sentences computed from a cell's tables that several chapters share, and the links between pages (how
a table itself is shown is :mod:`trexbook.styles`'s). The numbers come from :mod:`trex_core.attribution`
and :mod:`trex_core.statistics`; this module only presents them.
"""

from __future__ import annotations

import pandas as pd

from trex_core.attribution import objective_label, objectives
from trex_core.statistics import significance


def beyond_noise(table: pd.DataFrame, n_episodes: int, z: float = 2.0) -> str:
    """One sentence: which pi_c moved which objective by more than z standard errors (see :func:`significance`)."""
    sig = significance(table, n_episodes, z)
    moved = [
        f"{r.policy} on " + " and ".join(f"R^{i}" for i in objectives(table.columns) if r[f"sig{i}"])
        for _, r in sig.iterrows()
        if any(r[f"sig{i}"] for i in objectives(table.columns))
    ]
    return f"Beyond noise (|R_k − R_c| > {z:g} standard errors): {', '.join(moved) or 'none'}."


def describe(table: pd.DataFrame, names: tuple[str, ...] | None = None) -> str:
    """Plain sentences on one cell's table, findings first: which removals move which objective beyond their
    controls (per-objective verdicts), then the paper's descriptive numbers (the largest RAS and ΔR(c)); the
    objectives called by ``names`` where given (``speed``), else R^i."""
    comp = table[table.policy.str.match(r"c\d") & table.R1.notna()]
    if comp.empty:
        return "No complementary policy could be trained."
    objs = objectives(table.columns)
    top = comp.loc[comp.RAS.idxmax()]

    def move(r):
        return ", ".join(
            f"{objective_label(i, names)} {'down' if r[f'dR{i}'] > 0 else 'up'} {abs(r[f'dR{i}']):.1%}" for i in objs
        )

    paper = f"largest RAS: {top.policy} ({move(top)}; RAS {top.RAS:.3f})"
    if not all(f"dR{i} verdict" in comp for i in objs):
        return f"The paper's reading (one number per cluster, no control): {paper}."
    moved = [
        f"removing {r.policy} moves {objective_label(i, names)} {r[f'dR{i} verdict']} (ΔR^{i} {r[f'dR{i}']:+.3f} "
        f"[{r[f'dR{i} lo']:+.3f}, {r[f'dR{i} hi']:+.3f}])"
        for _, r in comp.iterrows()
        for i in objs
        if r[f"dR{i} verdict"] in ("up", "down")
    ]
    none = sum(int((comp[f"dR{i} verdict"] == "no effect").sum()) for i in objs)
    pairs = len(comp) * len(objs)
    text = "; ".join(moved)
    head = text[:1].upper() + text[1:] + "." if moved else "No removal moves an objective beyond its controls."
    like = sum(int((comp[f"dR{i} verdict"] == "like random removal").sum()) for i in objs)
    rest = pairs - len(moved) - none - like
    alike = f", {like} {'moves' if like == 1 else 'move'} as random removals of its size do," if like else ""
    return (
        f"{head} Of {pairs} (cluster, objective) pairs, {len(moved)} {'moves' if len(moved) == 1 else 'move'}, "
        f"{none} {'is' if none == 1 else 'are'} shown to have no effect{alike} and {rest} "
        f"{'is' if rest == 1 else 'are'} undetermined. Descriptive, as in the paper: {paper}."
    )


def describe_control(table: pd.DataFrame, names: tuple[str, ...] | None = None) -> str:
    """The size-matched random removals in one sentence: how many clusters move an objective beyond theirs (a
    verdict up or down), each named with its ΔR(c), interval, the controls' mean and the objectives that move
    (called by ``names`` where given). A ΔR(c) beyond the controls without an objective that moves is not named: a
    norm is no finding on its own."""
    if "beyond control" not in table:
        return ""
    comp = table[table.policy.str.match(r"c\d+$") & table.R1.notna()]
    if comp["beyond control"].isna().all():
        return "No random-removal control was trained for this cell."
    moving = {
        r.policy: [
            f"{objective_label(i, names)} {r[f'dR{i} verdict']}"
            for i in objectives(r.index)
            if r.get(f"dR{i} verdict") in ("up", "down")
        ]
        for _, r in comp.iterrows()
    }
    named = [
        f"{r.policy} ({int(r['size'])} sub-trajectories, {', '.join(moving[r.policy])}): ΔR {r.dR:.3f} "
        f"[{r['dR lo']:.3f}, {r['dR hi']:.3f}] against {r['dR control']:.3f}"
        for _, r in comp.iterrows()
        if moving[r.policy]
    ]
    verb = "moves" if len(named) == 1 else "move"
    text = f"Against random removals of the same size, {len(named)} of the {len(comp)} clusters {verb} an objective"
    text += (": " + "; ".join(named) + ".") if named else "."
    seeds = int(comp.seeds.iloc[0]) if "seeds" in comp else 1
    return text + ("" if seeds > 1 else " With one proxy seed, training-seed variation is not in the intervals.")


def resample_sentence(resampled: pd.DataFrame) -> str:
    """What :func:`resample`'s rows of every cell (``env``, ``preference`` added) say, in one paragraph: how often
    another seed chose seed 0's k, and the ARI against seed 0 over the other seeds."""
    k0 = resampled.groupby(["env", "preference"], sort=False).k.transform("first")  # resample's first row: seed 0
    others = resampled[resampled.seed != 0]
    same = int((others.k == k0[others.index]).sum())
    n_cells = resampled.groupby(["env", "preference"]).ngroups
    ari = others["ARI vs seed 0"]
    worst = others.loc[ari.idxmin()]
    return (
        f"Over {len(others)} re-samplings ({n_cells} cells, {len(others) // n_cells} seeds each), "
        f"the silhouette chose seed 0's k again {same} times; the ARI against seed 0's clustering has median "
        f"{ari.median():.2f} (range {ari.min():.2f} to {ari.max():.2f}; lowest: {worst.env} {worst.preference}, "
        f"seed {int(worst.seed)})."
    )


def attribution_sentence(verdicts: pd.DataFrame, per_sample: pd.DataFrame) -> str:
    """What the repeated whole attributions say, in one paragraph. ``verdicts``: one row per (cell, other sample)
    with :func:`trex_core.stability.verdict`'s columns; ``per_sample``: the claims judged per sample
    (:func:`trexbook.claims.per_sample`, columns ``seed <s>``). Only (claim, sample) pairs whose cells were all
    re-sampled are counted: the others could not change."""
    n = len(verdicts)
    top, ras = verdicts["top cluster persists"].astype(bool), verdicts["top by RAS persists"].astype(bool)
    text = (
        f"Seed 0's cluster of largest ΔR(c) is matched to the other sample's largest in {int(top.sum())} of {n} "
        f"repeated attributions, its cluster of largest RAS (the paper's “most influential”) in {int(ras.sum())} of "
        f"{n}. Of the per-objective verdicts of matched clusters, {int(verdicts['verdicts persist'].sum())} of "
        f"{int(verdicts['verdicts compared'].sum())} are the same as seed 0's"
    )
    seeds = [c for c in per_sample.columns if c.startswith("seed ") and c != "seed 0"]
    pairs = [(r["claim"], c, r["seed 0"], r[c]) for _, r in per_sample.iterrows() for c in seeds]
    pairs = [p for p in pairs if p[3] != "not sampled"]  # a claim whose cells were not re-sampled could not change
    changed = [p for p in pairs if p[2] != p[3]]
    text += f". The claims' verdicts are seed 0's in {len(pairs) - len(changed)} of {len(pairs)} (claim, sample) pairs"
    if changed:
        text += "; they change for " + "; ".join(
            f"“{claim.rstrip('.')}” at {seed} ({a} at seed 0, {b} there)" for claim, seed, a, b in changed
        )
    return text + "."


def not_yet_complete(recorded: dict[int, tuple[dict, list]]) -> str:
    """The banner of a page that reads the recorded attributions (:func:`trexbook.profiles.recorded_samples`):
    how many of them are not recorded yet, or '' when every one is."""
    missing = sum(len(m) for _, m in recorded.values())
    if not missing:
        return ""
    total = missing + sum(len(h) for h, _ in recorded.values())
    return (
        f"**Not yet complete**: {missing} of the {total} attributions (the nine cells on {len(recorded)} samples of "
        "$D_k$) are not recorded with the committed code and settings under this profile; what is recorded is shown."
    )


def cell_link(env: str, pref: str) -> str:
    """A MyST link to a paper cell's page from a page in ``book/`` (``pref``: "w1;w2"), titled as the page is."""
    from trex_core import paper

    from .profiles import cell_title, pref_tag

    w = paper.weights(pref)
    return f"{{doc}}`{cell_title(env, w)} <cells/{env}_{pref_tag(w)}>`"


def cell_anchor(env: str, pref: str) -> str:
    """An HTML link to a paper cell's page from a page in ``book/``, for a table's cell (where MyST roles are not
    read): :func:`cell_link`'s page and title."""
    from trex_core import paper

    from .profiles import cell_title, pref_tag

    w = paper.weights(pref)
    return f'<a href="cells/{env}_{pref_tag(w)}.html">{cell_title(env, w)}</a>'


def markdown_table(df: pd.DataFrame) -> str:
    """A table as Markdown (a notebook's Markdown output: its links and roles are rendered by the book)."""
    return df.to_markdown(index=False)


def data_link(env: str, preference) -> str:
    """A cell page's link to its table as CSV (``book/data/<cell>.csv``, written by the batch with the page), and
    what the table holds."""
    from .profiles import pref_tag

    return (
        f"{{download}}`This cell's table (CSV) <../data/{env}_{pref_tag(preference)}.csv>`: every policy's mean "
        "returns and, per training seed, `R<i> s<s>`; each cluster's $\\Delta R^i$ with its interval (`dR<i> lo`, "
        "`dR<i> hi`), "
        "every random removal's effect (`dR<i> control<r>`), the verdicts and the smallest detectable effects "
        "(`dR<i> verdict`, `dR<i> mde`), and the seeds marked as collapsed."
    )


def dataset_sentence(episodes, cfg, expert_mean=None) -> str:
    """What a cell's D_k is, from the cell: how many episodes, how many ended before the step limit and why, their
    mean length, the share of ε-random actions, and (given the expert's mean report returns) D_k's mean w·R against
    the expert's."""
    import numpy as np

    from trex_core import envs

    T, lengths = cfg.sample.T, np.asarray(episodes.lengths)
    early = int((lengths < T).sum())
    text = (
        f"$D_k$ holds {len(lengths)} episodes of at most T = {T} steps, sampled from the expert with a uniformly "
        f"random action in place of its own with probability ε = {cfg.sample.epsilon} "
        f"({episodes.random[np.arange(T)[None] < lengths[:, None]].mean():.1%} of the steps taken). "
    )
    if early:
        text += (
            f"{early} of them {'ends' if early == 1 else 'end'} early (mean length {lengths.mean():.0f} steps, "
            f"shortest {lengths.min()}): an "
            f"episode of this body ends when {envs.termination(cfg.env)}."
        )
    else:
        text += "Every episode runs to the step limit."
    if expert_mean is not None:
        w = np.asarray(cfg.preference, float)
        share = (episodes.returns @ w).mean() / (np.asarray(expert_mean, float) @ w)
        text += (
            rf" $D_k$'s mean $w \cdot R$ is {share:.0%} of the expert's own (its report episodes, without random "
            "actions): "
            + ("the random actions and the early ends are" if early else "the random actions are")
            + r" in $D_k$, which $\pi_k$ learns from."
        )
    return text


def state_sentence(table: pd.DataFrame, episode: int, step: int) -> str:
    """One state's explanation in a sentence, from :func:`trex_core.explain.explain_state`'s table: which clusters'
    removal changes the action beyond their random removals, by how much, and whether the state lies in their own
    sub-trajectories."""
    beyond = table[table["beyond control"].astype(bool)].sort_values("ΔA", ascending=False)
    head = f"Episode {episode}, step {step}: "
    if beyond.empty:
        return head + "no cluster's removal changes the action beyond its random removals."
    parts = [
        f"removing {r.cluster} changes the action by {r['ΔA']:.2f} [{r['ΔA lo']:.2f}, {r['ΔA hi']:.2f}] against "
        f"{r['ΔA control']:.2f} for random removals of its size (this state is "
        f"{'inside' if r['in cluster'] else 'outside'} {r.cluster}'s sub-trajectories)"
        for _, r in beyond.iterrows()
    ]
    rest = len(table) - len(beyond)
    tail = f"; the other {rest} clusters' removals stay within their random removals." if rest else "."
    return head + "; ".join(parts) + tail


#: a body "travels" at a mean forward velocity of at least this (length units per second), and "leaves the
#: ground" when its torso's highest point is at least this above its start (the bar a hopping expert is held to)
FAST, ABOVE = 1.0, 0.1


def motion_sentence(m: dict, start: float, horizon: int) -> str:
    """What a body does in one cell's D_k, from :func:`trex_core.motion.motion` (plus ``episodes``, their number):
    its pace, whether it leaves the ground (torso ``start`` high at rest) and how many episodes end before
    ``horizon`` steps."""
    pace = (
        "travels forward" if m["velocity"] >= FAST else "moves forward slowly" if m["velocity"] > 0 else "drifts back"
    )
    air = "leaving the ground" if m["height max"] >= start + ABOVE else "without leaving the ground"
    return (
        f"{pace} at {m['velocity']:.2f} per second, {air} (torso up to {m['height max']:.2f}, mean {m['height']:.2f}); "
        f"{round(m['ended early'] * m['episodes'])} of {m['episodes']} episodes end before {horizon} steps "
        f"(mean length {m['length']:.0f})"
    )


def cluster_sentence(row) -> str:
    """One cluster's descriptors (a row of :func:`trex_core.motion.descriptors`) as the caption of its strip."""
    per_step = ", ".join(f"{k.removesuffix(' per step')} {row[k]:.2f}" for k in row.index if k.endswith(" per step"))
    body = "".join(
        f"; {k.removesuffix(' (°)')} {row[k]:.0f}°" if k.endswith("(°)") else f"; {k} {row[k]:.2f}"
        for k in row.index
        if k in ("torso height", "pitch (°)")
    )
    return (
        f"**Cluster {row['cluster']}** ({int(row['size'])} sub-trajectories): per step {per_step}, action energy "
        f"{row['action energy']:.2f}{body}; first step {row['mean first step']:.0f} on average; "
        f"{row['random actions']:.0%} random actions; {row['ends its episode']:.0%} hold their episode's early end."
    )


def clusters_sentence(env: str, cells: dict) -> str:
    """An environment's clusterings in one paragraph (``cells``: {(env, "w1;w2"): record}): per preference the chosen
    k, the silhouette and the cluster sizes, each linked to its cell page, and how many are well separated."""
    from trex_core import paper

    parts, separated = [], 0
    for w in paper.PREFERENCES:
        cl = cells[(env, paper.tag(w))].clusters
        s = float(cl.silhouette.max())
        separated += s >= 0.25
        sizes = " / ".join(str(int(n)) for n in sorted(cl.sizes, reverse=True))
        parts.append(f"{cell_link(env, paper.tag(w))}: k = {cl.k}, silhouette {s:.2f}, sizes {sizes}")
    return (
        "; ".join(parts)
        + f". {separated} of {len(paper.PREFERENCES)} clusterings have a silhouette of 0.25 or more (clusters that sit "
        "apart); the others split a continuum."
    )


def validation_sentences(result: dict, ratio: float, cells: int) -> str:
    """The validation's finding first (:func:`trex_core.agreement.outcome` and the cost), then its evidence: the
    moving pairs of both methods, recall and precision, opposite directions, the rank correlation beside its
    ceiling, and the share of pairs within their seeds' noise."""
    import math
    from fractions import Fraction

    from trex_core import agreement

    def share(x):
        return "undefined" if math.isnan(x) else f"{x:.2f}"

    if not result["pairs"]:
        return "No cell is recorded both ways yet: nothing to compare."
    outcome, cheap = agreement.outcome(result), ratio <= agreement.COST_TARGET
    verdict = {
        "passes": "The warm start **passes** the validation",
        "fails": "The warm start **fails** the validation",
        "cannot judge detection": "The validation **cannot judge detection** (retraining at this N and R finds "
        f"fewer than {agreement.MIN_MOVING} moving pairs, too few to measure recall and precision), so it does not "
        "validate the warm start",
    }[outcome]
    head = f"{verdict}; its cost, **{ratio:.2f}** of retraining's, {'meets' if cheap else 'misses'} the target of "
    head += f"{Fraction(agreement.COST_TARGET).limit_denominator(12)}. "
    head += (
        "The book's headline numbers may use warm starts."
        if outcome == "passes" and cheap
        else "The book's headline numbers stay with retraining."
    )
    moving = result["moving"]
    return (
        f"{head}\n\nOver the {cells} cells' {result['pairs']} (cluster, objective) pairs, retraining finds "
        f"{moving['retrain']} moving and the warm start {moving['new']}, {moving['both']} of them the same way: "
        f"recall {share(result['recall'])}, precision {share(result['precision'])} (targets "
        f"{agreement.TARGETS['recall']:g} each), {result['opposite']} found the opposite way (target 0). The rank "
        f"correlation of the cluster-mean $\\Delta R^i$ is {result['spearman']:.2f} against a ceiling of "
        f"{result['spearman_ceiling']:.2f} between two halves of retraining's seeds (target "
        f"{agreement.CEILING_SHARE:.0%} of it); {share(result['within_noise'])} of the pairs agree within their "
        "seeds' noise (about 0.95 if both methods estimate the same effect)."
    )
