"""Scenario tags: named rules over the frames table, marked per frame as Boolean columns of the index.

A :class:`Tag` is a polars expression over the frame columns
(:data:`~mimic_core.fleet.schema.FRAME_COLUMNS`, never the simulator's truth)
plus how its frames become events (:func:`~mimic_core.fleet.events.events`):
runs closer than ``merge_gap_s`` merge, runs shorter than ``min_duration_s``
drop. The index stores one Boolean column per tag, named as the tag, true on
the frames of its kept events (:func:`mark_tags`), so that a query such as
``crossing_street AND night`` reads the columns directly.

:data:`TAGS` is the table; :data:`TAGS_VERSION` changes whenever a rule,
threshold or duration does (an index built with another version re-tags its
logs). ``sim_checkable`` says whether :mod:`mimic_core.fleet.audit` scores the
tag against the simulator's truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from mimic_core.curation.motion import ROTATING_RADPS, STATIONARY_MPS
from mimic_core.fleet.events import events, is_one_log, mark_events, one_log_spans

#: bump when any rule, threshold or duration of TAGS changes
TAGS_VERSION = "3"

#: the sky's brightness (mean luma 0..1 of the image's top quarter) below which a frame counts as night
NIGHT_LUMA = 0.44

_c = pl.col


def _lateral() -> pl.Expr:
    """The nearest person's lateral offset (m, left positive) from distance and bearing."""
    return _c("person_ahead_m") * _c("person_bearing_deg").radians().sin()


@dataclass(frozen=True, eq=False)
class Tag:
    """One scenario tag. ``where``: which frames (a polars expression over the frame columns; null is
    false); ``rule``: the same in words, for people; ``peak``: the event's frame of peak interest is where
    this is smallest (None: the middle frame); ``sim_checkable``: scored against the simulator's truth."""

    name: str
    rule: str
    where: pl.Expr
    min_duration_s: float
    merge_gap_s: float
    meaning: str
    peak: pl.Expr | None = None
    sim_checkable: bool = True


TAGS: tuple[Tag, ...] = (
    Tag(
        "turn_left_at_corner",
        "heading_change_deg >= 45 AND speed >= 0.15",
        (_c("heading_change_deg") >= 45.0) & (_c("speed") >= 0.15),
        1.0,
        1.0,
        "turning left by 45 degrees or more within 4 s while driving (a corner of the route)",
        -_c("yaw_rate"),
    ),
    Tag(
        "turn_right_at_corner",
        "heading_change_deg <= -45 AND speed >= 0.15",
        (_c("heading_change_deg") <= -45.0) & (_c("speed") >= 0.15),
        1.0,
        1.0,
        "turning right by 45 degrees or more within 4 s while driving",
        _c("yaw_rate"),
    ),
    Tag(
        "crossing_street",
        "crosswalk_under",
        _c("crosswalk_under"),
        2.0,
        1.5,
        "on a crosswalk or the road (gutter included): crossing a street",
    ),
    Tag(
        "pedestrian_crossing_ahead",
        "person_ahead_m <= 6 AND |person_bearing_deg| <= 50 AND |person_cross_mps| >= 0.5 "
        "AND |person lateral offset| <= 2.5",
        (_c("person_ahead_m") <= 6.0)
        & (_c("person_bearing_deg").abs() <= 50.0)
        & (_c("person_cross_mps").abs() >= 0.5)
        & (_lateral().abs() <= 2.5),
        0.5,
        1.0,
        "the nearest person ahead (within 6 m and 50 degrees) walks across the robot's heading at 0.5 m/s or more",
        _c("person_ahead_m"),
    ),
    Tag(
        "pedestrian_close",
        "person_ahead_m < 1.5",
        _c("person_ahead_m") < 1.5,
        0.2,
        1.0,
        "a person ahead closer than 1.5 m (to the nearest point seen of them)",
        _c("person_ahead_m"),
    ),
    Tag(
        "passing_obstacle",
        "obstacle_ahead_m <= 2.5 AND speed >= 0.2",
        (_c("obstacle_ahead_m") <= 2.5) & (_c("speed") >= 0.2),
        0.5,
        1.0,
        "driving with an object, plant or structure in the corridor within 2.5 m (going round or past it)",
        _c("obstacle_ahead_m"),
    ),
    Tag(
        "narrow_passage",
        "free_width_m < 1.2 AND speed >= 0.2",
        (_c("free_width_m") < 1.2) & (_c("speed") >= 0.2),
        0.5,
        1.0,
        "driving where the free walkable width 2-4 m ahead is under 1.2 m",
        _c("free_width_m"),
    ),
    Tag(
        "curb_ramp",
        "curb_ahead_m <= 1.0 AND speed >= 0.1",
        (_c("curb_ahead_m") <= 1.0) & (_c("speed") >= 0.1),
        0.3,
        1.0,
        "driving forward over a curb ramp or curb edge (a step of the ground within 1 m ahead; the camera "
        "looks forward, so a curb driven over backwards is not seen)",
        _c("curb_ahead_m"),
    ),
    Tag(
        "waiting",
        "|speed| < 0.1 AND person_ahead_m <= 4 AND |person lateral offset| <= 1.0",
        (_c("speed").abs() < 0.1) & (_c("person_ahead_m") <= 4.0) & (_lateral().abs() <= 1.0),
        1.0,
        1.0,
        "standing still with a person ahead within 4 m and 1 m of the robot's line",
        _c("person_ahead_m"),
    ),
    Tag(
        "reversing",
        "speed <= -0.1",
        _c("speed") <= -0.1,
        0.5,
        0.5,
        "driving backwards",
        _c("speed"),
    ),
    Tag(
        "spin_in_place",
        f"|turn_rate| > {ROTATING_RADPS:g} AND |speed| < {STATIONARY_MPS:g}",
        (_c("turn_rate").abs() > ROTATING_RADPS) & (_c("speed").abs() < STATIONARY_MPS),
        0.5,
        0.5,
        "the recorded heading turns while the robot stands still (a quirk of real logs)",
    ),
    Tag(
        "gps_jump",
        "gps_jump_m >= 3",
        _c("gps_jump_m") >= 3.0,
        0.0,
        4.5,
        "the GPS fix jumps by 3 m or more against odometry (the jump and its return merge into one event)",
        -_c("gps_jump_m"),
    ),
    Tag(
        "night",
        f"sky_brightness < {NIGHT_LUMA}",
        _c("sky_brightness") < NIGHT_LUMA,
        5.0,
        2.0,
        "a dark sky: night (street lamps and lit windows keep the whole image's brightness up)",
    ),
    Tag(
        "crowded",
        "people_within_5m >= 3",
        _c("people_within_5m") >= 3,
        1.0,
        1.0,
        "three or more people within 5 m",
    ),
    Tag(
        "hard_brake",
        "accel <= -1.2",
        _c("accel") <= -1.2,
        0.2,
        0.5,
        "braking at 1.2 m/s^2 or more",
        _c("accel"),
    ),
)

