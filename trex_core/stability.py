"""Stability across sampling seeds: does another D_k give the same clusters and the same verdicts?

A cell's clusters come from one D_k, m episodes sampled with one seed; floating-point differences between
CPUs are enough to change an episode (the attribution issue measured it). This module re-samples D_k with
other cell seeds (sampling, splitting, encoding and clustering only: cheap) and compares each clustering with
seed 0's:

* :func:`resample`: for each seed, the chosen k, the cluster sizes, the silhouette, and the adjusted Rand
  index (scikit-learn) between the seed-0 K-means' assignment of the new D_k (each embedding to its nearest
  seed-0 centroid; the encoder is the same expert, so the embeddings share one space) and the new D_k's own
  clustering. ARI 1: the same partition; 0: no better than chance.
* :func:`match`: clusters of two seeds matched one to one on centroid distance (the Hungarian algorithm,
  scipy), so that a whole attribution can be compared cluster by cluster (:func:`compare`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from sklearn.metrics import adjusted_rand_score

from .clustering import Clusters
from .pipeline import CellConfig, run_cell


def assign(vectors: np.ndarray, clusters: Clusters) -> np.ndarray:
    """Each vector's nearest centroid of ``clusters``."""
    d = np.linalg.norm(np.asarray(vectors, float)[:, None] - clusters.centroids[None].astype(float), axis=-1)
    return d.argmin(1)


def resample(cfg: CellConfig, seeds=(1, 2, 3, 4), progress: bool = False, reference=None) -> pd.DataFrame:
    """One row per cell seed (0 and ``seeds``): sub-trajectories, k, cluster sizes, silhouette, ARI against seed 0.

    ``reference``: seed 0's clustering as the book shows it (its record's :class:`Clusters` and number of
    sub-trajectories, ``(clusters, n)``); default, seed 0 computed again from ``cfg``. A D_k sampled again is another
    D_k (the dynamics grow floating-point differences), so the book passes its record: seed 0's row is then the cell
    page's, and the other seeds are compared with the clusters the book explains."""
    if 0 in seeds:
        raise ValueError(f"seeds {list(seeds)} must not contain 0, the reference seed")
    if reference is None:
        res = run_cell(replace(cfg, seed=0), progress=progress, until="clustering")
        reference = (res.clusters, len(res.segments))
    base, n0 = reference
    rows = [_row(0, n0, base, 1.0)]
    for s in seeds:
        res = run_cell(replace(cfg, seed=s), progress=progress, until="clustering")
        ari = adjusted_rand_score(assign(res.embeddings.vectors, base), res.clusters.labels)
        rows.append(_row(s, len(res.segments), res.clusters, float(ari)))
    return pd.DataFrame(rows)


def _row(seed: int, n: int, cl: Clusters, ari: float) -> dict:
    return {
        "seed": seed,
        "sub-trajectories": n,
        "k": cl.k,
        "sizes": " / ".join(str(int(x)) for x in sorted(cl.sizes, reverse=True)),
        "largest share": float(cl.sizes.max() / cl.sizes.sum()),
        "silhouette": float(cl.silhouette.max()),
        "ARI vs seed 0": ari,
    }


def summary(resampled: pd.DataFrame) -> pd.DataFrame:
    """Per cell (``env``, ``preference`` columns added to :func:`resample`'s rows): the k of every seed, how often
    another seed chose seed 0's k, the range of the largest cluster's share, and the ARI against seed 0 (smallest,
    median) over the other seeds."""
    return (
        resampled.groupby(["env", "preference"], sort=False)
        .agg(
            k=("k", lambda k: ", ".join(map(str, k))),
            k_same_as_seed0=("k", lambda k: f"{(k == k.iloc[0]).sum() - 1} of {len(k) - 1}"),
            largest_share=("largest share", lambda x: f"{x.min():.0%}-{x.max():.0%}"),
            ARI_min=("ARI vs seed 0", lambda a: a.iloc[1:].min()),
            ARI_median=("ARI vs seed 0", lambda a: a.iloc[1:].median()),
        )
        .reset_index()
    )


