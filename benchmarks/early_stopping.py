"""What early stopping would buy the retrained proxies, read from their training logs (no training).

    python benchmarks/early_stopping.py [--runs runs/full] [--patience 1 2 3 4]

A proxy (π_k, π_c, a control) is trained for its ``steps`` and keeps the checkpoint of best selection score among
its candidates every ``eval_every`` steps (``training.fit``). Its learning rate is a warm-up then constant, so
the first S steps of a run do not depend on its budget: stopping at S gives today's checkpoint exactly when that
checkpoint comes at or before S. This reads every cached proxy's log (``<runs>/<env>/<pref>/seed<n>/policies/
*.json``: its candidates' steps and scores) and prints, per environment, where the kept checkpoints lie (the
budget binds where they sit at the last step), and, for early stopping with patience p (stop once p candidates
in a row do not beat the best), the share of proxies that keep today's checkpoint and the share of training steps
spent. What the other proxies' report returns would be is not in the logs: a rule that changes them needs the
validation against retraining (the book's validation page).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd


def stop(steps: list[int], scores: list[float], patience: int) -> tuple[int, int]:
    """(kept step, stopping step) of early stopping with ``patience`` over the candidates (steps, scores), in
    order: the best so far is kept; training stops at the candidate after which ``patience`` candidates in a row
    did not beat it (the last candidate when that never happens)."""
    best, kept, since = -np.inf, steps[0], 0
    for s, v in zip(steps, scores):
        if v > best:
            best, kept, since = v, s, 0
        else:
            since += 1
            if since >= patience:
                return kept, s
    return kept, steps[-1]


def logs(runs: Path) -> pd.DataFrame:
    """One row per cached proxy: environment, file, candidate steps and scores, budget."""
    rows = []
    for f in sorted(runs.glob("*/*/seed*/policies/*.json")):
        log = json.loads(f.read_text())
        if "evals" in log:
            ev = log["evals"]
            rows.append(
                {
                    "env": f.parts[-5],
                    "proxy": str(f.relative_to(runs)),
                    "steps": [e["step"] for e in ev],
                    "scores": [e["score"] for e in ev],
                    "budget": log["config"]["steps"],
                }
            )
    return pd.DataFrame(rows)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", default="runs/full", help="the profile's run folder (default: runs/full)")
    p.add_argument("--patience", type=int, nargs="+", default=[1, 2, 3, 4], help="patience values (default 1-4)")
    args = p.parse_args()
    if any(x < 1 for x in args.patience):
        p.error(f"--patience {args.patience}: expected whole numbers >= 1")
    table = logs(Path(args.runs))
    if table.empty:
        p.error(f"no proxy logs under {args.runs}/<env>/<preference>/seed<n>/policies/: run the book's cells first")
    table["kept"] = [s[int(np.argmax(v))] for s, v in zip(table.steps, table.scores)]
    table["at last step"] = [k == s[-1] for k, s in zip(table.kept, table.steps)]
    where = table.groupby("env").agg(
        proxies=("kept", "size"),
        **{f"kept step q{q}": ("kept", lambda x, q=q: np.percentile(x, q)) for q in (25, 50, 75, 90)},
        **{"kept at the last step": ("at last step", "mean")},
    )
    print(f"{len(table)} cached proxies under {args.runs}\n\nWhere the kept checkpoint lies:")
    print(where.round(2).to_string())
    rows = []
    for patience in args.patience:
        for env, g in [*table.groupby("env"), ("all", table)]:
            res = [stop(s, v, patience) for s, v in zip(g.steps, g.scores)]
            rows.append(
                {
                    "patience": patience,
                    "env": env,
                    "same checkpoint": np.mean([k == today for (k, _), today in zip(res, g.kept)]),
                    "training spent": np.mean([s / b for (_, s), b in zip(res, g.budget)]),
                }
            )
    print("\nEarly stopping with patience p (share of proxies keeping today's checkpoint; share of steps spent):")
    print(pd.DataFrame(rows).pivot(index="patience", columns="env").round(3).to_string())


if __name__ == "__main__":
    main()
