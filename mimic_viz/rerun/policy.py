"""The policy layers: ``log_modes``, ``log_heads``, ``log_anchors``, ``log_errors`` (one per layer).

They draw the :class:`~mimic_viz.predictions.LogPolicy` of an excerpt
(``excerpt.policy``): predicted trajectories are ego-frame waypoints at a
sample's ``t_ns`` (x forward, y left, 5 Hz from 0.2 s); each is drawn from the
robot (the ego origin is prepended) and moved into the world frame by the
robot's pose at ``t_ns``, or projected into the fisheye through the log's
camera model and mount as the ``future`` layer projects the ground truth
(:func:`~mimic_viz.excerpt.project_ego_ground`). A sample's modes are logged
at its time; frames after it show them (Rerun's latest-at) until the next
sample, or for :data:`~mimic_core.eval.hold.HOLD_S` when the next one is
further away (samples curation dropped), after which an empty row clears
them (:func:`~mimic_core.eval.hold.hold_rows`), so a stale prediction is
never drawn where the robot no longer is: the sample every viewer shows at
that time (:func:`~mimic_core.eval.hold.shown_at`), on both timelines.
Declared, with their needs, entities and views, in :mod:`.registry`.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from mimic_core.eval.hold import HOLD_S, hold_rows  # noqa: F401 - HOLD_S: this layer's hold, for callers
from mimic_core.eval.mode_rank import best_last
from mimic_core.io.futures import DENSIFY, densify, ego_to_world, with_origin  # noqa: F401
from mimic_viz import style
from mimic_viz.excerpt import LogExcerpt, project_ego_ground, true_runs
from mimic_viz.rerun import entities
from mimic_viz.rerun.timeline import time_columns
from mimic_viz.style import RERUN

#: heights of the policy's lines above the ground in 3-D (m): above the ground truth (0.03), below the goal
MODES_Z = 0.05
HEADS_Z = 0.04
ANCHORS_Z = 0.02


# -- geometry ---------------------------------------------------------------------------------------


def projected_pieces(excerpt: LogExcerpt, ego_xy: np.ndarray) -> list[np.ndarray]:
    """An ego-frame ground polyline (T, 2) in the fisheye: its visible pieces, each (n >= 2, 2) pixels."""
    uv, ok = project_ego_ground(excerpt.camera, excerpt.mount, densify(ego_xy))
    return [uv[a:b] for a, b in true_runs(ok) if b - a >= 2]


class ModeRows:
    """Rows of mode lines for ``send_columns``, one row per time: each mode in 3-D (world frame, at
    :data:`MODES_Z`) and its visible pieces in the fisheye; one highlighted mode per row drawn wider (the
    best, or the one a controller followed)."""

    def __init__(self, excerpt: LogExcerpt):
        self.excerpt, self.camera = excerpt, excerpt.has_camera
        self.strips3, self.colors3, self.radii3, self.labels3, self.n3 = [], [], [], [], []
        self.strips2, self.colors2, self.radii2, self.n2 = [], [], [], []

    def add(self, world, ego, colors, order, highlighted: int, labels) -> None:
        """One row: modes ``world`` and ``ego`` (M, T, 2), drawn in ``order`` (the last on top), each with
        its colour and label (indexed by mode)."""
        pieces = 0
        for j in order:
            wide = j == highlighted
            self.strips3.append(np.column_stack([world[j], np.full(len(world[j]), MODES_Z)]))
            self.colors3.append(colors[j].rgb)
            self.radii3.append(RERUN.best_mode_m if wide else RERUN.mode_m)
            self.labels3.append(labels[j])
            if self.camera:
                for piece in projected_pieces(self.excerpt, ego[j]):
                    self.strips2.append(piece)
                    self.colors2.append(colors[j].rgb)
                    self.radii2.append(RERUN.best_mode_px if wide else RERUN.mode_px)
                    pieces += 1
        self.n3.append(len(order))
        self.n2.append(pieces)

    def add_empty(self) -> None:
        """A row that clears the modes."""
        self.n3.append(0)
        self.n2.append(0)

    def send(self, rec, entity_3d: str, entity_image: str, index) -> None:
        """The rows, on ``index`` (one time per row); the image's only with a camera."""
        rec.send_columns(
            entity_3d,
            indexes=index,
            columns=rr.LineStrips3D.columns(
                strips=self.strips3,
                colors=self.colors3,
                radii=self.radii3,
                labels=self.labels3,
                show_labels=[False] * len(self.strips3),
            ).partition(self.n3),
        )
        if self.camera:
            rec.send_columns(
                entity_image,
                indexes=index,
                columns=rr.LineStrips2D.columns(strips=self.strips2, colors=self.colors2, radii=self.radii2).partition(
                    self.n2
                ),
            )


