"""Fleet query benchmark: a tag query and a join with a policy's errors over a fleet the size of CoS.

The fleet: a real index (``build_index``) of two simulated 60 s logs (64x36), its two parts repeated as
3,040 logs (50.7 h, 3.6 M frames) with shifted times and log names, in ``recordings/bench/fleet_cos/``
(made once, then reused). A per-sample errors file holds one sample every 4th frame (0.9 M rows), its
``log`` the bare file name for a third of the logs (an older file). Measured in a fresh process each (so
the peak RSS is the query's own):

* tag query: ``query_hits(FLEET, "pedestrian_close and not night")`` (every column of the hit frames), and
  its events (``query_events``), both over the index's consolidated copy (``open_frames``; writing it,
  once per index change, is timed on its own);
* join: ``read_per_sample`` + ``errors_by_tag`` (every sample on its nearest frame, the table per tag);
* reference: a plain pyarrow loop over the same parquet parts (read the tag columns of each part, filter
  with pyarrow.compute; for the join, per log a numpy ``searchsorted`` of the samples' times into its
  frames' and a Python dict per tag).

Goals: tag query < 0.5 s, join < 2 s, peak RSS < 2 GB.

Usage: python benchmarks/bench_query.py [--logs 3040] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

from _common import ROOT, figure, quiet_log, timer

FLEET = ROOT / "recordings" / "bench" / "fleet_cos"
ERRORS = ROOT / "recordings" / "bench" / "fleet_cos_errors.parquet"
QUERY = "pedestrian_close and not night"


def _base_index(tmp: Path) -> Path:
    from mimic_core.fleet.index import build_index

    logs = tmp / "logs"
    for k in range(2):
        src = quiet_log(f"fleet_base_{k}", 60.0, 11 + k, 64, 36, "query.make_log.seconds")
        dst = logs / f"base{k}" / "log.mcap"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(src, dst)
    res = build_index([logs], tmp / "base")
    assert not res.failed, res.failed
    return tmp / "base"


def _make_fleet(n_logs: int) -> None:
    import polars as pl

    from mimic_core.fleet.schema import INDEX_FORMAT
    from mimic_core.fleet.store import INDEX_JSON, part_path, scan_index
    from mimic_core.io.atomic import atomic_write_text

    stamp = FLEET / "made.json"
    if stamp.is_file() and json.loads(stamp.read_text()).get("logs") == n_logs:
        return
    t0 = timer()
    if FLEET.exists():
        shutil.rmtree(FLEET)
    tmp = FLEET.parent / "fleet_cos_base"
    shutil.rmtree(tmp, ignore_errors=True)
    base = scan_index(_base_index(tmp)).collect()
    parts = base.partition_by("log", maintain_order=True)
    logs = {}
    errors = []
    for k in range(n_logs):
        src = parts[k % len(parts)]
        key = f"robot{k % 40:02d}/day{k // 40:03d}/log_{k:05d}.mcap"
        shift = k * 10**12 - int(src["t_ns"][0])  # logs 1000 s apart
        df = src.with_columns(
            pl.lit(key).alias("log"),
            pl.lit(f"/data/cos/{key.split('/')[0]}").alias("log_root"),
            pl.lit(f"h{k}").alias("log_hash"),
            pl.col("t_ns") + (1_700_000_000_000_000_000 + shift),
        )
        p = part_path(FLEET, key)
        p.parent.mkdir(parents=True, exist_ok=True)
        df.write_parquet(p)
        logs[key] = {"rows": df.height, "root": f"/data/cos/{key.split('/')[0]}", "hash": f"h{k}"}
        s = df.filter(pl.col("frame") % 4 == 0).select("log", "t_ns", "frame", "speed")
        name = key.rsplit("/", 1)[-1] if k % 3 == 0 else key
        errors.append(
            s.select(
                (pl.lit(f"{k}:") + pl.col("frame").cast(pl.String)).alias("sample_id"),
                pl.lit(name).alias("log"),
                pl.col("t_ns") + 2_000_000,
                "frame",
                (0.2 + (pl.col("frame") % 17) / 10 + pl.col("speed").abs() / 4).alias("minADE_1s"),
                (0.5 + (pl.col("frame") % 13) / 5).alias("minFDE_1s"),
                ((pl.col("frame") % 17) < 8).alias("tp_1s"),
            )
        )
    atomic_write_text(FLEET / INDEX_JSON, json.dumps({"format": INDEX_FORMAT, "logs": logs}))
    pl.concat(errors).write_parquet(ERRORS)
    shutil.rmtree(tmp, ignore_errors=True)
    stamp.write_text(json.dumps({"logs": n_logs}))
    figure("query.make_fleet.seconds", timer() - t0, "s", what="writing the benchmark fleet (not a goal)")


def _peak_mb() -> float:
    """This process's peak resident memory (VmHWM: unlike ru_maxrss, not inherited from the parent across exec)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _measure(what: str, repeat: int) -> dict:
    """One measurement in this (fresh) process: best wall time of ``repeat`` and the peak RSS."""
    import polars as pl

    from mimic_core.fleet import query as q

    times = []
    before = _peak_mb()
    out: dict = {}
    for _ in range(repeat):
        t0 = timer()
        if what == "compact":
            shutil.rmtree(FLEET / q.COMPACT_DIR, ignore_errors=True)
            q.open_frames(FLEET)
            out = {"bytes": sum(p.stat().st_size for p in (FLEET / q.COMPACT_DIR).glob("*.parquet"))}
        elif what == "tag_query":
            hits = q.query_hits(FLEET, QUERY)
            out = {"hits": hits.height, "columns": hits.width}
        elif what == "tag_events":
            ev = q.query_events(FLEET, QUERY)
            out = {"events": ev.height}
        elif what == "join":
            from mimic_core.eval.per_sample import read_per_sample

            errors = read_per_sample(ERRORS)
            table, _placed, info = q.errors_by_tag(FLEET, errors)
            out = {"samples": info["samples"], "placed": info["placed"], "tags": table.height}
        elif what == "ref_tag_query":
            out = _ref_tag_query()
        elif what == "ref_join":
            out = _ref_join()
        else:
            raise SystemExit(f"unknown measurement {what}")
        times.append(timer() - t0)
    del pl
    return {
        "seconds": min(times),
        "first_s": times[0],
        "peak_rss_mb": _peak_mb(),
        "rss_after_imports_mb": before,
        **out,
    }


