"""Running an experiment end to end, resumably (``mimic experiment``).

``run_experiment(name, out, scale)``:

1. data (``OUT/data``): simulate ``scale.logs`` logs (:func:`~mimic_core.sim.simulate.simulate_logs`, which
   skips complete ones) or take the user's, curate them (:func:`~mimic_core.curation.curate`, which skips
   unchanged logs) and, for rows that need it, expand the train split
   (:func:`~mimic_core.expansion.dataset.expand`, resumable);
2. per trained row and seed (``OUT/runs/<row>-<hash>/seed<k>/``): train (:func:`~mimic_core.train.loop.train`;
   a finished run is skipped, an interrupted one resumed), predict the test split with recovery samples
   (:func:`~mimic_core.train.predict.predict`, skipped when its files name the same checkpoint), score the
   row's head (:func:`~mimic_core.eval.metrics.evaluate`, kept in ``metrics.json``);
3. the analytic baselines on the first run's SAMPLES (:mod:`mimic_core.eval.baselines`);
4. ``OUT/table.md`` and ``OUT/results.json`` (:mod:`.table`).

Seeds vary the training (weights, batches, masking); the data are the same for every seed.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from mimic_core.errors import ConfigError
from mimic_core.experiment.plan import Scale, Variant, run_name, variants
from mimic_core.io.atomic import atomic_write_text
from mimic_core.io.discover import find_logs
from mimic_core.parallel import map_logs

if TYPE_CHECKING:
    from mimic_core.train.config import TrainConfig

Progress = Callable[[str], None]


@dataclass
class DataFiles:
    """Where an experiment's data are: log folders, the catalog, the frame cache, the expansions (or None)."""

    logs: list[Path]
    catalog: Path
    cache: Path
    expansions: Path | None = None
    counts: dict = field(default_factory=dict)
    simulated: bool = True
    #: what the catalog holds (its logs' content hashes, the curation config) and the expansions made
    key: dict = field(default_factory=dict)


@dataclass
class RunRecord:
    """One trained row and seed: its folder, checkpoint, metrics {subset: {metric: value}}, what ran now."""

    variant: Variant
    seed: int
    folder: Path
    metrics: dict
    trained: bool
    predicted: bool
    train_s: float = 0.0
    predict_s: float = 0.0


@dataclass
class ExperimentResult:
    experiment: str
    out: Path
    table: Path
    results: Path
    runs: list[RunRecord]
    wall_s: float

    @property
    def trained(self) -> list[str]:
        """``<row>/seed<k>`` of the runs that trained in this invocation."""
        return [f"{r.folder.parent.name}/{r.folder.name}" for r in self.runs if r.trained]


def _say(progress: Progress | None, text: str) -> None:
    if progress is not None:
        progress(text)


