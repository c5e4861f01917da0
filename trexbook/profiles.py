"""The book's profiles: the settings of every cell under full, quick and smoke, and the notebooks' access to them.

* ``full``: the paper's parameters (m=25, ε=0.05, T=500, l=20, α=5, k in 3..10)
  and the default proxy budget, seeds and controls (``CellConfig``); the committed book is built with it;
* ``quick``: the same pipeline at a small budget, to check a change end to end (m=8 episodes of T=250, k=3,
  50 proxy steps, 2 proxy seeds, 1 control per cluster, 2 report episodes; the cells run two at a time; the
  stability chapter re-samples the clusters only): its proxies are far from the expert, so its numbers are not
  findings;
* ``smoke``: tiny budgets for CI (seconds per cell).

A notebook reads its cell through :func:`cell_config` and the summary chapters read every cell's record with
:func:`load_cells` (read only: a summary never recomputes a cell, and needs no cache).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import pandas as pd

from trex_core import envs, paper, presets
from trex_core.pipeline import CellConfig
from trex_core.resolved import resolved


@dataclass(frozen=True)
class Profile:
    """One of the book's profiles: what its cells are and how much its chapters sample."""

    name: str
    """full, quick or smoke."""
    settings: dict
    """Its cells' settings by their dotted names (:mod:`trex_core.presets`: the names ``--dry-run`` prints and
    ``trex pla --preset`` sets); what it does not name is the cell's default or its environment's proxy."""
    stability: int
    """Extra sampling seeds of the stability chapter's re-sampling of the clusters (D_k, sub-trajectories,
    embeddings and clusters only: seconds a seed)."""
    samples: tuple
    """(n, preferences): the samples of D_k (sampling seeds 0..n-1) the paper's cells are attributed on, and at
    which of the paper's preferences the samples after seed 0 are drawn (None: all three); a claim is judged over
    them (:func:`trexbook.claims.over_samples`). Seed 0 is the cell's page; the others are records only."""
    validation: dict
    """The settings of the validation's two methods on the same cells (warm starts against retraining, the
    reference), by their dotted names over the profile's own: under the full profile those of the book's first
    round, on which the validation was computed (N = 3 proxy seeds, R = 3 random removals per cluster, 10 report
    episodes, the first proxy), whatever its headline cells use."""
    validation_experts: dict = field(default_factory=dict)
    """{env: the expert's file} of the validation's cells where it is not the shipped expert: under the full profile
    HalfCheetah's and Swimmer's first experts (their validation was computed before the experts that trade off like
    the paper's shipped)."""


#: the checkout: the book's runs go to ``ROOT/runs/<profile>``
ROOT = Path(__file__).resolve().parents[1]
#: the first experts of HalfCheetah and Swimmer, which the book's first round explained (kept beside their records)
FIRST_EXPERTS = {env: ROOT / "records" / "experts" / f"{env}-first" / f"{env}.pt" for env in ("halfcheetah", "swimmer")}

#: the book's profiles; the smoke profile re-samples the (0.5, 0.5) cells only, to keep the tests short. The full
#: profile's cells use the design the method page's frontier chose (N = 6 proxy seeds, R = 3 random removals per
#: cluster), 30 report episodes (so that they stay under a third of a seed mean's variance in every environment)
#: and the cheaper proxy (its final block at the state tokens alone, its steps in bfloat16: ``benchmarks/proxy.py
#: --compare``); the validation keeps the first round's settings and experts, on which it was computed
BOOK: dict[str, Profile] = {
    "full": Profile(
        "full",
        {
            "proxy_seeds": 6,
            "controls": 3,
            "report_episodes": 30,
            "proxy.final_rows": "states",
            "proxy.precision": "bfloat16",
        },
        4,
        (3, None),
        {
            "proxy_seeds": 3,
            "controls": 3,
            "report_episodes": 10,
            "proxy.final_rows": "all",
            "proxy.precision": "float32",
        },
        FIRST_EXPERTS,
    ),
    "quick": Profile(
        "quick",
        {
            "sample.m": 8,
            "sample.T": 250,
            "cluster.k_min": 3,
            "cluster.k_max": 3,
            "cluster.n_init": 4,
            "proxy.steps": 50,
            "proxy.eval_every": 25,
            "proxy.select_episodes": 1,
            "proxy.warmup": 10,
            "report_episodes": 2,
            "proxy_seeds": 2,
            "controls": 1,
        },
        2,
        (2, None),
        {},
    ),
    "smoke": Profile("smoke", presets.CELL["tiny"], 1, (2, ((0.5, 0.5),)), {}),
}
#: the records' label of the book's first round (its first experts: HalfCheetah's and Swimmer's before they were
#: rebuilt to trade off like the paper's), kept readable beside the book's own (the claims chapter compares them)
FIRST_ROUND = "retrain-N3-R3"

