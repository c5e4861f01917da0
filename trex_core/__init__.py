"""trex_core: TREX's preference-level analysis of multi-objective RL policies, one module per job.

envs -> experts (behaviour, modt) -> sampling -> segments -> encoding -> clustering -> proxies (policies) ->
attribution (statistics), orchestrated by ``pipeline.run_cell`` and wrapped by the ``trex`` command line (cli);
the README's layout table lists every module.
"""

__version__ = "0.1.0"
