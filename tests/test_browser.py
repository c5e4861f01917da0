"""The cluster browser of the cell pages (trexbook.browser): which members get frames, what the page holds, and in
headless Chromium that a click on a point shows its frames (and that the page check sees when it does not)."""

import shutil
from types import SimpleNamespace

import numpy as np
import pytest

from trex_core import clustering, motion
from trex_core import segments as seg_mod
from trexbook import browser, checkbook


@pytest.fixture(scope="module")
def cell(random_episodes):
    """A hand-made cell: D_k of random HalfCheetah actions, its sub-trajectories clustered on (pitch, reward)."""
    seg = seg_mod.split(random_episodes, seg_mod.SegmentConfig(l=10, alpha=5))
    vectors = np.stack([seg.obs[:, :, 1].mean(1), seg.rewards[:, :, 0].mean(1)], axis=1)
    clusters = clustering.cluster(vectors, clustering.ClusterConfig(k_min=2, k_max=2))
    return SimpleNamespace(
        episodes=random_episodes, segments=seg, embeddings=SimpleNamespace(vectors=vectors), clusters=clusters
    )


def test_spread_takes_each_clusters_nearest_and_farthest_member(cell):
    cl, v = cell.clusters, cell.embeddings.vectors
    picked = browser.spread(v, cl, per_cluster=4)
    for c in range(cl.k):
        ranked = clustering.nearest(v, cl, c, n=int((cl.labels == c).sum()))
        mine = picked[cl.labels[picked] == c]
        assert len(mine) == min(4, len(ranked)) and mine[0] == ranked[0] and mine[-1] == ranked[-1]
    assert len(browser.spread(v, cl, per_cluster=10_000)) == len(cl.labels)  # never more than a cluster holds


@pytest.mark.slow
def test_the_browser_page_holds_one_strip_per_bold_member(cell):
    out = browser.browser(cell, per_cluster=3, body="halfcheetah")
    assert out.startswith(f'<div class="{browser.CLASS}">') and "<script" in out
    assert out.count("data:image/jpeg;base64,") == 3 * cell.clusters.k


def _page(tmp_path, html: str) -> str:
    from bokeh.util.paths import bokehjs_path

    (tmp_path / "book").mkdir(exist_ok=True)
    shutil.copy(bokehjs_path() / "js" / "bokeh.min.js", tmp_path / "book" / "bokeh.min.js")
    (tmp_path / "book" / "p.html").write_text(
        f'<html><title>t</title><script src="bokeh.min.js"></script><body><article>{html}</article></body></html>'
    )
    return checkbook.check_pages(tmp_path, ["book/p.html"])["book/p.html"]


@pytest.mark.slow
def test_a_click_on_a_point_shows_its_frames(tmp_path, cell):
    r = _page(tmp_path, browser.browser(cell, per_cluster=2, body="halfcheetah"))
    assert r["browsers"] == 1 and r["browsers_showing_frames"] == 1, r


def test_the_page_check_sees_a_browser_whose_click_shows_nothing(tmp_path, cell):
    described = motion.member_descriptors(cell.episodes, cell.segments, "halfcheetah")
    broken = {0: "data:image/jpeg;base64,AAAA", 1: "data:image/jpeg;base64,AAAA"}  # not an image
    r = _page(tmp_path, browser.html(cell.clusters.pca, cell.clusters.labels, described, 10, broken))
    assert r["browsers"] == 1 and r["browsers_showing_frames"] == 0, r
