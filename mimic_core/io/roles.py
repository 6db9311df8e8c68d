"""Which topic plays which role (camera, calibration, odometry, GPS, depth, semantic).

Roles are found from the schema name (the topic name only breaks ties and tells
depth and semantic images from the camera); the user can override any of them.

A log may carry several cameras (:func:`detect_cameras`): each image topic is one camera, named by the side
word in its topic (``front``, ``left``, ``right``, ``rear``; ``back`` reads as ``rear``), else by the topic's
own name, and paired with the calibration topic that shares its prefix (``/camera/left/image`` with
``/camera/left/calibration``, ``/front_camera/image_raw/compressed`` with ``/front_camera/camera_info``).
Every camera has the roles ``camera:NAME`` and, where it has one, ``calibration:NAME``; the plain ``camera``
and ``calibration`` roles are those of the selected camera (``camera=``; by default the front one, as before).
"""

from __future__ import annotations

from dataclasses import dataclass

from mimic_core.errors import ConfigError

ROLES = ("camera", "calibration", "odometry", "gps", "depth", "semantic")

COMPRESSED_IMAGE = {"foxglove.CompressedImage", "sensor_msgs/msg/CompressedImage", "sensor_msgs/CompressedImage"}
RAW_IMAGE = {"foxglove.RawImage", "sensor_msgs/msg/Image", "sensor_msgs/Image"}
CALIBRATION = {"foxglove.CameraCalibration", "sensor_msgs/msg/CameraInfo", "sensor_msgs/CameraInfo"}
# Best first: odometry carries velocities; poses and transforms only positions.
POSE_SCHEMAS = [
    {"nav_msgs/msg/Odometry", "nav_msgs/Odometry", "foxglove.Odometry"},
    {
        "foxglove.PoseInFrame",
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/PoseStamped",
        "geometry_msgs/msg/PoseWithCovarianceStamped",
    },
    {"foxglove.FrameTransform", "foxglove.FrameTransforms", "tf2_msgs/msg/TFMessage"},
]
GPS = {"foxglove.LocationFix", "sensor_msgs/msg/NavSatFix", "sensor_msgs/NavSatFix"}

_DEPTH_WORDS = ("depth", "disparity", "range")
#: the side words that name a camera (a topic with one of them is that camera); ``back`` reads as ``rear``
SIDES = ("front", "left", "right", "rear")
_SIDE_ALIASES = {"back": "rear"}
#: topic path parts that end a camera's prefix (what its image and calibration topics share)
_STREAM_WORDS = {
    "image",
    "image_raw",
    "image_color",
    "image_rect",
    "image_rect_color",
    "compressed",
    "camera_info",
    "calibration",
    "info",
}
_SEMANTIC_WORDS = ("semantic", "segmentation", "seg", "label", "class")


@dataclass(frozen=True)
class TopicInfo:
    """What role detection needs to know of a topic."""

    topic: str
    schema_name: str
    message_count: int
    decodable: bool


def _has_word(topic: str, words) -> bool:
    t = topic.lower().replace("-", "/").replace("_", "/")
    return any(w in t.split("/") or w in t for w in words)


def _pick(cands: list[TopicInfo]) -> str | None:
    """Prefer decodable topics, then 'front' cameras, then the busiest."""
    if not cands:
        return None
    cands = sorted(cands, key=lambda c: (not c.decodable, "front" not in c.topic.lower(), -c.message_count, c.topic))
    return cands[0].topic


@dataclass(frozen=True)
class CameraStream:
    """One camera of a log: its name, image topic and calibration topic (None when it has none)."""

    name: str
    image: str
    calibration: str | None


def _prefix(topic: str) -> tuple[str, ...]:
    """The path parts of a camera topic before its stream words (``/camera/left/image`` -> camera, left)."""
    parts = [p for p in topic.strip("/").split("/") if p]
    out: list[str] = []
    for p in parts:
        if p.lower() in _STREAM_WORDS or p.lower().startswith("image"):
            break
        out.append(p)
    return tuple(out)


def _side(topic: str) -> str | None:
    """The one side word in a topic's name (its parts split at / _ -), if exactly one."""
    words = topic.lower().replace("-", "/").replace("_", "/").split("/")
    found = {_SIDE_ALIASES.get(w, w) for w in words if w in SIDES or w in _SIDE_ALIASES}
    return found.pop() if len(found) == 1 else None


def _own_name(topic: str) -> str:
    prefix = _prefix(topic)
    return "_".join(prefix) if prefix else (topic.strip("/").replace("/", "_") or "camera")


def _matches(image: str, calibration: str) -> int:
    """How well a calibration topic fits an image topic: the parts of prefix they share (0: not at all)."""
    a, b = _prefix(image), _prefix(calibration)
    sa, sb = _side(image), _side(calibration)
    if sa is not None and sb is not None and sa != sb:
        return 0
    n = min(len(a), len(b))
    if a[:n] != b[:n]:
        return 0
    return n + (1 if a == b else 0)


def _camera_images(topics: list[TopicInfo]) -> list[TopicInfo]:
    images = [t for t in topics if t.schema_name in COMPRESSED_IMAGE | RAW_IMAGE]
    return [t for t in images if not _has_word(t.topic, _DEPTH_WORDS) and not _has_word(t.topic, _SEMANTIC_WORDS)]


