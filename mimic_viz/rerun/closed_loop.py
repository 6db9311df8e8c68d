"""A closed-loop drive in Rerun: the ``closed_loop`` layer and a failed route's recording.

:func:`log_closed_loop` is the layer (declared in :mod:`.registry`; on by
default, drawn for logs that have ``/closed_loop/step``, which ``mimic
closed-loop --save-logs`` writes): at every policy step its final modes from
the robot, in 3-D (world frame) and projected into the fisheye, the mode the
controller followed green and wider, the others on the score ramp
(:func:`~mimic_viz.closed_loop.mode_colors`); the goal the policy had (the
current waypoint), in 3-D and in the image; the world's people; the route's
polyline, waypoints and safe path (static); and at the end a marker where the
robot stopped, labelled with the outcome, with the outcome and every
intervention as a text log. Each step's rows stay shown (Rerun's latest-at)
until the next step, 0.2 s later.

:func:`drive_recording` is the recording of one saved drive with the default
layers (the camera, the robot's pose and path in 3-D, the driven future, the
speed, and this layer): what ``mimic closed-loop --failures`` writes per
failed route.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr

from mimic_core.io.futures import with_origin
from mimic_viz import style
from mimic_viz.closed_loop import read_drive
from mimic_viz.excerpt import LogExcerpt, project_ego_ground, world_to_ego_xy
from mimic_viz.rerun import entities
from mimic_viz.rerun.policy import ModeRows
from mimic_viz.rerun.recording import Output, parse_layers, view_logs
from mimic_viz.rerun.timeline import set_time, time_columns
from mimic_viz.style import RERUN

#: heights above the ground in 3-D (m): the route under the driven path's future, the goal above the modes
ROUTE_Z, SAFE_PATH_Z, GOAL_Z, PEOPLE_Z = 0.015, 0.02, 0.15, 0.9
#: line and point radii in 3-D (m)
ROUTE_M, SAFE_PATH_M, WAYPOINT_M, END_M = 0.03, 0.025, 0.12, 0.3


def _levels(outcome: str | None) -> str:
    return "INFO" if outcome == "reached" else "ERROR"


def log_closed_loop(rec, excerpt: LogExcerpt, opts) -> int:
    """The closed-loop layer (see the module docstring); returns the number of steps drawn."""
    from mimic_core.eval.closed_loop.collision import PERSON_RADIUS

    drive = read_drive(excerpt.log)
    in_range = np.flatnonzero((drive.t_ns >= excerpt.start_ns) & (drive.t_ns < excerpt.end_ns))
    # the route, static
    if len(drive.polyline):
        rec.log(
            entities.CLOSED_LOOP_ROUTE,
            rr.LineStrips3D(
                [np.column_stack([drive.polyline, np.full(len(drive.polyline), ROUTE_Z)])],
                colors=[style.ROUTE_ON_DARK.rgb],
                radii=[ROUTE_M],
                show_labels=False,
                labels=[f"route {drive.index:03d} ({drive.kind}, {drive.route.get('length_m', 0):.1f} m)"],
            ),
            static=True,
        )
        wp = drive.waypoints
        rec.log(
            entities.CLOSED_LOOP_WAYPOINTS,
            rr.Points3D(
                np.column_stack([wp, np.full(len(wp), ROUTE_Z)]),
                colors=[style.WAYPOINT.rgb] * len(wp),
                radii=[WAYPOINT_M] * len(wp),
                labels=[f"waypoint {k}" + (" (goal)" if k == len(wp) - 1 else "") for k in range(len(wp))],
                show_labels=False,
            ),
            static=True,
        )
        safe = drive.safe_path
        if safe is not None:
            rec.log(
                entities.CLOSED_LOOP_SAFE_PATH,
                rr.LineStrips3D(
                    [np.column_stack([safe, np.full(len(safe), SAFE_PATH_Z)])],
                    colors=[style.SAFE_PATH.rgb],
                    radii=[SAFE_PATH_M],
                    labels=["safe path"],
                    show_labels=False,
                ),
                static=True,
            )
    if len(in_range):
        _log_steps(rec, excerpt, drive, in_range)
        people_t = drive.t_ns[in_range]
        if drive.scene is not None and drive.scene.pedestrians:
            pos, kinds = [], []
            for t in people_t:
                xy, kinds = drive.people_at(int(t))
                pos.append(np.column_stack([xy, np.full(len(xy), PEOPLE_Z)]))
            colors = [(style.PERSON_CROSSING if k == "across" else style.PERSON).rgb for k in kinds]
            n = len(kinds)
            rec.send_columns(
                entities.CLOSED_LOOP_PEOPLE,
                indexes=time_columns(excerpt, people_t),
                columns=rr.Points3D.columns(
                    positions=np.concatenate(pos),
                    colors=np.tile(np.array(colors, np.uint8), (len(pos), 1)),
                    radii=np.full(n * len(pos), PERSON_RADIUS),
                    labels=[f"person ({k})" for k in kinds] * len(pos),
                ).partition([n] * len(pos)),
            )
    # interventions and the outcome, as text; a marker where it ended
    texts = [
        (
            drive.start_ns + int(round(float(iv["t_s"]) * 1e9)),
            "WARN",
            f"intervention: {iv.get('cause')}"
            + (f" ({iv['detail']})" if iv.get("detail") else "")
            + f" at {float(iv['t_s']):.1f} s, {float(iv.get('s', 0)):.1f} m along the route",
        )
        for iv in drive.interventions
    ]
    if drive.outcome is not None:
        o = drive.outcome
        texts.append(
            (
                drive.end_ns,
                _levels(drive.outcome_name),
                f"route {drive.index:03d} ({drive.kind}): {drive.outcome_text()}; "
                f"drove {float(o.get('distance_m', 0)):.1f} m of {float(o.get('shortest_m', 0)):.1f} m, "
                f"SPL {float(o.get('spl', 0)):.2f}, "
                f"{len(drive.interventions)} interventions, policy {drive.policy}",
            )
        )
    texts = [x for x in texts if excerpt.start_ns <= x[0] < excerpt.end_ns]
    if texts:
        t = np.array([x[0] for x in texts], np.int64)
        rec.send_columns(
            entities.CLOSED_LOOP_LOG,
            indexes=time_columns(excerpt, t),
            columns=rr.TextLog.columns(text=[x[2] for x in texts], level=[x[1] for x in texts]),
        )
    if drive.outcome is not None and excerpt.start_ns <= drive.end_ns < excerpt.end_ns:
        ex, ey, _ = drive.end_pose()
        color = style.OUTCOME_FAILED if drive.failed else style.OUTCOME_REACHED
        set_time(rec, excerpt, drive.end_ns)
        rec.log(
            entities.CLOSED_LOOP_END,
            rr.Points3D(
                [[ex, ey, GOAL_Z]], colors=[color.rgb], radii=[END_M], labels=[drive.outcome_text()], show_labels=True
            ),
        )
    return len(in_range)


def _log_steps(rec, excerpt: LogExcerpt, drive, steps: np.ndarray) -> None:
    """Every step's modes and goal, in 3-D and in the image."""
    camera = excerpt.has_camera
    rows = ModeRows(excerpt)
    for k in steps:
        paths = drive.modes_world(int(k))
        ego = with_origin(np.asarray(drive.modes[k], np.float64)[:, :, :2]) if len(paths) else np.zeros((0, 1, 2))
        chosen = int(drive.chosen[k])
        scores = drive.scores[k]
        order = [j for j in range(len(paths)) if j != chosen] + ([chosen] if chosen < len(paths) else [])
        labels = [f"{'followed ' if j == chosen else ''}mode {j}: {float(scores[j]):.3g}" for j in range(len(paths))]
        rows.add(paths, ego, drive.colors(int(k)), order, chosen, labels)
    t = drive.t_ns[steps]
    index = time_columns(excerpt, t)
    rows.send(rec, entities.CLOSED_LOOP_MODES, entities.IMAGE_CLOSED_LOOP_MODES, index)
    goals = drive.goal_xy[steps]
    rec.send_columns(
        entities.CLOSED_LOOP_GOAL,
        indexes=index,
        columns=rr.Points3D.columns(
            positions=np.column_stack([goals, np.full(len(goals), GOAL_Z)]),
            colors=np.tile(style.GOAL.rgb, (len(t), 1)),
            radii=np.full(len(t), RERUN.goal_m),
            labels=["goal"] * len(t),
        ),
    )
    if not camera:
        return

    pose = drive.pose[steps]
    ego_goal = world_to_ego_xy(goals[:, None, :], pose[:, 0], pose[:, 1], pose[:, 2])
    uv, ok = project_ego_ground(excerpt.camera, excerpt.mount, ego_goal)
    seen = ok[:, 0]
    pts = uv[seen, 0]
    rec.send_columns(
        entities.IMAGE_CLOSED_LOOP_GOAL,
        indexes=index,
        columns=rr.Points2D.columns(
            positions=pts,
            colors=np.tile(style.GOAL.rgb, (len(pts), 1)),
            radii=np.full(len(pts), RERUN.goal_px),
            labels=["goal"] * len(pts),
        ).partition(seen.astype(int)),
    )


def drive_recording(log_path: str | os.PathLike, out: str | os.PathLike, *, layers=None) -> Path:
    """A saved closed-loop drive as a Rerun recording ``out`` (.rrd), with the default layers (``layers``: others,
    as ``mimic view --layers`` takes them; ``closed_loop`` is added); returns ``out``."""
    use = tuple(dict.fromkeys([*parse_layers(layers), "closed_loop"]))
    (res,) = view_logs([Path(log_path)], Output(save=Path(out)), layers=list(use))
    return Path(res.path)


__all__ = ["drive_recording", "log_closed_loop"]
