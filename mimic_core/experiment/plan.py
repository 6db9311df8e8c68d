"""What each experiment compares: its rows (variants), the head each is scored on, and the scales.

An experiment is a list of :class:`Variant` rows. An analytic baseline (``cv``,
``goal-line``) needs no training; every other row is a policy trained on the
catalog's train split with one :class:`~mimic_core.train.loop.TrainConfig`
built from the :class:`Scale` and the row's changes (architecture, trained
heads, relighting, corrective expansions), predicted on the test split (regular
and recovery samples) and scored on one head.

- ``main`` (the paper's Tab. I on regular samples, Tab. II on recovery): CV,
  goal line, ViNT*, CityWalker*, MIMIC, all trained on the same data without
  expansion (the data rows show what expansion adds); plus the pretrained
  GNM, ViNT, NoMaD, MBRA and CityWalker rows, which need weights this toolkit
  does not have (:data:`PRETRAINED_ROWS`).
- ``heads`` (Tab. III): MIMIC trained with the query-free head only (scored on
  QF), head S only (scored on S), head L only (its final modes), I+S+M+L and
  I+S+M+L+QF (the final modes).
- ``data`` (Tab. IV): no expansion, sensor augmentation (relit history),
  corrective expansion (``mimic expand`` samples mixed in), both.

Rows with the same training settings share one run (the MIMIC row of ``main``
is the I+S+M+L+QF row of ``heads`` and the no-expansion row of ``data``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from mimic_core.errors import ConfigError
from mimic_core.train.config import TRAIN_DEFAULTS


@dataclass(frozen=True)
class Variant:
    """One row. ``baseline``: an analytic baseline's name (no training); else ``model``: model
    config overrides, ``relight``/``expansions``: the data changes; ``head``: the head scored."""

    name: str
    key: str
    baseline: str | None = None
    model: dict = field(default_factory=dict)
    head: str = "final"
    relight: bool = False
    expansions: bool = False
    #: online corrections: the key of the row whose trained run drives the collection routes and is
    #: fine-tuned on its own relabelled states (:mod:`mimic_core.eval.closed_loop.online`)
    online_from: str | None = None
    #: online rows: :class:`~mimic_core.eval.closed_loop.online.CollectConfig` fields their collections
    #: set (``{"expert_yields": True}``)
    collect: dict = field(default_factory=dict)
    #: run only when ``--rows`` names it (a variant of the method beside the paper's rows)
    optional: bool = False

    @property
    def trained(self) -> bool:
        return self.baseline is None


MIMIC = Variant("MIMIC", "mimic")
HISTORY_GRID = {"coarse_grid": 4}  # the cpu-small-hg preset's change
NARROW_HISTORY_GRID = {"coarse_grid": 4, "coarse_grid_channels": 8}  # the cpu-small-hg8 preset's change
EXPERT_YIELDS = {"expert_yields": True}  # collect-online --expert-yields
OBSERVED_EXPERT = {"expert_foresight": "observed"}  # collect-online --expert-foresight observed
EVERY_ROUTE_CROSSED = {"crossing_share": 1.0}  # collect-online --crossing-share 1: twice the crossers met


def _online_variant(name: str, key: str, base: str, collect: dict | None = None, model: dict | None = None) -> Variant:
    """An optional online row: ``base``'s run fine-tuned on its own drives, collected with ``collect``."""
    return Variant(
        name,
        key,
        expansions=True,
        model=dict(model or {}),
        online_from=base,
        collect=dict(collect or {}),
        optional=True,
    )


def _optional_pair(what: str, suffix: str, model: dict) -> tuple[Variant, Variant]:
    """The corrective and online rows with a model change, ``corrective-<suffix>`` and ``online-<suffix>``."""
    base = Variant(
        f"MIMIC + corrective expansion, {what}", f"corrective-{suffix}", expansions=True, model=model, optional=True
    )
    return base, _online_variant(
        f"MIMIC + online corrections, {what} (privileged)", f"online-{suffix}", base.key, model=model
    )


