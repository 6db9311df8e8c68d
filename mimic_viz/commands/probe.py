"""`mimic probe`: what a trained policy does on one frame when one of its inputs is changed (a goal sweep)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mimic_core.parsing import parse_list
from mimic_viz.commands._common import print_json
from mimic_viz.figures import check_figure_path


def register(app: typer.Typer) -> None:
    app.command(
        "probe",
        help="Probe a trained policy on one camera frame of a log. --goal-sweep (the one probe for now): the "
        "frame's real inputs (history images, ego history, camera) with the goal replaced by synthetic goals, "
        "bearings -180..180 deg (0 ahead, + left) every --bearing-step at each of --distances, and once with "
        "the goal token masked; records every final mode's score and bearing (endpoint, and at 2 m of path) "
        "and the best mode (the one the controller follows). Prints per distance the best mode's bearing "
        "error and the slope of its bearing against the goal's (1: it goes where its goal is; 0: it ignores "
        "its goal), writes the figure and FIG.json (the whole result) beside it.\n\n"
        "Example: mimic probe runs/cpu recordings/sample/log_000.mcap --frame 400 --goal-sweep "
        "--catalog recordings/catalog.parquet --out figs/probe_400.png",
    )(probe_cmd)


def probe_cmd(
    source: Path = typer.Argument(..., metavar="RUN_DIR", help="A run directory or a checkpoint."),
    log: Path = typer.Argument(..., metavar="LOG", help="An MCAP log file."),
    frame: int = typer.Option(..., "--frame", metavar="F", help="The camera frame to probe."),
    goal_sweep: bool = typer.Option(
        False, "--goal-sweep", help="Sweep synthetic goals (required: the one probe for now)."
    ),
    distances: str = typer.Option("3,6,12", "--distances", metavar="D1,D2,...", help="Goal distances, metres."),
    bearing_step: float = typer.Option(15.0, "--bearing-step", help="Goal bearing step, degrees (0 < step <= 180)."),
    catalog: Path = typer.Option(
        None,
        "--catalog",
        help="Curation catalog: the frame's own goal is run too (when "
        "the frame is one of its rows), and its frames are the history's, as in training.",
    ),
    out: Path = typer.Option(..., "--out", metavar="FIG.png|pdf|svg", help="The figure (FIG.json goes beside it)."),
    device: str = typer.Option("cpu", "--device", help="cpu or cuda."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (the result, and the paths written)."),
) -> None:
    from mimic_core.eval.probe import goal_sweep as run_goal_sweep
    from mimic_core.eval.probe import sweep_bearings
    from mimic_core.io.atomic import atomic_write_text
    from mimic_viz.figures.probe import goal_sweep_figure

    if not goal_sweep:
        raise typer.BadParameter("choose a probe: --goal-sweep (the one probe for now)", param_hint="--goal-sweep")
    out = check_figure_path(out)  # before any work
    json_path = out.with_suffix(".json")
    dists = parse_list(distances, float, what="--distances")
    result = run_goal_sweep(
        source, log, frame, bearings_deg=sweep_bearings(bearing_step), distances_m=dists, catalog=catalog, device=device
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    goal_sweep_figure(result, out)
    atomic_write_text(json_path, json.dumps(result, allow_nan=False) + "\n")
    if as_json:
        print_json({**result, "outputs": {"figure": str(out), "json": str(json_path)}})
        return
    print(table(result))
    print(f"wrote {out}, {json_path}")


def _f(v, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def table(result: dict) -> str:
    """The printed summary: one line per distance (best-mode bearing error, fit slope and correlation at the
    endpoint and at 2 m of path), the masked-goal best mode and the frame's own goal when known."""
    s = result["summary"]
    st = result["settings"]
    lines = [
        f"{Path(result['log']).name} frame {result['frame']}: goal sweep of {len(st['bearings_deg'])} bearings "
        f"x {len(st['distances_m'])} distances ({Path(result['checkpoint']).name})",
        f"{'distance':>8}  {'MAE':>6}  {'slope':>6}  {'r':>6}  {'2m MAE':>6}  {'2m slope':>8}  reading",
    ]
    for p in s["per_distance"]:
        e, a = p["endpoint"], p["at_2m"]
        lines.append(
            f"{p['distance_m']:>6g} m  {_f(e['mae_deg'], '5.1f'):>5}\u00b0  {_f(e['slope'], '6.2f'):>6}  "
            f"{_f(e['corr'], '6.2f'):>6}  {_f(a['mae_deg'], '5.1f'):>5}\u00b0  {_f(a['slope'], '8.2f'):>8}  "
            f"{p['reading']}"
        )
    lines.append(
        f"(MAE: best-mode endpoint bearing vs goal bearing, every bearing; slope, r: over |bearing| <= "
        f"{st['front_deg']:g} deg)"
    )
    if result.get("masked") is not None:
        lines.append(f"goal masked: best mode endpoint bearing {_f(s['masked_best_endpoint_bearing_deg'], '+.1f')} deg")
    a = result.get("actual_goal")
    if a is not None:
        lines.append(
            f"catalog goal ({a['distance_m']:.1f} m, {a['bearing_deg']:+.1f} deg): best mode endpoint bearing "
            f"{_f(a['best_endpoint_bearing_deg'], '+.1f')} deg"
        )
    return "\n".join(lines)
