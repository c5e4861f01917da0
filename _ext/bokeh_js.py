"""A Sphinx extension for the book: serve BokehJS (the installed bokeh's own ``bokeh.min.js``, so the version always
matches the Python side that wrote the cluster browsers) from the built book's ``_static``, loaded by every page."""

from __future__ import annotations

import shutil
from pathlib import Path


def _name() -> str:
    import bokeh

    return f"bokeh-{bokeh.__version__}.min.js"


def _copy(app, exception) -> None:
    if exception is None and app.builder.format == "html":
        from bokeh.util.paths import bokehjs_path

        dest = Path(app.outdir) / "_static"
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy(Path(bokehjs_path()) / "js" / "bokeh.min.js", dest / _name())


def setup(app):
    app.add_js_file(_name())
    app.connect("build-finished", _copy)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
