"""Step 3 of PLA (continued): cluster the embeddings into the behaviour clusters C_k.

K-means (scikit-learn) for every k in [k_min, k_max]; the number of clusters
n_k is the k with the highest mean silhouette score. Kept for the book: the
silhouette curve, the labels, the centroids, for every cluster the member
closest to its centroid (its representative sub-trajectory) and 2-D PCA
coordinates of all embeddings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import checks


@dataclass
class ClusterConfig:
    """Settings of the K-means clustering and the silhouette search."""

    k_min: int = 3
    """Smallest number of clusters tried (3, the authors' code: every cell of the paper has 3, 4 or 6 clusters)."""
    k_max: int = 10
    """Largest number of clusters tried."""
    n_init: int = 10
    """K-means restarts per k."""
    random_state: int = 0
    """Seed of K-means and of the silhouette sample."""
    silhouette_sample: int = 5000
    """At most this many points score the silhouette (it is quadratic in S)."""

    def check(self, prefix: str = "cluster.") -> None:
        """Every setting in its range (:mod:`trex_core.checks`); k_min <= k_max is :func:`check_config`'s."""
        checks.fields(
            self,
            prefix,
            k_min=checks.at_least(2),
            k_max=checks.at_least(2),
            n_init=checks.at_least(1),
            random_state=checks.SEED,
            silhouette_sample=checks.at_least(2),
        )


@dataclass
class Clusters:
    """The behaviour clusters of D_k."""

    labels: np.ndarray  # (S,)
    centroids: np.ndarray  # (k, d)
    ks: np.ndarray  # k values tried
    silhouette: np.ndarray  # mean silhouette per k tried
    representative: np.ndarray  # (k,) index of the segment closest to each centroid
    pca: np.ndarray  # (S, 2)
    pca_centroids: np.ndarray  # (k, 2)

    @property
    def k(self) -> int:
        return len(self.centroids)

    @property
    def sizes(self) -> np.ndarray:
        return np.bincount(self.labels, minlength=self.k)


def check_config(cfg: ClusterConfig, n_points: int) -> None:
    if cfg.k_min < 2 or cfg.k_max < cfg.k_min:
        raise ValueError(f"k range [{cfg.k_min}, {cfg.k_max}] is empty or starts below 2; expected 2 <= k_min <= k_max")
    if cfg.k_max >= n_points:
        raise ValueError(
            f"k_max={cfg.k_max} but there are only {n_points} sub-trajectories; "
            f"the silhouette needs k_max < number of sub-trajectories"
        )


def cluster(vectors: np.ndarray, cfg: ClusterConfig) -> Clusters:
    """K-means with k chosen by the mean silhouette score."""
    from sklearn.cluster import KMeans  # here, not at the top: a cell read from its caches never imports scikit-learn
    from sklearn.decomposition import PCA
    from sklearn.metrics import silhouette_score

    X = np.asarray(vectors, dtype=np.float64)
    check_config(cfg, len(X))
    ks = np.arange(cfg.k_min, cfg.k_max + 1)
    scores, fits = [], []
    for k in ks:
        km = KMeans(n_clusters=int(k), n_init=cfg.n_init, random_state=cfg.random_state).fit(X)
        n = min(cfg.silhouette_sample, len(X))
        scores.append(silhouette_score(X, km.labels_, sample_size=n, random_state=cfg.random_state))
        fits.append(km)
    best = fits[int(np.argmax(scores))]
    d = np.linalg.norm(X[:, None, :] - best.cluster_centers_[None], axis=-1)  # (S, k)
    rep = np.array(
        [np.flatnonzero(best.labels_ == c)[np.argmin(d[best.labels_ == c, c])] for c in range(best.n_clusters)]
    )
    pca = PCA(n_components=2, random_state=cfg.random_state).fit(X)
    return Clusters(
        best.labels_.astype(np.int64),
        best.cluster_centers_.astype(np.float32),
        ks,
        np.asarray(scores),
        rep,
        pca.transform(X).astype(np.float32),
        pca.transform(best.cluster_centers_).astype(np.float32),
    )


def nearest(vectors: np.ndarray, clusters: Clusters, c: int, n: int = 3) -> np.ndarray:
    """Indices of the ``n`` members of cluster ``c`` nearest its centroid, nearest first (the first is the
    representative)."""
    if not 0 <= c < clusters.k:
        raise ValueError(f"cluster {c} does not exist; the clustering has k={clusters.k}")
    members = np.flatnonzero(clusters.labels == c)
    d = np.linalg.norm(np.asarray(vectors, np.float64)[members] - clusters.centroids[c], axis=1)
    return members[np.argsort(d, kind="stable")[:n]]
