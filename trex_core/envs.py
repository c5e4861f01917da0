"""MO-MuJoCo environments with the PEDA / D4MORL (PGMORL) objectives.

The bodies are gymnasium's MuJoCo v5 models; only the vector reward, the
observation and the termination rule change, following SPEC section 3:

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

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.swimmer_v5 import SwimmerEnv
from gymnasium.spaces import Box

MAX_EPISODE_STEPS = 500


def _quiet_mujoco() -> None:
    """Drop mujoco 4's 'settotalmass is deprecated' warning for gymnasium's XML files."""

    def warn(msg: str) -> None:
        if "settotalmass" not in msg:
            print(f"MuJoCo warning: {msg}")

    mujoco.set_mju_user_warning(warn)


_quiet_mujoco()


class MOHalfCheetah(HalfCheetahEnv):
    """HalfCheetah with PEDA's objectives: running speed (capped at 4) and energy."""

    def __init__(self, **kwargs):
        super().__init__(frame_skip=5, **kwargs)
        self.reward_space = Box(
            low=np.array([-np.inf, -np.inf], np.float32), high=np.array([5.0, 5.0], np.float32), dtype=np.float32
        )
        self.reward_dim = 2

    def step(self, action):
        action = np.clip(action, -1.0, 1.0)
        x_before = self.data.qpos[0]
        self.do_simulation(action, self.frame_skip)
        velocity = (self.data.qpos[0] - x_before) / self.dt
        obs = self._get_obs()
        reward = np.array([min(4.0, velocity) + 1.0, 4.0 - float(np.sum(action**2)) + 1.0], dtype=np.float32)
        terminated = bool(abs(self.data.qpos[2]) >= np.deg2rad(50))
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, {"x_velocity": velocity}


class MOAnt(AntEnv):
    """Ant with PEDA's objectives: x and y velocity of the torso, each plus survival minus control cost."""

    def __init__(self, **kwargs):
        super().__init__(
            frame_skip=5,
            terminate_when_unhealthy=False,
            include_cfrc_ext_in_observation=False,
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
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, {"x_velocity": vx, "y_velocity": vy}


class MOSwimmer(SwimmerEnv):
    """Swimmer with PEDA's objectives: forward speed and energy."""

    def __init__(self, **kwargs):
        super().__init__(frame_skip=4, **kwargs)
        self.reward_space = Box(
            low=np.array([-np.inf, -np.inf], np.float32), high=np.array([np.inf, 0.3], np.float32), dtype=np.float32
        )
        self.reward_dim = 2

    def step(self, action):
        action = np.clip(action, -1.0, 1.0)
        x_before = self.data.qpos[0]
        self.do_simulation(action, self.frame_skip)
        velocity = (self.data.qpos[0] - x_before) / self.dt
        obs = self._get_obs()
        reward = np.array([velocity, 0.3 - 0.15 * float(np.sum(action**2))], dtype=np.float32)
        if self.render_mode == "human":
            self.render()
        return obs, reward, False, False, {"x_velocity": velocity}


#: short name -> (gymnasium id, entry point, the paper's display name)
PAPER_ENVS = {
    "halfcheetah": ("trex/MO-HalfCheetah-v0", MOHalfCheetah, "MO-HalfCheetah"),
    "ant": ("trex/MO-Ant-v0", MOAnt, "MO-Ant"),
    "swimmer": ("trex/MO-Swimmer-v0", MOSwimmer, "MO-Swimmer"),
}

for _id, _cls, _ in PAPER_ENVS.values():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=_cls, max_episode_steps=MAX_EPISODE_STEPS)


def _mo_gymnasium_ids() -> list[str]:
    import mo_gymnasium  # noqa: F401  (registers the mo-* ids)

    return sorted(i for i in gym.registry if i.startswith("mo-"))


def resolve(env: str) -> str:
    """Map a short name (``halfcheetah``) or a registered id to a gymnasium id.

    Raises a ValueError naming the unknown value and listing the known ones.
    """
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


def short_name(env: str) -> str:
    """A file-system friendly name: ``halfcheetah`` for the paper's envs, else the id with '/' replaced."""
    env_id = resolve(env)
    for name, (pid, _, _) in PAPER_ENVS.items():
        if pid == env_id:
            return name
    return env_id.replace("/", "_")


def display_name(env: str) -> str:
    """The paper's name (``MO-HalfCheetah``) or the id itself."""
    env_id = resolve(env)
    for pid, _, display in PAPER_ENVS.values():
        if pid == env_id:
            return display
    return env_id


def make(env: str, **kwargs) -> gym.Env:
    """Build an environment by short name or id; checks it has vector rewards and continuous actions."""
    env_id = resolve(env)
    e = gym.make(env_id, **kwargs)
    if not isinstance(e.action_space, Box):
        raise ValueError(f"environment {env_id!r} has action space {e.action_space}; expected a continuous Box")
    if not hasattr(e.unwrapped, "reward_space"):
        raise ValueError(f"environment {env_id!r} has no reward_space; expected a multi-objective environment")
    return e


def spec(env: str) -> dict:
    """Sizes of an environment: obs_dim, act_dim, n_obj, max_steps."""
    e = make(env)
    out = {
        "env_id": resolve(env),
        "obs_dim": int(np.prod(e.observation_space.shape)),
        "act_dim": int(np.prod(e.action_space.shape)),
        "n_obj": int(np.prod(e.unwrapped.reward_space.shape)),
        "max_steps": int(e.spec.max_episode_steps or MAX_EPISODE_STEPS),
    }
    e.close()
    return out
