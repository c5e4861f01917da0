import numpy as np
import pytest

from trex_core import render


def test_segment_frames_replays_the_episode(random_episodes):
    frames = render.segment_frames(random_episodes, episode=2, start=10, length=6, size=(48, 64), every=2)
    assert frames.shape == (3, 48, 64, 3) and frames.dtype == np.uint8
    assert frames.std() > 0  # not a blank image
    gif = render.gif_bytes(frames)
    assert gif[:6] == b"GIF89a"


def test_replaying_many_at_once_gives_the_frames_of_each_replay(random_episodes):
    """One renderer for every strip, each episode replayed once: the same pixels as one replay per strip, in the
    requests' order (two strips of one episode, one of another, given out of order)."""
    requests = [(3, 4, [0, 2]), (1, 0, [1]), (3, 1, [0, 5, 5])]
    many = render.replay_many(random_episodes, requests, size=(32, 48))
    one = [render.replay(random_episodes, e, s, max(o) + 1, size=(32, 48), offsets=o) for e, s, o in requests]
    assert [f.shape for f in many] == [(2, 32, 48, 3), (1, 32, 48, 3), (2, 32, 48, 3)]
    for a, b in zip(many, one, strict=True):
        np.testing.assert_array_equal(a, b)


def test_replay_detects_a_foreign_episode(random_episodes):
    import dataclasses

    tampered = dataclasses.replace(random_episodes, obs=random_episodes.obs + 1.0)
    with pytest.raises(RuntimeError, match="diverged"):
        render.segment_frames(tampered, episode=0, start=0, length=3, size=(32, 32))


ACT_DIM = {"halfcheetah": 6, "ant": 8, "swimmer": 2}


def _gait(act_dim):
    t = [0]

    def act(obs, w):
        t[0] += 1
        return 0.5 * np.sin(0.3 * t[0] + np.arange(act_dim) * np.pi / 2)[None].repeat(obs.shape[0], 0)

    return act


@pytest.mark.parametrize("env", sorted(ACT_DIM))
def test_late_frames_show_the_whole_body(env):
    """The last 20 steps of a 500-step moving episode: the robot covers >= 2% of every frame, inside the border."""
    from trex_core import envs, sampling

    ep = sampling.rollout(
        sampling.FunctionActor(_gait(ACT_DIM[env])), envs.resolve(env), np.array([0.5, 0.5]), [3], T=500
    )
    assert ep.lengths[0] == 500
    seg = render.replay(ep, 0, 480, 20, size=(120, 160), segmentation=True)
    assert seg.shape == (20, 120, 160)
    for frame in seg:
        share, on_border = render.body_share(frame)
        assert share >= 0.02 and not on_border


def _segmentation_at(env: str, dx: float) -> np.ndarray:
    """The body-id frame of ``env`` reset and moved ``dx`` metres along x."""
    cam = render.Camera(env, (120, 160))
    cam.env.reset(seed=0)
    u = cam.env.unwrapped
    qpos = u.data.qpos.copy()
    qpos[0] += dx
    u.set_state(qpos, u.data.qvel)
    frame = cam.render(segmentation=True)
    cam.close()
    return frame


@pytest.mark.parametrize("env", sorted(ACT_DIM))
def test_camera_follows_a_body_far_from_the_origin(env):
    share, on_border = render.body_share(_segmentation_at(env, 40.0))
    assert share >= 0.02 and not on_border


def test_body_share_counts_robot_pixels_and_the_border():
    frame = np.zeros((10, 10), int)
    frame[4:6, 4:6] = 3
    assert render.body_share(frame) == (0.04, False)
    frame[0, 5] = 1
    assert render.body_share(frame)[1]


def test_label_writes_the_time_step():
    frames = np.full((2, 40, 80, 3), 128, np.uint8)
    out = render.label(frames, [450, 451])
    assert out.shape == frames.shape and (out[:, :14, :58] != 128).any() and (out[:, 25:] == 128).all()


def test_a_strip_puts_the_frames_side_by_side_whole():
    frames = np.stack([np.full((6, 8, 3), v, np.uint8) for v in (10, 20, 30)])
    s = render.strip(frames, gap=2)
    assert s.shape == (6, 3 * 8 + 2 * 2, 3)
    assert (
        (s[:, :8] == 10).all() and (s[:, 8:10] == 255).all() and (s[:, 10:18] == 20).all() and (s[:, -8:] == 30).all()
    )
    import io

    from PIL import Image

    assert Image.open(io.BytesIO(render.png_bytes(s))).size == (28, 6)


@pytest.mark.parametrize("env", sorted(ACT_DIM))
def test_the_floor_is_in_view_far_from_the_origin_and_the_dynamics_do_not_change(env):
    """100 m from the origin (past the models' 40 m floors) the floor still fills a good part of the frame; the
    widened model steps exactly as the environment's own does."""
    floor = float((_segmentation_at(env, 100.0) == 0).mean())  # the world body: the floor
    assert floor >= 0.1
    from trex_core import envs

    a, b = envs.make(env), envs.make(env)
    render.widen_floor(b.unwrapped.model)
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    act = _gait(ACT_DIM[env])
    for _ in range(200):
        action = act(oa[None], None)[0]
        oa, *_ = a.step(action)
        ob, *_ = b.step(action)
        np.testing.assert_array_equal(oa, ob)