def agreement(policy_cell, expert_cell) -> float:
    """How alike two cells' clusterings are when they explain different policies at one preference (a policy
    that is not a MODT(P), encoded with the model-free features, and the MODT(P) expert): the expert cell's
    sub-trajectories in the policy cell's feature space (z-scored with its statistics), each assigned to the
    policy cell's nearest centroid, against the expert cell's own clusters (adjusted Rand index; 1: the same
    partition of the expert's D_k, 0: chance)."""
    from .encoding import FeatureEncoder

    vectors = FeatureEncoder(reference=policy_cell.segments).encode(expert_cell.segments)
    return float(adjusted_rand_score(expert_cell.clusters.labels, assign(vectors, policy_cell.clusters)))


def match(reference: Clusters, other: Clusters) -> dict[int, int]:
    """{cluster of ``other``: the cluster of ``reference`` it is matched to}, one to one on centroid distance;
    with different k, the surplus clusters stay unmatched."""
    cost = np.linalg.norm(other.centroids[:, None].astype(float) - reference.centroids[None].astype(float), axis=-1)
    rows, cols = linear_sum_assignment(cost)
    return {int(r): int(c) for r, c in zip(rows, cols)}


def compare(reference, other) -> pd.DataFrame:
    """Two results of one cell (other sampling seeds), cluster by matched cluster: size, ΔR(c), RAS(c) and
    whether each is beyond control, with the reference cluster each one is matched to."""
    pairs = match(reference.clusters, other.clusters)
    ref = reference.table.set_index("policy")
    oth = other.table.set_index("policy")
    rows = []
    for c_other, c_ref in sorted(pairs.items(), key=lambda kv: kv[1]):
        if f"c{c_ref}" not in ref.index or f"c{c_other}" not in oth.index:
            continue
        a, b = ref.loc[f"c{c_ref}"], oth.loc[f"c{c_other}"]
        row = {
            "seed-0 cluster": f"c{c_ref}",
            "matched": f"c{c_other}",
            "size (seed 0)": int(a["size"]),
            "size": int(b["size"]),
        }
        for col in ("dR", "RAS", "beyond control"):
            if col in ref:
                row[f"{col} (seed 0)"], row[col] = a[col], b[col]
        rows.append(row)
    return pd.DataFrame(rows)


def _removals(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of a cell's table for the clusters whose removal was trained (π_c with a ΔR(c))."""
    return table[table.policy.str.match(r"c\d+$") & table.dR.notna()]


def verdict(reference, other) -> dict:
    """One repeated attribution against seed 0's: whether the top cluster persists, ranked by ΔR(c) and by RAS (the
    paper's "most influential", :func:`top_persists`), how many of the other seed's trained removals are beyond
    control, and for the matched clusters how many per-objective verdicts (up, down, no effect, undetermined) are
    the same as seed 0's."""
    comp = _removals(other.table)
    same, pairs = objective_verdicts_persist(reference, other)
    return {
        "top cluster persists": top_persists(reference, other),
        "top by RAS persists": top_persists(reference, other, by="RAS"),
        "clusters beyond control": int(comp["beyond control"].fillna(False).sum()),
        "of": len(comp),
        "verdicts persist": same,
        "verdicts compared": pairs,
    }


def objective_verdicts_persist(reference, other) -> tuple[int, int]:
    """(same, compared): over the clusters matched between the two seeds (:func:`match`) and every objective, how
    many per-objective verdicts of the other seed equal seed 0's (tables without verdicts: (0, 0))."""
    pairs = match(reference.clusters, other.clusters)
    ref, oth = (_removals(t).set_index("policy") for t in (reference.table, other.table))
    cols = [c for c in ref.columns if c.endswith(" verdict") and c.startswith("dR")]
    same = compared = 0
    for c_other, c_ref in pairs.items():
        a, b = f"c{c_ref}", f"c{c_other}"
        if a in ref.index and b in oth.index:
            for col in cols:
                if col in oth.columns:
                    compared += 1
                    same += int(ref.loc[a, col] == oth.loc[b, col])
    return same, compared


def top_persists(reference, other, by: str = "dR") -> bool:
    """Whether seed 0's cluster of largest ``by`` (ΔR(c) or RAS) is matched to the other seed's cluster of largest
    ``by``."""
    pairs = match(reference.clusters, other.clusters)

    def top(table):
        comp = _removals(table)
        return int(comp.loc[comp[by].idxmax()].policy[1:]) if len(comp) else None

    t_ref, t_other = top(reference.table), top(other.table)
    return t_ref is not None and t_other is not None and pairs.get(t_other) == t_ref
