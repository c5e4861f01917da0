"""trex_core: TREX's preference-level analysis of multi-objective RL policies, one module per stage.

envs -> experts (behaviour, modt) -> sampling -> segments -> encoding -> clustering -> policies -> attribution,
orchestrated by pipeline.run_cell and wrapped by the ``trex`` command line (cli).
"""

__version__ = "0.1.0"
