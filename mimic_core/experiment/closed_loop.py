"""The closed-loop experiment (the paper's Tab. V): every row drives the same seeded routes.

``mimic experiment closed-loop`` trains its rows as the other experiments do
(:func:`~mimic_core.experiment.run.run_trained`: same data, same recipe, one run
per training seed, scored open loop on the test split too), then drives every
row in the closed-loop simulator (:func:`~mimic_core.eval.closed_loop.evaluate`)
on ``short_routes`` short routes with pedestrians and ``long_routes`` long ones
for each of the report's route seeds. Route worlds are generated from the route
seed, never from the simulation seed of the training logs, so no row has seen
the worlds it drives in.

Each (row, training seed, route seed, length) drive is one folder
``OUT/closed_loop/<row>/seed<k>/routes<seed>-<length>/`` holding the suite's own
``results.json`` and ``table.md``; a folder whose results name the same
checkpoint and settings is reused, so an interrupted experiment resumes. The
drives run in ``workers`` processes (:func:`~mimic_core.parallel.map_logs`).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import MimicError
from mimic_core.experiment.plan import EXPERIMENTS, Scale, Variant, run_name
from mimic_core.experiment.table import _clean, markdown, summarize_row
from mimic_core.io.atomic import atomic_write_text
from mimic_core.parallel import map_logs

if TYPE_CHECKING:
    from mimic_core.experiment.run import DataFiles, Progress, RunRecord

#: interventions are reported per this many metres of long route (the paper's unit)
INTERVENTION_UNIT_M = 400.0


@dataclass(frozen=True)
class DriveJob:
    """One closed-loop suite: ``policy`` (a run directory or a baseline name) on ``routes`` routes."""

    row: str
    seed: int
    policy: str
    checkpoint: str | None
    route_seed: int
    length: str
    routes: int
    size: tuple[int, int]
    folder: str

    def settings(self) -> dict:
        from mimic_core.eval.closed_loop.pedestrians import PEOPLE_VERSION

        return {
            "policy": self.policy,
            "checkpoint": self.checkpoint,
            "route_seed": self.route_seed,
            "length": self.length,
            "routes": self.routes,
            "size": list(self.size),
            "people_version": PEOPLE_VERSION,
        }


def drive_job(job: DriveJob) -> dict:
    """Run one suite (or reuse a finished one with the same settings): its results document."""
    from mimic_core.eval.closed_loop import evaluate

    folder = Path(job.folder)
    done = folder / "job.json"
    if (
        done.is_file()
        and (folder / "results.json").is_file()
        and json.loads(done.read_text()).get("settings") == job.settings()
    ):
        return json.loads((folder / "results.json").read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = evaluate(
            job.policy,
            folder,
            routes=job.routes,
            length=job.length,
            seed=job.route_seed,
            pedestrians=True,
            size=tuple(job.size),
            threads=1,
        )
    atomic_write_text(done, json.dumps({"settings": job.settings()}) + "\n")
    return doc


def drive_all(jobs: list[DriveJob], workers: int, progress: Progress | None = None) -> dict[str, dict]:
    """Every job's results document by folder; a failing job raises with its one-line reason."""
    out = {}
    for o in map_logs(drive_job, jobs, workers=workers, name=lambda j: f"{j.row}/seed{j.seed}/{j.length}"):
        if not o.ok:
            raise MimicError(f"closed loop {o.item.folder}: {o.error}")
        out[o.item.folder] = o.value
        if progress is not None:
            progress(
                f"drove {o.item.row} (seed {o.item.seed}) on {o.item.routes} {o.item.length} routes of seed "
                f"{o.item.route_seed}: goal reaching {o.value['summary']['goal_reaching']:.0%}"
            )
    return out


