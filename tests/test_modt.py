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


@pytest.mark.parametrize("n_head", [1, 2])
def test_the_final_block_computes_only_the_rows_asked_for(n_head):
    """The loss's forward computes the final block at the state tokens alone: the same outputs as every token's
    read at the state tokens (float32 sums in another order: 1e-6), and the last state token alone is the last
    row of the tokens before it. An unknown choice of rows is refused."""
    m = _model(n_head=n_head, n_layer=3)
    s, a, g, t, w = _batch()
    every = m.hidden(s, a, g, t, w, rows="all")
    torch.testing.assert_close(m.hidden(s, a, g, t, w, rows="states"), every[:, 1::3], rtol=0, atol=1e-6)
    torch.testing.assert_close(m(s, a, g, t, w), m.head(every[:, 1::3]), rtol=0, atol=1e-6)
    last = m.hidden(s, a, g, t, w, rows="last state")
    assert last.shape == (4, 1, 16)
    torch.testing.assert_close(last[:, 0], every[:, -2], rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="rows='actions': expected"):
        m.hidden(s, a, g, t, w, rows="actions")


@pytest.mark.slow
def test_bfloat16_steps_train_a_model_as_float32_ones_do():
    """Mixed precision changes the numbers a step computes, not what training does: a small MODT(P) fitted to a
    fixed target by 150 steps in either format reaches a loss as low as the other's (within 2% of the starting loss)
    and far below where it started (bfloat16 carries 8 bits of mantissa: its products differ by about 0.4%)."""
    from trex_core.training import TrainConfig, Trajectories, train

    rng = np.random.default_rng(0)
    N, L = 64, 6
    obs = rng.normal(size=(N, L, 17)).astype(np.float32)
    acts = np.tanh(obs[..., :6] * 0.5).astype(np.float32)
    data = Trajectories(
        obs,
        acts,
        rng.normal(size=(N, L, 2)).astype(np.float32),
        np.tile(np.arange(L), (N, 1)),
        np.full((N, 2), 0.5, np.float32),
        np.full(N, L),
        rng.normal(size=(N, 2)).astype(np.float32),
    )
    losses = {}
    for precision in ("float32", "bfloat16"):
        cfg = TrainConfig(
            steps=150,
            eval_every=0,
            context=6,
            n_embd=32,
            batch=32,
            warmup=10,
            lr=3e-3,
            dropout=0.0,
            precision=precision,
        )
        _, log = train(data, "halfcheetah", cfg, progress=False)
        losses[precision] = (log["loss"][0][1], log["loss"][-1][1])
    (f0, f1), (b0, b1) = losses["float32"], losses["bfloat16"]
    assert f1 < 0.3 * f0 and b1 < 0.3 * b0
    # both near zero: their difference is small against where training started (it did compute in another format)
    assert b1 != f1 and abs(b1 - f1) < 0.02 * max(f0, b0)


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
