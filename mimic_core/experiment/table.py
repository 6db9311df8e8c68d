"""An experiment's outputs: ``table.md`` (the paper's tables, mean ± std over seeds) and ``results.json``.

Per row and subset, each metric's values over the seeds (a seed whose value is
NaN, e.g. no valid ground truth at that step, is left out), their mean and
standard deviation (sample standard deviation, ddof 1; 0 for one seed). A
cell reads ``mean ± std``, or ``mean`` with one seed, ``n/a`` with none.
Both are also kept as ``tables/<experiment>.md`` and ``.json``, so one output
folder can hold all three experiments (which then share data and runs).
``results.json``: ``{experiment, scale, seeds, command, data, timings,
rows: [{name, key, head, subsets: {subset: {samples, metrics: {m: {mean, std,
values}}}}}], pretrained: {rows, note}, runs: [...]}``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.experiment.plan import COLUMNS, PRETRAINED_NOTE, PRETRAINED_ROWS, SUBSETS, Scale, Variant, run_name
from mimic_core.io.atomic import atomic_write_text

if TYPE_CHECKING:
    from mimic_core.experiment.run import DataFiles, RunRecord

TITLES = {
    ("main", "regular"): "Tab. I: open loop, regular test samples",
    ("main", "recovery"): "Tab. II: open loop, recovery test samples (observations shifted laterally)",
    ("heads", "regular"): "Tab. III: trained heads, regular test samples",
    ("heads", "recovery"): "Tab. III (recovery): trained heads, recovery test samples",
    ("data", "regular"): "Tab. IV: training data, regular test samples",
    ("data", "recovery"): "Tab. IV (recovery): training data, recovery test samples",
    ("closed-loop", "regular"): "Open loop, regular test samples (the closed-loop rows)",
    ("closed-loop", "recovery"): "Open loop, recovery test samples (the closed-loop rows)",
}


def _finite(v) -> float | None:
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else float(v)


def summarize_row(records: Sequence[RunRecord]) -> dict:
    """{subset: {"samples": n, "metrics": {metric: {mean, std, values}}}} over a row's seeds."""
    out = {}
    for subset in SUBSETS:
        per = [m for r in records if (m := r.metrics.get(subset))]
        if not per:
            continue
        metrics = {}
        for m in COLUMNS + ("L2_4s", "L2_8s"):
            values = [_finite(p.get(m)) for p in per]
            vals = np.array([v for v in values if v is not None], float)
            mean = float(vals.mean()) if vals.size else None
            std = float(vals.std(ddof=1)) if vals.size > 1 else (0.0 if vals.size else None)
            metrics[m] = {"mean": mean, "std": std, "values": values}
        out[subset] = {"samples": int(per[0].get("samples", 0)), "metrics": metrics}
    return out


def cell(stat: dict | None, seeds: int) -> str:
    if not stat or stat["mean"] is None:
        return "n/a"
    n = sum(v is not None for v in stat["values"])
    return f"{stat['mean']:.3f}" if n <= 1 and seeds <= 1 else f"{stat['mean']:.3f} ± {stat['std']:.3f}"