EXPERIMENTS: dict[str, tuple[Variant, ...]] = {
    "main": (
        Variant("CV", "cv", baseline="cv"),
        Variant("Goal line", "goal-line", baseline="goal-line"),
        Variant("ViNT*", "vint", model={"architecture": "vint"}),
        Variant("CityWalker*", "citywalker", model={"architecture": "citywalker"}),
        MIMIC,
    ),
    "heads": (
        Variant("QF only", "heads-qf", model={"loss_heads": ["QF"]}, head="QF"),
        Variant("S only", "heads-s", model={"loss_heads": ["S"]}, head="S"),
        Variant("L only", "heads-l", model={"loss_heads": ["L"]}),
        Variant("I+S+M+L", "heads-isml", model={"loss_heads": ["I", "S", "M", "L"]}),
        Variant("I+S+M+L+QF", "mimic"),
    ),
    "data": (
        Variant("No expansion", "mimic"),
        Variant("Sensor augmentation", "relight", relight=True),
        Variant("Corrective expansion", "corrective", expansions=True),
        Variant("Both", "relight-corrective", relight=True, expansions=True),
    ),
    # Tab. V: the same rows drive the closed-loop simulator's routes (:mod:`.closed_loop`)
    "closed-loop": (
        Variant("CV", "cv", baseline="cv"),
        Variant("Goal line", "goal-line", baseline="goal-line"),
        Variant("ViNT*", "vint", model={"architecture": "vint"}),
        Variant("CityWalker*", "citywalker", model={"architecture": "citywalker"}),
        Variant("MIMIC, no expansion", "mimic"),
        Variant("MIMIC + sensor augmentation", "relight", relight=True),
        Variant("MIMIC + corrective expansion", "corrective", expansions=True),
        Variant("MIMIC + both", "relight-corrective", relight=True, expansions=True),
        # the reference the paper's method suggests: what the policy's own states, relabelled, would give
        Variant("MIMIC + online corrections (privileged)", "online", expansions=True, online_from="corrective"),
        *_optional_pair("history grid", "hg", HISTORY_GRID),  # the cpu-small-hg history (4 x 4 patch grid)
        # the online row whose collections let the expert drive where it yields (waiting and setting off)
        _online_variant(
            "MIMIC + online corrections, expert yields (privileged)", "online-ey", "corrective", EXPERT_YIELDS
        ),
        # both: the history grid, collected with the expert driving where it yields
        _online_variant(
            "MIMIC + online corrections, history grid, expert yields (privileged)",
            "online-hg-ey",
            "corrective-hg",
            EXPERT_YIELDS,
            HISTORY_GRID,
        ),
        # and with the narrower grid (cpu-small-hg8: each cell squeezed to 8 channels)
        *_optional_pair("narrow history grid", "hg8", NARROW_HISTORY_GRID),
        # labelled by an expert that yields on what the robot could see (people's motion now), not their future
        _online_variant(
            "MIMIC + online corrections, observed expert (privileged)", "online-obs", "corrective", OBSERVED_EXPERT
        ),
        # the released recipe with twice the routes a round: twice the crossing people met (about 13 per 40 routes)
        _online_variant(
            "MIMIC + online corrections, 80 routes a round (privileged)", "online-r80", "corrective", {"routes": 80}
        ),
        # the released recipe with someone crossing on every collection route (half of them by default)
        _online_variant(
            "MIMIC + online corrections, a crosser on every route (privileged)",
            "online-x",
            "corrective",
            EVERY_ROUTE_CROSSED,
        ),
        # and labelled by the observed expert
        _online_variant(
            "MIMIC + online corrections, observed expert, a crosser on every route (privileged)",
            "online-obs-x",
            "corrective",
            {**OBSERVED_EXPERT, **EVERY_ROUTE_CROSSED},
        ),
        # and that expert driving where it yields: waiting and setting off when what it sees says so
        _online_variant(
            "MIMIC + online corrections, observed expert yields (privileged)",
            "online-obs-ey",
            "corrective",
            {**OBSERVED_EXPERT, **EXPERT_YIELDS},
        ),
    ),
}

