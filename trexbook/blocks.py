"""The generated blocks of the book's own pages: the method page's bodies and report episodes, the reproduce
page's cost of a rebuild (:mod:`trexbook.generated` writes them, with the README's). Every number is read from
committed files: the environments, the records and the executed notebooks' metadata."""

from __future__ import annotations

import pandas as pd

from trex_core import artifacts, envs


def markdown(df: pd.DataFrame, floatfmt: str = ".1f", **kw) -> str:
    """A generated table as Markdown (no index; ``kw``: tabulate's, such as ``disable_numparse``)."""
    return df.to_markdown(index=False, floatfmt=floatfmt, **kw)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def cost_block() -> str:
    """What rebuilding the full book costs, from what it recorded: the wall time of every attribution it reads (its
    cells, their other samples of D_k, the validation's warm starts; :func:`trexbook.batch.record_jobs`) on the
    machines that computed them, and the papermill time of the pages that read them."""
    from . import batch, records
    from .generated import notebooks
    from .profiles import cell_config

    jobs = batch.jobs()
    cfgs = [cell_config(p["env"], tuple(p["preference"]), "full") for t, _, p in jobs if t == "pla.ipynb"]
    cfgs += batch.record_jobs("full", [t for t, _, _ in jobs])
    seen, hours, core_hours, machines, missing = set(), 0.0, 0.0, set(), 0
    for cfg in cfgs:
        where = records.folder(cfg, "full")
        if where in seen:
            continue
        seen.add(where)
        if not records.current(cfg, "full"):
            missing += 1
            continue
        meta = artifacts.load_json(where / "record.json")
        hours += sum(meta["timings"].values()) / 3600
        core_hours += meta["training_seconds"][cfg.proxy_method] / 3600
        machines.add(f"{meta['machine']['cpu']}, {meta['machine']['cores']} cores")
    nb = notebooks()
    chapters = nb[~nb.notebook.str.startswith("cells/")]
    text = (
        f"The {_count(len(seen) - missing, 'attribution')} the book reads took **{hours:.1f} hours** of wall time "
        "to compute "
        f"({core_hours:.1f} core-hours of proxy training; on {', '.join(sorted(machines)) or 'no machine yet'})"
    )
    if missing:
        text += (
            f"; {missing} more {'is' if missing == 1 else 'are'} not recorded with the committed code and settings yet"
        )
    return text + (
        f". From the committed records alone, without computing anything, the {len(chapters)} chapters re-execute "
        f"in {chapters['wall (s)'].sum() / 60:.0f} minutes (their last executions' papermill time).\n"
    )


def episodes_block() -> str:
    """The report episodes' share of a seed mean's variance (:func:`trex_core.evidence.episode_share`), per
    environment and objective: the median over the groups of proxies of every full-profile record that kept its
    report episodes, with how many groups and records."""
    from trex_core import evidence

    from . import records

    rows = []
    for path in sorted(records.root("full").glob("*/*/seed*/*/evidence.json")):
        shares = evidence.episode_share(evidence.load(path))
        if len(shares):
            env = path.parts[-5]
            rows.append(shares.assign(env=env, record=str(path.parent)))
    if not rows:
        return "No record keeps its report episodes yet.\n"
    t = pd.concat(rows)
    out = [
        {
            "environment": envs.display_name(env),
            "objective": envs.objective_names(env)[objective - 1],
            "report episodes": episodes,
            "records": g.record.nunique(),
            "groups": len(g),
            "share (median)": f"{g.share.median():.2f}",
        }
        for (env, objective, episodes), g in t.groupby(["env", "objective", "episodes"], sort=True)
    ]
    return markdown(pd.DataFrame(out), disable_numparse=True) + "\n"


def bodies_block() -> str:
    """The paper's bodies as built (gears and reset noise read back from the environments) beside gymnasium's."""

    rows = []
    for name, (env_id, _, display) in envs.PAPER_ENVS.items():
        ours, gym_body = envs.body(name), envs.body(name, gear=None, reset_noise_scale=0.1)
        rows.append(
            {
                "env": display,
                "id": f"`{env_id}`",
                "actuator gear": " ".join(f"{g:g}" for g in ours["actuator_gear"]),
                "gymnasium v5 gear": " ".join(f"{g:g}" for g in gym_body["actuator_gear"]),
                "reset noise c": f"{ours['reset_noise_scale']:g}",
                "gymnasium v5 c": f"{gym_body['reset_noise_scale']:g}",
                "frame skip": str(ours["frame_skip"]),
                "timestep": f"{ours['timestep']:g}",
            }
        )
    return markdown(pd.DataFrame(rows), disable_numparse=True) + "\n"
