"""`mimic distributions`: the goals and motion a policy trains on against those the closed loop hands it."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mimic_core.errors import LogError
from mimic_viz.commands._common import print_json, progress_display, stdout_console
from mimic_viz.figures import check_figure_path

FORMAT = "mimic.distributions/1"


def register(app: typer.Typer) -> None:
    app.command(
        "distributions",
        help="Training goals vs closed-loop goals: the kept train-split samples of CATALOG (goal distance and "
        "bearing, speed, yaw rate, heading change over the next 8 s) against every 5 Hz step of the scripted "
        "oracle driving N seeded routes as `mimic closed-loop` makes them (the goal handed to the policy, the "
        "robot's speed and yaw rate, the turn ahead); writes one figure of both distributions and FIG.json "
        "(the summaries) beside it, and prints the summaries side by side.\n\n"
        "Example: mimic distributions recordings/catalog.parquet --routes 20 --length short --seed 0 "
        "--out runs/distributions.png",
    )(distributions_cmd)


def distributions_cmd(
    catalog: Path = typer.Argument(..., metavar="CATALOG", help="A curation catalog (.parquet)."),
    routes: int = typer.Option(20, "--routes", min=1, help="Number of routes to drive."),
    length: str = typer.Option("short", "--length", help="short (~20 m, a turn or a crossing) or long (~400 m)."),
    seed: int = typer.Option(
        0,
        "--seed",
        min=0,
        help="Seed of the routes and their worlds (as `mimic closed-loop --seed`: same seed, same routes).",
    ),
    pedestrians: bool = typer.Option(False, "--pedestrians", help="People walking along and across the routes."),
    out: Path = typer.Option(
        ..., "--out", metavar="FIG.png", help="The figure (.png, .pdf or .svg); FIG.json goes beside it."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the summaries as one JSON object."),
) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn

    from mimic_core.curation.goal_stats import training_goal_summary, training_goals
    from mimic_core.eval.closed_loop.route_stats import drive_routes, route_goal_summary
    from mimic_core.io.atomic import atomic_write_text
    from mimic_viz.figures.distributions import distributions_figure

    if length not in ("short", "long"):
        raise typer.BadParameter(f"expected short or long, got {length!r}", param_hint="--length")
    out = check_figure_path(out)  # before any work
    train, info = training_goals(catalog, "train", with_info=True)
    if not train.height:
        raise LogError(catalog, f"no kept samples in the train split ({info.reason}): nothing to compare")
    with progress_display(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), transient=True
    ) as bar:
        task = bar.add_task("routes", total=routes)

        def progress(done: int, total: int, last) -> None:
            bar.update(task, completed=done, description=f"routes ({last.outcome})" if last is not None else "routes")

        steps, table = drive_routes(routes, length, seed, pedestrians=pedestrians, policy="oracle", progress=progress)
    doc = {
        "format": FORMAT,
        "catalog": str(catalog),
        "settings": {
            "split": "train",
            "kept_only": True,
            "routes": routes,
            "length": length,
            "seed": seed,
            "pedestrians": bool(pedestrians),
            "policy": "oracle",
        },
        "training": training_goal_summary(train, info),
        "routes": route_goal_summary(steps, table),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    title = (
        f"Goals and motion: {train.height} kept train samples of {Path(catalog).name} "
        f"({doc['training']['logs']} log(s)) vs {steps.height} closed-loop steps on {routes} {length} route(s), "
        f"seed {seed}{', with pedestrians' if pedestrians else ''} (oracle)"
    )
    distributions_figure(
        train,
        steps,
        out,
        routes_df=table,
        train_label="training (kept, train split)",
        route_label="closed loop (oracle)",
        title=title,
    )
    js = out.with_suffix(".json")
    doc["figure"], doc["json"] = str(out), str(js)
    atomic_write_text(js, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    if as_json:
        print_json(doc)
        return
    _print(doc)


def _fmt(v, spec: str = ".1f", pct: bool = False) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.1f}%" if pct else format(v, spec)


def _print(doc: dict) -> None:
    from rich.table import Table

    t, r = doc["training"], doc["routes"]
    con = stdout_console()
    sc = t.get("split_scheme", {})
    con.print(
        f"training: {t['samples']} kept train samples from {t['logs']} log(s) (split {sc.get('scheme', '?')}); "
        f"closed loop: {r['samples']} steps on {r.get('routes', 0)} route(s) "
        + ", ".join(f"{k} {n}" for k, n in r.get("kinds", {}).items())
        + "; outcomes "
        + ", ".join(f"{k} {n}" for k, n in r.get("outcomes", {}).items())
    )
    tab = Table(title="goals and motion: training vs closed loop")
    tab.add_column("quantity")
    tab.add_column("training", justify="right")
    tab.add_column("closed loop", justify="right")

    def q3(d: dict, spec: str = ".1f") -> str:
        if not d.get("n"):
            return "-"
        return " / ".join(format(d[k], spec) for k in ("p05", "p50", "p95"))

    for name, key, spec in (
        ("goal distance p05/p50/p95 (m)", "goal_d_m", ".1f"),
        ("|goal bearing| p05/p50/p95 (deg)", "abs_goal_bearing_deg", ".1f"),
        ("speed p05/p50/p95 (m/s)", "speed_mps", ".2f"),
        ("|yaw rate| p05/p50/p95 (deg/s)", "abs_yaw_rate_dps", ".1f"),
        ("|turn over 8 s| p05/p50/p95 (deg)", "abs_turn_8s_deg", ".1f"),
    ):
        tab.add_row(name, q3(t[key], spec), q3(r[key], spec))
    for name, key in (
        ("goals |bearing| > 45 deg", "bearing_abs_gt_45deg"),
        ("goals |bearing| > 90 deg", "bearing_abs_gt_90deg"),
        ("goals farther than 6 m", "goal_d_gt_6m"),
        ("goals farther than 12 m", "goal_d_gt_12m"),
        ("goals nearer than 2 m", "goal_d_lt_2m"),
        ("|yaw rate| > 20 deg/s", "yaw_rate_abs_gt_20dps"),
        ("|turn over 8 s| > 30 deg", "turn_8s_abs_gt_30deg"),
    ):
        tab.add_row(name, _fmt(t["shares"][key], pct=True), _fmt(r["shares"][key], pct=True))
    con.print(tab)
    if t.get("goal_strategies"):
        con.print(
            "training goal strategies: "
            + "; ".join(
                f"{k} {100 * v['share']:.0f}% (median {v['goal_d_m'].get('p50', 0):.1f} m)"
                for k, v in t["goal_strategies"].items()
            )
        )
    if r.get("turns_deg"):
        con.print(
            f"route corners: {len(r['turns_deg'])}, mean |turn| {r['abs_turn_deg_mean']:.1f} deg; "
            f"longest waypoint leg {r['waypoint_spacing_max_m']:.1f} m"
        )
    con.print(f"wrote {doc['figure']} and {doc['json']}")