def markdown(
    experiment: str,
    sc: Scale,
    seeds: int,
    rows: list[dict],
    data: DataFiles,
    command: str | None,
    timings: dict | None,
) -> str:
    lines = [f"# mimic experiment {experiment} (scale {sc.name}, {seeds} seed{'s' if seeds > 1 else ''})", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    counts = dict(data.counts)
    scheme = counts.pop("scheme", "?")
    split = ", ".join(f"{k} {v}" for k, v in counts.items())
    made = (
        f"{sc.logs} simulated logs of {sc.seconds:g} s at {sc.size[0]}x{sc.size[1]} (sim seed {sc.sim_seed})"
        if data.simulated
        else "the logs under " + ", ".join(map(str, data.logs))
    )
    kept = "every straight sample" if sc.straight_keep >= 1.0 else f"{sc.straight_keep:g} of the straight samples"
    lines += [
        f"Data: {made}, curated keeping {kept}; kept samples per split ({scheme}): {split}.",
        f"Training: preset {sc.preset}{' ' + json.dumps(sc.model) if sc.model else ''}, {sc.max_steps} steps of "
        f"{sc.batch_size}, lr {sc.lr:g}, {sc.sample_weights} sample weights, the same loader for every "
        "trained row; seeds vary the training only. Recovery samples: the test samples with the observations "
        f"shifted by +/-{sc.alpha:g} m (alternating) and the label the shifted future.",
    ]
    if timings is not None:  # None: the caller states the wall time itself
        lines.append(
            f"Wall time of the invocation that wrote this table: {timings.get('total_s', 0):.0f} s "
            "(finished runs it reused not counted)."
        )
    lines.append("")
    for subset in SUBSETS:
        present = [r for r in rows if subset in r["subsets"]]
        if not present:
            continue
        n = present[0]["subsets"][subset]["samples"]
        lines += [f"## {TITLES[(experiment, subset)]} ({n} samples)", ""]
        lines += ["| Method | " + " | ".join(COLUMNS) + " |", "|---|" + "---:|" * len(COLUMNS)]
        if experiment == "main":
            for name in PRETRAINED_ROWS:
                lines.append(f"| {name} | {PRETRAINED_NOTE} |" + " |" * (len(COLUMNS) - 1))
        for r in present:
            stats = r["subsets"][subset]["metrics"]
            label = r["name"] + (f" (head {r['head']})" if r["head"] != "final" else "")
            lines.append(f"| {label} | " + " | ".join(cell(stats.get(m), seeds) for m in COLUMNS) + " |")
        lines.append("")
    lines += [
        "Metres; mAP in [0, 1]; minADE/minFDE over the 6 best final modes (single-mode rows: their one "
        "trajectory); L2 of the highest-scoring mode; definitions in docs/eval.md. `*`: the architecture "
        "re-trained here on this data.",
        "",
    ]
    return "\n".join(lines)


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_outputs(
    experiment: str,
    out: Path,
    sc: Scale,
    seeds: int,
    variants: tuple[Variant, ...],
    records: Sequence[RunRecord],
    data: DataFiles,
    timings: dict,
    command: str | None,
) -> tuple[Path, Path]:
    rows = []
    for v in variants:
        mine = [r for r in records if r.variant is v]
        rows.append({"name": v.name, "key": run_name(v, sc, data.key), "head": v.head, "subsets": summarize_row(mine)})
    doc = {
        "experiment": experiment,
        "scale": sc.to_dict(),
        "seeds": seeds,
        "command": command,
        "data": {
            "logs": [str(p) for p in data.logs],
            "catalog": str(data.catalog),
            "kept_per_split": data.counts,
            "expansions": str(data.expansions) if data.expansions else None,
        },
        "timings": timings,
        "rows": rows,
        "pretrained": {"rows": list(PRETRAINED_ROWS) if experiment == "main" else [], "note": PRETRAINED_NOTE},
        "runs": [
            {
                "row": r.variant.name,
                "seed": r.seed,
                "folder": str(r.folder),
                "trained_now": r.trained,
                "predicted_now": r.predicted,
                "train_s": r.train_s,
                "predict_s": r.predict_s,
            }
            for r in records
        ],
    }
    text = markdown(experiment, sc, seeds, rows, data, command, timings)
    blob = json.dumps(_clean(doc), indent=1, allow_nan=False) + "\n"
    # one folder may hold all three experiments (they share data and runs): each keeps its own copy
    atomic_write_text(out / "tables" / f"{experiment}.md", text)
    atomic_write_text(out / "tables" / f"{experiment}.json", blob)
    return atomic_write_text(out / "table.md", text), atomic_write_text(out / "results.json", blob)


__all__ = ["TITLES", "cell", "markdown", "summarize_row", "write_outputs"]
