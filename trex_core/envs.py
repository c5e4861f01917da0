"""MO-MuJoCo environments with the PEDA / D4MORL (PGMORL) objectives.

The bodies are PEDA's (Zhu et al., ICLR 2023, from PGMORL): gymnasium's MuJoCo
v5 model files compiled with PEDA's actuator gears, and PEDA's reset noise
(c = 1e-3; gymnasium's default is 0.1). PEDA's reset noise has gymnasium's own
form (HalfCheetah and Ant: qpos + U(-c, c), qvel + c N(0, 1); Swimmer: qpos and
qvel + U(-c, c)), so only its scale changes:

=========== ================================= ==================
env         actuator gear (PEDA / gymnasium)  reset noise c
=========== ================================= ==================
HalfCheetah gymnasium's (120 90 60 120 60 30) 1e-3 (gymnasium 0.1)
Ant         100 on all 8 motors (150)         1e-3 (gymnasium 0.1)
Swimmer     300 on both motors (150)          1e-3 (gymnasium 0.1)
=========== ================================= ==================

The gear is set on gymnasium's model file through MuJoCo's ``MjSpec`` before
compiling (PEDA's own files are not copied); :func:`body` reads the gears and
the noise back from a built environment, and every expert records it. The
vector reward, the observation and the termination rule are PEDA's:

=========== ========== ====================== ============================================
env         frame_skip objective 1            objective 2
=========== ========== ====================== ============================================
HalfCheetah 5          min(4, dx/dt) + 1      4 - sum(a^2) + 1
Ant         5          dx/dt + 1 - .5 sum a^2 dy/dt + 1 - .5 sum a^2   (torso centre of mass)
Swimmer     4          dx/dt                  0.3 - 0.15 sum(a^2)
=========== ========== ====================== ============================================

Every environment clips the action to [-1, 1], returns a vector reward of
shape (2,), exposes ``unwrapped.reward_space`` as MO-Gymnasium does and is
limited to 500 steps. They are registered as gymnasium ids
(``trex/MO-HalfCheetah-v0`` ...); :func:`make` also accepts the short names
``halfcheetah``, ``ant``, ``swimmer`` and any MO-Gymnasium id with a
continuous action space (``mo-halfcheetah-v5`` ...).
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.swimmer_v5 import SwimmerEnv
from gymnasium.spaces import Box

from .environments import DECLARED, paper_envs

MAX_EPISODE_STEPS = 500
#: PEDA's reset noise scale c (gymnasium's v5 default: 0.1)
PEDA_RESET_NOISE = 1e-3
#: PEDA's actuator gear of every motor, where it differs from gymnasium's model file (the declarations')
PEDA_GEAR = {name: d.gear for name, d in paper_envs().items()}


def _quiet_mujoco() -> None:
    """Drop mujoco 4's 'settotalmass is deprecated' warning for gymnasium's XML files."""

    def warn(msg: str) -> None:
        if "settotalmass" not in msg:
            print(f"MuJoCo warning: {msg}")

    mujoco.set_mju_user_warning(warn)


_quiet_mujoco()


class PedaBody:
    """Mixin for gymnasium's MuJoCo v5 classes: compile the model file with one actuator gear for every motor
    (``gear``; None keeps the file's gears) and reset with noise scale ``reset_noise_scale``."""

    def _set_body(self, gear: float | None, reset_noise_scale: float) -> dict:
        for name, value, lo, hi in (("gear", gear, 1.0, 1000.0), ("reset_noise_scale", reset_noise_scale, 0.0, 1.0)):
            if value is None and name == "gear":
                continue
            if not isinstance(value, (int, float)) or not np.isfinite(value) or not lo <= value <= hi:
                raise ValueError(
                    f"{type(self).__name__}: {name}={value!r} is outside the options; expected a number in [{lo}, {hi}]"
                )
        self._gear = None if gear is None else float(gear)
        return {"reset_noise_scale": float(reset_noise_scale)}

    def _initialize_simulation(self):
        spec = mujoco.MjSpec.from_file(self.fullpath)
        if self._gear is not None:
            for actuator in spec.actuators:
                actuator.gear[0] = self._gear
        with warnings.catch_warnings():  # gymnasium's files use mujoco's deprecated 'settotalmass'
            warnings.filterwarnings("ignore", message=".*settotalmass.*")
            model = spec.compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def _advance(self, action) -> tuple[np.ndarray, float]:
        """Clip the action to [-1, 1], simulate one step; returns the clipped action and the x velocity of qpos[0]."""
        action = np.clip(action, -1.0, 1.0)
        x_before = self.data.qpos[0]
        self.do_simulation(action, self.frame_skip)
        return action, float((self.data.qpos[0] - x_before) / self.dt)

    def _done(self, obs, reward, terminated: bool, info: dict):
        """The step's tuple (after a frame for ``render_mode="human"``)."""
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info


class MOHalfCheetah(PedaBody, HalfCheetahEnv):
    """HalfCheetah with PEDA's objectives: running speed (capped at 4) and energy; PEDA's body (gymnasium's
    gears) and reset noise."""

    def __init__(
        self, gear: float | None = PEDA_GEAR["halfcheetah"], reset_noise_scale: float = PEDA_RESET_NOISE, **kwargs
    ):
        super().__init__(frame_skip=5, **self._set_body(gear, reset_noise_scale), **kwargs)
        self.reward_space = Box(
            low=np.array([-np.inf, -np.inf], np.float32), high=np.array([5.0, 5.0], np.float32), dtype=np.float32
        )
        self.reward_dim = 2

    def step(self, action):
        action, velocity = self._advance(action)
        reward = np.array([min(4.0, velocity) + 1.0, 4.0 - float(np.sum(action**2)) + 1.0], dtype=np.float32)
        terminated = bool(abs(self.data.qpos[2]) >= np.deg2rad(50))
        return self._done(self._get_obs(), reward, terminated, {"x_velocity": velocity})


class MOAnt(PedaBody, AntEnv):
    """Ant with PEDA's objectives: x and y velocity of the torso, each plus survival minus control cost;
    PEDA's body (gear 100 on all 8 motors; gymnasium's 150) and reset noise."""

    def __init__(self, gear: float | None = PEDA_GEAR["ant"], reset_noise_scale: float = PEDA_RESET_NOISE, **kwargs):
        super().__init__(
            frame_skip=5,
            terminate_when_unhealthy=False,
            include_cfrc_ext_in_observation=False,
            **self._set_body(gear, reset_noise_scale),
            **kwargs,
        )
        self.reward_space = Box(low=-np.inf, high=np.inf, shape=(2,), dtype=np.float32)
        self.reward_dim = 2

    def step(self, action):
        action = np.clip(action, -1.0, 1.0)
        xy_before = self.get_body_com("torso")[:2].copy()
        self.do_simulation(action, self.frame_skip)
        vx, vy = (self.get_body_com("torso")[:2] - xy_before) / self.dt
        other = 1.0 - 0.5 * float(np.sum(action**2))
        obs = self._get_obs()
        reward = np.array([vx + other, vy + other], dtype=np.float32)
        terminated = not bool(np.isfinite(self.state_vector()).all())
        return self._done(obs, reward, terminated, {"x_velocity": vx, "y_velocity": vy})


class MOSwimmer(PedaBody, SwimmerEnv):
    """Swimmer with PEDA's objectives: forward speed and energy; PEDA's body (gear 300 on both motors;
    gymnasium's 150) and reset noise."""

    def __init__(
        self, gear: float | None = PEDA_GEAR["swimmer"], reset_noise_scale: float = PEDA_RESET_NOISE, **kwargs
    ):
        super().__init__(frame_skip=4, **self._set_body(gear, reset_noise_scale), **kwargs)
        self.reward_space = Box(
            low=np.array([-np.inf, -np.inf], np.float32), high=np.array([np.inf, 0.3], np.float32), dtype=np.float32
        )
        self.reward_dim = 2

    def step(self, action):
        action, velocity = self._advance(action)
        reward = np.array([velocity, 0.3 - 0.15 * float(np.sum(action**2))], dtype=np.float32)
        return self._done(self._get_obs(), reward, False, {"x_velocity": velocity})


#: short name -> (gymnasium id, entry point, the paper's display name), from the paper's declarations
PAPER_ENVS = {name: (d.env_id, globals()[d.body], d.display) for name, d in paper_envs().items()}

for _id, _cls, _ in PAPER_ENVS.values():
    if _id not in gym.registry:
        # vector rewards: gymnasium's passive checker would warn "the reward must be a float"
        # (MO-Gymnasium drops the checker too)
        gym.register(id=_id, entry_point=_cls, max_episode_steps=MAX_EPISODE_STEPS, disable_env_checker=True)


def _mo_gymnasium_ids() -> list[str]:
    import mo_gymnasium  # noqa: F401  (registers the mo-* ids)

    return sorted(i for i in gym.registry if i.startswith("mo-"))


@dataclass(frozen=True)
class EnvSpec:
    """An environment resolved once: its gymnasium id and sizes. Every function that takes an environment takes
    a short name, an id or an EnvSpec; a cell resolves its environment once (:meth:`CellConfig.validate`) and
    passes the spec along (to worker processes too), so nothing builds an environment just to read its sizes."""

    env_id: str
    obs_dim: int
    act_dim: int
    n_obj: int
    max_steps: int
    body: tuple = ()
    """The body (:func:`body`) as sorted (key, value) pairs, read when the spec was built."""


def resolve(env: str | EnvSpec) -> str:
    """Map a short name (``halfcheetah``), a registered id or an :class:`EnvSpec` to a gymnasium id.

    Raises a ValueError naming the unknown value and listing the known ones.
    """
    if isinstance(env, EnvSpec):
        return env.env_id
    return _resolve_name(env)


def _resolve_name(env: str) -> str:
    """:func:`resolve` of a name (not a spec): what a cell does once (:meth:`trex_core.pipeline.CellConfig.spec`)."""
    if env in PAPER_ENVS:
        return PAPER_ENVS[env][0]
    if env in gym.registry:
        return env
    known = _mo_gymnasium_ids()
    if env in known:
        return env
    raise ValueError(
        f"unknown environment {env!r}; expected one of {sorted(PAPER_ENVS)}, "
        f"{[v[0] for v in PAPER_ENVS.values()]} or an MO-Gymnasium id such as {known[:6]}"
    )


def short_name(env: str | EnvSpec) -> str:
    """A file-system friendly name: ``halfcheetah`` for the paper's envs, else the id with '/' replaced."""
    env_id = resolve(env)
    for name, (pid, _, _) in PAPER_ENVS.items():
        if pid == env_id:
            return name
    return env_id.replace("/", "_")


#: what each objective of a declared environment measures, as a reader names it (the table above)
OBJECTIVES = {name: d.objectives for name, d in DECLARED.items()}


def objective_names(env: str | EnvSpec) -> tuple[str, ...]:
    """The objectives' names in order: :data:`OBJECTIVES` for a declared environment (the paper's bodies,
    MO-Gymnasium's three-objective Hopper), else "objective 1", "objective 2", ..."""
    name = short_name(env)
    if name in OBJECTIVES:
        return OBJECTIVES[name]
    return tuple(f"objective {i}" for i in range(1, spec(env).n_obj + 1))


#: why an episode of a declared environment ends before its step limit (the paper's bodies' ``step`` above)
TERMINATION = {name: d.termination for name, d in DECLARED.items()}


def termination(env: str | EnvSpec) -> str:
    """Why an episode ends before the step limit (:data:`TERMINATION` for a declared environment)."""
    name = short_name(env)
    if name in TERMINATION:
        return TERMINATION[name]
    if "hopper" in name or "walker" in name:
        return "the body became unhealthy (gymnasium's rule: the torso too low, or tilted, or the state too large)"
    return "the environment's own termination rule"


def display_name(env: str | EnvSpec) -> str:
    """A declared environment's name for a reader (the paper's ``MO-HalfCheetah``, ``MO-Hopper``), else its id (a
    name it does not know, as given)."""
    try:
        env_id = resolve(env)
    except ValueError:
        return str(env)
    for d in DECLARED.values():
        if d.env_id == env_id:
            return d.display
    return env_id


def make(env: str | EnvSpec, **kwargs) -> gym.Env:
    """Build an environment by short name, id or spec; checks it has vector rewards and continuous actions.

    Gymnasium's passive environment checker is off (as in ``mo_gymnasium.make``): it expects a scalar reward and
    warns on every vector one."""
    return _build(resolve(env), **kwargs)


def _build(env_id: str, **kwargs) -> gym.Env:
    if env_id not in gym.registry:  # a fresh (spawned) process that got a spec: MO-Gymnasium registers its ids
        _mo_gymnasium_ids()
    e = gym.make(env_id, **{"disable_env_checker": True, **kwargs})
    if not isinstance(e.action_space, Box):
        raise ValueError(f"environment {env_id!r} has action space {e.action_space}; expected a continuous Box")
    if not hasattr(e.unwrapped, "reward_space"):
        raise ValueError(f"environment {env_id!r} has no reward_space; expected a multi-objective environment")
    return e


def spec(env: str | EnvSpec) -> EnvSpec:
    """The :class:`EnvSpec` of an environment (built once per id and process)."""
    return env if isinstance(env, EnvSpec) else _spec(resolve(env))


@functools.cache
def _spec(env_id: str) -> EnvSpec:
    e = _build(env_id)
    out = EnvSpec(
        env_id=env_id,
        obs_dim=int(np.prod(e.observation_space.shape)),
        act_dim=int(np.prod(e.action_space.shape)),
        n_obj=int(np.prod(e.unwrapped.reward_space.shape)),
        max_steps=int(e.spec.max_episode_steps or MAX_EPISODE_STEPS),
        body=tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in sorted(body(e).items())),
    )
    e.close()
    return out