def _parts() -> list[Path]:
    from mimic_core.fleet.store import part_path, read_manifest

    return [part_path(FLEET, k) for k in sorted(read_manifest(FLEET)["logs"])]


def _ref_tag_query() -> dict:
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    n = 0
    width = 0
    for p in _parts():
        t = pq.read_table(p)
        mask = pc.and_(pc.fill_null(t["pedestrian_close"], False), pc.invert(pc.fill_null(t["night"], False)))
        hit = t.filter(mask)
        n += hit.num_rows
        width = hit.num_columns
    return {"hits": n, "columns": width}


def _ref_join() -> dict:
    import numpy as np
    import pyarrow.parquet as pq

    from mimic_core.fleet.schema import FRAME_COLUMNS

    errors = pq.read_table(ERRORS, columns=["log", "t_ns", "minADE_1s"]).to_pydict()
    by_log: dict[str, list[int]] = {}
    for i, name in enumerate(errors["log"]):
        by_log.setdefault(name, []).append(i)
    t_err = np.asarray(errors["t_ns"], np.int64)
    v_err = np.asarray(errors["minADE_1s"], np.float64)
    sums: dict[str, list[float]] = {}
    placed = 0
    for p in _parts():
        schema = pq.read_schema(p)
        tags = [f.name for f in schema if str(f.type) == "bool" and f.name not in FRAME_COLUMNS]
        t = pq.read_table(p, columns=["log", "t_ns", *tags])
        key = t["log"][0].as_py()
        rows = by_log.get(key, []) + by_log.get(key.rsplit("/", 1)[-1], [])  # bare names are unique here
        if not rows:
            continue
        ft = t["t_ns"].to_numpy()
        et = t_err[rows]
        j = np.clip(np.searchsorted(ft, et), 1, len(ft) - 1)
        j = np.where(np.abs(ft[j - 1] - et) <= np.abs(ft[j] - et), j - 1, j)
        ok = np.abs(ft[j] - et) <= 250_000_000
        placed += int(ok.sum())
        for tag in tags:
            on = t[tag].to_numpy(zero_copy_only=False)[j] & ok
            sums.setdefault(tag, []).extend(v_err[rows][on].tolist())
    means = {k: (sum(v) / len(v) if v else None) for k, v in sums.items()}
    return {"samples": len(errors["log"]), "placed": placed, "tags": len(means)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", type=int, default=3040)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--measure", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.measure:
        print(json.dumps(_measure(args.measure, args.repeat)))
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _make_fleet(args.logs)
    import polars as pl

    from mimic_core.fleet.query import with_frame_spans
    from mimic_core.fleet.store import scan_index

    lf = scan_index(FLEET)
    size = (
        with_frame_spans(lf.select("log", "t_ns", "dist_m"))
        .select(
            pl.col("log").n_unique().alias("logs"), pl.len().alias("frames"), (pl.col("span_s").sum() / 3600).alias("h")
        )
        .collect()
        .row(0, named=True)
    )
    figure("query.fleet.hours", size["h"], "h", what=f"{size['logs']} logs, {size['frames']} frames")
    goals = {"tag_query": 0.5, "tag_events": 0.5, "join": 2.0}
    results = {}
    for what in ("compact", "tag_query", "tag_events", "join", "ref_tag_query", "ref_join"):
        r = subprocess.run(
            [sys.executable, __file__, "--measure", what, "--repeat", str(args.repeat)],
            capture_output=True,
            text=True,
            check=True,
        )
        res = json.loads(r.stdout.strip().splitlines()[-1])
        results[what] = res
        extra = {k: v for k, v in res.items() if k not in ("seconds", "peak_rss_mb")}
        goal = goals.get(what)
        figure(
            f"query.{what}.seconds",
            res["seconds"],
            "s",
            what=f"best of {args.repeat}",
            **({"goal": goal, "met": res["seconds"] < goal} if goal else {}),
            **extra,
        )
        figure(
            f"query.{what}.peak_rss_mb",
            res["peak_rss_mb"],
            "MB",
            **({"goal": 2048, "met": res["peak_rss_mb"] < 2048} if goal else {}),
        )
    figure(
        "query.tag_query.speedup_vs_pyarrow_loop",
        results["ref_tag_query"]["seconds"] / results["tag_query"]["seconds"],
        "x",
    )
    figure("query.join.speedup_vs_pyarrow_loop", results["ref_join"]["seconds"] / results["join"]["seconds"], "x")


if __name__ == "__main__":
    main()
