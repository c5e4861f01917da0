"""The online behaviour policy of the expert recipe: CAPQL, an ARS population, or PPO (one module each).

* :mod:`.capql`: morl-baselines' CAPQL, a preference-conditioned SAC;
* :mod:`.ars`: a population of linear sb3-contrib ARS policies on a preference grid;
* :mod:`.ppo`: stable-baselines3's PPO on the preference-augmented observation;
* :mod:`.common`: the probe of each chunk, the best-chunk export and the resume check they share;
* :mod:`.learners`: the learners by name, :class:`BehaviourConfig`, :func:`train`, :func:`load_policy`.

Using a behaviour policy needs only torch; training needs the ``experts`` extra (``pip install .[experts]``:
morl-baselines, sb3-contrib, stable-baselines3).
"""

from .ars import ARSConfig, PopulationPolicy
from .capql import CAPQLConfig, CAPQLPolicy
from .learners import LEARNERS, BehaviourConfig, collector, learner_label, load_policy, train
from .ppo import GaussianPolicy, PPOConfig, PreferenceConditioned

__all__ = [
    "LEARNERS",
    "ARSConfig",
    "BehaviourConfig",
    "CAPQLConfig",
    "CAPQLPolicy",
    "GaussianPolicy",
    "PPOConfig",
    "PopulationPolicy",
    "PreferenceConditioned",
    "collector",
    "learner_label",
    "load_policy",
    "train",
]
