"""Frame strips of sub-trajectories, rendered off-screen (set ``MUJOCO_GL=egl`` on a headless machine).

Observations omit the x position, so a sub-trajectory is re-created by
replaying its episode: reset with the episode's seed and step the recorded
(executed) actions; MuJoCo is deterministic, so the states are the ones that
were sampled.

The frames come from MuJoCo's own ``mujoco.Renderer`` with a tracking camera
(``mjCAMERA_TRACKING`` on the body's root, its look-at point moved to the
root's centre of mass before every frame), so the body stays in view at any
time step. (gymnasium's renderer turns a configured camera back into a free
one, which is how the book's strips came to show an empty floor once the body
had run out of view.) :func:`body_share` measures, with MuJoCo's segmentation
rendering, which share of a frame the body covers and whether it touches the
border; the tests use it. The models' floors end 40 m from the origin, which a fast body passes within an episode;
the renderer widens them (:func:`widen_floor`, rendering only).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from . import envs
from .sampling import Episodes

os.environ.setdefault("MUJOCO_GL", "egl")

#: camera distance, elevation and azimuth per paper environment (others: CAMERA_DEFAULT)
CAMERA = {
    "halfcheetah": {"distance": 2.8, "elevation": -15.0, "azimuth": 90.0},
    "ant": {"distance": 4.5, "elevation": -30.0, "azimuth": 90.0},
    "swimmer": {"distance": 3.0, "elevation": -70.0, "azimuth": 90.0},
    "mo-hopper-v5": {"distance": 3.0, "elevation": -10.0, "azimuth": 90.0},
}
CAMERA_DEFAULT = {"distance": 5.0, "elevation": -20.0, "azimuth": 90.0}


#: half-extent (m) of the rendered floor: a body that runs 125 m in an episode (HalfCheetah at its speed cap) stays
#: above it; the models' own floors end at 40 m
FLOOR = 2000.0


def widen_floor(model) -> None:
    """Make every plane of ``model`` render out to :data:`FLOOR` metres, its checker squares kept at their size (the
    texture repeats scaled with the plane). A plane is infinite for MuJoCo's collisions whatever its size, so the
    dynamics do not change (``tests/test_render.py`` checks it step by step, and :func:`replay` checks every
    replayed step against the recorded observations)."""
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and model.geom_size[g][0] < FLOOR:
            scale = FLOOR / model.geom_size[g][0]
            model.geom_size[g][:2] = FLOOR
            if model.geom_matid[g] >= 0 and not model.mat_texuniform[model.geom_matid[g]]:
                model.mat_texrepeat[model.geom_matid[g]] *= scale


class Camera:
    """Off-screen renderer of one environment's body, with a camera that tracks its root body."""

    def __init__(self, env: str, size=(240, 320)):
        self.env = envs.make(env)
        u = self.env.unwrapped
        self.model, self.data = u.model, u.data
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, size[0])
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, size[1])
        widen_floor(self.model)
        self.renderer = mujoco.Renderer(self.model, height=size[0], width=size[1])
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.cam.trackbodyid = 1  # the root body (torso) of every MuJoCo locomotion model
        for k, v in CAMERA.get(envs.short_name(env), CAMERA_DEFAULT).items():
            setattr(self.cam, k, v)

    def render(self, segmentation: bool = False) -> np.ndarray:
        """The current state as RGB (H, W, 3) uint8, or with ``segmentation`` the (H, W) body id of each pixel's
        geom (-1 where no geom)."""
        self.cam.lookat[:] = self.data.subtree_com[1]
        if segmentation:
            self.renderer.enable_segmentation_rendering()
            self.renderer.update_scene(self.data, camera=self.cam)
            seg = self.renderer.render()
            self.renderer.disable_segmentation_rendering()
            geom, kind = seg[..., 0], seg[..., 1]
            body = np.full(geom.shape, -1, np.int64)
            is_geom = (kind == mujoco.mjtObj.mjOBJ_GEOM) & (geom >= 0)
            body[is_geom] = self.model.geom_bodyid[geom[is_geom]]
            return body
        self.renderer.update_scene(self.data, camera=self.cam)
        return self.renderer.render().copy()

    def close(self) -> None:
        self.renderer.close()
        self.env.close()