# -- rows over time ----------------------------------------------------------------------------------


def hold_index(excerpt: LogExcerpt, times: np.ndarray, which: np.ndarray) -> list:
    """Both timelines of the rows of :func:`~mimic_core.eval.hold.hold_rows` (``which`` -1: a clearing row).

    A sample's row goes on the frame shown at its time; a clearing row (at the first instant past the hold)
    on the first frame after the hold, so that on the frame timeline too every frame within the hold
    shows the sample (the frame shown at the clearing row's time is still within it)."""
    times = np.asarray(times, np.int64)
    frame = excerpt.frame_number_at(times)
    clear = np.asarray(which) < 0
    if excerpt.has_camera and len(excerpt.frames) and clear.any():
        frame[clear] = np.searchsorted(excerpt.frames.t_ns, times[clear], "left")
    return time_columns(excerpt, times, frame)


def _sample_poses(excerpt: LogExcerpt, t_ns: np.ndarray) -> dict[str, np.ndarray]:
    return excerpt.trajectory.states_at(np.asarray(t_ns, np.int64))


# -- the final modes ---------------------------------------------------------------------------------


def log_modes(rec, excerpt: LogExcerpt, opts) -> int:
    """The final modes of every sample: lines in 3-D (world frame) and projected into the fisheye.

    Coloured by score: the best green, the others on a ramp by score
    (:func:`~mimic_viz.style.mode_colors`); the best is drawn last (on top)
    and wider. Returns the number of samples drawn.
    """
    lp = excerpt.policy
    if lp is None or lp.final is None or not len(lp.t_ns):
        return 0
    final = lp.final
    pose = _sample_poses(excerpt, lp.t_ns)
    drawn = np.flatnonzero(pose["valid"] & final.mask.any(axis=1))
    if not len(drawn):
        return 0
    times, which = hold_rows(lp.t_ns[drawn], excerpt.end_ns)
    rows = ModeRows(excerpt)
    for w in which:
        if w < 0:
            rows.add_empty()
            continue
        i = int(drawn[w])
        slots = np.flatnonzero(final.mask[i])
        scores = final.score[i, slots]
        order = best_last(scores)  # the best on top
        best = order[-1]
        paths = with_origin(final.traj[i, slots, :, :2].astype(np.float64))
        world = ego_to_world(paths, pose["x"][i], pose["y"][i], pose["yaw"][i])
        labels = [
            f"{'best ' if j == best else ''}mode {int(final.mode[i, slots[j]])}: {scores[j]:.3g}"
            for j in range(len(slots))
        ]
        rows.add(world, paths, style.mode_colors(scores), order, best, labels)
    rows.send(rec, entities.MODES, entities.IMAGE_MODES, hold_index(excerpt, times, which))
    return len(drawn)


# -- every horizon head's modes -----------------------------------------------------------------------


def log_heads(rec, excerpt: LogExcerpt, opts) -> int:
    """Each horizon head's modes (I, S, M, L, QF), one entity per head, in 3-D (world frame) at each sample.

    A head's colour (:data:`~mimic_viz.style.HEAD_COLORS`), fainter for lower
    scores; the head's best mode wider. Returns rows sent over all heads.
    """
    lp = excerpt.policy
    if lp is None or not lp.heads or not len(lp.t_ns):
        return 0
    pose = _sample_poses(excerpt, lp.t_ns)
    total = 0
    for head, modes in lp.heads.items():
        drawn = np.flatnonzero(pose["valid"] & modes.mask.any(axis=1))
        if not len(drawn):
            continue
        times, which = hold_rows(lp.t_ns[drawn], excerpt.end_ns)
        color = style.HEAD_COLORS[head]
        strips, colors, radii, counts = [], [], [], []
        for w in which:
            if w < 0:
                counts.append(0)
                continue
            i = int(drawn[w])
            slots = np.flatnonzero(modes.mask[i])
            scores = modes.score[i, slots].astype(np.float64)
            span = scores.max() - scores.min()
            strength = (scores - scores.min()) / span if span > 0 else np.ones(len(scores))
            order = best_last(scores)
            best = order[-1]
            world = ego_to_world(
                with_origin(modes.traj[i, slots, :, :2].astype(np.float64)), pose["x"][i], pose["y"][i], pose["yaw"][i]
            )
            for j in order:
                strips.append(np.column_stack([world[j], np.full(len(world[j]), HEADS_Z)]))
                colors.append(color.rgba(0.25 + 0.75 * float(strength[j])))
                radii.append(RERUN.head_best_m if j == best else RERUN.head_mode_m)
            counts.append(len(slots))
        rec.send_columns(
            entities.HEAD_MODES[head],
            indexes=hold_index(excerpt, times, which),
            columns=rr.LineStrips3D.columns(strips=strips, colors=colors, radii=radii).partition(counts),
        )
        total += len(times)
    return total


