"""The cluster browser of a cell page: D_k's sub-trajectories in the first two principal components of their
embeddings (the static figure's plane), interactive, drawn by Bokeh.

Hovering a point shows what that sub-trajectory does (:func:`trex_core.motion.member_descriptors`); clicking one
shows its frames beside the plot. Frames are rendered for ``per_cluster`` members of every cluster, spread from the
one nearest the centroid to the farthest (evenly by rank of distance), so that a reader sees a cluster's typical
and its atypical members; the others are drawn faint and carry descriptors only (rendering every member would put
megabytes of images into each page). The frames travel inside the page as JPEG data URIs; BokehJS is served from
the book's ``_static`` by the ``_ext/bokeh_js.py`` Sphinx extension, so the built book works offline.
"""

from __future__ import annotations

import base64
import io

import numpy as np

#: matplotlib's colour cycle (tab10), the static figures' cluster colours
COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]

#: the CSS class of the browser's outer element (the page check finds browsers by it)
CLASS = "trex-browser"


def spread(vectors: np.ndarray, clusters, per_cluster: int) -> np.ndarray:
    """Indices of up to ``per_cluster`` members of every cluster, evenly spaced in rank of distance to the centroid
    (the nearest, the farthest and those between), cluster by cluster."""
    from trex_core import clustering

    out = []
    for c in range(clusters.k):
        ranked = clustering.nearest(vectors, clusters, c, n=int((clusters.labels == c).sum()))
        pick = np.unique(np.linspace(0, len(ranked) - 1, min(per_cluster, len(ranked))).round().astype(int))
        out.append(ranked[pick])
    return np.concatenate(out)


def jpeg_uri(image: np.ndarray, quality: int = 80) -> str:
    """An RGB image as a ``data:image/jpeg;base64,...`` address."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="JPEG", quality=quality)
    return "data:image/jpeg;base64," + base64.b64encode(buf.getvalue()).decode()


def offsets(length: int, frames: int = 3) -> np.ndarray:
    """The steps, from a sub-trajectory's start, of its ``frames`` frames: first to last, evenly spaced."""
    return np.unique(np.linspace(0, length - 1, frames).round().astype(int))


def strip_uri(shot: np.ndarray, start: int, pick: np.ndarray) -> str:
    """A sub-trajectory's frames (:func:`offsets` ``pick`` from ``start``), labelled, as one JPEG strip."""
    from trex_core import render

    return jpeg_uri(render.strip(render.label(shot, start + pick)))


def describe(row) -> str:
    """One sub-trajectory's descriptors as short HTML lines."""
    return "<br>".join(
        f"{k}: {v:.0%}" if k in ("random actions", "ends its episode") else f"{k}: {v:.2f}"
        for k, v in row.items()
        if k not in ("episode", "first step")
    )


PER_CLUSTER = 12
"""members shown per cluster (nearest to farthest)"""


def browser(cell, per_cluster: int = PER_CLUSTER, frames: int = 3, size=(120, 160), body: str | None = None) -> str:
    """The browser of one cell as HTML (:func:`html`), with frames for :func:`spread`'s members: ``cell`` a
    :class:`trex_core.pipeline.CellResult` (its embeddings choose them) or a :class:`trexbook.page.CellPage` (its
    record keeps them). ``body``: the short environment name for the descriptors' pose columns."""
    from trex_core import motion

    seg, length = cell.segments, cell.segments.obs.shape[1]
    described = motion.member_descriptors(cell.episodes, seg, body)
    shown = cell.shown if hasattr(cell, "shown") else spread(cell.embeddings.vectors, cell.clusters, per_cluster)
    from trex_core import render

    pick, shown = offsets(length, frames), [int(i) for i in shown]
    shots = render.replay_many(cell.episodes, [(seg.episode[i], seg.start[i], pick) for i in shown], size)
    images = {i: strip_uri(shot, int(seg.start[i]), pick) for i, shot in zip(shown, shots, strict=True)}
    return html(cell.clusters.pca, cell.clusters.labels, described, length, images)


def html(pca: np.ndarray, labels: np.ndarray, described, length: int, images: dict[int, str]) -> str:
    """The browser as HTML: Bokeh's script and element and the panel beside it, wrapped in a ``<div
    class="trex-browser">``. ``pca`` (S, 2) and ``labels`` (S,) place and colour the sub-trajectories,
    ``described`` (:func:`trex_core.motion.member_descriptors`, S rows) says what each does, ``images`` maps the
    index of a sub-trajectory drawn bold to the address of its frames."""
    from bokeh.embed import components
    from bokeh.models import ColumnDataSource, CustomJS, HoverTool, TapTool
    from bokeh.plotting import figure

    labels = np.asarray(labels).astype(int)
    start = described["first step"].to_numpy(int)
    base = {
        "x": pca[:, 0],
        "y": pca[:, 1],
        "cluster": [f"c{c}" for c in labels],
        "colour": [COLOURS[c % len(COLOURS)] for c in labels],
        "episode": described["episode"].to_numpy(int),
        "steps": [f"{s}-{s + length - 1}" for s in start],
        "text": [describe(r) for _, r in described.iterrows()],
    }
    shown = np.array(sorted(images), dtype=int)
    rest = np.setdiff1d(np.arange(len(labels)), shown)
    faint = ColumnDataSource({k: np.asarray(v)[rest] for k, v in base.items()})
    members = ColumnDataSource({k: np.asarray(v)[shown] for k, v in base.items()})
    members.data["img"] = [images[i] for i in shown]

    fig = figure(
        width=430,
        height=400,
        title="Click a bold point to see its frames",
        x_axis_label="PC 1",
        y_axis_label="PC 2",
        tools="pan,wheel_zoom,box_zoom,reset",
    )
    fig.scatter("x", "y", source=faint, size=4, color="colour", alpha=0.25)
    bold = fig.scatter("x", "y", source=members, size=10, color="colour", line_color="black", legend_field="cluster")
    fig.legend.location = "top_left"
    tooltip = "<b>@cluster</b>, episode @episode, steps @steps<br>@text{safe}"
    fig.add_tools(HoverTool(tooltips=tooltip), TapTool(renderers=[bold]))
    fig.toolbar.active_tap = fig.select_one(TapTool)
    panel = f"trex-panel-{members.id}"
    show = CustomJS(
        args={"source": members, "panel": panel},
        code="""
        const i = source.selected.indices[0];
        if (i === undefined) { return; }
        const d = source.data;
        document.getElementById(panel).innerHTML = `<b>${d.cluster[i]}</b>, episode ${d.episode[i]}, steps ` +
          `${d.steps[i]}<br><img class="trex-frames" src="${d.img[i]}" alt="frames of ${d.cluster[i]}"><br>` +
          `<span>${d.text[i]}</span>`;
        """,
    )
    members.selected.js_on_change("indices", show)
    script, div = components(fig)
    hint = "<i>Click a bold point: its frames (first, middle and last step) and what it does appear here.</i>"
    return f'<div class="{CLASS}">{div}<div class="trex-panel" id="{panel}">{hint}</div></div>\n{script}'
