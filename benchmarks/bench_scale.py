"""Scale-out benchmark: curation and expansion on Ray (1 and 2 workers) against the local pool; DDP training.

In one run, on simulated logs:

- ``scale.curate.logs_per_min.ray{1,2}``: ``curate()`` with each log a Ray
  task, at most 1 or 2 at once, on a local Ray with 2 CPUs started once
  (its start and the workers' first imports are ``scale.ray.start_seconds``,
  not in the rates); ``.reference``: the local process pool with as many
  workers, in the same run (its process start-up is in its time, as it is
  in every ``mimic curate --workers N``);
- ``scale.expand.windows_per_min.ray{1,2}`` (+ ``.reference``): the same for
  ``expand()`` (one variant per window, 64x64 views, no fusing);
- ``scale.train.samples_per_s.ddp{1,2}``: the ``tiny`` policy trained by
  torchrun in 1 and 2 gloo processes (the same global batch), from the
  metrics rows after the first (start-up and the first steps left out);
  ``ddp2.reference`` is the 1-process figure;
- per-unit costs for projections: ``scale.curate.cpu_s_per_log``,
  ``scale.expand.cpu_s_per_window`` and ``scale.expand.cpu_s_per_log`` (the
  2-worker Ray time x 2 CPUs; the simulated logs last a minute, as CoS's
  do on average), and the CoS projection (3,040 logs) on ``--cluster-cpus``,
  ``scale.projection.cos_{curate,expand}_hours.cpusN``.

On a shared 2-core machine two workers cannot beat one by much and the
figures move from run to run; compare the ratios within one run.

Usage: python benchmarks/bench_scale.py [--logs 4] [--seconds 60] [--every 8] [--steps 30]
       [--size 64] [--fuse] [--parts curate,expand,train] [--cluster-cpus 64]
"""

from __future__ import annotations

import argparse
import csv
import shutil
import tempfile
import warnings
from pathlib import Path

from _common import figure, timer

#: logs in the paper's dataset (CoS): 3,040 logs, about 50 hours, so about a minute each
COS_LOGS = 3040


def _rate(n: float, seconds: float) -> float:
    return n / (seconds / 60.0)


def bench_curate(logs: Path, tmp: Path, backend, n_logs: int, hours: float) -> float:
    from mimic_core.curation import curate

    ray_s = {}
    for workers in (1, 2):
        t0 = timer()
        res = curate(
            [logs], tmp / f"pool{workers}.parquet", workers=workers, backend="process" if workers > 1 else "serial"
        )
        pool = timer() - t0
        assert len(res.processed) == n_logs, res.failed
        t0 = timer()
        res = curate([logs], tmp / f"ray{workers}.parquet", workers=workers, backend=backend)
        ray_s[workers] = timer() - t0
        assert len(res.processed) == n_logs, res.failed
        what = f"{n_logs} simulated logs, {hours * 60 / n_logs:.0f} min each"
        figure(
            f"scale.curate.logs_per_min.ray{workers}",
            _rate(n_logs, ray_s[workers]),
            "logs/min",
            what=f"{what}; Ray tasks, {workers} at once",
            seconds=round(ray_s[workers], 3),
        )
        figure(
            f"scale.curate.logs_per_min.ray{workers}.reference",
            _rate(n_logs, pool),
            "logs/min",
            what=f"{what}; local {'process pool, 2 workers' if workers > 1 else 'serial (one process)'}",
            seconds=round(pool, 3),
        )
    figure(
        "scale.curate.cpu_s_per_log_hour", ray_s[2] * 2 / hours, "s", what="2-worker Ray time x 2 CPUs / hours of log"
    )
    cost = ray_s[2] * 2 / n_logs
    figure("scale.curate.cpu_s_per_log", cost, "s", what="2-worker Ray time x 2 CPUs / logs (task overhead included)")
    return cost


