"""The semantic classes of the Coco robot logs: one table of id, name, colour and group.

Semantic images are uint8 class ids per pixel (docs/log-layout.md, as in the real
logs). The simulator renders them, relighting and point-cloud fusion select
pixels by group, and the viewer colours them; all of them read this table.

Groups (``SemanticClass.group``): ``unknown``, ``ego`` (the robot's own
body), ``actor`` (people, riders, vehicles: they move on their own),
``ground``, ``object``, ``vegetation``, ``structure``, ``sky``. The sets
the expansion selects pixels by:

- :data:`GROUND_IDS`: the ground; a relative depth model is scaled on it;
- :data:`DYNAMIC_IDS`: the actors; their points are left out of fused
  neighbour frames, where they would be ghosts at the wrong place;
- :data:`FOREGROUND_IDS`: actors plus obstacles and foreign objects on the
  ground; relighting keeps their look (small strength) while the scene's
  light changes.
"""

from __future__ import annotations

from dataclasses import dataclass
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


GROUPS = ("unknown", "ego", "actor", "ground", "object", "vegetation", "structure", "sky")


@dataclass(frozen=True)
class SemanticClass:
    """One class: ``id`` (uint8 pixel value), ``name``, display ``color`` (RGB 0-255), ``group``,
    and ``foreground`` (relighting keeps its look)."""

    id: int
    name: str
    color: tuple[int, int, int]
    group: str
    foreground: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "id", int(self.id))  # a plain int, not the enum member
        if self.group not in GROUPS:
            raise ValueError(f"semantic class {self.name}: unknown group {self.group!r}")


_C = CocoClass
CLASSES: tuple[SemanticClass, ...] = (
    SemanticClass(_C.UNKNOWN, "UNKNOWN", (0, 0, 0), "unknown"),
    SemanticClass(_C.EGO_OCCLUSION, "EGO_OCCLUSION", (60, 60, 60), "ego"),
    SemanticClass(_C.ACTOR_PERSON, "ACTOR_PERSON", (220, 20, 60), "actor", foreground=True),
    SemanticClass(_C.ACTOR_RIDER, "ACTOR_RIDER", (255, 0, 0), "actor", foreground=True),
    SemanticClass(_C.ACTOR_VEHICLE, "ACTOR_VEHICLE", (0, 0, 142), "actor", foreground=True),
    SemanticClass(_C.GROUND_CURB, "GROUND_CURB", (196, 196, 196), "ground"),
    SemanticClass(_C.GROUND_CROSSWALK, "GROUND_CROSSWALK", (255, 255, 255), "ground"),
    SemanticClass(_C.GROUND_DRIVEWAY, "GROUND_DRIVEWAY", (170, 120, 50), "ground"),
    SemanticClass(_C.GROUND_NATURAL, "GROUND_NATURAL", (107, 142, 35), "ground"),
    SemanticClass(_C.GROUND_SIDEWALK, "GROUND_SIDEWALK", (244, 35, 232), "ground"),
    SemanticClass(_C.GROUND_ROAD, "GROUND_ROAD", (128, 64, 128), "ground"),
    SemanticClass(_C.GROUND_ROAD_GUTTER, "GROUND_ROAD_GUTTER", (90, 40, 90), "ground"),
    SemanticClass(_C.OBJECT_TRAFFIC_LIGHT, "OBJECT_TRAFFIC_LIGHT", (250, 170, 30), "object"),
    SemanticClass(_C.OBJECT_OBSTACLE, "OBJECT_OBSTACLE", (220, 220, 0), "object", foreground=True),
    SemanticClass(_C.OBJECT_FOD, "OBJECT_FOD", (255, 128, 0), "object", foreground=True),
    SemanticClass(_C.VEGETATION_OBSTACLE, "VEGETATION_OBSTACLE", (0, 160, 0), "vegetation"),
    SemanticClass(_C.STATIC_STRUCTURE, "STATIC_STRUCTURE", (70, 70, 70), "structure"),
    SemanticClass(_C.SKY, "SKY", (70, 130, 180), "sky"),
)

CLASS_BY_ID: dict[int, SemanticClass] = {c.id: c for c in CLASSES}
CLASS_NAMES: dict[int, str] = {c.id: c.name for c in CLASSES}
"""Class id -> name, for metadata and viewers."""
CLASS_COLORS: dict[int, tuple[int, int, int]] = {c.id: c.color for c in CLASSES}
"""Class id -> RGB, for viewers and figures."""


def ids_in(group: str) -> tuple[int, ...]:
    """The ids of one group, ascending (a ValueError names the known groups)."""
    if group not in GROUPS:
        raise ValueError(f"unknown semantic group {group!r}; groups are {', '.join(GROUPS)}")
    return tuple(c.id for c in CLASSES if c.group == group)


GROUND_IDS: tuple[int, ...] = ids_in("ground")
DYNAMIC_IDS: tuple[int, ...] = ids_in("actor")
FOREGROUND_IDS: tuple[int, ...] = tuple(c.id for c in CLASSES if c.foreground)

__all__ = [
    "CLASSES",
    "CLASS_BY_ID",
    "CLASS_COLORS",
    "CLASS_NAMES",
    "DYNAMIC_IDS",
    "FOREGROUND_IDS",
    "GROUND_IDS",
    "GROUPS",
    "CocoClass",
    "SemanticClass",
    "ids_in",
]
