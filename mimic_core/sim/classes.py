"""Coco semantic class ids (uint8 per pixel), as in the real logs (docs/log-layout.md)."""

from __future__ import annotations

from enum import IntEnum


class CocoClass(IntEnum):
    """Semantic class ids of the Coco robot logs."""

    UNKNOWN = 0
    EGO_OCCLUSION = 1
    ACTOR_PERSON = 2
    ACTOR_RIDER = 3
    ACTOR_VEHICLE = 4
    GROUND_CURB = 6
    GROUND_CROSSWALK = 7
    GROUND_DRIVEWAY = 8
    GROUND_NATURAL = 9
    GROUND_SIDEWALK = 10
    GROUND_ROAD = 11
    GROUND_ROAD_GUTTER = 12
    OBJECT_TRAFFIC_LIGHT = 14
    OBJECT_OBSTACLE = 15
    OBJECT_FOD = 16
    VEGETATION_OBSTACLE = 17
    STATIC_STRUCTURE = 19
    SKY = 20


CLASS_NAMES: dict[int, str] = {int(c): c.name for c in CocoClass}
"""Class id -> name, for metadata and viewers."""