def body(env: str | gym.Env, **kwargs) -> dict:
    """What an expert is trained and evaluated on, read back from a built environment: the actuator gears of
    the compiled model, the reset noise scale, the frame skip and the model's timestep (of a spec or a name
    without ``kwargs``: read once, when its spec was built)."""
    if isinstance(env, (str, EnvSpec)) and not kwargs:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in spec(env).body}
    built = isinstance(env, (str, EnvSpec))
    e = make(env, **kwargs) if built else env
    u = e.unwrapped
    out = {
        "actuator_gear": [round(float(g), 6) for g in u.model.actuator_gear[:, 0]],
        "reset_noise_scale": float(getattr(u, "_reset_noise_scale", float("nan"))),
        "frame_skip": int(u.frame_skip),
        "timestep": float(u.model.opt.timestep),
    }
    if built:
        e.close()
    return out


def check_body(recorded: dict | None, env: str, what: str) -> None:
    """Raise a ValueError naming every difference between a recorded body and ``env``'s."""
    if recorded is None:
        raise ValueError(
            f"{what} records no body (actuator gears and reset noise); it predates the bodies of "
            f"trex 0.3 and cannot be checked against {resolve(env)}: retrain it with `trex expert train`"
        )
    have = body(env)
    diff = [
        f"{k}: {recorded.get(k)!r} there, {have[k]!r} in {resolve(env)}" for k in have if recorded.get(k) != have[k]
    ]
    if diff:
        raise ValueError(f"{what} was trained on another body than {resolve(env)}'s: " + "; ".join(diff))
