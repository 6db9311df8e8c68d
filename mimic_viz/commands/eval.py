"""`mimic eval`: open-loop metrics of PREDICTIONS against SAMPLES, in the paper's table layout."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from mimic_viz.commands._common import print_json, stdout_console

SHORT = ("minADE_1s", "minFDE_1s", "mAP", "L2_1s", "L2_2s")
LONG = SHORT + ("L2_4s", "L2_8s")


def register(app: typer.Typer) -> None:
    app.command(
        "eval",
        help="Open-loop metrics of a policy's predictions: minADE/minFDE at 1 s over the final modes, mAP "
        "(a mode's 1 s endpoint within 1 m, first hit per sample), L2 at 1/2 s (--long: 4/8 s) of the "
        "highest-scoring mode; one row per subset (regular, recovery, all), with --heads one per head too. "
        "Several PREDICTIONS/SAMPLES files are concatenated.\n\n"
        "Example: mimic eval runs/PREDICTIONS.parquet --samples runs/SAMPLES.parquet --per-sample runs/errors.parquet",
    )(eval_cmd)


def eval_cmd(
    predictions: list[Path] = typer.Argument(..., metavar="PREDICTIONS...", help="PREDICTIONS.parquet file(s)."),
    samples: list[Path] = typer.Option(..., "--samples", metavar="SAMPLES", help="SAMPLES.parquet (repeatable)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object {subset: {metric: value}}."),
    long: bool = typer.Option(False, "--long", help="Also L2_4s and L2_8s."),
    heads: bool = typer.Option(False, "--heads", help="Also each horizon head (I, S, M, L, QF) present."),
    modes: int = typer.Option(6, "--modes", min=1, help="Highest-scoring modes per sample and head that count."),
    per_sample: Path = typer.Option(
        None, "--per-sample", metavar="OUT.parquet", help="Write every sample's errors under the final modes."
    ),
) -> None:
    from mimic_core.eval.contract import read_predictions, read_samples
    from mimic_core.eval.metrics import evaluate, write_per_sample

    s = read_samples(samples)
    p = read_predictions(predictions, s, heads=None if heads else ["final"], max_modes=modes)
    if "final" not in p.heads:
        from mimic_core.eval.contract import ContractError

        raise ContractError(", ".join(map(str, predictions)), "no rows of head final")
    res = evaluate(s, p)
    if per_sample is not None:
        write_per_sample(per_sample, s, p)
    if as_json:
        print_json(_json(res, heads))
    else:
        _print(res, p, LONG if long else SHORT, heads, per_sample)


def _clean(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}


def _json(res: dict, heads: bool) -> dict:
    out = {}
    for subset, by_head in res.items():
        row = _clean(by_head["final"])
        if heads:
            row["heads"] = {h: _clean(m) for h, m in by_head.items() if h != "final"}
        out[subset] = row
    return out


def _print(res: dict, preds, columns: tuple[str, ...], heads: bool, per_sample: Path | None) -> None:
    from rich.table import Table

    meta = preds.metadata[0] if preds.metadata else {}
    title = ", ".join(preds.paths)
    if meta.get("config_hash"):
        title += f" (config {meta['config_hash']}, catalog {meta.get('catalog_hash', '?')})"
    table = Table(title=title)
    names = ["subset"] + (["head"] if heads else []) + ["samples", *columns]
    for c in names:
        table.add_column(c, justify="left" if c in ("subset", "head") else "right", no_wrap=True)
    for subset, by_head in res.items():
        order = ["final"] + [h for h in by_head if h != "final"]  # the final modes first, then I, S, M, L, QF
        for i, h in enumerate(order):
            m = by_head[h]
            cells = [subset if i == 0 else ""] + ([h] if heads else []) + [str(m["samples"])]
            cells += [_fmt(m[c]) if c in m else "-" for c in columns]
            table.add_row(*cells)
    # wide enough for every header and value: the table in the paper's layout is never wrapped or cut
    need = 4 + sum(max(len(c), 9) + 3 for c in names)
    con = stdout_console()
    if con.width < need:
        con = stdout_console(need)
    con.print(table)
    con.print(
        "metres; mAP in [0, 1]; n/a: no sample with a valid ground truth at that step; -: beyond the head's horizon"
        if heads
        else "metres; mAP in [0, 1]; n/a: no sample with a valid ground truth at that step"
    )
    if per_sample is not None:
        con.print(f"per-sample errors: {per_sample}")


def _fmt(v: float) -> str:
    return "n/a" if isinstance(v, float) and math.isnan(v) else f"{v:.3f}"
