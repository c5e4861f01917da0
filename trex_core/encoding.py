"""Step 3 of PLA: encode every sub-trajectory of D_k as a vector.

An encoder is anything with a ``name`` and ``encode(segments) -> (S, d)``.
:class:`TransformerEncoder` is the paper's: the expert MODT(P) reads the
(return-to-go, state, action) tokens of the sub-trajectory and the final
block's outputs are averaged. :class:`FeatureEncoder` needs no model (for
experts that are not transformers): the standardised, flattened
observations and actions of the sub-trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from .modt import MODT, safe_std
from .segments import Segments


@dataclass
class Embeddings:
    """One vector per sub-trajectory."""

    vectors: np.ndarray  # (S, d)
    encoder: str


class Encoder(Protocol):
    name: str

    def encode(self, segments: Segments) -> np.ndarray: ...


class TransformerEncoder:
    """Mean of the expert transformer's final-block tokens over the 3l tokens of a sub-trajectory."""

    name = "transformer"

    def __init__(self, model: MODT, batch: int = 256):
        self.model, self.batch = model.eval(), batch

    def encode(self, seg: Segments) -> np.ndarray:
        out = []
        w = torch.as_tensor(seg.preference, dtype=torch.float32)
        for i in range(0, len(seg), self.batch):
            sl = slice(i, i + self.batch)
            s = torch.as_tensor(seg.obs[sl])
            out.append(
                self.model.embed(
                    s,
                    torch.as_tensor(seg.actions[sl]),
                    torch.as_tensor(seg.rtg[sl]),
                    torch.as_tensor(seg.timesteps[sl]).long(),
                    w.expand(s.shape[0], -1),
                ).numpy()
            )
        return np.concatenate(out) if out else np.zeros((0, self.model.cfg.n_embd), np.float32)


class FeatureEncoder:
    """Model-free: z-scored observations and actions of the sub-trajectory, flattened; z-scored with the data's own
    statistics, or with those of ``reference`` (to place another D_k in the same space)."""

    name = "features"

    def __init__(self, reference: Segments | None = None):
        self.reference = reference

    def encode(self, seg: Segments) -> np.ndarray:
        x = np.concatenate([seg.obs, seg.actions], axis=-1)
        ref = x if self.reference is None else np.concatenate([self.reference.obs, self.reference.actions], axis=-1)
        flat = ref.reshape(-1, ref.shape[-1])
        z = (x - flat.mean(0)) / safe_std(flat)
        return z.reshape(len(seg), -1).astype(np.float32)


def encode(segments: Segments, encoder: Encoder) -> Embeddings:
    return Embeddings(encoder.encode(segments), encoder.name)