# -- the anchors -----------------------------------------------------------------------------------------


def log_anchors(rec, excerpt: LogExcerpt, opts) -> int:
    """Each head's anchor set (ego frame), one static entity per head under a frame that follows the robot.

    The anchors never change, so they are logged once; ``world/anchors``
    carries the robot's pose at every pose sample in range, so they are drawn
    at the current pose whether or not the ``pose`` layer is shown. Returns
    the number of pose rows.
    """
    lp = excerpt.policy
    anchors = None if lp is None else lp.anchors
    tr = excerpt.trajectory
    idx = excerpt.trajectory_rows
    if not anchors or not len(idx):
        return 0
    for head, entity in entities.HEAD_ANCHORS.items():
        a = with_origin(np.asarray(anchors[head][:, :, :2], np.float64))
        strips = [np.column_stack([p, np.full(len(p), ANCHORS_Z)]) for p in a]
        rec.log(
            entity,
            rr.LineStrips3D(
                strips,
                colors=[style.HEAD_COLORS[head].rgba(0.55)] * len(strips),
                radii=[RERUN.anchor_m] * len(strips),
                labels=[f"{head} anchor {k}" for k in range(len(strips))],
                show_labels=False,
            ),
            static=True,
        )
    h = tr.yaw[idx] / 2.0
    z = np.zeros(len(idx))
    rec.send_columns(
        entities.ANCHORS,
        indexes=time_columns(excerpt, tr.t_ns[idx]),
        columns=rr.Transform3D.columns(
            translation=np.column_stack([tr.x[idx], tr.y[idx], z]),
            quaternion=np.column_stack([z, z, np.sin(h), np.cos(h)]),
        ),
    )
    return len(idx)


# -- the errors -----------------------------------------------------------------------------------------


def log_errors(rec, excerpt: LogExcerpt, opts) -> int:
    """minADE_1s, minFDE_1s (m) and the mAP true positive at 1 s (1 / 0) of every sample, as time series.

    From the per-sample errors (``--per-sample``, or computed from the final
    modes); a sample without a value (no valid ground truth) has no point.
    Returns rows sent over the three series.
    """
    lp = excerpt.policy
    df = None if lp is None else lp.errors
    if df is None or not df.height:
        return 0
    t = df["t_ns"].to_numpy().astype(np.int64)
    series = (
        (entities.ERROR_MIN_ADE, df["minADE_1s"].cast(float).to_numpy(), style.MIN_ADE, "minADE_1s (m)", False),
        (entities.ERROR_MIN_FDE, df["minFDE_1s"].cast(float).to_numpy(), style.MIN_FDE, "minFDE_1s (m)", False),
        (entities.ERROR_TP, df["tp_1s"].cast(float).to_numpy(), style.TRUE_POSITIVE, "TP at 1 s (1 = hit)", True),
    )
    n = 0
    for entity, values, color, name, points in series:
        values = np.asarray(values, np.float64)
        ok = np.isfinite(values)
        if not ok.any():
            continue
        kind = (
            rr.SeriesPoints(colors=[color.rgb], names=[name], markers=["circle"], marker_sizes=[3.0])
            if points
            else rr.SeriesLines(colors=[color.rgb], names=[name])
        )
        rec.log(entity, kind, static=True)
        rec.send_columns(entity, indexes=time_columns(excerpt, t[ok]), columns=rr.Scalars.columns(scalars=values[ok]))
        n += int(ok.sum())
    return n
