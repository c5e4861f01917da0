"""Experts: the shipped ones (:mod:`.registry`), the recipe that builds one (:mod:`.recipe`), the D4MORL dataset
layout (:mod:`.d4morl`), DAgger rounds after MODT(P)'s behaviour cloning (:mod:`.dagger`), their evaluation and
hypervolume (:mod:`.evaluation`) and how good they are against the paper's (:mod:`.quality`)."""

from .d4morl import load as load_d4morl
from .evaluation import evaluate_behaviour, evaluate_expert, hypervolume, reference_point
from .recipe import RECIPES, ExpertConfig, default_config, train_expert
from .registry import behaviour_policy, card, default_path, load, recorded_body, ship

__all__ = [
    "RECIPES",
    "ExpertConfig",
    "behaviour_policy",
    "card",
    "default_config",
    "default_path",
    "evaluate_behaviour",
    "evaluate_expert",
    "hypervolume",
    "load",
    "load_d4morl",
    "recorded_body",
    "reference_point",
    "ship",
    "train_expert",
]