#: each profile's part, by name (what the notebooks and the batch's keys read)
PROFILES = {n: p.settings for n, p in BOOK.items()}
STABILITY = {n: p.stability for n, p in BOOK.items()}
SAMPLES = {n: p.samples for n, p in BOOK.items()}
VALIDATION = {n: p.validation for n, p in BOOK.items()}


def get(profile: str | Profile | None = None) -> Profile:
    """The profile: a :class:`Profile` as it is, else :func:`profile_name`'s."""
    return profile if isinstance(profile, Profile) else BOOK[profile_name(profile)]


def proxy_workers(profile: str | None = None, workers: int | None = None) -> int:
    """Proxies trained at once in a cell: ``workers`` if given, else $TREX_PROXY_WORKERS, else one per CPU
    (smoke: 1, its trainings are tiny). :func:`run` sets the variable to 1 when it runs cells in parallel."""
    if workers is not None:
        return workers
    if os.environ.get("TREX_PROXY_WORKERS"):
        return int(os.environ["TREX_PROXY_WORKERS"])
    return 1 if profile_name(profile) == "smoke" else os.cpu_count() or 1


def cell_workers(profile: str | None = None, workers: int | None = None) -> int:
    """Cells run at once by :func:`run`: ``workers`` if given, else one per CPU for the quick and smoke profiles
    (whose cells are short and leave cores idle while a notebook starts, renders and plots) and 1 for the full
    profile (its cells already keep every core busy with their proxy workers)."""
    if workers is not None:
        return workers
    return 1 if profile_name(profile) == "full" else (os.cpu_count() or 1)


def profile_name(name: str | Profile | None = None) -> str:
    """The profile's name: the argument's, else $TREX_PROFILE, else 'smoke' (what nbval runs)."""
    if isinstance(name, Profile):
        return name.name
    name = name or os.environ.get("TREX_PROFILE", "smoke")
    if name not in PROFILES:
        raise ValueError(f"unknown profile {name!r}; expected one of {sorted(PROFILES)}")
    return name


#: the nested settings a notebook's flat override names reach (``m``: ``sample.m``; ``proxy_steps``: ``proxy.steps``)
FLAT = {"sample": ("m", "epsilon", "T"), "segment": ("l", "alpha"), "cluster": ("k_min", "k_max", "n_init")}


def _path(key: str) -> str:
    """The setting a flat override name sets: ``sample.m``, ``proxy.steps``, ``report_episodes``."""
    part = next((part for part, names in FLAT.items() if key in names), None)
    if part:
        return f"{part}.{key}"
    if key in {f.name for f in fields(CellConfig)}:  # proxy_seeds, proxy_method: the cell's own
        return key
    return f"proxy.{key.removeprefix('proxy_')}" if key.startswith("proxy_") else key


def scratch(profile: str) -> Path:
    """The folder a profile's runs go under (``<it>/runs/<profile>``): the checkout, or for a profile other than the
    full one ``$TREX_SCRATCH`` when that is set (the test suite's scratch folder, :func:`trexbook.records.root`)."""
    where = os.environ.get("TREX_SCRATCH")
    return Path(where) if where and profile != "full" else ROOT


