"""The ``trex`` command line: thin wrappers over :mod:`trex_core.pipeline` and :mod:`trex_core.experts`.

Options are generated from the settings dataclasses, so ``--help`` shows each
field's docstring and default; nothing is defined twice.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Collection
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from .options import add_fields, collect, given, sources  # noqa: E402

#: the commands, and which of them share the settings of a cell
COMMANDS = ("pla", "explain-state", "show", "expert")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole parser, or with ``only`` a command's name, one whose other commands have no options.

    The settings dataclasses live beside the work they configure (torch, scikit-learn, MuJoCo), so a
    command's options cost their imports: ``trex --help`` (``only=""``) imports none of them and
    ``trex show`` none but its own.
    """
    p = argparse.ArgumentParser(
        prog="trex",
        description="TREX: trajectory-based explanations of multi-objective RL policies (preference-level analysis).",
    )
    sub = p.add_subparsers(dest="command", required=True)

    pla = sub.add_parser(
        "pla",
        help="run the preference-level analysis of one environment at one preference",
        description="Sample D_k from the expert, cluster its sub-trajectories, train pi_k and every pi_c, "
        "print the attribution table and write CSV + figures. Stages are cached under --runs.",
    )

    def add_cell_options(parser):
        """The settings that key a cell (``trex pla`` computes it, ``trex explain-state`` reads it)."""
        from .clustering import ClusterConfig
        from .pipeline import CellConfig
        from .presets import CELL
        from .sampling import SampleConfig
        from .segments import SegmentConfig
        from .training import TrainConfig

        parser.add_argument(
            "--preset",
            choices=sorted(CELL),
            default="paper",
            help="a named set of settings, applied before the options given (paper: every default, the paper's "
            "parameters; tiny: a cell in about a minute, whose proxies train 10 steps: it shows the method work, its "
            "numbers are not findings; default: paper)",
        )
        add_fields(parser, CellConfig, skip=("preference", "sample", "segment", "cluster", "proxy"), dotted="")
        parser.add_argument(
            "--preference", type=float, nargs="+", default=[0.5, 0.5], help="ω_k, e.g. 0.5 0.5 (default: 0.5 0.5)"
        )
        for cls, prefix, skip, dotted in (
            (SampleConfig, "", ("seed",), "sample."),
            (SegmentConfig, "", (), "segment."),
            (ClusterConfig, "cluster-", (), "cluster."),
        ):
            add_fields(parser, cls, prefix=prefix, skip=skip, dotted=dotted)
        from .proxies import proxy_config

        envs = ("halfcheetah", "ant", "swimmer", "mo-hopper-v5")
        add_fields(parser, TrainConfig, prefix="proxy-", per_env={e: proxy_config(e) for e in envs}, dotted="proxy.")

    if only in (None, "pla"):
        add_cell_options(pla)
    pla.add_argument("--quiet", action="store_true", help="no progress bars")
    pla.add_argument(
        "--dry-run",
        action="store_true",
        help="print every setting of the cell with where it came from (default, environment, option), the seeds "
        "derived from them and the proxies it would train, then exit without work",
    )
    pla.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="proxies (pi_k, pi_c) trained at once, one process and one torch thread each "
        "(default: the CPU count, %(default)s)",
    )
    pla.add_argument(
        "--sample-workers",
        type=int,
        default=1,
        help="processes that sample D_k, each stepping its share of the m episodes in lockstep (default: 1; D_k is "
        "the same up to floating-point noise, which the dynamics can grow)",
    )
    pla.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="where the proxies train: local processes (default) or Ray tasks (pip install 'trex-core[ray]')",
    )
    pla.add_argument(
        "--ray-address",
        default=None,
        help="address of a running Ray cluster (default: $RAY_ADDRESS, else a local Ray with --workers CPUs)",
    )

    xs = sub.add_parser(
        "explain-state",
        help="which cluster's removal changes the action at one state of D_k (a finished cell, no training)",
        description="Read a cell that `trex pla` finished (the same options key it), take the state of D_k at "
        "--episode and --step with its history window, and compare the action of pi_k with that of every pi_c and "
        "control per seed: per cluster the action change with its 95% interval, against the cluster's random "
        "removals. Prints the table and writes a figure.",
    )
    if only in (None, "explain-state"):
        add_cell_options(xs)
    xs.add_argument(
        "--run",
        default=None,
        help="a cell's run folder (runs/<env>/<ω>/seed<n>): its recorded settings instead of the cell options",
    )
    xs.add_argument("--episode", type=int, required=True, help="episode of D_k (0..m-1)")
    xs.add_argument("--step", type=int, required=True, help="step of that episode (0..its length-1)")
    xs.add_argument("--out", default=None, help="figure path (default: the cell's attribution/state_e<E>_t<t>.png)")
    run_only = xs.add_argument_group(
        "trex pla's options for how it runs: accepted, so that its command line can be "
        "reused as it is, and ignored (they do not key the cell)"
    )
    run_only.add_argument("--quiet", action="store_true", help="as trex pla's (ignored)")
    for option in ("--workers", "--sample-workers", "--backend", "--ray-address"):
        run_only.add_argument(option, default=None, help="as trex pla's (ignored)")

    show = sub.add_parser("show", help="what a run folder holds: its settings and its stages, finished or not")
    show.add_argument("--run", required=True, help="a cell's run folder (runs/<env>/<ω>/seed<n>)")

    ex = sub.add_parser(
        "expert", help="train or evaluate an expert (CAPQL, ARS or PPO -> D4MORL-style data -> MODT(P))"
    )
    exs = ex.add_subparsers(dest="expert_command", required=True)
    tr = exs.add_parser("train", help="run (or resume) the expert recipe for one environment")
    tr.add_argument("--env", default="halfcheetah", help="short name or gymnasium id (default: halfcheetah)")
    tr.add_argument("--workdir", default=None, help="run directory (default: runs/experts/<env>)")
    tr.add_argument("--ship", action="store_true", help="copy the result into trex_core/experts as the default expert")
    tr.add_argument(
        "--dataset", default=None, help="train MODT(P) on this D4MORL-layout file instead of collecting one"
    )
    tr.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="members of a PPO population (--behaviour-ppo-grid) trained at a time, one process and one torch thread "
        "each; the result does not depend on it (default: 1)",
    )
    if only in (None, "expert"):
        from .behaviour import ARSConfig, BehaviourConfig, CAPQLConfig, PPOConfig
        from .experts import RECIPES, ExpertConfig, default_config
        from .presets import EXPERT
        from .training import TrainConfig

        tr.add_argument(
            "--preset",
            choices=sorted(EXPERT),
            default="recipe",
            help="a named set of settings over the environment's recipe, applied before the options given (recipe: "
            "the recipe as it is; tiny: every budget cut, the recipe end to end in about a minute: it shows the "
            "recipe work, its expert is not one; default: recipe)",
        )

        recipes = {e: default_config(e) for e in RECIPES}
        add_fields(tr, ExpertConfig, skip=("env",), per_env=recipes, dotted="")
        add_fields(
            tr,
            BehaviourConfig,
            prefix="behaviour-",
            skip=("env",),
            per_env={e: r.behaviour for e, r in recipes.items()},
            dotted="behaviour.",
        )
        for name, cls in (("capql", CAPQLConfig), ("ars", ARSConfig), ("ppo", PPOConfig)):
            per_env = {e: getattr(r.behaviour, name) for e, r in recipes.items()}
            add_fields(tr, cls, prefix=f"behaviour-{name}-", per_env=per_env, dotted=f"behaviour.{name}.")
        modt = {e: r.modt for e, r in recipes.items()}
        halfcheetah = default_config("halfcheetah").modt
        add_fields(tr, TrainConfig, prefix="modt-", defaults=halfcheetah, per_env=modt, dotted="modt.")
    ev = exs.add_parser("eval", help="evaluate an expert across preferences: returns, Pareto-front plot, hypervolume")
    ev.add_argument("--env", default="halfcheetah", help="short name or gymnasium id (default: halfcheetah)")
    ev.add_argument("--expert", default=None, help="checkpoint (default: the shipped expert of --env)")
    ev.add_argument("--out", default=None, help="output folder (default: runs/experts/<env>/eval)")
    ev.add_argument(
        "--preferences",
        nargs="+",
        default=None,
        metavar="W1,W2",
        help="preferences to evaluate, e.g. 0.1,0.9 0.3,0.7 (default: --eval-points evenly spaced)",
    )
    ev.add_argument(
        "--hv-ref",
        nargs="+",
        type=float,
        default=None,
        metavar="R",
        help="reference point of the hypervolume, one value per objective (default: the origin for the paper's "
        "environments, as PEDA; else each objective's minimum over the evaluated returns minus 10%% of its range)",
    )
    ev.add_argument(
        "--falls-to-card",
        action="store_true",
        help="also measure how the expert fares under the cells' sampling of D_k (25 episodes at each of the "
        "paper's preferences, ε = 0.05: how many end early), write sampling_falls.csv and keep it in the expert's "
        "card where the card lacks it (a card written by `trex expert train` has it)",
    )
    if only in (None, "expert"):
        add_fields(ev, ExpertConfig, skip=("env", "n_trajectories", "dataset_seed"))
    p.pla = pla  # --dry-run and --preset ask which of its options were given
    p.explain_state = xs
    p.expert_train = tr
    return p


