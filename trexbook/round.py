"""The round's re-execution: every paper cell on each of its samples of D_k and the hopper cells, with the design
the method page's frontier chose and the round's experts, cell by cell and resumable.

    python -m trexbook.round [--dry-run] [--env halfcheetah ...] [--workers 2]

Each cell is recorded as it finishes (:func:`trexbook.records.compute`: ``records/full/<env>/<ω>/seed<s>/<label>``,
its label naming the design, so the records of the first round stay beside it and readable); a cell whose record is
current is skipped, and a killed cell resumes from its caches (``runs/full/``). The order puts the pages first: the
nine cells' first samples, then the hopper's, then the other samples.

What changes against the first round, and why (the method page states the measurements): the full profile's
settings (:data:`trexbook.profiles.BOOK`: N and R from the frontier, the cheaper proxy, 30 report episodes) and the
experts that trade off like the paper's (HalfCheetah's and Swimmer's, computed on their files before they shipped:
a record keys its expert by the file's digest, so the shipped copies keep the records current). :data:`SETTINGS` and
:data:`EXPERTS` hold what a later round changes before it is folded into the profile.
"""

from __future__ import annotations

import argparse
import time

from . import records
from .profiles import BEYOND, ROOT, SAMPLES, cell_config, own_policy_config, sampled

#: the round's settings over the full profile's (flat names, as :func:`trexbook.profiles.cell_config` takes them):
#: none since they were folded into the full profile
SETTINGS: dict = {}
#: the round's experts that are not (yet) the shipped ones, {env: the expert's file}: none since HalfCheetah's and
#: Swimmer's shipped
EXPERTS: dict = {}
PROFILE = "full"


def configs(envs_: list[str] | None = None) -> list:
    """The round's cells in the order they run: the paper's cells on sample 0, the hopper cells, the paper's cells
    on the other samples of D_k, then the own-policy chapter's cell; only those of ``envs_`` where given."""
    cells = [(env, w, 0) for env, w in sampled(PROFILE, 0)]
    cells += [(env, w, 0) for env, prefs in BEYOND.items() for w in prefs]
    cells += [(env, w, s) for s in range(1, SAMPLES[PROFILE][0]) for env, w in sampled(PROFILE, s)]
    out = []
    for env, w, s in cells:
        if envs_ and env not in envs_:
            continue
        expert = str(EXPERTS[env]) if env in EXPERTS else None
        out.append(cell_config(env, w, PROFILE, s, expert=expert, **SETTINGS))
    own = own_policy_config(PROFILE, **SETTINGS)  # last: the own-policy chapter's cell (its page reads its record)
    if not envs_ or own.env in envs_:
        out.append(own)
    return out


def main(argv=None) -> int:
    import warnings

    from trex_core.cli import one_line_warning

    warnings.formatwarning = one_line_warning  # a long job's log: one plain line per warning
    p = argparse.ArgumentParser(prog="python -m trexbook.round", description=__doc__.splitlines()[0])
    p.add_argument("--env", nargs="+", help="only these environments (default: all)")
    p.add_argument("--workers", type=int, default=2, help="proxies trained at once")
    p.add_argument("--dry-run", action="store_true", help="list the cells and whether each is recorded; run none")
    a = p.parse_args(argv)
    todo = configs(a.env)
    for cfg in todo:
        cfg.validate()  # every setting checked before any work
    for i, cfg in enumerate(todo, 1):
        where = records.folder(cfg, PROFILE).relative_to(ROOT)
        if records.current(cfg, PROFILE):
            print(f"[round] {i}/{len(todo)} {where}: recorded", flush=True)
            continue
        if a.dry_run:
            print(f"[round] {i}/{len(todo)} {where}: to compute", flush=True)
            continue
        t0 = time.time()
        print(f"[round] {i}/{len(todo)} {where}: computing", flush=True)
        records.compute(cfg, PROFILE, a.workers)
        print(
            f"[round] {i}/{len(todo)} {where}: recorded in {time.time() - t0:.0f} s (commit it, then run "
            "`python -m trexbook.generated`: the method page's report-episode block reads every record)",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
