"""A log's trajectory a time window at a time: what is held is bounded by the window, not by the log.

An hour of 20 Hz odometry is 72 000 poses, and the cleaned motion built on them (headings, masks,
rolling means) is some tens of MB of arrays and their temporaries; a day-long log would be ten times
that. :class:`TrajectoryWindows` reads the trajectory in windows of :data:`WINDOW_S` seconds of log
time, each with :data:`MARGIN_S` seconds of trajectory either side, so that whatever looks a few
seconds ahead or behind (behaviour horizons, abnormal margins, rolling means) sees the same poses it
would see in the whole trajectory.

What must agree between windows comes from one compact first pass (:class:`Outline`): the cleaned
pose times of the whole log (8 bytes a pose), their segments (split at time gaps by
:func:`~mimic_core.io.trajectory.split_at_gaps`, as the whole trajectory is), the path length and
the ENU origin. A log no longer than one window is read once, as :attr:`Log.trajectory
<mimic_core.io.log.Log.trajectory>`, so short logs give exactly what they always did.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import Issue
from mimic_core.io.trajectory import EgoTrajectory, split_at_gaps
from mimic_core.memory import release_freed_memory

if TYPE_CHECKING:
    from mimic_core.io.log import Log

#: seconds of log time per window
WINDOW_S = 300.0
#: seconds of trajectory read before and after each window (longer than anything that looks around a
#: sample: the 4 s behaviour horizon, the abnormal margins, the 10 s a GPS jump may last)
MARGIN_S = 30.0


@dataclass
class Outline:
    """The whole log's trajectory, compactly: what every window must agree on.

    ``t_ns`` (N,) int64 cleaned pose times; ``segment`` (N,) int32 their segments; ``gaps`` the time
    gaps (t_ns before, t_ns after); ``distance_m`` the path length within segments; ``enu_origin``
    (lat, lon, alt) of the local frame, None without GPS.
    """

    t_ns: np.ndarray
    segment: np.ndarray
    gaps: list[tuple[int, int]]
    distance_m: float
    enu_origin: tuple[float, float, float] | None

    def __len__(self) -> int:
        return len(self.t_ns)

    @property
    def duration_s(self) -> float:
        return (int(self.t_ns[-1]) - int(self.t_ns[0])) / 1e9 if len(self.t_ns) else 0.0

    def segment_at(self, t_ns: np.ndarray) -> np.ndarray:
        """The segment of each log time (M,) int32: the segment of the latest pose at or before it."""
        if not len(self.t_ns):
            return np.zeros(len(t_ns), np.int32)
        j = np.clip(np.searchsorted(self.t_ns, t_ns, "right") - 1, 0, len(self.t_ns) - 1)
        return self.segment[j].astype(np.int32)


def continuing_turns(before: float, again: float) -> float:
    """The whole turns (rad) to add to a window's unwrapped heading so that it continues the window
    before: ``before`` is that window's heading at a sample both share, ``again`` this window's there (a
    heading is unwrapped from where its window's trajectory starts)."""
    return float(np.round((before - again) / (2 * np.pi)) * 2 * np.pi)


@dataclass
class Window:
    """One window: samples at log times in [start_ns, end_ns) belong to it (None: open-ended, the whole
    log's single window); ``trajectory`` covers the window and its margins, with the whole log's
    segment numbers and ENU origin."""

    start_ns: int | None
    end_ns: int | None
    trajectory: EgoTrajectory

    def holds(self, t_ns: np.ndarray) -> np.ndarray:
        """Which of the log times ``t_ns`` (M,) belong to this window (M,) bool."""
        t_ns = np.asarray(t_ns, np.int64)
        inside = np.ones(len(t_ns), bool)
        if self.start_ns is not None:
            inside &= t_ns >= self.start_ns
        if self.end_ns is not None:
            inside &= t_ns < self.end_ns
        return inside


class TrajectoryWindows:
    """The trajectory of an open log, window by window (see module docstring).

    ``outline`` is the whole log's (first pass); iterating yields :class:`Window` objects in time
    order, whose windows tile the log's state messages. What cleaning the trajectory finds is reported
    to the log once, by the first pass, as it is for :attr:`Log.trajectory
    <mimic_core.io.log.Log.trajectory>`.
    """

    def __init__(self, log: Log, window_s: float = WINDOW_S, margin_s: float = MARGIN_S) -> None:
        if window_s <= 0 or margin_s < 0:
            raise ValueError(f"window_s must be > 0 and margin_s >= 0 (got {window_s}, {margin_s})")
        self.log, self.window_s = log, window_s
        self.margin_ns = int(margin_s * 1e9)
        span = _state_span(log)
        width = int(window_s * 1e9)
        if span is None or span[1] - span[0] < width:
            self.cores: list[tuple[int | None, int | None]] = [(None, None)]
        else:
            first, last = span
            n = math.ceil((last - first + 1) / width)
            edges = [first + k * width for k in range(n)] + [last + 1]
            self.cores = list(zip(edges[:-1], edges[1:]))

    @property
    def single(self) -> bool:
        """Whether the log is read as one window (its whole trajectory, once)."""
        return len(self.cores) == 1

    @cached_property
    def outline(self) -> Outline:
        if self.single:
            traj = self.log.trajectory
            return Outline(traj.t_ns, traj.segment, traj.gaps, traj.distance_m(), traj.enu_origin)
        return self._first_pass()

    def __iter__(self) -> Iterator[Window]:
        if self.single:
            yield Window(None, None, self.log.trajectory)
            return
        outline = self.outline
        last = len(self.cores) - 1
        for k, (a, b) in enumerate(self.cores):
            assert a is not None and b is not None
            traj = self.log.trajectory_between(
                a - self.margin_ns,
                b + self.margin_ns,
                enu_origin=outline.enu_origin,
                segments=lambda t: _segments_from(outline, t),
                issues=[],  # reported by the first pass
            )
            # the first window also holds what comes before the first state message, the last what comes
            # after the last (a camera frame there takes the nearest pose, as in the whole trajectory)
            yield Window(None if k == 0 else a, None if k == last else b, traj)
            del traj
            release_freed_memory()  # what the window's reading and its consumer freed

    def _first_pass(self) -> Outline:
        """Every window's cleaned pose times and steps, no margins; the segments over the whole log."""
        log, origin = self.log, self.log.enu_origin
        times: list[np.ndarray] = []
        steps: list[np.ndarray] = []  # the step to each pose from the one before it (m), NaN for the first
        found: list[list[Issue]] = []
        last_xy: tuple[float, float] | None = None
        for a, b in self.cores:
            issues: list[Issue] = []
            traj = log.trajectory_between(a, b, enu_origin=origin, segments=_one_segment, issues=issues)
            found.append(issues)
            origin = origin or traj.enu_origin
            if not len(traj):
                continue
            prev_x = np.r_[np.nan if last_xy is None else last_xy[0], traj.x[:-1]]
            prev_y = np.r_[np.nan if last_xy is None else last_xy[1], traj.y[:-1]]
            steps.append(np.hypot(traj.x - prev_x, traj.y - prev_y))
            times.append(traj.t_ns)
            last_xy = (float(traj.x[-1]), float(traj.y[-1]))
        t = np.concatenate(times) if times else np.zeros(0, np.int64)
        step = np.concatenate(steps) if steps else np.zeros(0)
        for issue in merge_window_issues(found, self.window_s):
            log._report(issue)
        gap_issues: list[Issue] = []
        segment, gaps = split_at_gaps(t, str(log.path), gap_issues)
        for issue in gap_issues:
            log._report(issue)
        same = np.r_[False, segment[1:] == segment[:-1]] if len(t) else np.zeros(0, bool)
        distance = float(np.sum(step[same & np.isfinite(step)]))
        return Outline(t, segment, gaps, distance, origin)


def _state_span(log: Log) -> tuple[int, int] | None:
    """(first, last) log time (ns) of the messages the trajectory is read from (odometry, GPS)."""
    spans = [
        (ch.start_ns, ch.end_ns)
        for ch in (log.role_channel("odometry"), log.role_channel("gps"))
        if ch is not None and ch.start_ns is not None and ch.end_ns is not None
    ]
    if not spans:
        return None
    return min(s for s, _ in spans), max(e for _, e in spans)


def _one_segment(t: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The first pass's segment rule: none (the whole log's are found once all its times are known)."""
    return np.zeros(len(t), np.int32), []


def _segments_from(outline: Outline, t: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """A window's segments (the whole log's numbers) and the gaps inside it, for its pose times ``t``."""
    if not len(t):
        return np.zeros(0, np.int32), []
    gaps = [(a, b) for a, b in outline.gaps if a >= t[0] and b <= t[-1]]
    return outline.segment_at(t), gaps


def merge_window_issues(found: list[list[Issue]], window_s: float) -> list[Issue]:
    """One Issue per kind from the issues each window's (of ``window_s`` seconds) cleaning found: a kind
    met in several windows says so (its counts are those of the first window that met it)."""
    if len(found) <= 1:
        return [i for issues in found for i in issues]
    first: dict[str, Issue] = {}
    seen_in: dict[str, int] = {}
    for issues in found:
        for kind in {i.kind for i in issues}:
            seen_in[kind] = seen_in.get(kind, 0) + 1
        for issue in issues:
            first.setdefault(issue.kind, issue)
    out = []
    for kind, issue in first.items():
        more = seen_in[kind] - 1
        if more:
            many = "window" if more == 1 else "windows"
            issue = Issue(
                kind,
                f"{issue.message} (in the first {window_s:g} s window with it; the same in {more} more {many})",
            )
        out.append(issue)
    return out


__all__ = [
    "MARGIN_S",
    "WINDOW_S",
    "Outline",
    "TrajectoryWindows",
    "Window",
    "continuing_turns",
    "merge_window_issues",
]
