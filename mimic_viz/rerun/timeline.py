"""The two timelines of every recording, and stamping rows with them.

``frame`` is the camera frame number shown at a time (so scrubbing it steps
through the images); ``log_time`` is the log's own clock. Every row a layer
sends carries both: column-wise through :func:`time_columns`, or one row at a
time after :func:`set_time`.

A recording of clips of several logs one after another (``mimic query --view``:
a few seconds around each hit) stamps rows on :data:`HITS_TIMELINE` only: an
excerpt whose ``clip_shift_ns`` is set puts its time ``t`` at ``t +
clip_shift_ns`` there (the clips' frame numbers and log times overlap).
"""

from __future__ import annotations

import numpy as np
import rerun as rr

FRAME_TIMELINE = "frame"
LOG_TIME_TIMELINE = "log_time"
HITS_TIMELINE = "hits"


def use_log_clock(rec) -> None:
    """Make ``rec`` stamp rows with the log's clock only.

    The SDK injects its own ``log_time`` (the wall clock when a row is logged)
    into every ``rec.log`` call, overriding :func:`set_time`'s: such rows land
    at today's date, months or years from the log's own times, and the
    recording's time range (Duration in the viewer) spans the gap.
    """
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)


def time_columns(excerpt, t_ns: np.ndarray, frame: np.ndarray | None = None) -> list:
    """Both timelines for rows at times ``t_ns`` (N,) int64 ns, for ``rec.send_columns``.

    ``frame`` (N,): the frame numbers to stamp; None: the frame shown at each time
    (:meth:`~mimic_viz.excerpt.LogExcerpt.frame_number_at`).
    """
    t_ns = np.asarray(t_ns, np.int64)
    shift = getattr(excerpt, "clip_shift_ns", None)
    if shift is not None:
        return [rr.TimeColumn(HITS_TIMELINE, duration=(t_ns + int(shift)).astype("timedelta64[ns]"))]
    frame = excerpt.frame_number_at(t_ns) if frame is None else np.asarray(frame, np.int64)
    return [
        rr.TimeColumn(FRAME_TIMELINE, sequence=frame),
        rr.TimeColumn(LOG_TIME_TIMELINE, timestamp=t_ns.astype("datetime64[ns]")),
    ]


def set_time(rec, excerpt, t_ns: int, frame: int | None = None) -> None:
    """Stamp the next ``rec.log`` calls with time ``t_ns`` and frame ``frame`` (None: the frame shown then)."""
    shift = getattr(excerpt, "clip_shift_ns", None)
    if shift is not None:
        rec.set_time(HITS_TIMELINE, duration=np.timedelta64(int(t_ns) + int(shift), "ns"))
        return
    frame = int(excerpt.frame_number_at(np.array([t_ns]))[0]) if frame is None else int(frame)
    rec.set_time(FRAME_TIMELINE, sequence=frame)
    rec.set_time(LOG_TIME_TIMELINE, timestamp=np.datetime64(int(t_ns), "ns"))
