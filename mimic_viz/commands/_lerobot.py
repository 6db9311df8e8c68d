"""What `mimic info` and `mimic view` do with a LeRobot dataset folder (its episodes play the part of logs)."""

from __future__ import annotations

from pathlib import Path

from mimic_core.errors import ConfigError
from mimic_core.lerobot.read import open_lerobot
from mimic_viz.commands._common import print_json, stdout_console

#: episodes listed by `mimic info` before the rest are summed up in a line
EPISODES_SHOWN = 50


def dataset_alone(paths: list[Path]) -> Path:
    """The one LeRobot dataset folder of ``mimic view``'s paths (it is viewed alone)."""
    if len(paths) != 1:
        raise ConfigError(f"{paths[0]}: a LeRobot dataset is viewed alone; give its folder and nothing else")
    return paths[0]


def info_dataset(path: Path, as_json: bool) -> None:
    """``mimic info DATASET``: the dataset's fps, features, videos, tasks and episodes."""
    from rich.table import Table

    d = open_lerobot(path).describe()
    if as_json:
        print_json(d)
        return
    con = stdout_console()
    con.print(
        f"[bold]{d['path']}[/bold]  (LeRobot dataset {d['codebase_version']}, robot {d['robot_type'] or '-'})",
        highlight=False,
    )
    splits = ", ".join(f"{k} {v}" for k, v in d["splits"].items()) or "-"
    con.print(
        f"  {d['total_episodes']} episodes, {d['total_frames']} frames at {d['fps']} fps "
        f"({d['total_frames'] / d['fps']:.1f} s), {d['total_tasks']} tasks; splits: {splits}",
        highlight=False,
    )
    t = Table(title="Features")
    t.add_column("feature")
    t.add_column("dtype")
    t.add_column("shape", justify="right")
    t.add_column("names")
    for f in d["features"]:
        names = f["names"]
        shown = ", ".join(map(str, names)) if isinstance(names, list) else ("-" if names is None else str(names))
        t.add_row(
            f["name"], f["dtype"], "x".join(map(str, f["shape"])), shown if len(shown) < 70 else shown[:67] + "..."
        )
    con.print(t)
    if len(d["cameras"]) > 1:
        con.print(f"Cameras ({len(d['cameras'])}): {', '.join(d['cameras'])}", highlight=False)
    for v in d["videos"]:
        con.print(
            f"Video {v['key']}: {v['codec']} {v['pix_fmt']} {v['width']}x{v['height']} at {v['fps']} fps, "
            f"{v['files']} files",
            highlight=False,
        )
    t = Table(title="Episodes")
    for col in ("episode", "length", "duration s"):
        t.add_column(col, justify="right")
    t.add_column("source")
    t.add_column("task")
    for e in d["episodes"][:EPISODES_SHOWN]:
        src = " ".join(str(e[k]) for k in ("source", "log", "split") if k in e) or "-"
        t.add_row(str(e["index"]), str(e["length"]), f"{e['duration_s']:.1f}", src, "; ".join(e["tasks"]) or "-")
    con.print(t)
    if len(d["episodes"]) > EPISODES_SHOWN:
        con.print(f"  ... and {len(d['episodes']) - EPISODES_SHOWN} more episodes (--json lists them all)")