def given_options(argv: list[str], command: str = "pla") -> dict[str, str]:
    """The destinations of the options that ``argv`` gives explicitly (not left at their defaults), each with the
    spelling it was given by (``--sample.m`` or ``--m``); ``command``: the subparser's attribute of
    :func:`build_parser` (``pla``, ``explain_state``, ``expert_train``)."""
    parser, unset = (
        build_parser(command.replace("_", "-").removesuffix("-train")),
        object(),
    )  # not a string: argparse would convert a string default
    dests = vars(parser.parse_args(argv))
    getattr(parser, command).set_defaults(**{d: unset for d in dests})
    given = {d for d, v in vars(parser.parse_args(argv)).items() if v is not unset} - {"command"}
    typed = {a.split("=")[0] for a in argv if a.startswith("--")}
    spelling = {a.dest: s for a in getattr(parser, command)._actions for s in a.option_strings if s in typed}
    return {d: spelling.get(d, "--" + d.replace("_", "-")) for d in sorted(given)}


def one_line_warning(message, category, filename, lineno, line=None) -> str:
    """A warning as the command line prints it: one plain line, without the source line Python adds."""
    return "trex: warning: " + " ".join(str(message).split()) + "\n"


def main(argv=None) -> int:
    import warnings

    warnings.formatwarning = one_line_warning
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), "")
    args = build_parser(command if command in COMMANDS else "").parse_args(argv)
    from .artifacts import ArtifactError
    from .experts import commands as expert_commands

    try:
        if args.command == "pla":
            return _pla(args, given_options(argv))
        if args.command == "explain-state":
            return _explain_state(args, given_options(argv, "explain_state"))
        if args.command == "show":
            return _show(args)
        if args.command == "expert" and args.expert_command == "train":
            return expert_commands.train(args, given_options(argv, "expert_train"))
        return expert_commands.evaluate(args)
    except (ValueError, FileNotFoundError, ArtifactError) as e:
        print(f"trex: error: {e}", file=sys.stderr)
        return 2


