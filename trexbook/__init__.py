"""The book's machinery, beside the method (not in the wheel; it imports :mod:`trex_core`, never the reverse).

=================  ==========================================================================================
module             job
=================  ==========================================================================================
``profiles``       the full, quick and smoke settings of every cell; what a notebook calls to read its cell
``batch``          papermill runs every notebook into ``book/``, resumable by each notebook's key
``present``        how a table is shown (bold where beyond control, compact wide tables), shared sentences
``claims``         the paper's claims, judged on the cells' tables
``audit``          the paper's published tables, recomputed from their own columns
``generated``      the README's blocks and the page *How this book was made*, from the executed notebooks
``provenance``     the machine and package versions each executed notebook records
``checkbook``      the built book in headless Chromium: pages, images, nothing from outside, typeset math
=================  ==========================================================================================

``python -m trexbook --profile full`` runs the batch; the notebooks import this package from the checkout (the
batch puts it on their ``PYTHONPATH``).
"""
