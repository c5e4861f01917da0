"""Writes the notebook templates of notebooks/ (run once by hand when their text changes)."""

from pathlib import Path

import nbformat as nbf

OUT = Path(__file__).resolve().parents[1] / "notebooks"


def nb(*cells):
    book = nbf.v4.new_notebook()
    book.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    for kind, src, *tags in cells:
        c = nbf.v4.new_markdown_cell(src) if kind == "md" else nbf.v4.new_code_cell(src)
        if tags:
            c.metadata["tags"] = tags[0]
        book.cells.append(c)
    return book


PARAMS_TAGS = ["parameters", "remove-cell"]

pla = nb(
    ("md", "# Preference-level analysis of one cell\n\nThis page is one execution of `notebooks/pla.ipynb` for one environment and one preference ω_k. "
           "It follows the five steps of the paper's section 3: sample D_k from the expert, split it into sub-trajectories, "
           "encode and cluster them, train the original policy π_k and one complementary policy π_c per cluster, and attribute."),
    ("code", '''# parameters: None takes the profile's value (profile: full = the paper's parameters, quick, smoke)
env = "halfcheetah"
preference = [0.5, 0.5]
profile = None  # None: $TREX_PROFILE, else "smoke"
seed = 0
m = None
epsilon = None
T = None
l = None
alpha = None
k_min = None
k_max = None
proxy_steps = None
proxy_n_layer = None
proxy_n_embd = None
report_episodes = None''', PARAMS_TAGS),
    ("code", '''import os

os.environ.setdefault("MUJOCO_GL", "egl")
import matplotlib.pyplot as plt
import mediapy
import numpy as np
import pandas as pd
from IPython.display import HTML, Markdown, display

from trex_core import book, envs, plots, render, report
from trex_core.pipeline import run_cell

cfg = book.cell_config(env, preference, profile, seed, m=m, epsilon=epsilon, T=T, l=l, alpha=alpha, k_min=k_min,
                       k_max=k_max, proxy_steps=proxy_steps, proxy_n_layer=proxy_n_layer, proxy_n_embd=proxy_n_embd,
                       report_episodes=report_episodes)
display(Markdown(f"**{envs.display_name(cfg.env)} at ω = {cfg.preference}**, profile `{book.profile_name(profile)}`: "
                 f"m={cfg.sample.m}, ε={cfg.sample.epsilon}, T={cfg.sample.T}, l={cfg.segment.l}, α={cfg.segment.alpha}, "
                 f"k ∈ [{cfg.cluster.k_min}, {cfg.cluster.k_max}], proxy {cfg.proxy.n_layer}x{cfg.proxy.n_embd}, "
                 f"{cfg.proxy.steps} steps, {cfg.report_episodes} report episodes, seed {cfg.seed}."))
res = run_cell(cfg, progress=False)'''),
    ("md", "## 1-2. The dataset D_k and its sub-trajectories\n\nThe expert acts ε-greedily for m episodes; the episodes are cut into sub-trajectories of l steps overlapping by α."),
    ("code", '''ep = res.episodes
display(pd.DataFrame({"episodes": [len(ep.lengths)], "mean length": [ep.lengths.mean()], "random actions": [f"{ep.random.mean():.1%}"],
                      "mean R1": [ep.returns[:, 0].mean()], "mean R2": [ep.returns[:, 1].mean()],
                      "sub-trajectories": [len(res.segments)]}).round(2))'''),
    ("md", "## 3. Embeddings and clusters\n\nEach sub-trajectory is encoded by the expert's transformer (the mean of its final-block tokens). "
           "K-means is run for every k in the range, and the k with the best mean silhouette is kept (left). "
           "Right: the embeddings in their first two principal components, coloured by cluster; the stars are the "
           "sub-trajectories closest to each centroid, whose frames are shown below."),
    ("code", '''fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
plots.silhouette(res.clusters, ax=axes[0])
plots.pca(res.clusters, ax=axes[1])
plt.show()'''),
    ("md", "## 4-5. Complementary policies and attribution\n\nπ_k is trained on all of D_k, each π_c on D_k without cluster c, with the same architecture, budget and seed. "
           "Checkpoints are selected on separate selection episodes; the returns below are means over the report episodes. "
           "ΔR^i = (R^i_k − R^i_c)/|R^i_k| is positive when π_c lost return on objective i; ΔR(c) is their L2 norm and "
           "RAS(c) = |w_1 ΔR^1 − w_2 ΔR^2| measures the shift of the trade-off. ΔA columns: the mean L2 distance between "
           "π_c's and π_k's actions on D_k's states, overall, on the removed cluster's own states, and on the rest."),
    ("code", '''cols = ["policy", "size", "R1", "R2", "dR1", "dR2", "dR", "RAS", "ΔA", "ΔA(in c)", "ΔA(rest)", "note"]
display(report.bold_max(res.table[[c for c in cols if c in res.table]]))
display(Markdown(report.describe(res.table)))'''),
    ("md", "The trade-off plane shows every policy at its mean (R^1, R^2) with ±1 standard deviation over the report episodes; "
           "the dotted lines cross at π_k. A removal that moves a point right and down traded energy for speed (or y for x in Ant); "
           "one that moves it left and down lost on both."),
    ("code", '''plots.tradeoff(res.table)
plt.show()
sig = report.significance(res.table, cfg.report_episodes)
display(Markdown("Beyond noise (|R_k − R_c| > 2 standard errors): " + (", ".join(
    f"{r.policy} on " + " and ".join(f"R^{i}" for i in (1, 2) if r[f"sig{i}"]) for _, r in sig.iterrows() if r.sig1 or r.sig2) or "none") + "."))'''),
    ("md", "## Representative behaviour of each cluster\n\nFor every cluster, the sub-trajectory closest to its centroid, replayed in MuJoCo and rendered off-screen "
           "(every other step of the l steps, left to right), then as a looping GIF."),
    ("code", '''for c in range(res.clusters.k):
    i = int(res.clusters.representative[c])
    e, s = int(res.segments.episode[i]), int(res.segments.start[i])
    frames = render.segment_frames(res.episodes, e, s, cfg.segment.l, size=(160, 200))
    display(Markdown(f"**Cluster c{c}** ({res.clusters.sizes[c]} sub-trajectories): episode {e}, steps {s}-{s + cfg.segment.l - 1}"))
    mediapy.show_images(list(frames[::2]), height=110, border=True)
    display(HTML(render.gif_html(frames, width=260)))'''),
)

