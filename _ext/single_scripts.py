"""A Sphinx extension for the book: every page loads each script once.

sphinx-thebe's inline configuration (``const THEBE_JS_URL = ...``) is registered twice by the Jupyter Book stack, so
every page declared the constant twice and the browser's console showed a SyntaxError on every page. The second of
two identical scripts (the same file, or the same inline body and attributes) is dropped from the page."""

from __future__ import annotations


def _once(app, pagename, templatename, context, doctree) -> None:
    seen, kept = set(), []
    for js in context.get("script_files", []):
        # the file and the attributes (an inline script's body among them), not the priority it was added with; an
        # inline script's filename is None or "", by who added it
        name = getattr(js, "filename", str(js)) or ""
        key = (name, tuple(sorted((k, str(v)) for k, v in getattr(js, "attributes", {}).items())))
        if key not in seen:
            seen.add(key)
            kept.append(js)
    context["script_files"] = kept


def setup(app):
    app.connect("html-page-context", _once, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