def suite_metrics(short: dict | None, long: dict | None) -> dict:
    """The Tab. V numbers of one (row, seed, route seed): short-route goal reaching, pedestrian avoidance
    and SPL; interventions per 400 m of long route; the short routes' outcome counts."""
    m: dict = {}
    if short is not None:
        s = short["summary"]
        m.update(
            goal_reaching=s["goal_reaching"],
            pedestrian_avoidance=s["pedestrian_avoidance"],
            pedestrians_met=s["pedestrians_met"],
            spl=s["spl"],
            outcomes=s["outcomes"],
            collisions=s["collisions"],
        )
    if long is not None:
        routes = long["routes"]
        metres = sum(r["shortest_m"] for r in routes)
        n_iv = sum(len(r["interventions"]) for r in routes)
        m.update(
            interventions_per_400m=(INTERVENTION_UNIT_M * n_iv / metres) if metres > 0 else None,
            long_goal_reaching=long["summary"]["goal_reaching"],
            long_m=round(metres, 1),
            long_pedestrian_avoidance=long["summary"]["pedestrian_avoidance"],
            long_pedestrians_met=long["summary"]["pedestrians_met"],
        )
    return m


def stat(values: list) -> dict:
    """mean, std (ddof 1; 0 for one value) and the values, over the seeds that have one."""
    vals = np.array([v for v in values if v is not None], float)
    return {
        "mean": float(vals.mean()) if vals.size else None,
        "std": float(vals.std(ddof=1)) if vals.size > 1 else (0.0 if vals.size else None),
        "values": list(values),
    }


__all__ = ["INTERVENTION_UNIT_M", "DriveJob", "drive_all", "drive_job", "stat", "suite_metrics"]


def drive_rows(
    rows: Iterable[Variant], records: Sequence[RunRecord], out: Path, sc: Scale, progress: Progress | None = None
) -> dict:
    """Drive every row (each trained seed's newest checkpoint; a baseline once) on the scale's routes.

    Returns ``{(row key, seed, route seed): suite_metrics(...)}``."""
    from mimic_core.train.loop import latest_checkpoint

    jobs: list[DriveJob] = []
    keys = []
    size = (int(sc.size[0]), int(sc.size[1]))
    for v in rows:
        runs: list[tuple[int, Path | None, str]]  # (seed, run folder or None, the policy driven)
        if v.baseline is None:  # a trained row
            runs = [(r.seed, r.folder / "run", str(r.folder / "run")) for r in records if r.variant is v]
        else:
            runs = [(0, None, v.baseline)]
        for seed, run_dir, policy in runs:
            ckpt = latest_checkpoint(run_dir) if run_dir is not None else None
            for rs in sc.route_seeds:
                for length, n in (("short", sc.short_routes), ("long", sc.long_routes)):
                    if n < 1:
                        continue
                    folder = out / "closed_loop" / v.key / f"seed{seed}" / f"routes{rs}-{length}"
                    jobs.append(
                        DriveJob(
                            v.name,
                            seed,
                            policy,
                            ckpt.name if ckpt is not None else None,
                            int(rs),
                            length,
                            int(n),
                            size,
                            str(folder),
                        )
                    )
                keys.append((v.key, seed, int(rs)))
    docs = drive_all(jobs, max(1, int(sc.drive_workers)), progress)
    out_m = {}
    for key in keys:
        k, seed, rs = key
        base = out / "closed_loop" / k / f"seed{seed}"
        out_m[key] = suite_metrics(docs.get(str(base / f"routes{rs}-short")), docs.get(str(base / f"routes{rs}-long")))
    return out_m


#: Tab. V's columns: (key in suite_metrics, header, format)
COLUMNS = (
    ("goal_reaching", "Goal reaching", "pct"),
    ("pedestrian_avoidance", "Pedestrian avoidance", "pct"),
    ("spl", "SPL", "f3"),
    ("interventions_per_400m", "Interventions / 400 m", "f2"),
)


def _fmt(st: dict, kind: str, seeds: int) -> str:
    if st["mean"] is None:
        return "n/a"
    f = (lambda x: f"{100 * x:.0f}%") if kind == "pct" else (lambda x: f"{x:.3f}" if kind == "f3" else f"{x:.2f}")
    n = sum(v is not None for v in st["values"])
    return f(st["mean"]) if n <= 1 else f"{f(st['mean'])} ± {f(st['std'])}"


