"""The paper's arithmetic, checked: Tables 1-3's ΔR^i, ΔR(c) and RAS(c) recomputed from their own R columns.

The book's chapter "Auditing the paper's tables" shows :func:`audit`'s rows; a reader can see which printed
numbers follow from the printed returns and, where they do not, which variant of the formula they match.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from trex_core import attribution, paper


def audit(t: pd.DataFrame | None = None, tol: float = 0.0015) -> pd.DataFrame:
    """Row by row: the published ΔR^1, ΔR^2, ΔR(c), RAS(c) against the formulas applied to the published R columns.

    Also tries the variants a reader may suspect: RAS with Eq. 3's typo (|w1ΔR^1 - w2ΔR^1|) and
    RAS computed from the *printed* (rounded) ΔR columns. ``tol`` allows for 3-decimal rounding.
    """
    t = paper.table() if t is None else t
    rows = []
    for (env, pref), cell in t.groupby(["env", "preference"], sort=False):
        w = paper.weights(pref)
        orig = cell[cell.policy == "original"][["R1", "R2"]].values[0]
        for _, r in cell[cell.policy.str.match(r"c\d")].iterrows():
            dR = attribution.delta_r(orig, r[["R1", "R2"]].values.astype(float))
            printed = r[["dR1", "dR2"]].values.astype(float)
            ras = float(attribution.ras(w, dR))
            row = {
                "env": env,
                "preference": pref,
                "policy": r.policy,
                "dR1 printed": r.dR1,
                "dR1 formula": dR[0],
                "dR2 printed": r.dR2,
                "dR2 formula": dR[1],
                "dR printed": r.dR,
                "dR formula": float(attribution.delta_r_norm(dR)),
                "RAS printed": r.RAS,
                "RAS formula": ras,
                "RAS typo (w1ΔR1-w2ΔR1)": abs(w[0] * dR[0] - w[1] * dR[0]),
                "RAS from printed ΔR": float(attribution.ras(w, printed)),
            }
            row["dR1 ok"] = abs(row["dR1 printed"] - row["dR1 formula"]) <= tol
            row["dR2 ok"] = abs(row["dR2 printed"] - row["dR2 formula"]) <= tol
            row["dR ok"] = abs(row["dR printed"] - row["dR formula"]) <= tol
            row["RAS ok"] = abs(row["RAS printed"] - ras) <= tol
            row["RAS matches"] = (
                ", ".join(
                    name
                    for name, v in (
                        ("formula", ras),
                        ("typo", row["RAS typo (w1ΔR1-w2ΔR1)"]),
                        ("unweighted |ΔR1-ΔR2|", abs(dR[0] - dR[1])),
                        ("sum |w_i ΔR^i|", float(np.abs(w * dR).sum())),
                    )
                    if abs(r.RAS - v) <= tol
                )
                or "none"
            )
            rows.append(row)
    return pd.DataFrame(rows)