experts_nb = nb(
    ("md", "# The experts\n\nThe paper's expert, PEDA's MODT(P) trained on D4MORL, cannot be obtained, so each expert here is rebuilt from scratch "
           "(`trex expert train`): a CAPQL behaviour policy trained online on the PEDA-objective environment, a D4MORL-style dataset "
           "collected with it at preferences drawn uniformly on the simplex, and MODT(P) trained on that dataset. "
           "Each expert's card (`trex_core/experts/<env>.json`) records the recipe, the budgets, the wall times and this evaluation."),
    ("code", '''profile = None''', PARAMS_TAGS),
    ("code", '''import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import Markdown, display

from trex_core import experts, plots, report

cards = {}
for env in ["halfcheetah", "ant", "swimmer"]:
    try:
        experts.default_path(env)
        cards[env] = experts.card(env)
    except FileNotFoundError as e:
        display(Markdown(f"*{e}*"))'''),
    ("md", "## Returns across preferences\n\nThe expert at 11 evenly spaced preferences (and the paper's three), next to the behaviour policy it was distilled from and the dataset's trajectories. "
           "A preference-conditioned expert should trace a front: R^1 rises and R^2 falls as w_1 grows."),
    ("code", '''fig, axes = plt.subplots(1, max(len(cards), 1), figsize=(5 * max(len(cards), 1), 4), layout="constrained", squeeze=False)
for ax, (env, card) in zip(axes[0], cards.items()):
    ev = pd.DataFrame(card["evaluation"])
    pts = {"dataset (behaviour, stochastic)": np.array(card["dataset"]["returns"]), "expert MODT(P)": ev[["R1", "R2"]].values}
    if "behaviour_evaluation" in card:
        pts["behaviour CAPQL (deterministic)"] = pd.DataFrame(card["behaviour_evaluation"])[["R1", "R2"]].values
    plots.front(pts, ax=ax, title=f"{report.ENV_NAMES[env]}: HV {card['hypervolume']['expert']:.3g}")
plt.show()'''),
    ("md", "## Against the paper's expert\n\nScalarised return w·R of our expert at the paper's preferences, against the expert rows of the paper's tables (same objective units)."),
    ("code", '''rows = []
for env, card in cards.items():
    ev = pd.DataFrame(card["evaluation"])
    paper = report.paper_table(env)
    for _, r in ev[ev.paper].iterrows():
        pref = f"{r.w1:g};{r.w2:g}"
        p = paper[(paper.preference == pref) & (paper.policy == "expert")].iloc[0]
        w = np.array([r.w1, r.w2])
        rows.append({"env": report.ENV_NAMES[env], "preference": pref, "R1": r.R1, "R2": r.R2, "paper R1": p.R1, "paper R2": p.R2,
                     "w·R": r["w.R"], "paper w·R": float(w @ [p.R1, p.R2]), "% of paper": 100 * r["w.R"] / float(w @ [p.R1, p.R2])})
quality = pd.DataFrame(rows)
display(quality.round(1))
for env, card in cards.items():
    t = card["training"]
    display(Markdown(f"**{report.ENV_NAMES[env]}**: CAPQL {t['behaviour_steps']} steps, dataset {card['dataset']['trajectories']} trajectories "
                     f"({card['dataset']['transitions']} transitions), MODT(P) {card['model']['n_layer']}x{card['model']['n_embd']} "
                     f"for {t['modt_steps']} steps (best at {t['modt_best_step']}); wall times (s): "
                     + ", ".join(f"{k} {v:.0f}" for k, v in t["wall_s"].items())))'''),
)