def row_stats(rows: Iterable[Variant], drives: dict, route_seed: int) -> list[dict]:
    """Per row: each Tab. V column's stat over the training seeds, the pedestrians met and outcome sums."""
    from mimic_core.eval.closed_loop.outcomes import OUTCOMES

    out = []
    for v in rows:
        ms = [
            m
            for (k, _seed, rs), m in sorted(drives.items(), key=lambda kv: kv[0][1])
            if k == v.key and rs == route_seed
        ]
        if not ms:
            continue
        cols = {c: stat([m.get(c) for m in ms]) for c, _h, _f in COLUMNS}
        met = [m.get("pedestrians_met", 0) for m in ms]
        outcomes = {o: sum(m.get("outcomes", {}).get(o, 0) for m in ms) for o in OUTCOMES}
        out.append(
            {
                "name": v.name,
                "key": v.key,
                "seeds": len(ms),
                "columns": cols,
                "pedestrians_met": met,
                "outcomes": outcomes,
                "long_m": ms[0].get("long_m"),
                "per_seed": ms,
            }
        )
    return out


#: the trained MIMIC rows (not the baselines nor the re-trained ViNT* and CityWalker*); each but ``mimic`` adds
#: something to the no-expansion row
MIMIC_ROWS = tuple(
    v.key for v in EXPERIMENTS["closed-loop"] if v.trained and v.model.get("architecture", "mimic") == "mimic"
)


def verdicts(table: list[dict]) -> list[str]:
    """Plain sentences a reader needs: where a baseline is as good as the best MIMIC row or better (goal
    reaching, interventions), and whether each expansion beats no expansion beyond the seeds' std."""

    def mean(r, c):
        return r["columns"][c]["mean"]

    mimic = [r for r in table if r["key"] in MIMIC_ROWS and mean(r, "goal_reaching") is not None]
    if not mimic:
        return []
    lines = []
    best = max(mimic, key=lambda r: mean(r, "goal_reaching"))
    calm = [r for r in mimic if mean(r, "interventions_per_400m") is not None]
    fewest = min(calm, key=lambda r: mean(r, "interventions_per_400m")) if calm else None
    for r in table:
        if r["key"] in MIMIC_ROWS:
            continue
        g = mean(r, "goal_reaching")
        if g is not None and g >= mean(best, "goal_reaching"):
            lines.append(
                f"**{r['name']} reaches as many goals as every MIMIC row or more** ({100 * g:.0f}% against "
                f"at most {100 * mean(best, 'goal_reaching'):.0f}%, {best['name']})."
            )
        i = mean(r, "interventions_per_400m")
        if fewest is not None and i is not None and i <= mean(fewest, "interventions_per_400m"):
            lines.append(
                f"**{r['name']} needs as few interventions as every MIMIC row or fewer** ({i:.1f} per 400 m "
                f"against at least {mean(fewest, 'interventions_per_400m'):.1f}, {fewest['name']})."
            )
    none = next((r for r in mimic if r["key"] == "mimic"), None)
    for r in mimic:
        if none is None or r is none:
            continue
        lines.append(_against_no_expansion(r, none, "goal_reaching"))
        if mean(r, "interventions_per_400m") is not None and mean(none, "interventions_per_400m") is not None:
            lines.append(_against_no_expansion(r, none, "interventions_per_400m"))
    return lines


def _against_no_expansion(r: dict, none: dict, column: str) -> str:
    """One sentence: row ``r`` against the no-expansion row on ``column``, judged by the sum of the seeds'
    stds (better: more goals, fewer interventions)."""
    a, b = r["columns"][column], none["columns"][column]
    if len(a.get("values") or []) < 2 or len(b.get("values") or []) < 2:
        judged = "one training seed: no std to judge it by"
    else:
        margin = (a["std"] or 0.0) + (b["std"] or 0.0)
        gain = a["mean"] - b["mean"] if column == "goal_reaching" else b["mean"] - a["mean"]
        judged = ("beyond" if gain > margin else "not beyond") + " the seeds' std"
    if column == "goal_reaching":
        said = f"goal reaching: {100 * a['mean']:.0f}% vs {100 * b['mean']:.0f}%"
    else:
        said = f"interventions: {a['mean']:.1f} vs {b['mean']:.1f} per 400 m"
    return f"{r['name']} against no expansion on {said} ({judged})."


