"""Common random numbers against independent proxies on real cells (run by hand, not in CI).

    python benchmarks/coupling.py --run --env ant --preference 0.5 0.5 [--profile full]   # train both designs
    python benchmarks/coupling.py                                                          # compare them

``--run``: one book cell under both designs (:attr:`trex_core.pipeline.CellConfig.coupling`) in one run folder,
so on one D_k and one clustering (its cache; the book's record of the cell may hold another D_k, sampled on
another machine), each design's evidence written to ``records/coupling/<env>/<ω>/seed<n>/<design>/`` with the
clusters' digest. Without it, for every cell recorded there under both designs, from the evidence alone:

* the seed-to-seed variance of ΔR^i: per training seed s, d_s = (R^i_{k,s} - R^i_{c,s}) / |R̄^i_k| (π_k and π_c
  of the same seed; coupled under common random numbers, merely paired by index under independent ones);
* the seed-to-seed variance of the cluster-minus-control difference e_s = (R^i_{r,s} - R^i_{c,s}) / |R̄^i_k|
  (control r = s trains with seed s);

each pooled over the cell's clusters (2 degrees of freedom per cluster at N = 3), per objective, and as the
ratio common / independent with its 95% interval (the F distribution of a ratio of pooled variances, which
assumes normal seeds: with heavy tails the interval is too narrow), then the cluster-mean ΔR^i of both designs
and their difference in standard errors (they estimate the same effect: a difference beyond 2 or 3 standard
errors would say the coupling changed what is estimated).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from trex_core import evidence

ROOT = Path(__file__).resolve().parents[1] / "records"


def per_seed(ev: evidence.Evidence) -> pd.DataFrame:
    """One row per (cluster, objective, seed): d (π_k minus π_c) and e (control minus π_c) of that seed, divided
    by |R̄_k^i|."""
    p = ev.proxies
    objectives = [c for c in p.columns if c[:1] == "R" and c[1:].isdigit()]
    k = p[p.kind == "original"].set_index("replicate")[objectives]
    Rk = k.mean().abs()
    rows = []
    for c, g in p[p.kind != "original"].groupby("cluster"):
        pc = g[g.kind == "cluster"].set_index("replicate")[objectives]
        ctrl = g[g.kind == "control"].set_index("replicate")[objectives]
        for s in pc.index:
            for i, obj in enumerate(objectives, 1):
                rows.append(
                    {
                        "cluster": int(c),
                        "objective": i,
                        "seed": int(s),
                        "d": (k.loc[s, obj] - pc.loc[s, obj]) / Rk[obj],
                        "e": (ctrl.loc[s, obj] - pc.loc[s, obj]) / Rk[obj] if s in ctrl.index else np.nan,
                    }
                )
    return pd.DataFrame(rows)


def pooled(df: pd.DataFrame, col: str) -> tuple[float, int]:
    """The variance of ``col`` pooled over clusters (each cluster's seeds about their own mean) and its dof."""
    g = df.dropna(subset=[col]).groupby("cluster")[col]
    ss = float(sum(((x - x.mean()) ** 2).sum() for _, x in g))
    dof = int(sum(len(x) - 1 for _, x in g))
    return ss / max(dof, 1), dof


def ratio(a: tuple[float, int], b: tuple[float, int]) -> tuple[float, float, float]:
    """a / b of two pooled variances with the 95% interval of the F distribution."""
    (va, da), (vb, db) = a, b
    r = va / vb
    return r, r / stats.f.ppf(0.975, da, db), r / stats.f.ppf(0.025, da, db)


def run(env: str, preference, profile: str, seed: int = 0, root: Path = ROOT) -> None:
    """Both designs of one book cell in one run folder; each one's evidence under ``root/coupling/``."""
    from dataclasses import replace

    from trex_core import artifacts, pipeline
    from trexbook.profiles import cell_config

    base = cell_config(env, preference, profile, seed)
    for design in ("common", "independent"):
        res = pipeline.run_cell(replace(base, coupling=design), progress=True)
        ev = evidence.from_returns(base.preference, len(res.segments), res.clusters.labels, res.returns)
        out = root / "coupling" / res.directory.relative_to(Path(base.runs)) / design
        out.mkdir(parents=True, exist_ok=True)
        evidence.save(out / "evidence.json", ev)
        artifacts.save_json(out / "clusters.json", {"labels digest": artifacts.digest(res.clusters.labels.tolist())})
        print(f"[coupling] {design}: {out}")


def compare(root: Path = ROOT) -> pd.DataFrame:
    """One row per cell and objective recorded under both designs on one D_k (the module's docstring)."""
    import json

    rows = []
    for common in sorted((root / "coupling").glob("*/*/seed*/common/evidence.json")):
        folder = common.parent.parent
        indep = folder / "independent" / "evidence.json"
        if not indep.exists():
            continue
        same = {
            json.loads((folder / d / "clusters.json").read_text())["labels digest"] for d in ("common", "independent")
        }
        if len(same) != 1:
            raise ValueError(f"{folder}: the two designs were trained on different clusterings")
        a, b = per_seed(evidence.load(common)), per_seed(evidence.load(indep))
        cell = str(folder.relative_to(root / "coupling"))
        for i in sorted(a.objective.unique()):
            ai, bi = a[a.objective == i], b[b.objective == i]
            row = {"cell": cell, "objective": f"R^{i}"}
            for col, name in (("d", "ΔR^i"), ("e", "cluster - control")):
                r, lo, hi = ratio(pooled(ai, col), pooled(bi, col))
                row[f"{name}: variance ratio"] = f"{r:.2f} [{lo:.2f}, {hi:.2f}]"
            ma, mb = ai.groupby("cluster").d.mean(), bi.groupby("cluster").d.mean()
            ga, gb = ai.groupby("cluster").d, bi.groupby("cluster").d
            se = np.sqrt(ga.var() / ga.count() + gb.var() / gb.count())
            row["ΔR^i common"] = " ".join(f"{x:+.3f}" for x in ma)
            row["ΔR^i independent"] = " ".join(f"{x:+.3f}" for x in mb)
            row["difference / SE"] = " ".join(f"{x:+.1f}" for x in (ma - mb) / se)
            rows.append(row)
    return pd.DataFrame(rows)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--profile", default="full")
    p.add_argument("--records", type=Path, default=ROOT, help="the records folder (default: the repository's)")
    p.add_argument("--run", action="store_true", help="train both designs of one cell (--env, --preference)")
    p.add_argument("--env", default="halfcheetah")
    p.add_argument("--preference", type=float, nargs="+", default=[0.5, 0.5])
    args = p.parse_args()
    if args.run:
        run(args.env, args.preference, args.profile, root=args.records)
        return
    table = compare(args.records)
    if table.empty:
        print(f"no cell of {args.records / 'coupling'} is recorded under both designs")
        return
    print(table.to_markdown(index=False))


if __name__ == "__main__":
    main()
