"""MODT(P): the preference-conditioned Multi-Objective Decision Transformer (PEDA).

One timestep is three tokens, (return-to-go g_t, state s_t ⊕ preference ω,
action a_t), each embedded by its own linear layer plus a learned timestep
embedding; a LayerNorm, then a GPT-2 style causal transformer without
positional embeddings. The action a_t is predicted from the output at the
state token through a tanh head. The return-to-go is the vector
g_t = ω ⊙ sum_{t'>=t} r_t' (one entry per objective), scaled by 1/rtg_scale.

Everything needed to rebuild a model is in its checkpoint:
``{"model": state_dict, "config": asdict(ModelConfig), ...}``; the state
normalisation (mean/std) and the preference -> return regression used for
target returns are buffers, so they travel in the state_dict.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from . import checks


@dataclass(kw_only=True)
class Size:
    """A MODT(P)'s size: the one definition that the model (:class:`ModelConfig`) and its trainer
    (:class:`trex_core.training.TrainConfig`) share. The defaults are the proxies' (the experts' recipe sets its
    own)."""

    n_layer: int = 2
    """Transformer blocks."""
    n_embd: int = 64
    """Width of every token."""
    n_head: int = 1
    """Attention heads."""
    context: int = 20
    """K: timesteps of history the transformer sees."""
    dropout: float = 0.1
    """Dropout in embeddings, attention and MLP."""

    def check_size(self, prefix: str = "", **rules) -> None:
        """Check the size fields and ``rules`` for the config's other fields (:func:`trex_core.checks.fields`),
        then that n_head divides n_embd (each head takes n_embd / n_head of the width)."""
        one = checks.at_least(1)
        size = dict(n_layer=one, n_embd=one, n_head=one, context=one, dropout=checks.within(0, 1, open_hi=True))
        checks.fields(self, prefix, **size, **rules)
        if self.n_embd % self.n_head:
            raise ValueError(f"{prefix}n_head={self.n_head}: expected a divisor of {prefix}n_embd={self.n_embd}")

    def size(self) -> dict:
        """The size fields alone (to build a :class:`ModelConfig` from a trainer's config)."""
        return {f.name: getattr(self, f.name) for f in fields(Size)}


@dataclass
class ModelConfig(Size):
    """Size and interface of a MODT(P)."""

    state_dim: int
    """Observation size of the environment (without the preference)."""
    act_dim: int
    """Action size; actions live in [-1, 1]."""
    n_obj: int
    """Number of objectives n (size of the preference and of the return-to-go)."""
    max_ep_len: int = 500
    """Largest timestep index the timestep embedding knows."""
    rtg_scale: float = 1000.0
    """Returns-to-go are divided by this before embedding."""


class CausalSelfAttention(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.n_head, self.dropout = cfg.n_head, cfg.dropout
        self.qkv = nn.Linear(cfg.n_embd, 3 * cfg.n_embd)
        self.proj = nn.Linear(cfg.n_embd, cfg.n_embd)
        self.resid_drop = nn.Dropout(cfg.dropout)

    def forward(self, x, rows: torch.Tensor | None = None):
        """Causal attention; with ``rows`` (positions, ascending) only those positions' outputs, each seeing every
        position up to its own (exact: the other rows' outputs are not computed)."""
        B, L, C = x.shape
        q, k, v = self.qkv(x).split(C, dim=2)
        mask = None
        if rows is not None:
            q, mask = q[:, rows], torch.arange(L) <= rows[:, None]
            mask = None if mask.all() else mask  # rows that see every position (acting) need none
        q, k, v = (t.view(B, -1, self.n_head, C // self.n_head).transpose(1, 2) for t in (q, k, v))
        drop = self.dropout if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, is_causal=rows is None, dropout_p=drop)
        return self.resid_drop(self.proj(y.transpose(1, 2).reshape(B, q.shape[2], C)))


class Block(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.ln1, self.ln2 = nn.LayerNorm(cfg.n_embd), nn.LayerNorm(cfg.n_embd)
        self.attn = CausalSelfAttention(cfg)
        self.mlp = nn.Sequential(
            nn.Linear(cfg.n_embd, 4 * cfg.n_embd),
            nn.GELU(),
            nn.Linear(4 * cfg.n_embd, cfg.n_embd),
            nn.Dropout(cfg.dropout),
        )

    def forward(self, x, rows: torch.Tensor | None = None):
        x = (x if rows is None else x[:, rows]) + self.attn(self.ln1(x), rows)
        return x + self.mlp(self.ln2(x))


class MODT(nn.Module):
    """MODT(P). Inputs are batches of windows of L <= K timesteps:

    states (B, L, state_dim) raw observations, actions (B, L, act_dim),
    rtg (B, L, n_obj) unscaled weighted returns-to-go, timesteps (B, L) int,
    preference (B, n_obj).
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.n_embd
        self.embed_rtg = nn.Linear(cfg.n_obj, d)
        self.embed_state = nn.Linear(cfg.state_dim + cfg.n_obj, d)
        self.embed_action = nn.Linear(cfg.act_dim, d)
        self.embed_timestep = nn.Embedding(cfg.max_ep_len + 1, d)
        self.ln_in = nn.LayerNorm(d)
        self.drop = nn.Dropout(cfg.dropout)
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.n_layer))
        self.ln_f = nn.LayerNorm(d)
        self.head = nn.Sequential(nn.Linear(d, cfg.act_dim), nn.Tanh())
        # statistics travel inside the state_dict
        self.register_buffer("state_mean", torch.zeros(cfg.state_dim))
        self.register_buffer("state_std", torch.ones(cfg.state_dim))
        self.register_buffer("return_coef", torch.zeros(cfg.n_obj, cfg.n_obj))
        self.register_buffer("return_intercept", torch.zeros(cfg.n_obj))
        self.apply(self._init)

    @staticmethod
    def _init(m):
        if isinstance(m, (nn.Linear, nn.Embedding)):
            nn.init.normal_(m.weight, std=0.02)
            if getattr(m, "bias", None) is not None:
                nn.init.zeros_(m.bias)

    def hidden(self, states, actions, rtg, timesteps, preference, rows: str = "all"):
        """Final-block outputs (after the final LayerNorm), tokens ordered g, s, a: ``rows='all'``, every token,
        (B, 3L, d); ``'states'``, the state tokens s_1..s_L, (B, L, d), what the loss reads; ``'last state'``, the
        last state token s_L alone, (B, 1, d), what acting needs (the tokens after it are not fed). The final
        block computes only the rows asked for (exact, by causality: earlier blocks see every token)."""
        B, L, _ = states.shape
        s = ((states - self.state_mean) / self.state_std).clamp(-10, 10)
        s = torch.cat([s, preference[:, None, :].expand(B, L, -1)], dim=-1)
        t = self.embed_timestep(timesteps.clamp(max=self.cfg.max_ep_len))
        tokens = torch.stack(
            [self.embed_rtg(rtg / self.cfg.rtg_scale) + t, self.embed_state(s) + t, self.embed_action(actions) + t],
            dim=2,
        ).reshape(B, 3 * L, -1)
        if rows not in ("all", "states", "last state"):
            raise ValueError(f"rows={rows!r}: expected 'all', 'states' or 'last state'")
        x = self.drop(self.ln_in(tokens[:, :-1] if rows == "last state" else tokens))
        last = {"all": None, "states": torch.arange(1, 3 * L, 3), "last state": torch.tensor([3 * L - 2])}[rows]
        for i, block in enumerate(self.blocks):
            x = block(x, last if i == len(self.blocks) - 1 else None)
        return self.ln_f(x)

    def forward(self, states, actions, rtg, timesteps, preference, rows: str = "states"):
        """Predicted actions (B, L, act_dim): a_t from the state token of step t. ``rows='all'`` computes the final
        block at every token and reads the state tokens' (the same values; in training its dropout masks cover
        every token, so the random stream is another: :attr:`trex_core.training.TrainConfig.final_rows`)."""
        h = self.hidden(states, actions, rtg, timesteps, preference, rows=rows)
        return self.head(h[:, 1::3] if rows == "all" else h)

    @torch.no_grad()
    def embed(self, states, actions, rtg, timesteps, preference):
        """Sub-trajectory embedding: the mean of the final block's 3L output tokens, (B, d)."""
        return self.hidden(states, actions, rtg, timesteps, preference).mean(dim=1)

    def target_return(self, preference: np.ndarray) -> np.ndarray:
        """Initial return-to-go for a preference: (linear regression ω -> R) ⊙ ω."""
        w = torch.as_tensor(np.asarray(preference, dtype=np.float32))
        return ((w @ self.return_coef.T + self.return_intercept) * w).numpy()

    def checkpoint(self, **extra) -> dict:
        return {"model": self.state_dict(), "config": asdict(self.cfg), **extra}

    @classmethod
    def from_checkpoint(cls, ckpt: dict) -> MODT:
        model = cls(ModelConfig(**ckpt["config"]))
        model.load_state_dict(ckpt["model"])
        return model.eval()

    def n_params(self) -> int:
        return sum(p.numel() for p in self.parameters())


class MODTActor:
    """Rolls a MODT(P) out in n environments stepped in lockstep (one batched forward pass per step).

    Implements the actor protocol of :mod:`trex_core.sampling`: ``reset(n, ω)``,
    ``act(obs) -> actions`` and ``update(actions, rewards)`` with the actions
    actually executed and the vector rewards received. The return-to-go starts
    at ``target`` (default: the model's regression target) and the weighted
    reward ω ⊙ r is subtracted after every step.
    """

    def __init__(self, model: MODT, target: np.ndarray | None = None):
        self.model, self.target = model.eval(), target
        self.cfg = model.cfg

    def reset(self, n: int, preference: np.ndarray) -> None:
        K, c = self.cfg.context, self.cfg
        self.w = torch.as_tensor(np.asarray(preference, dtype=np.float32))
        g0 = self.model.target_return(preference) if self.target is None else np.asarray(self.target, np.float32)
        self.states = torch.zeros(n, 0, c.state_dim)
        self.actions = torch.zeros(n, 0, c.act_dim)
        self.rtg = torch.as_tensor(g0, dtype=torch.float32).expand(n, 1, c.n_obj).clone()
        self.t, self.K = 0, K

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        n = obs.shape[0]
        self.states = torch.cat([self.states, torch.as_tensor(obs, dtype=torch.float32)[:, None]], 1)[:, -self.K :]
        # the action of the current step is unknown: a zero placeholder (causal, so never seen by a_t's prediction)
        acts = torch.cat([self.actions, torch.zeros(n, 1, self.cfg.act_dim)], 1)[:, -self.K :]
        L = self.states.shape[1]
        ts = torch.arange(self.t - L + 1, self.t + 1).expand(n, L)
        h = self.model.hidden(self.states, acts, self.rtg[:, -L:], ts, self.w.expand(n, -1), rows="last state")
        return self.model.head(h[:, -1]).numpy()

    def update(self, actions: np.ndarray, rewards: np.ndarray) -> None:
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32))[:, None]
        self.actions = torch.cat([self.actions, a], 1)[:, -(self.K - 1) :] if self.K > 1 else self.actions[:, :0]
        r = torch.as_tensor(np.asarray(rewards, dtype=np.float32))
        self.rtg = torch.cat([self.rtg, (self.rtg[:, -1] - self.w * r)[:, None]], 1)[:, -self.K :]
        self.t += 1


def safe_std(x: np.ndarray) -> np.ndarray:
    """Standard deviation that is safe to divide by (constant features get 1)."""
    s = np.asarray(x).reshape(-1, np.shape(x)[-1]).std(axis=0)
    return np.where(s < 1e-6, 1.0, s)
