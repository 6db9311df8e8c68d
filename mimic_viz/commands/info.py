"""`mimic info`: what is in a log."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import typer

from mimic_viz.commands._common import camera_option, parse_roles, print_json, stdout_console


def register(app: typer.Typer) -> None:
    app.command(
        "info",
        help="Describe a log: channels (schema, encoding, count, rate), detected topic roles, its cameras, duration, "
        "distance travelled, speed statistics and warnings. Chunks are CRC-checked as they are read; --check "
        "reads and checks every chunk first. A LeRobot dataset folder (meta/info.json, e.g. from mimic "
        "export-lerobot) gets its fps, features, videos, tasks and episodes (index, length, duration, tasks).\n\n"
        "Example: mimic info recordings/sample/log_000.mcap --check --json",
    )(info)


def info(
    log_path: Path = typer.Argument(
        ..., metavar="LOG", help="An MCAP log file, or a LeRobot dataset folder (one with meta/info.json)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of tables."),
    role: list[str] = typer.Option([], "--role", help="Override a topic role, e.g. --role camera=/cam/image."),
    camera: str = camera_option(),
    check: bool = typer.Option(
        False,
        "--check",
        help="Decompress and CRC-check every chunk (the whole file) "
        "before describing it; damaged chunks are warnings and left out.",
    ),
) -> None:
    from mimic_core.io import open_log
    from mimic_core.io.describe import check_chunks, describe_log

    if log_path.is_dir():  # a LeRobot dataset: its episodes play the part of logs
        from mimic_viz.commands._lerobot import info_dataset

        info_dataset(log_path, as_json)
        return
    with open_log(log_path, roles=parse_roles(role), camera=camera) as log:
        checked = check_chunks(log) if check else None
        d = describe_log(log)
    if checked is not None:
        d["check"] = checked
    if as_json:
        print_json(d)
    else:
        _print_tables(d)


def _fmt_time(t_ns: int | None) -> str:
    if t_ns is None:
        return "-"
    return datetime.fromtimestamp(t_ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + " UTC"


def _fmt_duration(d: dict) -> str:
    if d["start_ns"] is None:
        return "0 s (no messages)"
    ns = d["end_ns"] - d["start_ns"]
    return f"{ns} ns" if ns < 1_000_000 else f"{ns / 1e9:.3f} s"


def _print_tables(d: dict) -> None:
    from rich.table import Table

    con = stdout_console()  # never truncate topic names in pipes
    con.print(
        f"[bold]{d['path']}[/bold]  ({d['library'] or 'unknown writer'}"
        f"{', profile ' + d['profile'] if d['profile'] else ''})"
    )
    con.print(
        f"  {d['message_count']} messages in {d['chunks']} chunks, duration {_fmt_duration(d)} "
        f"({_fmt_time(d['start_ns'])} to {_fmt_time(d['end_ns'])})"
    )
    t = Table(title="Channels", show_lines=False)
    for col, just in (
        ("topic", "left"),
        ("schema", "left"),
        ("encoding", "left"),
        ("count", "right"),
        ("rate Hz", "right"),
        ("role", "left"),
    ):
        t.add_column(col, justify=just)
    role_of: dict[str, str] = {}
    for k, v in d["roles"].items():  # a plain role (camera, calibration) before a camera's own (camera:left)
        if ":" not in k or v not in role_of:
            role_of[v] = k
    for c in d["channels"]:
        t.add_row(
            c["topic"],
            c["schema"] or "-",
            c["message_encoding"],
            str(c["count"]),
            f"{c['rate_hz']:.2f}",
            role_of.get(c["topic"], "") if c["decodable"] else "[red]undecodable[/red]",
        )
    con.print(t)
    if d["camera"]:
        cam = d["camera"]
        con.print(
            f"Camera: {cam['topic']}, {cam['frames']} frames, {cam['model']} {cam['width']}x{cam['height']}, "
            f"fx={cam['fx']:.3f} fy={cam['fy']:.3f} cx={cam['cx']:.1f} cy={cam['cy']:.1f}"
        )
    else:
        con.print("Camera: [yellow]none[/yellow] - this log has no camera image topic")
    if len(d["cameras"]) > 1:
        ct = Table(title="Cameras")
        for col, just in (
            ("name", "left"),
            ("image topic", "left"),
            ("calibration topic", "left"),
            ("resolution", "left"),
            ("rate Hz", "right"),
            ("frames", "right"),
        ):
            ct.add_column(col, justify=just)
        for c in d["cameras"]:
            ct.add_row(
                c["name"] + (" (selected)" if c["selected"] else ""),
                c["topic"],
                c["calibration_topic"] or "-",
                f"{c['width']}x{c['height']}",
                f"{c['rate_hz']:.2f}",
                str(c["frames"]),
            )
        con.print(ct)
    tr = d["trajectory"]
    if tr["samples"]:
        line = f"Trajectory ({tr['source']}): {tr['samples']} samples, {tr['distance_m']:.1f} m travelled"
        if "speed_mps" in tr:
            s = tr["speed_mps"]
            line += (
                f", speed mean {s['mean']:.2f} / median {s['median']:.2f} / p95 {s['p95']:.2f} / max "
                f"{s['max']:.2f} m/s, stationary {100 * tr['stationary_fraction']:.0f}%, reversing "
                f"{100 * tr['reversing_fraction']:.0f}%"
            )
        con.print(line)
        if "gps_odometry_disagreement_m" in tr:
            g = tr["gps_odometry_disagreement_m"]
            con.print(
                f"GPS vs odometry: median {g['median']:.2f} m, max {g['max']:.2f} m "
                f"(GPS coverage {100 * tr['gps_coverage']:.0f}%)"
            )
    else:
        con.print("Trajectory: none - the log has no pose, odometry or GPS topic")
    if d["metadata"]:
        con.print("Metadata: " + ", ".join(sorted(d["metadata"])))
    if "check" in d:
        c = d["check"]
        verdict = "all pass" if not c["bad"] else f"[red]{c['bad']} damaged[/red] (see the warnings)"
        con.print(f"Check: {c['chunks']} chunks decompressed and CRC-checked ({c['with_crc']} carry a CRC): {verdict}")
    # Warnings were already printed on stderr as they happened.