def _cell(args, options: Collection[str] = frozenset()):
    """The CellConfig the command line's cell options give, checked; ``options``: those given explicitly, which
    ``--preset``'s settings do not replace (and a policy cell encodes with the model-free features unless
    ``--encoder transformer`` asks for what it lacks)."""
    from . import presets, proxies
    from .clustering import ClusterConfig
    from .pipeline import CellConfig
    from .sampling import SampleConfig
    from .segments import SegmentConfig
    from .training import TrainConfig

    cfg = collect(
        args,
        CellConfig,
        preference=tuple(args.preference),
        sample=collect(args, SampleConfig),
        segment=collect(args, SegmentConfig),
        cluster=collect(args, ClusterConfig, "cluster_"),
        proxy=dataclasses.replace(proxies.proxy_config(args.env), **given(args, "proxy_", TrainConfig)),
    )
    said = sources(options)
    cfg = presets.apply(cfg, {k: v for k, v in presets.preset(args.preset).items() if k not in said})
    if cfg.policy and "encoder" in options and cfg.encoder == "transformer":
        raise ValueError(
            f"--encoder transformer with --policy {cfg.policy}: a policy that is not a MODT(P) has no transformer to "
            "encode its sub-trajectories with; expected --encoder features (a policy cell's default)"
        )
    if cfg.policy:
        cfg = dataclasses.replace(cfg, encoder="features")
    cfg.validate()
    return cfg


