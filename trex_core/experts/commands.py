"""``trex expert train`` and ``trex expert eval``: the expert commands of the command line (:mod:`trex_core.cli`
builds their options from the recipe's settings dataclasses)."""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Collection
from pathlib import Path

from ..options import collect, given


def config(args, options: Collection[str] = frozenset()):
    """The environment's recipe (:data:`trex_core.experts.recipe.RECIPES`) with what the command line gives: its
    ``--preset`` first, then ``options`` (the destinations given explicitly, which the preset does not replace)."""
    from .. import presets
    from ..behaviour import BehaviourConfig
    from ..training import TrainConfig
    from .recipe import ExpertConfig, default_config

    recipe = default_config(args.env)
    base = recipe.behaviour

    parts = {
        n: dataclasses.replace(getattr(base, n), **given(args, f"behaviour_{n}_", type(getattr(base, n))))
        for n in ("capql", "ars", "ppo")
    }
    top = {"learner": base.learner, "seed": base.seed, **given(args, "behaviour_", BehaviourConfig)}
    behaviour = BehaviourConfig(**{**top, "env": args.env, **parts})
    modt = dataclasses.replace(recipe.modt, **given(args, "modt_", TrainConfig))
    chosen = {k: v for k, v in given(args, "", ExpertConfig).items() if k != "env"}
    cfg = dataclasses.replace(recipe, **chosen, behaviour=behaviour, modt=modt)
    settings = presets.expert_preset(getattr(args, "preset", "recipe"), recipe)
    return presets.apply(cfg, {k: v for k, v in settings.items() if k.replace(".", "_") not in options})


def train(args, options: Collection[str] = frozenset()) -> int:
    from .. import envs, experts

    envs.resolve(args.env)
    if args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs}: expected a positive number of processes")
    cfg = config(args, options)
    cfg.check()
    workdir = Path(args.workdir or f"runs/experts/{envs.short_name(args.env)}")
    if args.dataset:
        experts.load_d4morl(args.dataset)  # fail early on a bad file
        workdir.mkdir(parents=True, exist_ok=True)
    model, info = experts.train_expert(cfg, workdir, dataset=args.dataset, jobs=args.jobs)
    print(_format_eval(info))
    print(f"expert: {workdir / info['expert_checkpoint']} (card: {workdir / 'card.json'})")
    if args.ship:
        print(f"shipped as {experts.ship(workdir, args.env)}")
    return 0


def evaluate(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from .. import artifacts, envs, experts, plots
    from ..behaviour import learner_label
    from .evaluation import objectives

    n_obj = envs.spec(args.env).n_obj
    if args.hv_ref is not None and len(args.hv_ref) != n_obj:
        raise ValueError(
            f"--hv-ref {args.hv_ref} has {len(args.hv_ref)} entries; {envs.resolve(args.env)} has {n_obj} objectives"
        )
    cfg = collect(args, experts.ExpertConfig, env=args.env)
    cfg.check()
    path = Path(args.expert) if args.expert else experts.default_path(args.env)
    model = experts.load(path, args.env, check_body=False)
    try:  # evaluating an expert on another body is allowed (it is how the body's effect is measured), but loudly
        envs.check_body(experts.recorded_body(path), args.env, f"expert {path}")
    except ValueError as e:
        print(f"WARNING: {e}\nWARNING: the returns below are on {envs.resolve(args.env)}'s body", file=sys.stderr)
    out = Path(args.out or f"runs/experts/{envs.short_name(args.env)}/eval")
    out.mkdir(parents=True, exist_ok=True)
    prefs = [[float(x) for x in p.split(",")] for p in args.preferences] if args.preferences else None
    table = experts.evaluate_expert(model, cfg, preferences=prefs)
    table.to_csv(out / "evaluation.csv", index=False)
    front = table[~table.paper][objectives(table)].values
    ref = experts.reference_point(args.env, front) if args.hv_ref is None else args.hv_ref
    hv = experts.hypervolume(front, ref)
    points = {"expert (MODT(P))": table[objectives(table)].values}
    card_path = path.with_suffix(".json")
    if card_path.exists():  # the expert's card has the behaviour policy and the dataset it was distilled from
        import numpy as np
        import pandas as pd

        card = artifacts.load_json(card_path)
        points["dataset (behaviour, stochastic)"] = np.array(card["dataset"]["returns"])
        if "behaviour_evaluation" in card:
            behaviour = pd.DataFrame(card["behaviour_evaluation"])
            points[f"behaviour {learner_label(card)}"] = behaviour[objectives(behaviour)].values
    if args.falls_to_card:
        _falls_to_card(model, args.env, out, card_path)
    title = f"{envs.display_name(args.env)}: hypervolume {hv:.4g}"
    plots.front_planes(points, title=title).savefig(out / "front.png", dpi=120)
    print(table.to_string(index=False, float_format="{:.2f}".format))
    print(
        f"hypervolume (reference point {[round(float(x), 3) for x in ref]}): {hv:.6g}; "
        f"wrote {out}/evaluation.csv and front.png"
    )
    return 0


def _falls_to_card(model, env: str, out: Path, card_path: Path) -> None:
    """``--falls-to-card``: the expert under the cells' sampling (:func:`evaluation.sampling_falls`) written to
    ``out/sampling_falls.csv`` and kept in its card where the card has none (a measurement the card lacks is added;
    one it holds is never replaced)."""
    from .. import artifacts
    from .evaluation import sampling_falls

    falls = sampling_falls(model, env, progress=True)
    falls.to_csv(out / "sampling_falls.csv", index=False)
    print(falls.to_string(index=False, float_format="{:g}".format))
    if not card_path.exists():
        print(f"{card_path} does not exist: the falls are in {out}/sampling_falls.csv only")
        return
    card = artifacts.load_json(card_path)
    if "sampling_falls" in card:
        print(f"{card_path} already keeps its sampling falls: left as it is")
        return
    try:
        artifacts.save_json(card_path, {**card, "sampling_falls": falls.to_dict(orient="records")})
    except OSError as e:
        raise SystemExit(f"trex: error: cannot write the falls into {card_path}: {e.strerror or e}") from None
    print(f"kept them in {card_path}")


def _format_eval(info: dict) -> str:
    import pandas as pd

    t = pd.DataFrame(info["evaluation"])
    return t.to_string(index=False, float_format="{:.2f}".format) + f"\nhypervolume: {info['hypervolume']}"