TAG_NAMES: tuple[str, ...] = tuple(t.name for t in TAGS)


def tag_by_name(name: str) -> Tag:
    """The tag of :data:`TAGS` named ``name`` (KeyError naming the known ones otherwise)."""
    for t in TAGS:
        if t.name == name:
            return t
    raise KeyError(f"no tag {name!r}; tags: {', '.join(TAG_NAMES)}")


def tag_events(frames: pl.DataFrame, tags: tuple[Tag, ...] = TAGS) -> pl.DataFrame:
    """The events of every tag over ``frames`` (:data:`~mimic_core.fleet.events.EVENT_COLUMNS`, ``name`` the tag's)."""
    parts = [
        events(frames, t.where, name=t.name, merge_gap_s=t.merge_gap_s, min_duration_s=t.min_duration_s, peak=t.peak)
        for t in tags
    ]
    return pl.concat(parts) if parts else pl.DataFrame()


def mark_tags(frames: pl.DataFrame, tags: tuple[Tag, ...] = TAGS) -> pl.DataFrame:
    """``frames`` with one Boolean column per tag, true on the frames of its events (min duration and gap merge
    applied)."""
    if is_one_log(frames):
        return _mark_one_log(frames, tags)
    out = frames
    for t in tags:
        ev = events(frames, t.where, name=t.name, merge_gap_s=t.merge_gap_s, min_duration_s=t.min_duration_s)
        out = mark_events(out, ev, t.name)
    return out


def _mark_one_log(frames: pl.DataFrame, tags: tuple[Tag, ...]) -> pl.DataFrame:
    """:func:`mark_tags` for one log's frames in time order (an index part), in numpy: the same runs,
    merges and minimum durations as :func:`~mimic_core.fleet.events.events`
    (:func:`~mimic_core.fleet.events.one_log_spans`), without its group-by and joins (an hour-long log's
    part is 72 000 rows)."""
    t = frames["t_ns"].to_numpy()
    hits = frames.select(tag.where.fill_null(False).alias(tag.name) for tag in tags)
    marks = []
    for tag in tags:
        start, end = one_log_spans(t, hits[tag.name].to_numpy(), tag.merge_gap_s, tag.min_duration_s)
        cover = np.zeros(len(t) + 1, np.int64)  # +1 where an event starts, -1 past its end
        np.add.at(cover, np.searchsorted(t, start, "left"), 1)
        np.add.at(cover, np.searchsorted(t, end, "right"), -1)
        marks.append(pl.Series(tag.name, np.cumsum(cover[:-1]) > 0, dtype=pl.Boolean))
    return frames.with_columns(marks)


__all__ = ["NIGHT_LUMA", "TAGS", "TAGS_VERSION", "TAG_NAMES", "Tag", "mark_tags", "tag_by_name", "tag_events"]