def _explain_state(args, options: Collection[str] = frozenset()) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    from . import cache, explain
    from .pipeline import load_cell
    from .runs import config_of, holdings

    cfg = config_of(Path(args.run)) if args.run else _cell(args, options)
    try:
        cell = load_cell(cfg)
    except cache.NotComputed as e:
        held = holdings(cfg.directory) if cfg.directory.is_dir() else {}
        what = ", ".join(f"{k} ({n} finished)" for k, n in held.items()) or "nothing"
        raise ValueError(
            f"{e}; its folder holds {what}: run `trex pla` with the same options first, or point at a finished run "
            "with --run"
        ) from None
    table = explain.explain_state(cell, args.episode, args.step)
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        print(table.round(4).to_string(index=False))
    out = Path(args.out or cell.directory / "attribution" / f"state_e{args.episode}_t{args.step}.png")
    out.parent.mkdir(parents=True, exist_ok=True)
    explain.figure(table, f"episode {args.episode}, step {args.step}").savefig(out, dpi=120)
    print(f"wrote {out}")
    return 0


def _show(args) -> int:
    """``trex show --run DIR`` (:func:`trex_core.runs.describe`)."""
    from .runs import describe

    print(describe(Path(args.run)))
    return 0


def _pla(args, options: Collection[str] = frozenset()) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    from . import attribution, envs, plots
    from .pipeline import run_cell

    cfg = _cell(args, options)
    if args.dry_run:
        from .actors import load
        from .resolved import planned, resolved
        from .runs import folder

        where = folder(cfg, load(cfg.policy, cfg.spec)[1] if cfg.policy else None)
        from .presets import preset

        said = sources(options)
        said |= {k: f"preset {args.preset}" for k in preset(args.preset) if k not in said}
        if cfg.policy and "encoder" not in said:
            said["encoder"] = "--policy (a policy that is not a MODT(P) has no transformer)"
        with pd.option_context("display.max_rows", 200, "display.width", 200, "display.max_colwidth", 80):
            print(resolved(cfg, said).to_string(index=False))
        print(f"\nwould train: {planned(cfg)}\nunder {where}; nothing was computed (--dry-run)")
        return 0
    res = run_cell(
        cfg,
        progress=not args.quiet,
        workers=args.workers,
        sample_workers=args.sample_workers,
        backend=args.backend,
        ray_address=args.ray_address,
    )
    out = res.directory / "attribution"
    plots.pca(res.clusters).savefig(out / "pca.png", dpi=120)
    plots.silhouette(res.clusters).savefig(out / "silhouette.png", dpi=120)
    plots.tradeoff_planes(res.table).savefig(out / "tradeoff.png", dpi=120)
    with pd.option_context("display.width", 250, "display.max_columns", 30, "display.max_colwidth", 40):
        print(attribution.interval_table(res.table, names=envs.objective_names(cfg.env)).to_string(index=False))
    print(
        "\nmean [95% interval] over the proxy seeds; 'beyond control': what moves more than removing as much "
        "random data does (trex_core.statistics)"
    )
    print(f"\nk = {res.clusters.k} (silhouette {res.clusters.silhouette.max():.3f})")
    table = "table.csv" if cfg.proxy_method == "retrain" else f"table-{cfg.proxy_method}.csv"
    print(f"wrote {out}/{table}, pca.png, silhouette.png, tradeoff.png")
    print("stage wall times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in res.timings.items()))
    if res.reused:
        said = ", ".join(n if r == "all" else f"{n} ({r})" for n, r in res.reused.items())
        print(f"resumed: {said} read from {res.directory} (their wall times are those of the run that computed them)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
