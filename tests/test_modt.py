import numpy as np
import pytest
import torch

from trex_core import artifacts
from trex_core.modt import MODT, ModelConfig, MODTActor


def _model(**kw):
    torch.manual_seed(0)
    cfg = dict(state_dim=5, act_dim=3, n_obj=2, context=6, n_layer=2, n_embd=16, dropout=0.0) | kw
    return MODT(ModelConfig(**cfg)).eval()


def _batch(B=4, L=6):
    g = torch.Generator().manual_seed(1)
    return (
        torch.randn(B, L, 5, generator=g),
        torch.rand(B, L, 3, generator=g) * 2 - 1,
        torch.rand(B, L, 2, generator=g) * 100,
        torch.arange(L).expand(B, L),
        torch.tensor([[0.3, 0.7]]).expand(B, 2),
    )


def test_shapes_and_tanh_range():
    m = _model()
    s, a, g, t, w = _batch()
    out = m(s, a, g, t, w)
    assert out.shape == (4, 6, 3) and out.abs().max() <= 1
    assert m.embed(s, a, g, t, w).shape == (4, 16)


def test_action_prediction_is_causal():
    """a_t is predicted from the state token of step t: it may not see a_t or anything later."""
    m = _model()
    s, a, g, t, w = _batch()
    base = m(s, a, g, t, w)
    a2, s2 = a.clone(), s.clone()
    a2[:, 3:] = 0.123
    s2[:, 4:] = 5.0
    out = m(s2, a2, g, t, w)
    torch.testing.assert_close(out[:, :4], base[:, :4])
    assert not torch.allclose(out[:, 4], base[:, 4])


def test_preference_changes_the_action():
    m = _model()
    s, a, g, t, _ = _batch()
    w1, w2 = torch.tensor([[0.1, 0.9]]).expand(4, 2), torch.tensor([[0.9, 0.1]]).expand(4, 2)
    assert not torch.allclose(m(s, a, g, t, w1), m(s, a, g, t, w2))


def test_checkpoint_roundtrip(tmp_path):
    m = _model()
    m.state_mean.fill_(0.5)
    m.return_intercept.copy_(torch.tensor([10.0, 20.0]))
    p = artifacts.save_checkpoint(tmp_path / "m.pt", m.checkpoint())
    m2 = MODT.from_checkpoint(artifacts.load_checkpoint(p))
    s, a, g, t, w = _batch()
    torch.testing.assert_close(m(s, a, g, t, w), m2(s, a, g, t, w))
    np.testing.assert_allclose(m2.target_return([0.25, 0.75]), [2.5, 15.0])


def test_actor_matches_teacher_forced_forward():
    """Rolling out step by step gives the same actions as one forward pass over the recorded window."""
    m = _model()
    s, a, _, _, _ = _batch(B=2, L=6)
    w = np.array([0.3, 0.7], np.float32)
    actor = MODTActor(m, target=np.array([50.0, 80.0]))
    actor.reset(2, w)
    r = np.random.default_rng(0).uniform(0, 2, (6, 2, 2)).astype(np.float32)
    preds, g = [], [np.tile([50.0, 80.0], (2, 1))]
    for t in range(6):
        preds.append(actor.act(s[:, t].numpy()))
        actor.update(a[:, t].numpy(), r[t])
        g.append(g[-1] - w * r[t])
    rtg = torch.as_tensor(np.stack(g[:6], 1), dtype=torch.float32)
    with torch.no_grad():
        full = m(s, a, rtg, torch.arange(6).expand(2, 6), torch.as_tensor(w).expand(2, 2))
    np.testing.assert_allclose(np.stack(preds, 1), full.numpy(), atol=1e-5)


def test_actor_with_a_sliding_window_matches_the_window_forward():
    """Past K steps the actor sees the last K steps only; its action equals the full forward over that window."""
    m = _model(context=3)
    s, a, _, _, _ = _batch(B=2, L=7)
    w = np.array([0.6, 0.4], np.float32)
    actor = MODTActor(m, target=np.array([30.0, 20.0]))
    actor.reset(2, w)
    r = np.random.default_rng(1).uniform(0, 2, (7, 2, 2)).astype(np.float32)
    g = [np.tile([30.0, 20.0], (2, 1))]
    for t in range(7):
        got = actor.act(s[:, t].numpy())
        actor.update(a[:, t].numpy(), r[t])
        g.append(g[-1] - w * r[t])
    rtg = torch.as_tensor(np.stack(g[4:7], 1), dtype=torch.float32)
    with torch.no_grad():
        full = m(s[:, 4:7], a[:, 4:7], rtg, torch.arange(4, 7).expand(2, 3), torch.as_tensor(w).expand(2, 2))
    np.testing.assert_allclose(got, full[:, -1].numpy(), atol=1e-5)


def test_corrupted_checkpoint_is_reported(tmp_path):
    p = artifacts.save_checkpoint(tmp_path / "m.pt", _model().checkpoint())
    p.write_bytes(p.read_bytes()[:200])
    with pytest.raises(artifacts.ArtifactError, match="corrupted or not a trex checkpoint") as err:
        artifacts.load_checkpoint(p)
    assert "weights_only" not in str(err.value), "never advise an unsafe load"


def test_actor_subtracts_the_weighted_reward_from_the_return_to_go():
    """After every step the return-to-go falls by ω ⊙ r (PEDA's MODT(P)), per episode and objective."""
    from trex_core.modt import MODTActor

    m = _model()
    actor = MODTActor(m, target=np.array([1000.0, 500.0]))
    w = np.array([0.25, 0.75], np.float32)
    actor.reset(2, w)
    obs = np.zeros((2, m.cfg.state_dim), np.float32)
    r = np.array([[4.0, 2.0], [-1.0, 3.0]], np.float32)
    for _ in range(3):
        actor.update(actor.act(obs), r)
    np.testing.assert_allclose(actor.rtg[:, -1].numpy(), np.array([1000.0, 500.0]) - 3 * w * r, rtol=1e-6)
    np.testing.assert_allclose(actor.rtg[:, -2].numpy(), np.array([1000.0, 500.0]) - 2 * w * r, rtol=1e-6)
