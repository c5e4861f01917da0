"""What trex knows about each environment, declared once: one :class:`Declared` per environment.

An environment's body and objectives, the paper's values where it is one of the paper's (marked ``paper=True``),
its proxy's settings, its expert's recipe, the observation columns its descriptors read and its display name all
live in its declaration; the modules that use them read views of :data:`DECLARED` (:data:`trex_core.envs.PAPER_ENVS`,
:data:`trex_core.proxies.PROXY`, :data:`trex_core.experts.recipe.RECIPES`, :data:`trex_core.motion.COLUMNS`, ...).
Adding an environment is one declaration here and its expert (``trex_core/experts/<name>.pt``, trained with
``trex expert train --env <name> --ship``). Any other MO-Gymnasium id works without one, with the defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Declared:
    """One environment as trex knows it."""

    name: str
    """The short name (the run folders', the records', the command line's)."""
    env_id: str
    """Its gymnasium id."""
    display: str
    """Its name for a reader (the paper's, for the paper's bodies)."""
    objectives: tuple[str, ...]
    """Each objective's name, in the reward's order."""
    rewards: tuple[str, ...]
    """Each objective's reward per step, as a formula (what its numbers measure)."""
    termination: str
    """Why an episode ends before its step limit."""
    paper: bool = False
    """One of the paper's three bodies (PEDA's): its tables, preferences and expert returns are the paper's."""
    body: str | None = None
    """The class in :mod:`trex_core.envs` that builds the paper's body (None: the id's own environment)."""
    gear: float | None = None
    """PEDA's actuator gear of every motor, where it differs from gymnasium's model file."""
    hypervolume: float | None = None
    """PEDA's published hypervolume of its expert, where it is one of the paper's."""
    proxy: dict = field(default_factory=dict)
    """What its cells' proxies change of :class:`trex_core.training.TrainConfig`'s defaults."""
    recipe: dict | None = None
    """Its shipped expert's recipe: what differs from :class:`trex_core.experts.recipe.ExpertConfig`'s defaults
    (None: no shipped expert; the default recipe)."""
    columns: dict = field(default_factory=dict)
    """Observation columns with a physical meaning, by name (the root's x is left out of gymnasium's and PEDA's
    observations, so column 0 is the torso's height and column 1 its pitch, in radians)."""
    gait: tuple[int, int] | None = None
    """The observation columns of the torso's height and its forward velocity, where its expert's evaluation
    reports its gait."""


#: the proxies of the cells where the default's π_k fell more than 5% short of the expert select their checkpoint
#: more carefully: a candidate every 100 steps scored on 5 episodes
CAREFUL_SELECTION = {"eval_every": 100, "select_episodes": 5}
#: the torso's height and pitch in gymnasium's and PEDA's observations
TORSO = {"torso height": 0, "pitch (°)": 1}

DECLARED: dict[str, Declared] = {
    d.name: d
    for d in (
        Declared(
            name="halfcheetah",
            env_id="trex/MO-HalfCheetah-v0",
            display="MO-HalfCheetah",
            objectives=("speed", "energy"),
            rewards=("min(4, dx/dt) + 1", "4 - Σa² + 1"),
            termination="the torso pitched 50° or more (PEDA's rule: the cheetah flipped)",
            paper=True,
            body="MOHalfCheetah",
            gear=None,
            hypervolume=5.73e6,
            proxy=CAREFUL_SELECTION,
            # the behaviour policy trained with twice the cells' random actions (ε = 0.1), so that its gait survives
            # the cells' 0.05; ω played by the behaviour the paper's expert shows at it (the rule
            # :func:`trex_core.experts.targets.paper_map`), not by the behaviour policy's own ω
            recipe={
                "behaviour": {"learner": "ppo", "ppo": {"curriculum": 0.5, "epsilon": 0.1}},
                "behaviour_map": "paper",
            },
            columns=TORSO,
            gait=(0, 8),
        ),
        Declared(
            name="ant",
            env_id="trex/MO-Ant-v0",
            display="MO-Ant",
            objectives=("x-velocity", "y-velocity"),
            rewards=("dx/dt + 1 - Σa²/2 (torso centre of mass)", "dy/dt + 1 - Σa²/2"),
            termination="the simulation's state left the finite numbers",
            paper=True,
            body="MOAnt",
            gear=100.0,
            hypervolume=6.21e6,
            recipe={"behaviour": {"learner": "ppo"}},
        ),
        Declared(
            name="swimmer",
            env_id="trex/MO-Swimmer-v0",
            display="MO-Swimmer",
            objectives=("speed", "energy"),
            rewards=("dx/dt", "0.3 - 0.15 Σa²"),
            termination="never: it always runs to the step limit",
            paper=True,
            body="MOSwimmer",
            gear=300.0,
            hypervolume=3.15e4,
            proxy=CAREFUL_SELECTION,
            # ARS trained three times longer, eight directions an update (the best four used) and a wider
            # perturbation: with one direction it was slow to leave standing still; ω played by the paper's behaviour
            recipe={
                "behaviour": {
                    "learner": "ars",
                    "ars": {"steps": 6_600_000, "n_delta": 8, "n_top": 4, "delta_std": 0.03},
                    "capql": {"gamma": 0.9999},
                    "ppo": {"gamma": 0.9999},
                },
                "behaviour_map": "paper",
                # a candidate every 250 steps scored on 5 episodes per probe preference: with one episode every
                # 500 steps the selection could not tell the two swimming modes apart at ω = (0.25, 0.75)
                "modt": {"steps": 4000, "eval_every": 250, "select_episodes": 5},
            },
        ),
        Declared(
            name="mo-hopper-v5",
            env_id="mo-hopper-v5",
            display="MO-Hopper",
            objectives=("forward speed", "jump height", "energy"),
            rewards=("dx/dt + 1", "10 (z - z₀) + 1", "-Σa² + 1"),
            termination="the body became unhealthy (gymnasium's rule: the torso too low, or tilted, or the state "
            "too large)",
            # one conditioned policy learnt one gait for every ω (balancing, or after a forward-first curriculum
            # hopping): a population of fifteen PPO policies instead, one per point of the grid-5 simplex, 819,200
            # steps each, the inner ones warm started from a corner on the objectives' common scale and retrained
            # where another member beats its own at its ω by more than 10 %; the dataset's ω is played by the
            # nearest member. The MODT(P) cloned from it answered ω too little (min ρ 0.32): six DAgger rounds
            # relabel its own rollouts by that teacher, a quarter drawn near the simplex's edges and a tenth at its
            # vertices, and the round the checkpoint selection ranks highest is kept
            recipe={
                "behaviour": {
                    "learner": "ppo",
                    "ppo": {
                        "steps": 15 * 819_200,
                        "grid": 5,
                        "warm_start": True,
                        "warm_steps": 409_600,
                        "payoff_scale": True,
                        "member_episodes": 5,
                        "member_T": 500,
                        "improve": 0.1,
                        "choice": "nearest",
                    },
                },
                "n_trajectories": 600,
                "modt": {"steps": 9000, "eval_every": 500, "select_episodes": 3, "select": "controllability"},
                "select_points": 6,
                "dagger_rounds": 6,
                "dagger_trajectories": 200,
                "dagger_steps": 3000,
                "dagger_boundary": 0.25,
                "dagger_vertices": 0.1,
                "dagger_keep": "best",
            },
            columns=TORSO,
            gait=(0, 5),
        ),
    )
}


def paper_envs() -> dict[str, Declared]:
    """The paper's three, in the paper's order."""
    return {n: d for n, d in DECLARED.items() if d.paper}
