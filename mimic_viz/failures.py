"""A policy's worst samples (``mimic failures``): the ranked table, a figure and a recording per failure.

``worst_failures`` ranks the per-sample errors (:mod:`mimic_core.eval.per_sample`)
and places each failure in its log (found by name with
:func:`~mimic_core.io.discover.find_logs`); ``write_failures`` makes, for
each, a panel of its camera frame with the predicted final modes
(:func:`~mimic_viz.figures.panels.frame_figure`) and a Rerun recording of the
window around it with the policy layers (:func:`~mimic_viz.rerun.recording.view_logs`).

``closed_loop_failures`` does the same for a closed-loop run (``mimic closed-loop --out DIR``): for each
route that did not reach its goal, a bird's-eye figure of the drive
(:func:`~mimic_viz.figures.closed_loop.drive_figure`) and a recording of its saved log with the
closed-loop layer (:func:`~mimic_viz.rerun.closed_loop.drive_recording`).
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mimic_core.errors import LogError, MimicError
from mimic_viz.closed_loop import failed_routes, read_drive, route_log_name
from mimic_viz.figures.closed_loop import drive_figure
from mimic_viz.rerun.registry import default_layers

#: seconds of log before and after a failure in its recording
WINDOW_S = 4.0
#: width of a failure's panel, inches (one panel, larger than a grid's so the modes can be read)
FIGURE_WIDTH_IN = 5.5
#: the errors shown beside the ranking metric, in this order
ERROR_COLUMNS = ("minADE_1s", "minFDE_1s", "L2_1s", "L2_2s", "L2_4s", "L2_8s", "tp_1s")


def locate_logs(names, folders) -> dict[str, Path]:
    """{log name as the files write it: its MCAP file} for the names found under ``folders`` (searched recursively).

    A name (a log's key, :mod:`mimic_core.io.discover`) matches a file whose path ends with it, or whose stem
    it is (``robot1/day1/log_000.mcap``, ``log_000.mcap`` or ``log_000``), so same-named logs of two robots
    find their own; folders that do not exist or hold no log are passed over; names not found are left out.
    """
    from mimic_core.io.discover import find_logs, naming_log

    files: list[Path] = []
    for folder in folders:
        if folder is None or not Path(folder).is_dir():
            continue
        try:
            files += find_logs([folder])
        except LogError:  # a folder without logs: the other folders may have them
            continue
    out = {}
    for name in names:
        for f in files:
            if naming_log([name], f.resolve())[0]:
                out[name] = f
                break
    return out


def default_log_folders(per_sample, samples=(), predictions=()) -> list[Path]:
    """Where ``mimic failures`` looks for the logs without ``--logs``: the folders the files' metadata name (those
    ``mimic predict`` found the catalog's logs in, then the catalog's folder:
    :func:`~mimic_core.eval.contract.log_dirs_of`), then the folders of the per-sample and SAMPLES files; each
    folder once."""
    from mimic_core.eval.contract import ContractError, log_dirs_of, read_metadata

    own = [Path(per_sample), *map(Path, samples)]
    named: list[Path] = []
    for f in [*own, *map(Path, predictions)]:
        try:
            named += log_dirs_of(read_metadata(f))
        except ContractError:  # a bad file is reported when it is read
            continue
    return list(dict.fromkeys([*named, *(f.parent for f in own)]))


def log_starts(paths: dict[str, Path]) -> dict[str, int]:
    """{name: the log's first message time, ns} (each log opened once)."""
    from mimic_core.io import open_log

    out = {}
    for name, path in paths.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a damaged log is reported when it is drawn, not here
            with open_log(path) as log:
                out[name] = int(log.start_ns)
    return out


def worst_failures(per_sample, metric: str = "minFDE_1s", top: int = 20, logs=()):
    """The ``top`` worst samples by ``metric`` as a polars frame, worst first.

    Columns: ``rank``, the per-sample columns, ``time_s`` (seconds from the
    log's start; null where the log is not found under ``logs``) and
    ``log_path`` (null likewise).
    """
    import polars as pl

    from mimic_core.eval.per_sample import read_per_sample, worst_samples

    table = read_per_sample(per_sample) if isinstance(per_sample, (str, os.PathLike)) else per_sample
    worst = worst_samples(table, metric, top)
    paths = locate_logs(worst["log"].unique(maintain_order=True).to_list(), logs)
    starts = log_starts(paths)
    names = worst["log"].to_list()
    t = worst["t_ns"].to_list()
    return worst.with_columns(
        pl.Series(
            "time_s", [(ti - starts[n]) / 1e9 if n in starts else None for n, ti in zip(names, t)], dtype=pl.Float64
        ),
        pl.Series("log_path", [str(paths[n]) if n in paths else None for n in names], dtype=pl.String),
    )


def check_logs_found(worst, folders=None) -> None:
    """A :class:`LogError` naming the first failure's log that was not found (under ``folders``, if given)."""
    missing = worst.filter(worst["log_path"].is_null())
    if missing.height:
        where = f" under {', '.join(map(str, folders))}" if folders else ""
        raise LogError(missing["log"][0], f"log not found{where} (give the folder that holds it with --logs DIR)")


@dataclass(frozen=True)
class FailureFiles:
    """What was written for one failure."""

    rank: int
    sample_id: str
    figure: Path
    recording: Path
    modes: int  # predicted modes drawn in the figure (0 without predictions)
    frame: int  # the sample's camera frame: where to put the recording's time cursor


def safe_name(text: str) -> str:
    """A file-name-safe version of a sample id (anything but letters, digits, ``-``, ``_``, ``.`` becomes ``_``)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("._") or "sample"


def _frame_of(excerpt_log, row: dict) -> int:
    if row.get("frame") is not None:
        return int(row["frame"])
    t = excerpt_log.frames.t_ns
    return int(np.clip(np.searchsorted(t, int(row["t_ns"]), "right") - 1, 0, len(t) - 1))


def _modes_of(policy, sample_id: str):
    """The final modes of one sample as figure :class:`~mimic_viz.figures.panels.Modes` (from the robot), or None."""
    if policy is None or not policy.has_predictions:
        return None
    from mimic_viz.figures.panels import Modes

    where = np.flatnonzero(policy.samples.sample_id == sample_id)
    return Modes(*policy.final_modes_of(int(where[0]))) if len(where) else None


def shifted_view(log, row: dict, policy) -> tuple[np.ndarray, np.ndarray] | None:
    """For a corrective (recovery) sample (``row``: its ``sample_id`` and ``t_ns``; ``policy``: a
    :class:`~mimic_viz.predictions.PolicyData` whose SAMPLES hold it): the current view synthesised
    from its shifted pose, at the camera's own size, and its label (N, 2) (the valid steps) in the
    shifted ego frame; None for a regular sample. ``mimic figure`` draws recovery samples with it too.

    The modes were predicted from that view, in that frame: drawing them over the recorded frame
    would put them alpha metres off."""
    from mimic_core.expansion.dataset import parse_variant

    variant = parse_variant(row["sample_id"])
    if variant is None or policy is None:
        return None
    from mimic_core.expansion.errors import WindowSkipped
    from mimic_core.expansion.perturb import PerturbConfig
    from mimic_core.expansion.synth import SynthConfig, WindowSynth

    alpha, profile, _style = variant
    where = np.flatnonzero(policy.samples.sample_id == row["sample_id"])
    if not len(where):
        return None
    cam = log.camera
    synth = WindowSynth(log, SynthConfig(size=(cam.width, cam.height)))
    try:
        window = synth.render_history(synth.perturb(int(row["t_ns"]), PerturbConfig(alpha=alpha, profile=profile)))
    except (MimicError, WindowSkipped) as e:
        warnings.warn(
            f"{row['sample_id']}: the shifted view cannot be synthesised ({e}); drawn over the recorded frame",
            stacklevel=2,
        )
        return None
    i = int(where[0])
    return window.views[-1].image, policy.samples.gt[i][policy.samples.valid[i], :2]


def _title(row: dict, metric: str) -> str:
    parts = [f"#{row['rank']} {row['sample_id']}", f"{metric} {row[metric]:.2f} m"]
    parts += [f"{c} {row[c]:.2f} m" for c in ("minADE_1s", "minFDE_1s") if c != metric and row.get(c) is not None]
    if row.get("tp_1s") is not None:
        parts.append("TP at 1 s" if row["tp_1s"] else "no TP at 1 s")
    return "  \u00b7  ".join(parts)


def write_failures(
    worst, out_dir, *, metric: str = "minFDE_1s", policy=None, window_s: float = WINDOW_S, progress=None
) -> list[FailureFiles]:
    """For each row of :func:`worst_failures`: ``OUT/<rank>_<sample>.png`` and ``OUT/<rank>_<sample>.rrd``.

    The figure is the sample's camera frame with the ground truth and (with
    ``policy``, a :class:`~mimic_viz.predictions.PolicyData` holding
    predictions) the final modes, best in green; the recording is the log from
    ``window_s`` before to ``window_s`` after the sample with the default layers
    and the policy layers its inputs allow. A row whose log was not found is a
    :class:`LogError`. ``progress(files)`` is called after each failure.
    """
    from mimic_core.io import open_log
    from mimic_viz.figures.panels import frame_figure
    from mimic_viz.rerun.recording import Output, policy_data, view_logs

    check_logs_found(worst)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    policy = policy_data(policy)
    given = policy.inputs.given if policy is not None else frozenset()
    layers = default_layers(given) + (("heads",) if "predictions" in given else ())
    written = []
    for row in worst.iter_rows(named=True):
        stem = f"{int(row['rank']):02d}_{safe_name(row['sample_id'])}"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with open_log(row["log_path"]) as log:
                frame = _frame_of(log, row)
                shifted = shifted_view(log, row, policy)
        modes = _modes_of(policy, row["sample_id"])
        title = _title(row, metric) + ("  \u00b7  view synthesised from the shifted pose" if shifted else "")
        figure = frame_figure(
            row["log_path"],
            [frame],
            out_dir / f"{stem}.png",
            modes=None if modes is None else {frame: modes},
            title=title,
            panel_width_in=FIGURE_WIDTH_IN,
            images=None if shifted is None else {frame: shifted[0]},
            truths=None if shifted is None else {frame: shifted[1]},
        )
        t = float(row["time_s"])
        (res,) = view_logs(
            [row["log_path"]],
            Output(save=out_dir / f"{stem}.rrd"),
            layers=layers,
            start_s=max(0.0, t - window_s),
            end_s=t + window_s,
            policy=policy,
            marks=[(int(row["t_ns"]), f"failure {_title(row, metric)} (frame {frame})")],
        )
        n_modes = 0 if modes is None else len(modes.scores)
        files = FailureFiles(int(row["rank"]), str(row["sample_id"]), figure, res.path, n_modes, frame)
        written.append(files)
        if progress:
            progress(files)
    return written


# -- a closed-loop run's failures ------------------------------------------------------------------


@dataclass(frozen=True)
class ClosedLoopFailureFiles:
    """What was written for one failed route."""

    index: int
    kind: str
    outcome: str
    text: str
    log: Path
    figure: Path
    recording: Path


def closed_loop_failures(
    results_dir: str | os.PathLike, out_dir: str | os.PathLike, *, logs_dir=None, progress=None
) -> list[ClosedLoopFailureFiles]:
    """For every route of the closed-loop run in ``results_dir`` whose outcome is not ``reached``:
    ``out_dir/route_NNN.png`` (:func:`~mimic_viz.figures.closed_loop.drive_figure`) and
    ``out_dir/route_NNN.rrd`` (:func:`~mimic_viz.rerun.closed_loop.drive_recording`), from its log
    under ``logs_dir`` (default ``results_dir/logs``). A failed route without a log is a
    :class:`LogError` before anything is written. ``progress(files)`` after each route."""
    from mimic_viz.rerun.closed_loop import drive_recording

    failed = failed_routes(results_dir, logs_dir)
    missing = [f for f in failed if f["log"] is None]
    if missing:
        where = Path(results_dir) / "logs" if logs_dir is None else Path(logs_dir)
        raise LogError(
            where / route_log_name(missing[0]["index"]),
            "no saved log of this failed route (run mimic closed-loop with --save-logs or --failures)",
        )
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for f in failed:
        stem = Path(route_log_name(f["index"])).stem
        drive = read_drive(f["log"])
        figure = drive_figure(drive, out_dir / f"{stem}.png")
        recording = drive_recording(f["log"], out_dir / f"{stem}.rrd")
        files = ClosedLoopFailureFiles(
            f["index"], str(f["kind"]), str(f["outcome"]), f["text"], f["log"], figure, recording
        )
        written.append(files)
        if progress:
            progress(files)
    return written


__all__ = [
    "ERROR_COLUMNS",
    "FIGURE_WIDTH_IN",
    "WINDOW_S",
    "ClosedLoopFailureFiles",
    "FailureFiles",
    "check_logs_found",
    "closed_loop_failures",
    "default_log_folders",
    "locate_logs",
    "log_starts",
    "safe_name",
    "shifted_view",
    "worst_failures",
    "write_failures",
]
