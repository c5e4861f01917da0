import numpy as np
import pytest
from sklearn.datasets import make_blobs

from trex_core.clustering import ClusterConfig, cluster


def test_silhouette_finds_the_blobs_and_representatives():
    X, y = make_blobs(n_samples=300, centers=4, n_features=8, cluster_std=0.5, random_state=0)
    cl = cluster(X, ClusterConfig(k_min=2, k_max=7, n_init=3))
    assert cl.k == 4 and list(cl.ks) == [2, 3, 4, 5, 6, 7]
    assert np.argmax(cl.silhouette) == 2
    for c in range(cl.k):
        members = np.flatnonzero(cl.labels == c)
        d = np.linalg.norm(X[members] - cl.centroids[c], axis=1)
        assert cl.representative[c] == members[np.argmin(d)]
    assert cl.pca.shape == (300, 2) and cl.sizes.sum() == 300


def test_seeded():
    X, _ = make_blobs(n_samples=100, centers=3, random_state=1)
    a, b = cluster(X, ClusterConfig(k_max=4, n_init=2)), cluster(X, ClusterConfig(k_max=4, n_init=2))
    assert (a.labels == b.labels).all()


@pytest.mark.parametrize(
    "kmin,kmax,n,msg", [(4, 3, 50, "empty"), (1, 3, 50, "starts below 2"), (2, 10, 8, "only 8 sub-trajectories")]
)
def test_bad_k_range(kmin, kmax, n, msg):
    with pytest.raises(ValueError, match=msg):
        cluster(np.random.default_rng(0).normal(size=(n, 3)), ClusterConfig(k_min=kmin, k_max=kmax))


def test_nearest_members_are_sorted_by_distance_to_the_centroid():
    from trex_core.clustering import Clusters, nearest

    X = np.array([[0.0], [3.0], [1.0], [10.0], [2.0], [11.0]])
    labels = np.array([0, 0, 0, 1, 0, 1])
    cl = Clusters(
        labels,
        np.array([[0.9], [10.0]], np.float32),
        np.array([2]),
        np.array([0.5]),
        np.array([2, 3]),
        np.zeros((6, 2), np.float32),
        np.zeros((2, 2), np.float32),
    )
    np.testing.assert_array_equal(nearest(X, cl, 0, n=3), [2, 0, 4])
    np.testing.assert_array_equal(nearest(X, cl, 1, n=3), [3, 5])
    with pytest.raises(ValueError, match="cluster 2 does not exist"):
        nearest(X, cl, 2)