#: the paper's pretrained rows: their weights cannot be had here, so the table says so
PRETRAINED_ROWS = ("GNM", "ViNT", "NoMaD", "MBRA", "CityWalker")
PRETRAINED_NOTE = "pretrained weights not available here"

#: subsets each experiment reports (the paper's tables: Tab. I regular, Tab. II recovery, ...)
SUBSETS = ("regular", "recovery")
#: table columns
COLUMNS = ("minADE_1s", "minFDE_1s", "mAP", "L2_1s", "L2_2s")


@dataclass(frozen=True)
class Scale:
    """Data and training sizes of one scale.

    Data: ``logs`` simulated logs of ``seconds`` each at ``size`` (w, h) pixels from ``sim_seed``
    (or the user's logs), curated keeping ``straight_keep`` of the straight samples (the paper's
    balancing keeps 0.35; on a few minutes of log every sample counts). Training: ``preset`` with
    ``model`` overrides, ``max_steps`` of
    ``batch_size``, peak ``lr``, uniform sample weights; predictions on the test split with
    recovery samples shifted by +/- ``alpha`` m; the ``data`` experiment's expansion every
    ``expand_every``-th training sample at lateral shifts ``expand_alphas`` m.
    """

    name: str
    logs: int
    seconds: float
    size: tuple[int, int]
    preset: str
    max_steps: int
    #: simulated camera rate (a divisor of 20: 5 renders only the frames the 5 Hz samples read)
    camera_hz: int = 20
    #: the training fields of the same name take TrainConfig's defaults, but for those a scale states
    batch_size: int = TRAIN_DEFAULTS["batch_size"]
    #: the scales' own peak learning rate (TrainConfig's default is 5e-4)
    lr: float = 1e-3
    weight_decay: float = TRAIN_DEFAULTS["weight_decay"]
    warmup_steps: int = TRAIN_DEFAULTS["warmup_steps"]
    eval_interval: int = TRAIN_DEFAULTS["eval_interval"]
    seeds: int = 1
    sim_seed: int = 0
    straight_keep: float = 0.35
    model: dict = field(default_factory=dict)
    #: the scales' own (TrainConfig's default is ``catalog``); a scale may ask for ``catalog``
    sample_weights: str = "uniform"
    alpha: float = 0.5
    expand_alphas: tuple[float, ...] = (-0.5, 0.5)
    expand_every: int = 2
    #: closed loop (``closed-loop`` experiment): per route seed, short routes with pedestrians and long
    #: routes; the report's route seeds (their worlds are never those of the training logs); worker processes
    short_routes: int = 20
    long_routes: int = 3
    route_seeds: tuple[int, ...] = (0, 1)
    drive_workers: int = 2
    #: online corrections (the ``online`` row), DAgger rounds: one per collection route seed (never a report
    #: seed), in each the current policy (first the base row's run) drives ``online_routes`` short routes
    #: with pedestrians, and is fine-tuned for ``online_steps`` at ``online_lr`` with ``online_ratio`` of
    #: each batch from every round's relabelled states so far
    online_routes: int = 40
    online_route_seeds: tuple[int, ...] = (500, 501, 502)
    online_steps: int = 1000
    #: the scales' own (TrainConfig's default is 0.25): the by-hand rounds on validation route seed 2 went
    #: from 9 of 20 goals (round 1, 0.25) to 12 (round 2, 0.4 with yielding samples balanced); the two
    #: ratios were not compared within one round (docs/closed-loop.md)
    online_ratio: float = 0.4
    online_lr: float = 5e-4
    #: trained rows run this many at once (processes; each with the experiment's torch threads), and
    #: logs simulated at once
    train_workers: int = 1
    sim_workers: int = 2

    def replace(self, **changes: Any) -> Scale:

        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["size"] = list(self.size)
        d["expand_alphas"] = list(self.expand_alphas)
        d["route_seeds"] = list(self.route_seeds)
        d["online_route_seeds"] = list(self.online_route_seeds)
        return d