def cell_config(env: str, preference, profile: str | None = None, seed: int = 0, **overrides) -> CellConfig:
    """The CellConfig of one book cell under a profile; ``overrides`` (not None) replace single fields.

    Keys of the nested settings are given flat: m, epsilon, T, l, alpha, k_min, k_max, proxy_steps, ...
    """
    name = profile_name(profile)
    base = CellConfig(env=env, preference=tuple(preference), seed=seed, runs=str(scratch(name) / "runs" / name))
    cfg = presets.apply(base, PROFILES[name])
    given = {_path(key): value for key, value in overrides.items() if value is not None}
    unknown = sorted(set(given) - presets.names(cfg))
    if unknown:
        raise ValueError(f"unknown cell setting {unknown[0]!r}")
    return presets.apply(cfg, given)


def settings(env: str, preference, profile: str | None = None, seed: int = 0, **overrides) -> pd.DataFrame:
    """Every setting of a book cell with where it came from: the notebook's overrides, the profile, the
    environment's proxy, or the default (:func:`trex_core.pipeline.resolved`)."""
    name = profile_name(profile)
    given = {"runs": f"profile {name}"} | dict.fromkeys(PROFILES[name], f"profile {name}")
    given |= {_path(key): "notebook override" for key, value in overrides.items() if value is not None}
    return resolved(cell_config(env, preference, profile, seed, **overrides), given)


def sampled(profile: str | None = None, seed: int = 0) -> list[tuple[str, tuple]]:
    """The paper's cells (env, preference) attributed on sample ``seed`` of D_k under ``profile`` (:data:`SAMPLES`)."""
    n, prefs = SAMPLES[profile_name(profile)]
    if not 0 <= seed < n:
        return []
    return [(env, w) for env in paper.ENVS for w in paper.PREFERENCES if seed == 0 or prefs is None or w in prefs]


def validation_configs(env: str, preference, profile: str | None = None) -> dict[str, CellConfig]:
    """The two cells the validation compares at one of the paper's cells: {"retrain": ..., "warm-start": ...}, the
    same D_k, clusters and controls (:data:`VALIDATION`)."""
    book = get(profile)
    base = presets.apply(cell_config(env, preference, book.name), book.validation)
    expert = book.validation_experts.get(env)
    base = replace(base, expert=str(expert)) if expert else base
    return {m: replace(base, proxy_method=m) for m in ("retrain", "warm-start")}


def samples(profile: str | None = None) -> list[tuple[str, tuple, int]]:
    """(env, preference, sampling seed) of every recorded attribution the summary chapters read: the nine paper
    cells on each of the profile's samples of D_k (seed 0's is computed by the cell's page)."""
    return [(env, w, s) for s in range(SAMPLES[profile_name(profile)][0]) for env, w in sampled(profile, s)]


def load_cell(env: str, preference, profile: str | None = None):
    """The caches of one of the book's cells, read only (:func:`trex_core.pipeline.load_cell`: D_k, its
    sub-trajectories, every proxy's returns), for a page that needs more than the cell's record (its motion, its
    frames); a cell that was not run raises :class:`trex_core.cache.NotComputed` naming it."""
    from trex_core.pipeline import load_cell as _load

    return _load(cell_config(env, preference, profile))


def load_record(env: str, preference, profile: str | None = None, seed: int = 0, **overrides):
    """The record of one of the book's cells (:mod:`trexbook.records`), read only: a cell whose record is missing
    or stale raises :class:`trex_core.cache.NotComputed` naming it."""
    from . import records

    return records.load(cell_config(env, preference, profile, seed, **overrides), profile_name(profile))


def load_cells(profile: str | None = None, seed: int = 0) -> dict:
    """The records of the book's paper cells on sample ``seed`` of D_k (seed 0: all nine; :func:`sampled`), read
    only: {(env, "w1;w2"): :class:`trexbook.records.CellRecord`}, in the book's order (the key is the form the
    tables' ``preference`` column and :func:`trexbook.claims.check` use)."""
    return {(env, paper.tag(w)): load_record(env, w, profile, seed) for env, w in sampled(profile, seed)}


