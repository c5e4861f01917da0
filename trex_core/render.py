"""Frame strips of sub-trajectories, rendered off-screen (set ``MUJOCO_GL=egl`` on a headless machine).

Observations omit the x position, so a sub-trajectory is re-created by
replaying its episode: reset with the episode's seed and step the recorded
(executed) actions; MuJoCo is deterministic, so the states are the ones that
were sampled. A tracking camera keeps the body in frame.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from . import envs
from .sampling import Episodes

os.environ.setdefault("MUJOCO_GL", "egl")

CAMERA = {
    "halfcheetah": {"distance": 3.5, "elevation": -15.0, "lookat": np.array([0.0, 0.0, 0.3])},
    "ant": {"distance": 9.0, "elevation": -35.0, "lookat": np.array([0.0, 0.0, 0.5])},
    "swimmer": {"distance": 4.0, "elevation": -60.0, "lookat": np.array([0.0, 0.0, 0.0])},
}


def segment_frames(episodes: Episodes, episode: int, start: int, length: int, size=(240, 320), every: int = 1) -> np.ndarray:
    """RGB frames (n, H, W, 3) of steps [start, start + length) of one episode of D_k."""
    name = envs.short_name(episodes.env_id)
    cam = {"type": mujoco.mjtCamera.mjCAMERA_TRACKING, "trackbodyid": 1, **CAMERA.get(name, {"distance": 5.0})}
    env = envs.make(episodes.env_id, render_mode="rgb_array", height=size[0], width=size[1], default_camera_config=cam)
    obs, _ = env.reset(seed=int(episodes.seeds[episode]))
    frames = []
    for t in range(start + length):
        if t >= start and (t - start) % every == 0:
            frames.append(env.render())
        if not np.allclose(obs, episodes.obs[episode, t], atol=1e-4):
            env.close()
            raise RuntimeError(f"replay of episode {episode} diverged from the recorded observations at step {t}")
        obs, *_ = env.step(episodes.actions[episode, t])
    env.close()
    return np.stack(frames)


def gif_bytes(frames: np.ndarray, fps: int = 10) -> bytes:
    """A looping GIF of the frames (Pillow, no ffmpeg needed)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    imgs = [Image.fromarray(f) for f in frames]
    imgs[0].save(buf, format="GIF", save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
    return buf.getvalue()


def gif_html(frames: np.ndarray, width: int = 320, fps: int = 10) -> str:
    """An inline ``<img>`` of :func:`gif_bytes`, for notebooks and the HTML book."""
    import base64

    data = base64.b64encode(gif_bytes(frames, fps)).decode()
    return f'<img src="data:image/gif;base64,{data}" width="{width}" alt="looping GIF of the sub-trajectory"/>'