def _calibrations(topics: list[TopicInfo]) -> list[TopicInfo]:
    return [t for t in topics if t.schema_name in CALIBRATION and not _has_word(t.topic, _DEPTH_WORDS)]


def detect_cameras(topics: list[TopicInfo]) -> list[CameraStream]:
    """The log's cameras (see the module docstring): front, left, right, rear, then the others by topic.

    A camera with both a compressed and a raw image topic (``/cam/image_raw`` and ``/cam/image_raw/compressed``)
    is one camera: the compressed one. Names are unique (a name two topics would share gets the topic's own name).
    """
    groups: dict[tuple, list[TopicInfo]] = {}
    for t in _camera_images(topics):  # one camera: one prefix and side (/cam/image_raw and its /compressed)
        key = _prefix(t.topic) or (t.topic.removesuffix("/compressed"),)
        groups.setdefault((key, _side(t.topic)), []).append(t)
    picked = [
        _pick([c for c in cands if c.schema_name in COMPRESSED_IMAGE]) or _pick(cands) for cands in groups.values()
    ]
    images: list[str] = sorted(t for t in picked if t)
    names = [_side(t) or _own_name(t) for t in images]
    names = [n if names.count(n) == 1 else _own_name(t) for t, n in zip(images, names, strict=True)]
    names = [n if names.count(n) == 1 else t.strip("/").replace("/", "_") for t, n in zip(images, names, strict=True)]
    cals = sorted(c.topic for c in _calibrations(topics))
    out = []
    for topic, name in zip(images, names, strict=True):
        if len(images) == 1 and len(cals) == 1:
            cal: str | None = cals[0]  # one camera, one calibration: theirs, whatever their names
        else:
            scored = sorted(((_matches(topic, c), c) for c in cals), key=lambda sc: (-sc[0], sc[1]))
            cal = scored[0][1] if scored and scored[0][0] > 0 else None
        out.append(CameraStream(name, topic, cal))
    return sorted(out, key=lambda c: (SIDES.index(c.name) if c.name in SIDES else len(SIDES), c.image))


def is_role(role: str) -> bool:
    """A role name :func:`detect_roles` knows: one of :data:`ROLES`, or ``camera:NAME`` / ``calibration:NAME``."""
    kind, sep, name = role.partition(":")
    return role in ROLES or (bool(sep) and bool(name) and kind in ("camera", "calibration"))


def detect_roles(
    topics: list[TopicInfo], overrides: dict[str, str] | None = None, camera: str | None = None
) -> dict[str, str]:
    """role -> topic for every role found; ``overrides`` win (unknown role names are an error).

    camera: the camera whose topics play the ``camera`` and ``calibration`` roles (a name of
    :func:`detect_cameras`; an unknown one is a :class:`ConfigError` naming the cameras there are); None: the
    front one (as a log with one camera always had). Depth and semantic images of another camera are then left
    out.
    """
    images = [t for t in topics if t.schema_name in COMPRESSED_IMAGE | RAW_IMAGE]
    depth = [t for t in images if _has_word(t.topic, _DEPTH_WORDS)]
    semantic = [t for t in images if t not in depth and _has_word(t.topic, _SEMANTIC_WORDS)]
    plain = [t for t in images if t not in depth and t not in semantic]
    compressed = [t for t in plain if t.schema_name in COMPRESSED_IMAGE]
    roles: dict[str, str | None] = {
        "camera": _pick(compressed) or _pick(plain),
        "depth": _pick(depth),
        "semantic": _pick(semantic),
        "calibration": _pick(
            [t for t in topics if t.schema_name in CALIBRATION and not _has_word(t.topic, _DEPTH_WORDS)]
        ),
        "gps": _pick([t for t in topics if t.schema_name in GPS]),
        "odometry": None,
    }
    for group in POSE_SCHEMAS:
        found = _pick([t for t in topics if t.schema_name in group])
        if found:
            roles["odometry"] = found
            break
    cams = detect_cameras(topics)
    for cam in cams:
        roles[f"camera:{cam.name}"] = cam.image
        if cam.calibration:
            roles[f"calibration:{cam.name}"] = cam.calibration
    if camera is not None:
        chosen = next((c for c in cams if c.name == camera), None)
        if chosen is None:
            have = ", ".join(c.name for c in cams) or "none"
            raise ConfigError(f"no camera {camera!r} (cameras: {have})")
        if chosen.image != roles["camera"]:
            prefix = _prefix(chosen.image)
            for aux in ("depth", "semantic"):  # another camera's depth or semantics would not fit this one's frames
                t = roles[aux]
                if t and (not prefix or _prefix(t)[: len(prefix)] != prefix):
                    roles[aux] = None
        roles["camera"] = chosen.image
        roles["calibration"] = chosen.calibration
    names = {t.topic for t in topics}
    for role, topic in (overrides or {}).items():
        if not is_role(role):
            raise ConfigError(f"unknown topic role {role!r} (roles: {', '.join(ROLES)})")
        if topic not in names:
            raise ConfigError(f"role {role!r}: topic {topic!r} is not in the log")
        roles[role] = topic
    return {r: t for r, t in roles.items() if t}