def bench_expand(
    catalog: Path, logs: Path, tmp: Path, backend, every: int, n_logs: int, size: int, fuse: bool
) -> float:
    from mimic_core.expansion.dataset import ExpandConfig, expand
    from mimic_core.expansion.synth import SynthConfig

    synth = SynthConfig(size=(size, size)) if fuse else SynthConfig(size=(size, size), fuse=())
    cfg = ExpandConfig(alphas=(0.4,), every=every, synth=synth)
    ray_s, n = {}, 0
    for workers in (1, 2):
        t0 = timer()
        ref = expand(
            catalog,
            tmp / f"xpool{workers}",
            cfg,
            logs=[logs],
            workers=workers,
            backend="process" if workers > 1 else "serial",
        )
        pool = timer() - t0
        t0 = timer()
        res = expand(catalog, tmp / f"xray{workers}", cfg, logs=[logs], workers=workers, backend=backend)
        ray_s[workers] = timer() - t0
        n = res.ok + res.skipped
        assert n == ref.ok + ref.skipped and not res.failed, res.failed
        what = f"{n} windows (every {every}th eligible), 1 variant, {size}x{size}, {'fused' if fuse else 'no fusing'}"
        figure(
            f"scale.expand.windows_per_min.ray{workers}",
            _rate(n, ray_s[workers]),
            "windows/min",
            what=f"{what}; Ray tasks, {workers} at once",
            seconds=round(ray_s[workers], 3),
        )
        figure(
            f"scale.expand.windows_per_min.ray{workers}.reference",
            _rate(n, pool),
            "windows/min",
            what=f"{what}; local {'process pool, 2 workers' if workers > 1 else 'serial (one process)'}",
            seconds=round(pool, 3),
        )
    figure("scale.expand.cpu_s_per_window", ray_s[2] * 2 / max(n, 1), "s", what="2-worker Ray time x 2 CPUs / windows")
    cost = ray_s[2] * 2 / n_logs
    figure("scale.expand.cpu_s_per_log", cost, "s", what=f"the same per log (every {every}th eligible window)")
    return cost


def _samples_per_s(run_dir: Path, batch: int) -> float:
    with open(run_dir / "metrics.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["train_loss"]]
    first, last = rows[0], rows[-1]
    return (int(last["step"]) - int(first["step"])) * batch / (float(last["elapsed_s"]) - float(first["elapsed_s"]))


def bench_train(catalog: Path, tmp: Path, steps: int) -> None:
    from mimic_core.train.launch import launch_ddp
    from mimic_core.train.loop import TrainConfig

    batch = 16
    sps = {}
    for n in (1, 2):
        cfg = TrainConfig(
            catalog=str(catalog),
            out=str(tmp / f"run{n}"),
            preset="tiny",
            max_steps=steps,
            batch_size=batch,
            eval_interval=10 * steps,
            ckpt_interval=10 * steps,
            log_interval=max(1, steps // 5),
            threads=1,
            seed=0,
        )
        launch_ddp(cfg, n)
        sps[n] = _samples_per_s(tmp / f"run{n}", batch)
    what = f"tiny preset, global batch {batch}, gloo, 1 torch thread per process"
    figure("scale.train.samples_per_s.ddp1", sps[1], "samples/s", what=f"{what}; 1 process (torchrun)")
    figure("scale.train.samples_per_s.ddp2", sps[2], "samples/s", what=f"{what}; 2 processes")
    figure("scale.train.samples_per_s.ddp2.reference", sps[1], "samples/s", what="the 1-process run above")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--every", type=int, default=8)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--size", type=int, default=64, help="expanded view size (square)")
    ap.add_argument("--fuse", action="store_true", help="fuse neighbour frames (mimic expand's default)")
    ap.add_argument("--parts", default="curate,expand,train")
    ap.add_argument("--cluster-cpus", type=int, default=64, help="CPUs of the cluster the projection assumes")
    args = ap.parse_args()
    parts = set(args.parts.split(","))
    warnings.simplefilter("ignore")
    from mimic_core.curation import curate
    from mimic_core.parallel_ray import ray_session
    from mimic_core.sim.simulate import simulate_logs

    tmp = Path(tempfile.mkdtemp(prefix="bench_scale_"))
    try:
        logs = tmp / "logs"
        simulate_logs(logs, args.logs, args.seconds, seed=5, size=(128, 72))
        catalog = tmp / "catalog.parquet"
        curate([logs], catalog)
        hours = args.logs * args.seconds / 3600.0
        t0 = timer()
        with ray_session(num_cpus=2) as backend:
            curate([logs], tmp / "warm.parquet", workers=2, backend=backend)  # workers start and import
            figure(
                "scale.ray.start_seconds",
                timer() - t0,
                "s",
                what="local Ray start (2 CPUs) + a first curation that starts its workers",
            )
            if "curate" in parts:
                cost = bench_curate(logs, tmp, backend, args.logs, hours)
                figure(
                    f"scale.projection.cos_curate_hours.cpus{args.cluster_cpus}",
                    COS_LOGS * cost / args.cluster_cpus / 3600,
                    "h",
                    what=f"{COS_LOGS} logs (CoS, ~1 min each) at the measured cost per log",
                )
            if "expand" in parts:
                cost = bench_expand(catalog, logs, tmp, backend, args.every, args.logs, args.size, args.fuse)
                figure(
                    f"scale.projection.cos_expand_hours.cpus{args.cluster_cpus}",
                    COS_LOGS * cost / args.cluster_cpus / 3600,
                    "h",
                    what=f"{COS_LOGS} logs at the measured cost per log (settings above)",
                )
        if "train" in parts:
            bench_train(catalog, tmp, args.steps)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