def prepare_data(
    folder: Path,
    sc: Scale,
    logs: Sequence[str | os.PathLike] | None,
    need_expansions: bool,
    progress: Progress | None = None,
    timings: dict | None = None,
) -> DataFiles:
    """Simulate (or take ``logs``), curate and, when ``need_expansions``, expand the train split."""
    import polars as pl

    from mimic_core.curation import curate
    from mimic_core.curation.catalog import scan_catalog
    from mimic_core.curation.config import CurationConfig
    from mimic_core.curation.splits import assign_splits
    from mimic_core.expansion.dataset import ExpandConfig, expand
    from mimic_core.sim.simulate import simulate_logs

    timings = {} if timings is None else timings
    t = time.perf_counter()
    if logs:
        roots = [Path(p) for p in logs]
        if not find_logs(roots):
            raise ConfigError(f"{', '.join(map(str, roots))}: no logs found")
    folder.mkdir(parents=True, exist_ok=True)
    if not logs:
        roots = [folder / "logs"]
        _say(progress, f"simulating {sc.logs} logs of {sc.seconds:g} s at {sc.size[0]}x{sc.size[1]}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            simulate_logs(
                roots[0],
                sc.logs,
                sc.seconds,
                seed=sc.sim_seed,
                size=tuple(sc.size),
                camera_hz=sc.camera_hz,
                workers=max(1, int(sc.sim_workers)),
            )
    timings["simulate_s"] = round(time.perf_counter() - t, 1)
    t = time.perf_counter()
    catalog = folder / "catalog.parquet"
    _say(progress, f"curating into {catalog}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = curate(roots, catalog, CurationConfig(straight_keep=sc.straight_keep))
    if res.failed:
        name, why = res.failed[0]
        raise ConfigError(f"{name}: curation failed ({why})")
    timings["curate_s"] = round(time.perf_counter() - t, 1)
    data = DataFiles(
        roots,
        catalog,
        folder / "cache",
        counts=split_counts(catalog),
        simulated=not logs,
        key={"catalog": catalog_content(catalog)},
    )
    if need_expansions:
        t = time.perf_counter()
        data.expansions = folder / "expansions"
        _say(progress, f"expanding the train split into {data.expansions}")
        # the effective train split (time blocks on few logs), not the catalog's own column
        train_rows = assign_splits(scan_catalog(catalog))[0].filter(pl.col("split") == "train")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = expand(
                train_rows,
                data.expansions,
                ExpandConfig(alphas=tuple(sc.expand_alphas), every=sc.expand_every),
                logs=roots,
                workers=max(1, int(sc.sim_workers)),
            )
        data.counts["corrective"] = res.ok
        data.key["corrective"] = [res.ok, list(sc.expand_alphas), sc.expand_every]
        timings["expand_s"] = round(time.perf_counter() - t, 1)
    return data


def catalog_content(catalog: Path) -> list:
    """``[[log, log content hash, curation config hash, curation rules version], ...]``: what a catalog was
    made from (its file's bytes may change when it is rewritten unchanged). A catalog from before the rules
    had a version gives rows without it, so the runs named after it keep their names."""
    from mimic_core.curation.catalog import scan_catalog, with_later_columns

    df = with_later_columns(scan_catalog(catalog)).select("log", "log_hash", "config_hash", "rules_version")
    return [list(r) if r[3] is not None else list(r[:3]) for r in df.unique().sort("log").collect().iter_rows()]


def split_counts(catalog: Path) -> dict:
    """Kept samples per effective split of the catalog (:func:`~mimic_core.curation.splits.assign_splits`)
    and the split scheme."""
    from mimic_core.curation.catalog import scan_catalog
    from mimic_core.curation.splits import assign_splits

    _, info = assign_splits(scan_catalog(catalog))
    return {**info.kept, "scheme": info.scheme}


def train_config(
    variant: Variant,
    sc: Scale,
    data: DataFiles,
    run_dir: Path,
    seed: int,
    threads: int | None,
    device: str,
    online: OnlineInputs | None = None,
) -> TrainConfig:
    """The row's training run; with ``online`` (the online row), a fine-tuning run from the base row's
    run on its relabelled drives, ``online_steps`` long at ``online_lr``."""
    from mimic_core.train.loop import TrainConfig

    cfg = TrainConfig(
        catalog=str(data.catalog.resolve()),
        out=str(run_dir),
        preset=sc.preset,
        model={**sc.model, **variant.model},
        expansions=str(data.expansions.resolve()) if variant.expansions else None,
        relight=variant.relight,
        sample_weights=sc.sample_weights,
        logs=tuple(str(p.resolve()) for p in data.logs),
        cache_dir=str(data.cache.resolve()),
        max_steps=sc.max_steps,
        batch_size=sc.batch_size,
        lr=sc.lr,
        weight_decay=sc.weight_decay,
        warmup_steps=min(sc.warmup_steps, sc.max_steps - 1),
        eval_interval=min(sc.eval_interval, sc.max_steps),
        ckpt_interval=min(sc.eval_interval, sc.max_steps),
        seed=seed,
        threads=threads,
        device=device,
    )
    if online is None:
        return cfg
    steps = sc.online_steps
    return replace(
        cfg,
        online=tuple(str(p.resolve()) for p in online.collected),
        online_ratio=sc.online_ratio,
        init_from=str(online.base_run.resolve()),
        max_steps=steps,
        lr=sc.online_lr,
        warmup_steps=min(sc.warmup_steps, steps - 1),
        eval_interval=min(sc.eval_interval, steps),
        ckpt_interval=min(sc.eval_interval, steps),
    )


@dataclass(frozen=True)
class OnlineInputs:
    """What the online row trains from: the base row's run and the drives collected with it."""

    base_run: Path
    collected: tuple[Path, ...]


def target_steps(variant: Variant, sc: Scale) -> int:
    """How many steps a row's run trains: the scale's, or the online row's fine-tuning steps."""
    return sc.online_steps if variant.online_from else sc.max_steps


def collect_round(
    run_dir: Path,
    name: str,
    seed: int,
    sc: Scale,
    route_seed: int,
    target: Path,
    progress: Progress | None = None,
    collect: dict | None = None,
) -> Path:
    """One round's drives: ``run_dir``'s newest checkpoint drives ``online_routes`` short routes with
    pedestrians of ``route_seed`` into ``target``, relabelled by the privileged expert (reused when
    collected with the same checkpoint and settings); ``collect``: further ``CollectConfig`` fields (the
    row's ``Variant.collect``)."""
    from mimic_core.eval.closed_loop.online import CollectConfig, collect_online

    ckpt, _step = checkpoint_step(run_dir)
    if ckpt is None:
        raise ConfigError(f"{run_dir}: {name} has no checkpoint to collect with")
    size = (int(sc.size[0]), int(sc.size[1]))
    # the row's settings win over the scale's (an online row may drive more routes a round)
    cfg = CollectConfig(
        **{"routes": sc.online_routes, "seed": int(route_seed), "size": size, "threads": 1, **(collect or {})}
    )
    doc_path = target / "collect.json"
    if doc_path.is_file():
        doc = json.loads(doc_path.read_text())
        if doc.get("checkpoint") == str(ckpt) and doc.get("settings") == cfg.to_dict():
            return target
    _say(
        progress,
        f"collecting online corrections: {name} (seed {seed}) on {cfg.routes} routes of seed {route_seed}",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        collect_online(run_dir, target, cfg, workers=max(1, int(sc.drive_workers)))
    return target


def checkpoint_step(run_dir: Path) -> tuple[Path | None, int]:
    """The newest complete checkpoint of a run and its step (None, 0 without one)."""
    from mimic_core.train.loop import latest_checkpoint

    ckpt = latest_checkpoint(run_dir)
    if ckpt is None:
        return None, 0
    return ckpt, int(json.loads((ckpt / "train_state.json").read_text())["step"])


def run_trained(
    variant: Variant,
    sc: Scale,
    data: DataFiles,
    folder: Path,
    seed: int,
    *,
    threads: int | None = 1,
    device: str = "cpu",
    progress: Progress | None = None,
    online: OnlineInputs | None = None,
) -> RunRecord:
    """Train (or resume, or skip), predict (or skip) and score one row and seed; see the module docstring.
    ``online``: the online row's inputs (:func:`train_online_rows`)."""
    from mimic_core.train.predict import predict

    run_dir = folder / "run"
    t = time.perf_counter()
    trained = train_to_end(variant, sc, data, run_dir, seed, threads, device, online, progress)
    ckpt, step = checkpoint_step(run_dir)
    assert ckpt is not None  # a finished run has its last checkpoint
    train_s = time.perf_counter() - t
    eval_dir = folder / "eval"
    preds = eval_dir / "PREDICTIONS.parquet"
    done = folder / "metrics.json"
    previous = json.loads(done.read_text()) if done.is_file() else {}
    predicted = previous.get("checkpoint") != ckpt.name or previous.get("head") != variant.head
    t = time.perf_counter()
    if predicted:
        _say(progress, f"predicting {variant.name} (seed {seed}) on the test split, regular and recovery")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            predict(
                run_dir,
                data.catalog,
                preds,
                split="test",
                recovery=True,
                alpha=sc.alpha,
                logs=data.logs,
                cache_dir=data.cache,
                device=device,
            )
        metrics = score(preds, eval_dir / "SAMPLES.parquet", variant.head)
        atomic_write_text(
            done,
            json.dumps(
                {"checkpoint": ckpt.name, "step": step, "head": variant.head, "metrics": metrics},
                indent=1,
                allow_nan=True,
            )
            + "\n",
        )
    else:
        metrics = previous["metrics"]
    return RunRecord(
        variant, seed, folder, metrics, trained, predicted, round(train_s, 1), round(time.perf_counter() - t, 1)
    )


def _train_job(job: tuple) -> RunRecord:
    v, sc, data, folder, seed, threads, device = job
    return run_trained(v, sc, data, folder, seed, threads=threads, device=device)


def train_all(jobs: list[tuple], workers: int, progress: Progress | None = None) -> list[RunRecord]:
    """Every (row, seed) run of ``jobs`` in order, ``workers`` at once (worker processes, one torch thread
    each as the rows ask); the records keep the callers' own :class:`Variant` objects."""
    if workers <= 1 or len(jobs) <= 1:
        return [
            run_trained(v, sc, data, folder, seed, threads=threads, device=device, progress=progress)
            for v, sc, data, folder, seed, threads, device in jobs
        ]

    records: list = [None] * len(jobs)
    _say(progress, f"training {len(jobs)} runs, {workers} at once")
    for o in map_logs(_train_job, jobs, workers=workers, name=lambda j: f"{j[0].name} (seed {j[4]})"):
        if not o.ok:
            raise ConfigError(o.error)
        rec = o.value
        rec.variant = jobs[o.index][0]  # the same object the table groups by
        records[o.index] = rec
        _say(progress, f"{'trained' if rec.trained else 'reused'} {rec.variant.name} (seed {rec.seed}) in {rec.folder}")
    return records


def score(predictions: Path, samples: Path, head: str) -> dict:
    """{subset: {metric: value}} of one head of a PREDICTIONS file (the 6 best modes, as mimic eval)."""
    from mimic_core.eval.contract import read_predictions, read_samples
    from mimic_core.eval.metrics import evaluate

    s = read_samples(samples)
    p = read_predictions(predictions, s, heads=[head], max_modes=6)
    return {subset: by_head[head] for subset, by_head in evaluate(s, p, heads=[head]).items()}


def run_baseline(variant: Variant, samples: Path, folder: Path) -> RunRecord:
    """An analytic baseline's predictions for ``samples`` and their scores (recomputed: they take a moment)."""
    from mimic_core.eval.baselines import write_baseline

    t = time.perf_counter()
    preds = write_baseline(variant.baseline, samples, folder / "PREDICTIONS.parquet")
    metrics = score(preds, samples, "final")
    atomic_write_text(
        folder / "metrics.json",
        json.dumps({"samples": str(samples), "head": "final", "metrics": metrics}, indent=1) + "\n",
    )
    return RunRecord(variant, 0, folder, metrics, False, True, 0.0, round(time.perf_counter() - t, 1))


def check_online_rows(rows: Sequence[Variant], sc: Scale) -> None:
    """An online row needs its base row in the same invocation, and collection seeds the table does not
    report on."""
    keys = {v.key for v in rows}
    for v in rows:
        if v.online_from and v.online_from not in keys:
            raise ConfigError(f"experiment: row {v.key!r} fine-tunes row {v.online_from!r}: add it to --rows")
    if any(v.online_from for v in rows):
        shared = sorted(set(sc.online_route_seeds) & set(sc.route_seeds))
        if shared:
            raise ConfigError(f"experiment: route seed {shared[0]} would be collected on and reported: choose others")


def train_online_rows(
    rows: Sequence[Variant],
    records: Sequence[RunRecord],
    sc: Scale,
    data: DataFiles,
    out: Path,
    threads: int | None,
    device: str,
    progress: Progress | None = None,
) -> list[RunRecord]:
    """The online rows, after the rows they start from: DAgger rounds, one per collection route seed
    (``sc.online_route_seeds``). Round r's policy (round 0: the base row's run) drives that seed's routes
    into ``<row>/seed<k>/collect/routes<S>``; the next policy is it fine-tuned on every round's drives so
    far (``<row>/seed<k>/rounds/round<r>/run``; the last round's run is the row's, ``<row>/seed<k>/run``,
    predicted and scored like any row)."""
    done = []
    for v in rows:
        if not v.online_from:
            continue
        for base in [r for r in records if r.variant.key == v.online_from]:
            folder = out / "runs" / run_name(v, sc, data.key) / f"seed{base.seed}"
            policy, name, collected = base.folder / "run", base.variant.name, []
            seeds = list(sc.online_route_seeds)
            for r, rs in enumerate(seeds):
                target = folder / "collect" / f"routes{rs}"
                collected.append(collect_round(policy, name, base.seed, sc, int(rs), target, progress, v.collect))
                inputs = OnlineInputs(policy, tuple(collected))
                if r == len(seeds) - 1:
                    done.append(
                        run_trained(
                            v,
                            sc,
                            data,
                            folder,
                            base.seed,
                            threads=threads,
                            device=device,
                            progress=progress,
                            online=inputs,
                        )
                    )
                    break
                policy = train_round(
                    v, sc, data, folder / "rounds" / f"round{r}" / "run", base.seed, threads, device, inputs, progress
                )
                name = f"{v.name}, round {r}"
    return done


def train_round(
    variant: Variant,
    sc: Scale,
    data: DataFiles,
    run_dir: Path,
    seed: int,
    threads: int | None,
    device: str,
    online: OnlineInputs,
    progress: Progress | None = None,
) -> Path:
    """An intermediate DAgger round's fine-tuning run (trained or resumed; not predicted): its folder."""
    train_to_end(variant, sc, data, run_dir, seed, threads, device, online, progress)
    return run_dir


def train_to_end(
    variant: Variant,
    sc: Scale,
    data: DataFiles,
    run_dir: Path,
    seed: int,
    threads: int | None,
    device: str,
    online: OnlineInputs | None = None,
    progress: Progress | None = None,
) -> bool:
    """Train the row's run in ``run_dir`` to its :func:`target_steps` (a new run, or resumed from its last
    checkpoint); whether it trained now (False: it was finished)."""
    from mimic_core.train.loop import train

    ckpt, step = checkpoint_step(run_dir)
    steps = target_steps(variant, sc)
    if step >= steps:
        return False
    what = "resuming" if ckpt is not None else "training"
    rounds = f" on {len(online.collected)} round(s) of online corrections" if online is not None else ""
    _say(progress, f"{what} {variant.name} (seed {seed}) for {steps} steps{rounds} in {run_dir}")
    cfg = train_config(variant, sc, data, run_dir, seed, threads, device, online)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        train(cfg, resume=ckpt is not None)
    return True


def run_experiment(
    experiment: str,
    out: str | os.PathLike,
    sc: Scale,
    *,
    seeds: int | None = None,
    logs: Sequence[str | os.PathLike] | None = None,
    threads: int | None = 1,
    device: str = "cpu",
    command: str | None = None,
    progress: Progress | None = None,
    only: Sequence[str] | None = None,
) -> ExperimentResult:
    """Run ``experiment`` (``main``, ``heads``, ``data``, ``closed-loop``) at scale ``sc`` into ``out``; see the
    module docstring (and :mod:`.closed_loop` for the drives of ``closed-loop``). ``only``: the keys of the
    rows to run (default all but the optional ones; the table lists the others as not run)."""
    from mimic_core.experiment.table import write_outputs

    rows = variants(experiment)
    if only:
        unknown = sorted(set(only) - {v.key for v in rows})
        if unknown:
            raise ConfigError(
                f"experiment: row(s) {', '.join(map(repr, unknown))} not in {experiment} "
                f"({', '.join(v.key for v in rows)})"
            )
        rows = tuple(v for v in rows if v.key in set(only))
        if not any(v.trained for v in rows):
            raise ConfigError("experiment: --rows needs at least one trained row (the baselines score its test split)")
    else:
        rows = variants(experiment, optional=False)
    seeds = sc.seeds if seeds is None else seeds
    if not isinstance(seeds, int) or seeds < 1:
        raise ConfigError(f"experiment: seeds={seeds!r} must be an integer >= 1")
    t0 = time.perf_counter()
    out = Path(out)
    timings: dict = {}
    check_online_rows(rows, sc)  # before the data: a bad --rows must not cost a simulation
    data = prepare_data(out / "data", sc, logs, any(v.expansions for v in rows), progress, timings)
    jobs = [
        (v, sc, data, out / "runs" / run_name(v, sc, data.key) / f"seed{seed}", seed, threads, device)
        for seed in range(seeds)
        for v in rows
        if v.trained and not v.online_from
    ]
    records = train_all(jobs, max(1, int(getattr(sc, "train_workers", 1))), progress)
    records += train_online_rows(rows, records, sc, data, out, threads, device, progress)
    first = next(r for r in records if r.variant.trained)
    samples = first.folder / "eval" / "SAMPLES.parquet"
    for v in rows:
        if not v.trained:
            _say(progress, f"baseline {v.name} on {samples}")
            records.append(run_baseline(v, samples, out / "runs" / run_name(v, sc, data.key)))
    if experiment == "closed-loop":
        from mimic_core.experiment.closed_loop import drive_rows, write_closed_loop

        t = time.perf_counter()
        drives = drive_rows(rows, records, out, sc, progress)
        timings["closed_loop_s"] = round(time.perf_counter() - t, 1)
        timings["total_s"] = round(time.perf_counter() - t0, 1)
        skipped = [v.name for v in variants(experiment, optional=False) if v not in rows]
        table, results = write_closed_loop(
            out, sc, seeds, rows, records, drives, data, timings, command, not_run=skipped
        )
        return ExperimentResult(experiment, out, table, results, records, timings["total_s"])
    timings["total_s"] = round(time.perf_counter() - t0, 1)
    table, results = write_outputs(experiment, out, sc, seeds, rows, records, data, timings, command)
    return ExperimentResult(experiment, out, table, results, records, timings["total_s"])


__all__ = [
    "DataFiles",
    "ExperimentResult",
    "OnlineInputs",
    "RunRecord",
    "collect_round",
    "prepare_data",
    "run_experiment",
    "run_trained",
    "score",
]