def recorded_cells(profile: str | None = None, seed: int = 0) -> tuple[dict, list[tuple[str, str]]]:
    """The records of :func:`load_cells` that exist and are current, and the cells ((env, "w1;w2")) that are not
    (for a page that shows what is there and says what is missing)."""
    from trex_core.cache import NotComputed

    have, missing = {}, []
    for env, w in sampled(profile, seed):
        try:
            have[(env, paper.tag(w))] = load_record(env, w, profile, seed)
        except NotComputed:
            missing.append((env, paper.tag(w)))
    return have, missing


def recorded_samples(profile: str | None = None) -> dict[int, tuple[dict, list[tuple[str, str]]]]:
    """:func:`recorded_cells` on every sample of D_k the profile attributes: {sampling seed: (the records that
    exist and are current, the cells that are not)}."""
    return {s: recorded_cells(profile, seed=s) for s in range(SAMPLES[profile_name(profile)][0])}


def recorded_both_ways(profile: str | None = None) -> tuple[dict, dict, pd.DataFrame, list[str]]:
    """The validation's records (:func:`validation_configs`) of the nine cells: the retrained and the warm-started
    tables of the cells recorded both ways ({(env, "w1;w2"): table} each), their proxies' training seconds per
    method (one row per cell, each method from its own record) and the titles of the cells that are not."""
    from . import records

    name, ref, new, cost, missing = profile_name(profile), {}, {}, [], []
    for env in paper.ENVS:
        for w in paper.PREFERENCES:
            cfgs = validation_configs(env, w, profile)
            if not all(records.current(c, name) for c in cfgs.values()):
                missing.append(cell_title(env, w))
                continue
            a, b = (records.load(cfgs[m], name) for m in ("retrain", "warm-start"))
            ref[(env, paper.tag(w))], new[(env, paper.tag(w))] = a.table, b.table
            seconds = {"retrain": a.training_seconds["retrain"], "warm-start": b.training_seconds["warm-start"]}
            cost.append({"cell": cell_title(env, w), **seconds})
    return ref, new, pd.DataFrame(cost, columns=["cell", "retrain", "warm-start"]), missing


def cell_title(env: str, w) -> str:
    """A cell page's title (its heading, the browser's title, the table of contents and the previous/next links):
    the body's display name without "MO-", and ω (:func:`omega`)."""
    name = envs.display_name(env).removeprefix("MO-")
    return f"{name}, ω = {omega(w)}"


def omega(w) -> str:
    """A preference as a reader writes it: (0.25, 0.75), thirds as 1/3 (not 0.3333333333333333)."""
    from fractions import Fraction

    def part(x: float) -> str:
        f = Fraction(float(x)).limit_denominator(12)
        return f"{f.numerator}/{f.denominator}" if f.denominator not in (1, 2, 4, 5, 10) else f"{float(x):g}"

    return f"({', '.join(part(x) for x in w)})"


def pref_tag(w) -> str:
    return "-".join(f"{x:g}" for x in w)


#: the cells beyond the paper: environment -> preferences (three objectives: the centre and two that favour one)
BEYOND = {"mo-hopper-v5": [(1 / 3, 1 / 3, 1 / 3), (0.6, 0.2, 0.2), (0.2, 0.2, 0.6)]}
#: the own-policy chapter's policy, a PPO policy that is not a Decision Transformer (``module:function``, as
#: ``trex pla --policy`` takes it), explained in its environment at its preference
OWN_POLICY = "trex_core.experts.registry:behaviour_policy"
OWN_POLICY_CELL = ("ant", (0.5, 0.5))


def own_policy_config(profile: str | None = None, **overrides) -> CellConfig:
    """The own-policy chapter's cell: :data:`OWN_POLICY` at :data:`OWN_POLICY_CELL`, its sub-trajectories encoded
    with the model-free features (there is no transformer to encode with); ``overrides`` as :func:`cell_config`'s."""
    return cell_config(*OWN_POLICY_CELL, profile, policy=OWN_POLICY, encoder="features", **overrides)


def backend() -> tuple[str, str | None]:
    """The proxies' backend and Ray address a notebook uses: ``$TREX_BACKEND`` (process or ray), ``$RAY_ADDRESS``."""
    return os.environ.get("TREX_BACKEND", "process"), os.environ.get("RAY_ADDRESS")