SCALES: dict[str, Scale] = {
    # main with one seed in minutes on 2 CPU cores: frozen efficientnet features are cached per frame; two
    # longer logs rather than more short ones, as the time-block splits leave a gap between blocks in every log
    "tiny": Scale("tiny", logs=2, seconds=150.0, size=(240, 135), preset="cpu-small", max_steps=300, straight_keep=1.0),
    # the closed-loop table's scale: 40 logs of 2 min (80 min of driving) with the camera at the policy's 5 Hz;
    # every sample kept (16 logs overfit after 3 epochs: docs/closed-loop.md) but weighted by inverse class
    # frequency (turns at corners are what the routes ask for), the goal masked less often than the paper's
    # 0.5 (a closed loop always has its goal), every 16th training window expanded, two rows trained at once
    "small": Scale(
        "small",
        logs=40,
        seconds=120.0,
        size=(240, 135),
        preset="cpu-small",
        max_steps=2000,
        seeds=3,
        camera_hz=5,
        sim_seed=1000,
        straight_keep=1.0,
        sample_weights="catalog",
        model={"goal_mask_p": 0.2},
        expand_every=16,
        train_workers=2,
    ),
    # the paper's model (DINOv3-S, 16 frames of 256 px, 4 decoder layers); not run on a CPU
    "paper": Scale(
        "paper",
        logs=200,
        seconds=600.0,
        size=(480, 270),
        preset="paper",
        max_steps=100_000,
        batch_size=64,
        lr=3e-4,
        warmup_steps=1000,
        eval_interval=2000,
        seeds=3,
    ),
}


def scale(name: str) -> Scale:
    if name not in SCALES:
        raise ConfigError(f"experiment: scale={name!r} is not one of {', '.join(SCALES)}")
    return SCALES[name]


def variants(experiment: str, optional: bool = True) -> tuple[Variant, ...]:
    """The experiment's rows; ``optional=False``: without those run only when named."""
    if experiment not in EXPERIMENTS:
        raise ConfigError(f"experiment: {experiment!r} is not one of {', '.join(EXPERIMENTS)}")
    return tuple(v for v in EXPERIMENTS[experiment] if optional or not v.optional)


def training_settings(variant: Variant, sc: Scale) -> dict:
    """What a trained row's run depends on (not max_steps: a longer run resumes a shorter one). An online
    row's also has the closed loop's ``PEOPLE_VERSION``: its drives meet the routes' people."""
    from mimic_core.eval.closed_loop.pedestrians import PEOPLE_VERSION

    return {
        "preset": sc.preset,
        "model": {**sc.model, **variant.model},
        "relight": variant.relight,
        "expansions": variant.expansions,
        "batch_size": sc.batch_size,
        "lr": sc.lr,
        "weight_decay": sc.weight_decay,
        "warmup_steps": sc.warmup_steps,
        "sample_weights": sc.sample_weights,
        "expand": [list(sc.expand_alphas), sc.expand_every] if variant.expansions else None,
        **(
            {
                "online": {
                    "from": variant.online_from,
                    "routes": sc.online_routes,
                    "route_seeds": list(sc.online_route_seeds),
                    "steps": sc.online_steps,
                    "ratio": sc.online_ratio,
                    "lr": sc.online_lr,
                    "size": list(sc.size),
                    "people_version": PEOPLE_VERSION,
                    **({"collect": dict(sorted(variant.collect.items()))} if variant.collect else {}),
                }
            }
            if variant.online_from
            else {}
        ),
    }


def run_name(variant: Variant, sc: Scale, data_key: dict | None = None) -> str:
    """``<key>-<8 hex digits of its training settings and data>``: the folder of a row's runs. ``data_key``:
    what the data are (the catalog's logs and curation; the expansions only for a row that uses them)."""
    if not variant.trained:
        return variant.key
    data = dict(data_key or {})
    if not variant.expansions:
        data.pop("corrective", None)
    settings = {**training_settings(variant, sc), "data": data}
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]
    return f"{variant.key}-{digest}"


__all__ = [
    "COLUMNS",
    "EXPERIMENTS",
    "PRETRAINED_NOTE",
    "PRETRAINED_ROWS",
    "SCALES",
    "SUBSETS",
    "Scale",
    "Variant",
    "run_name",
    "scale",
    "training_settings",
    "variants",
]
