"""`mimic yield-probe`: does a policy stop where the privileged expert stops (replayed collect-online drives)."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_viz.commands._common import print_json, stdout_console


def register(app: typer.Typer) -> None:
    app.command(
        "yield-probe",
        help="Replay `mimic collect-online` drives through a policy (open loop, the inputs the driving policy "
        "read at each step) and check the steps where the privileged expert's label stops or nearly (goes "
        "less than --stop-m in 2 s, for someone crossing): how often the policy's best mode (the one the "
        "controller follows) stops there too, how often any of its modes does, the scores of the best and the "
        "slowest mode, and how far the label, the best mode and each shorter head (I, S, M) go in 1 s. Tells "
        "a policy that scores its stopping mode too low from one that never predicts a stop.\n\n"
        "Example: mimic yield-probe runs/online runs/online_collect --routes 10",
    )(yield_probe_cmd)


def yield_probe_cmd(
    source: Path = typer.Argument(..., metavar="RUN_DIR", help="A run directory or a checkpoint."),
    folder: Path = typer.Argument(..., metavar="COLLECT_DIR", help="A `mimic collect-online` output folder."),
    routes: int = typer.Option(None, "--routes", min=1, help="Only the first N drives."),
    every_drive: bool = typer.Option(
        False, "--every-drive", help="Replay the drives without a yielding step too (by default skipped)."
    ),
    stop_m: float = typer.Option(0.8, "--stop-m", min=0.01, help="A label going less than this in 2 s stops (m)."),
    frozen_history: bool = typer.Option(
        False,
        "--frozen-history",
        help="Every history frame shows the step's own image (no motion in what the policy sees; times and "
        "ego states kept): compare with a plain run to see how much it reads from its earlier frames.",
    ),
    threads: int = typer.Option(1, "--threads", min=1, help="Torch threads."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (the summary and every step)."),
) -> None:
    from mimic_core.eval.yield_probe import reading, replay_drives, summarize_stops

    rows = replay_drives(
        source,
        folder,
        routes=routes,
        only_yielding_routes=not every_drive,
        threads=threads,
        frozen_history=frozen_history,
    )
    summary = summarize_stops(rows, stop_m)
    if as_json:
        print_json(
            {
                "run": str(source),
                "collect": str(folder),
                "frozen_history": frozen_history,
                "summary": summary,
                "steps": rows,
            }
        )
        return
    con = stdout_console()
    s = summary
    con.print(
        f"{Path(folder).name}: {s['steps']} steps of the drives"
        f"{'' if every_drive else ' with someone to yield to'}, {s['yielding_steps']} "
        f"where the expert yields; {s['stops']} where its label goes < {s['stop_m']:g} m in 2 s"
    )
    if s["stops"]:
        con.print(
            f"best mode stops too: {s['best_stops']} of {s['stops']}; some mode stops: {s['any_stops']} of "
            f"{s['stops']}; median score best {s['best_score']:.3f}, slowest {s['slowest_score']:.3f}"
        )
        a, e = s["at_stops"], s["elsewhere"]

        def f(v) -> str:
            return "n/a" if v is None else f"{v:.2f}"

        con.print("median 1 s displacement (m)   label   best   head I   head S   head M")
        for name, m in (("where the expert stops", a), ("elsewhere", e)):
            con.print(
                f"{name:<28} {f(m['label_1s']):>6} {f(m['best_1s']):>6} {f(m['head_I_1s']):>8} "
                f"{f(m['head_S_1s']):>8} {f(m['head_M_1s']):>8}"
            )
    con.print(reading(s))