def markdown_closed_loop(
    sc: Scale, seeds: int, table_by_seed: dict, command: str | None, timings: dict, not_run: list[str] | None = None
) -> str:
    from mimic_core.eval.closed_loop.outcomes import OUTCOMES

    lines = [f"# mimic experiment closed-loop (scale {sc.name}, {seeds} training seed{'s' if seeds > 1 else ''})", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [
        f"Every row drives {sc.short_routes} short routes with pedestrians and {sc.long_routes} long routes "
        f"per route seed, rendered at {sc.size[0]}x{sc.size[1]}; route worlds come from the route seed, never "
        "from the training logs' worlds. Cells: mean ± std over training seeds (baselines: one run). Goal "
        "reaching, pedestrian avoidance (of the crossing pedestrians met) and SPL on the short routes; "
        "interventions per 400 m on the long routes (`docs/closed-loop.md`).",
        "",
    ]
    for rs, table in table_by_seed.items():
        lines += [f"## Tab. V: closed loop, route seed {rs}", ""]
        head = (
            "| Method | "
            + " | ".join(h for _c, h, _f in COLUMNS)
            + " | pedestrians met | "
            + " | ".join(OUTCOMES)
            + " |"
        )
        lines += [head, "|---|" + "---:|" * (len(COLUMNS) + 1 + len(OUTCOMES))]
        for r in table:
            met = "/".join(str(m) for m in r["pedestrians_met"])
            lines.append(
                f"| {r['name']} | "
                + " | ".join(_fmt(r["columns"][c], f, seeds) for c, _h, f in COLUMNS)
                + f" | {met} | "
                + " | ".join(str(r["outcomes"][o]) for o in OUTCOMES)
                + " |"
            )
        lines.append("")
        lines += [f"- {t}" for t in verdicts(table)]
        lines.append("")
    if not_run:
        lines += [f"Rows not run in this invocation (`--rows`): {', '.join(not_run)}.", ""]
    lines += [
        "The paper's robot (its Tab. V): 90% goal reaching, 76% pedestrian avoidance, SPL 0.69, "
        "4 interventions per 400 m.",
        "",
        f"Wall time of the invocation that wrote this table: {timings.get('total_s', 0):.0f} s "
        f"(closed loop {timings.get('closed_loop_s', 0):.0f} s; finished runs it reused not counted).",
        "",
    ]
    return "\n".join(lines)


def write_closed_loop(
    out: Path,
    sc: Scale,
    seeds: int,
    rows: Sequence[Variant],
    records: Sequence[RunRecord],
    drives: dict,
    data: DataFiles,
    timings: dict,
    command: str | None,
    not_run: list[str] | None = None,
) -> tuple[Path, Path]:
    """OUT/table.md (Tab. V per route seed, then the same rows open loop) and OUT/results.json."""
    table_by_seed = {rs: row_stats(rows, drives, int(rs)) for rs in sc.route_seeds}
    open_rows = [
        {
            "name": v.name,
            "key": run_name(v, sc, data.key),
            "head": v.head,
            "subsets": summarize_row([r for r in records if r.variant is v]),
        }
        for v in rows
    ]
    text = (
        markdown_closed_loop(sc, seeds, table_by_seed, command, timings, not_run)
        + "\n"
        + markdown("closed-loop", sc, seeds, open_rows, data, None, None).split("\n", 2)[2]
    )
    doc = {
        "experiment": "closed-loop",
        "scale": sc.to_dict(),
        "seeds": seeds,
        "command": command,
        "not_run": list(not_run or []),
        "data": {
            "logs": [str(p) for p in data.logs],
            "catalog": str(data.catalog),
            "kept_per_split": data.counts,
            "key": data.key,
            "expansions": str(data.expansions) if data.expansions else None,
        },
        "timings": timings,
        "closed_loop": {str(rs): t for rs, t in table_by_seed.items()},
        "open_loop": open_rows,
        "runs": [
            {
                "row": r.variant.name,
                "seed": r.seed,
                "folder": str(r.folder),
                "trained_now": r.trained,
                "train_s": r.train_s,
                "predict_s": r.predict_s,
            }
            for r in records
        ],
    }
    blob = json.dumps(_clean(doc), indent=1, allow_nan=False) + "\n"
    atomic_write_text(out / "tables" / "closed-loop.md", text)
    atomic_write_text(out / "tables" / "closed-loop.json", blob)
    return atomic_write_text(out / "table.md", text), atomic_write_text(out / "results.json", blob)


__all__ += ["COLUMNS", "drive_rows", "markdown_closed_loop", "row_stats", "verdicts", "write_closed_loop"]
