"""The simulator's ground truth in a log: the ``/sim/truth`` topic, its message schema and its one reader.

The simulator (:mod:`mimic_core.sim.simulate`) writes one JSON message per
camera frame, at the image time, with the fields of :data:`TRUTH_SCHEMA`.
Curation's audit, the viewer and the expansion audit all read it through
:func:`read_truth`, which returns one polars DataFrame, one row per message,
sorted by time (stable), with :data:`TRUTH_COLUMNS`:

- ``t_ns`` Int64: the frame's time (the message's ``t_ns``, else its log time);
- ``frame`` Int64: camera frame number (null if the message has none);
- ``behavior`` Utf8: ``stopped``, ``reversing``, ``turn_left``, ``turn_right`` or ``straight``;
- ``abnormal`` Boolean (false if absent); ``abnormal_kind`` Utf8 (null when normal);
- ``x``, ``y``, ``z`` metres, ``yaw`` rad Float64: the true ego pose in the
  scene frame, which is also the odometry frame (roll = pitch = 0); null if absent;
- ``v`` m/s, ``w`` rad/s Float64: the true speed and yaw rate; null if absent.

It lives in ``io`` rather than ``sim`` because its readers need nothing of
the simulator: importing ``mimic_core.sim`` loads the renderer and numba.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import polars as pl

    from mimic_core.io.log import Log

TRUTH_TOPIC = "/sim/truth"

TRUTH_SCHEMA = {
    "type": "object",
    "properties": {
        "t_ns": {"type": "integer"},
        "frame": {"type": "integer"},
        "behavior": {"type": "string", "enum": ["stopped", "reversing", "turn_left", "turn_right", "straight"]},
        "abnormal": {"type": "boolean"},
        "abnormal_kind": {
            "type": ["string", "null"],
            "enum": ["spin_in_place", "reversing", "heading_flip", "gps_jump", None],
        },
        "quirks": {"type": "array", "items": {"type": "string"}},
        "pose": {"type": "object"},
        "v": {"type": "number"},
        "w": {"type": "number"},
        "scene_topic": {"type": "string"},
    },
}
"""JSON schema of one ``/sim/truth`` message (written with each channel's schema record)."""

TRUTH_COLUMNS = ("t_ns", "frame", "behavior", "abnormal", "abnormal_kind", "x", "y", "z", "yaw", "v", "w")


def _schema():
    import polars as pl

    return {
        "t_ns": pl.Int64,
        "frame": pl.Int64,
        "behavior": pl.Utf8,
        "abnormal": pl.Boolean,
        "abnormal_kind": pl.Utf8,
        "x": pl.Float64,
        "y": pl.Float64,
        "z": pl.Float64,
        "yaw": pl.Float64,
        "v": pl.Float64,
        "w": pl.Float64,
    }


def has_truth(log: Log) -> bool:
    """Whether the log has a ``/sim/truth`` channel (without reading it)."""
    return TRUTH_TOPIC in {c.topic for c in log.channels}


def _number(value: Any) -> float | None:
    return None if value is None else float(value)


def read_truth(log: Log, start_ns: int | None = None, end_ns: int | None = None) -> pl.DataFrame | None:
    """The log's truth as a polars DataFrame (see the module docstring), or None when it has none.

    ``log`` is an open :class:`~mimic_core.io.log.Log`; ``start_ns`` / ``end_ns``: only the messages
    logged in ``[start_ns, end_ns)``. Messages that are not JSON objects are left out; a log whose truth
    topic holds none (in range) gives None.
    """
    import polars as pl

    if not has_truth(log):
        return None
    parts: list[pl.DataFrame] = []
    rows: list[tuple] = []
    for ts, msg in log.messages(TRUTH_TOPIC, start_ns, end_ns):
        if not isinstance(msg, dict):
            continue
        pose = msg.get("pose")
        if not isinstance(pose, dict):
            pose = {}
        kind = msg.get("abnormal_kind")
        rows.append(
            (
                int(msg.get("t_ns", ts)),
                None if msg.get("frame") is None else int(msg["frame"]),
                msg.get("behavior"),
                bool(msg.get("abnormal", False)),
                str(kind) if kind else None,
                *(_number(pose.get(k)) for k in ("x", "y", "z", "yaw")),
                _number(msg.get("v")),
                _number(msg.get("w")),
            )
        )
        if len(rows) >= ROWS_PER_PART:  # into columns as it goes: an hour's rows as tuples would be ~30 MB
            parts.append(pl.DataFrame(rows, schema=_schema(), orient="row"))
            rows = []
    if rows or not parts:
        parts.append(pl.DataFrame(rows, schema=_schema(), orient="row"))
    df = pl.concat(parts, rechunk=True) if len(parts) > 1 else parts[0]
    if not len(df):
        return None
    t = df["t_ns"].to_numpy()
    if len(t) > 1 and (np.diff(t) < 0).any():
        df = df[np.argsort(t, kind="stable")]
    return df


#: truth messages gathered as Python rows before they become a DataFrame part
ROWS_PER_PART = 8192


__all__ = ["TRUTH_COLUMNS", "TRUTH_SCHEMA", "TRUTH_TOPIC", "has_truth", "read_truth"]
