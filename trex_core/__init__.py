"""trex_core: TREX's preference-level analysis of multi-objective RL policies, one module per job.

envs -> experts (behaviour, modt) -> sampling -> segments -> encoding -> clustering -> proxies (training,
backends, evaluation) -> attribution (statistics), orchestrated by ``pipeline.run_cell`` and wrapped by the
``trex`` command line (cli); the README's layout table lists every module. The book's machinery is ``trexbook``,
in the checkout beside ``book/``: it imports this package, never the reverse.
"""

__version__ = "0.1.0"