def body_share(body_ids: np.ndarray) -> tuple[float, bool]:
    """(share of pixels showing the robot, whether the robot touches the image border) of a segmentation frame;
    the robot is every body but the world (body 0, which holds the floor)."""
    robot = body_ids > 0
    border = np.concatenate([robot[0], robot[-1], robot[:, 0], robot[:, -1]])
    return float(robot.mean()), bool(border.any())


def replay(
    episodes: Episodes,
    episode: int,
    start: int,
    length: int,
    size=(240, 320),
    every: int = 1,
    segmentation: bool = False,
    offsets=None,
) -> np.ndarray:
    """Frames of steps [start, start + length) of one episode of D_k, every ``every``-th (or only those at
    ``offsets`` from ``start``): RGB (n, H, W, 3), or with ``segmentation`` the body id of every pixel (n, H, W).
    Raises a RuntimeError if the replay leaves the recorded episode."""
    steps = range(0, length, every) if offsets is None else offsets
    return replay_many(episodes, [(episode, start, steps)], size, segmentation)[0]


def replay_many(episodes: Episodes, requests, size=(240, 320), segmentation: bool = False) -> list[np.ndarray]:
    """:func:`replay` of several sub-trajectories at once, ``requests`` a list of (episode, start, offsets from
    start): one renderer for all of them, and each episode replayed once, to the last step any of its requests
    needs (a renderer takes about a second to open, and a page draws dozens of strips from a few episodes). The
    frames, in the requests' order, are those :func:`replay` gives one by one."""
    wanted: dict[int, dict[int, list[int]]] = {}  # episode -> step -> the requests that want its frame
    for r, (episode, start, offsets) in enumerate(requests):
        for o in {int(o) for o in offsets}:
            wanted.setdefault(int(episode), {}).setdefault(int(start) + o, []).append(r)
    out = [[] for _ in requests]
    cam = Camera(episodes.env_id, size)
    try:
        for episode, at in sorted(wanted.items()):
            obs, _ = cam.env.reset(seed=int(episodes.seeds[episode]))
            for t in range(max(at) + 1):
                for r in at.get(t, ()):
                    out[r].append(cam.render(segmentation))
                if not np.allclose(obs, episodes.obs[episode, t], atol=1e-4):
                    raise RuntimeError(
                        f"replay of episode {episode} diverged from the recorded observations at step {t}"
                    )
                obs, *_ = cam.env.step(episodes.actions[episode, t])
    finally:
        cam.close()
    return [np.stack(frames) for frames in out]


def segment_frames(
    episodes: Episodes, episode: int, start: int, length: int, size=(240, 320), every: int = 1, offsets=None
) -> np.ndarray:
    """RGB frames (n, H, W, 3) of steps [start, start + length) of one episode of D_k (:func:`replay`)."""
    return replay(episodes, episode, start, length, size, every, offsets=offsets)


def label(frames: np.ndarray, steps) -> np.ndarray:
    """The frames with their time step written in the top-left corner (Pillow's default font, a tenth of the
    frame's height, so that it stays readable when the strip is shown small)."""
    from PIL import Image, ImageDraw, ImageFont

    size = max(10, frames.shape[1] // 10)
    font = ImageFont.load_default(size=size)
    out = []
    for f, t in zip(frames, steps, strict=True):
        img = Image.fromarray(f)
        draw = ImageDraw.Draw(img)
        text = f"t = {int(t)}"
        box = draw.textbbox((4, 2), text, font=font)
        draw.rectangle([0, 0, box[2] + 4, box[3] + 3], fill=(255, 255, 255))
        draw.text((4, 2), text, fill=(0, 0, 0), font=font)
        out.append(np.asarray(img))
    return np.stack(out)


def strip(frames: np.ndarray, gap: int = 4) -> np.ndarray:
    """The frames side by side in one image, ``gap`` white pixels apart (one picture that scales as a whole, so a
    narrow page shrinks it instead of cropping its frames)."""
    n, h, w, c = frames.shape
    out = np.full((h, n * w + (n - 1) * gap, c), 255, dtype=frames.dtype)
    for i, f in enumerate(frames):
        out[:, i * (w + gap) : i * (w + gap) + w] = f
    return out


def png_bytes(image: np.ndarray) -> bytes:
    """An image as PNG (Pillow)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return buf.getvalue()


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