tables_nb = nb(
    ("md", "# Tables 1-3, regenerated\n\nOne table per environment: our nine cells (the `pla` pages) next to the paper's published numbers. "
           "As in the paper, the largest ΔR(c) and RAS(c) of each preference are in bold. "
           "Cluster numbers are arbitrary (K-means labels): compare patterns, not the row named c0."),
    ("code", '''profile = None''', PARAMS_TAGS),
    ("code", '''import numpy as np
import pandas as pd
from IPython.display import Markdown, display

from trex_core import book, report
from trex_core.experts import PAPER_PREFERENCES
from trex_core.pipeline import run_cell

results = {}
for env in book.PAPER_ENVS:
    for w in PAPER_PREFERENCES:
        res = run_cell(book.cell_config(env, w, profile), progress=False)
        results[(env, ";".join(f"{x:g}" for x in w))] = res.table
cols = ["preference", "policy", "R1", "R2", "dR1", "dR2", "dR", "RAS"]'''),
    ("md", "## Table 1: MO-HalfCheetah"),
    ("code", '''def show(env):
    ours = pd.concat([results[(env, p)] for p in ["0.25;0.75", "0.5;0.5", "0.75;0.25"]], ignore_index=True)
    display(Markdown("**Ours**"))
    display(report.bold_max(ours[cols]))
    display(Markdown("**Paper**"))
    display(report.bold_max(report.paper_table(env)[cols]))


show("halfcheetah")'''),
    ("md", "## Table 2: MO-Ant"),
    ("code", 'show("ant")'),
    ("md", "## Table 3: MO-Swimmer"),
    ("code", 'show("swimmer")'),
    ("md", "## The proxy gap\n\nπ_k is a surrogate of the expert trained only on D_k; the paper's original policies differ from their expert by up to ~10% in w·R. "
           "Ours, beside the paper's:"),
    ("code", '''rows = []
for (env, pref), t in results.items():
    w = np.array([float(x) for x in pref.split(";")])
    paper = report.paper_table(env)
    paper = paper[paper.preference == pref].set_index("policy")
    e, o = (t[t.policy == p][["R1", "R2"]].values[0] @ w for p in ("expert", "original"))
    pe, po = (paper.loc[p, ["R1", "R2"]].values.astype(float) @ w for p in ("expert", "original"))
    rows.append({"env": report.ENV_NAMES[env], "preference": pref, "expert w·R": e, "π_k w·R": o, "gap %": 100 * (o - e) / abs(e),
                 "paper expert w·R": pe, "paper π_k w·R": po, "paper gap %": 100 * (po - pe) / abs(pe)})
display(pd.DataFrame(rows).round(1))'''),
)

clusters_nb = nb(
    ("md", "# Appendix: the clusters\n\n2-D PCA of the sub-trajectory embeddings of every cell, coloured by cluster (as in the paper's appendix), "
           "with the silhouette score of the chosen k."),
    ("code", '''profile = None''', PARAMS_TAGS),
    ("code", '''import matplotlib.pyplot as plt

from trex_core import book, plots, report
from trex_core.experts import PAPER_PREFERENCES
from trex_core.pipeline import run_cell

fig, axes = plt.subplots(3, 3, figsize=(13, 12), layout="constrained")
for i, env in enumerate(book.PAPER_ENVS):
    for j, w in enumerate(PAPER_PREFERENCES):
        res = run_cell(book.cell_config(env, w, profile), progress=False)
        cl = res.clusters
        plots.pca(cl, ax=axes[i, j], title=f"{report.ENV_NAMES[env]} ω={w}: k={cl.k}, silhouette {cl.silhouette.max():.2f}")
plt.show()'''),
    ("md", "Silhouette curves of the nine cells:"),
    ("code", '''fig, axes = plt.subplots(3, 3, figsize=(12, 9), layout="constrained")
for i, env in enumerate(book.PAPER_ENVS):
    for j, w in enumerate(PAPER_PREFERENCES):
        plots.silhouette(run_cell(book.cell_config(env, w, profile), progress=False).clusters, ax=axes[i, j], title=f"{env} {w}")
plt.show()'''),
)

