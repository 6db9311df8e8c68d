"""The fleet index's frames table: its columns, their types and units, in one place.

A fleet index (``mimic index``) is one partitioned parquet dataset, one part per
log (hive-style ``log=<key>/part.parquet``), one row per camera frame. Every
reader (``mimic query``, ``mimic report``, the web UI's hit browser) and the
writer take the columns from :data:`FRAME_COLUMNS`; tag columns (one Boolean
per scenario tag, named as the tag) follow them, see :mod:`mimic_core.fleet.tags`.

Columns marked "added by the index" came with :mod:`mimic_core.fleet.measure`
beyond the first contract; readers that do not know them can ignore them.

Null means "not measured", never "no": a log without depth and semantics has
null scene columns; a log indexed without a catalog has null curation columns.
A scene column whose thing is absent (no person ahead) is null too, with
``scene`` true saying that the frame was measured.
"""

from __future__ import annotations

import polars as pl

#: format of the index's ``index.json`` (and of every part's parquet metadata)
INDEX_FORMAT = "mimic.fleet-index/1"

_S, _I, _F, _B = pl.Utf8, pl.Int64, pl.Float64, pl.Boolean

#: name -> (dtype, unit, meaning)
FRAME_COLUMNS: dict[str, tuple[pl.DataType | type[pl.DataType], str, str]] = {
    # identity
    "log": (_S, "", "the log's key: its path relative to the root it was found under (posix)"),
    "log_root": (_S, "", "absolute folder the log was found under when indexed"),
    "log_hash": (_S, "", "content hash of the log when indexed"),
    "t_ns": (_I, "ns", "camera frame time (log time)"),
    "frame": (_I, "", "camera frame number in the log"),
    # motion (odometry frame of the log)
    "x": (_F, "m", "ego x in the odometry frame"),
    "y": (_F, "m", "ego y in the odometry frame"),
    "yaw": (_F, "rad", "ego heading (cleaned, as curation uses it)"),
    "speed": (_F, "m/s", "forward speed (negative when reversing)"),
    "yaw_rate": (_F, "rad/s", "yaw rate"),
    "turn_rate": (_F, "rad/s", "how fast the recorded heading turns (reported rate or de-flipped heading's slope)"),
    "accel": (_F, "m/s^2", "forward acceleration"),
    "curvature": (_F, "1/m", "yaw rate / speed (null below 0.2 m/s)"),
    "dist_m": (_F, "m", "distance driven since the log's start"),
    "heading_change_deg": (
        _F,
        "deg",
        "heading change over the 4 s round the frame while moving (turning on the spot left out), left + "
        "(added by the index)",
    ),
    # GPS
    "gps_std_m": (_F, "m", "reported horizontal 1-sigma of the nearest GPS fix (null without GPS)"),
    "gps_jump_m": (_F, "m", "GPS fix minus odometry-predicted position, change over 1 s (null without GPS)"),
    # image
    "brightness": (_F, "0..1", "mean luma of the camera image"),
    "sky_brightness": (_F, "0..1", "mean luma of the sky's pixels (semantics; the image's top quarter without them)"),
    # curation (from --catalog; null without)
    "behavior": (_S, "", "the catalog's behaviour class of the nearest sample"),
    "abnormal": (_B, "", "the catalog's abnormal flag of the nearest sample"),
    "abnormal_kind": (_S, "", "the catalog's abnormal kind"),
    # scene (from depth + semantics; null without)
    "scene": (_B, "", "the frame has depth and semantics, so the scene columns were measured"),
    "person_ahead_m": (_F, "m", "distance to the nearest person ahead (null: none seen)"),
    "person_bearing_deg": (_F, "deg", "bearing of that person, left positive"),
    "person_in_corridor": (_B, "", "that person is inside the robot's corridor"),
    "person_cross_mps": (
        _F,
        "m/s",
        "that person's walking speed across the robot's heading, left positive (added by the index)",
    ),
    "people_within_5m": (pl.Int32, "", "people within 5 m"),
    "crosswalk_under": (_B, "", "crosswalk or road under the robot"),
    "crosswalk_ahead_m": (_F, "m", "distance to crosswalk ahead in the corridor (null: none)"),
    "curb_ahead_m": (_F, "m", "distance to a curb or ramp ahead in the corridor (null: none)"),
    "obstacle_ahead_m": (_F, "m", "distance to an obstacle in the corridor (null: none)"),
    "free_width_m": (_F, "m", "free width of the walkable ground 2-4 m ahead"),
    # the log's reading
    "log_warnings": (pl.List(pl.Utf8), "", "what the reader recovered from in the log"),
}

FRAME_SCHEMA: dict[str, pl.DataType | type[pl.DataType]] = {k: v[0] for k, v in FRAME_COLUMNS.items()}

__all__ = ["FRAME_COLUMNS", "FRAME_SCHEMA", "INDEX_FORMAT"]