audit_nb = nb(
    ("md", "# Auditing the paper's tables\n\nThe derived columns of the paper's Tables 1-3 recomputed from the paper's own R columns with "
           "`trex_core.attribution` (ΔR^i = (R^i_k − R^i_c)/|R^i_k|, ΔR(c) = ‖ΔR‖₂, RAS(c) = |w_1ΔR^1 − w_2ΔR^2|). "
           "A value agrees when it matches to the printed rounding (±0.0015). For RAS we also try the formula as printed, with its typo "
           "(|w_1ΔR^1 − w_2ΔR^1|), and Σ|w_iΔR^i|, to see what the published column was computed with."),
    ("code", '''profile = None''', PARAMS_TAGS),
    ("code", '''import pandas as pd
from IPython.display import Markdown, display

from trex_core import report

a = report.audit()
show = ["env", "preference", "policy", "dR1 printed", "dR1 formula", "dR2 printed", "dR2 formula", "dR printed", "dR formula",
        "RAS printed", "RAS formula", "RAS matches"]


def mark(row):
    return ["background-color: #fdd" if (c.split(" ")[0] + " ok" in row and not row[c.split(" ")[0] + " ok"] and "printed" in c) else ""
            for c in row.index]


display(a[show + ["dR1 ok", "dR2 ok", "dR ok", "RAS ok"]].style.apply(mark, axis=1).format(precision=3).hide(
    ["dR1 ok", "dR2 ok", "dR ok", "RAS ok"], axis="columns"))'''),
    ("md", "## Summary"),
    ("code", '''summary = a.groupby("env")[["dR1 ok", "dR2 ok", "dR ok", "RAS ok"]].agg(lambda s: f"{s.sum()}/{len(s)}")
display(summary)
display(Markdown("RAS column, what it matches, per environment: " + "; ".join(
    f"{env}: " + ", ".join(f"{k} ({v})" for k, v in g["RAS matches"].value_counts().items()) for env, g in a.groupby("env"))))
bad = a[~(a["dR1 ok"] & a["dR2 ok"] & a["dR ok"])]
display(Markdown(f"Rows whose ΔR^1, ΔR^2 or ΔR(c) disagree with the paper's own R columns: {len(bad)} of {len(a)}."))
display(bad[["env", "preference", "policy", "dR1 printed", "dR1 formula", "dR2 printed", "dR2 formula", "dR printed", "dR formula"]].round(3))'''),
)

claims_nb = nb(
    ("md", "# The paper's claims, checked\n\nEach qualitative claim of the paper's Results and Discussion is stated as a pattern that does not depend on how clusters are numbered, "
           "and checked against our nine cells. A deviation counts only when it exceeds the evaluation noise "
           "(|R_k − R_c| larger than two standard errors over the report episodes). A verdict is *inconclusive* when a cell is missing "
           "or when our π_k is too far (>20% in w·R) from the expert to stand in for it."),
    ("code", '''profile = None''', PARAMS_TAGS),
    ("code", '''import pandas as pd
from IPython.display import Markdown, display

from trex_core import book, report
from trex_core.experts import PAPER_PREFERENCES
from trex_core.pipeline import run_cell

results, n_ep = {}, None
for env in book.PAPER_ENVS:
    for w in PAPER_PREFERENCES:
        cfg = book.cell_config(env, w, profile)
        results[(env, ";".join(f"{x:g}" for x in w))] = run_cell(cfg, progress=False).table
        n_ep = cfg.report_episodes
verdicts = report.claims(results, n_ep)
display(pd.DataFrame([{"claim": c.text, "verdict": c.verdict, "why": c.why} for c in verdicts]).style.set_properties(**{"text-align": "left"}))
display(Markdown(f"Profile `{book.profile_name(profile)}`, {n_ep} report episodes per policy."))'''),
)

for name, book in [("pla", pla), ("experts", experts_nb), ("tables", tables_nb), ("clusters", clusters_nb), ("paper_audit", audit_nb), ("claims", claims_nb)]:
    nbf.write(book, OUT / f"{name}.ipynb")
    print("wrote", OUT / f"{name}.ipynb")
