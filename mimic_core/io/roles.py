"""Which topic plays which role (camera, calibration, odometry, GPS, depth, semantic).

Roles are found from the schema name (the topic name only breaks ties and tells
depth and semantic images from the camera); the user can override any of them.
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


def detect_roles(topics: list[TopicInfo], overrides: dict[str, str] | None = None) -> dict[str, str]:
    """role -> topic for every role found; ``overrides`` win (unknown role names are an error)."""
    images = [t for t in topics if t.schema_name in COMPRESSED_IMAGE | RAW_IMAGE]
    depth = [t for t in images if _has_word(t.topic, _DEPTH_WORDS)]
    semantic = [t for t in images if t not in depth and _has_word(t.topic, _SEMANTIC_WORDS)]
    camera = [t for t in images if t not in depth and t not in semantic]
    compressed = [t for t in camera if t.schema_name in COMPRESSED_IMAGE]
    roles: dict[str, str | None] = {
        "camera": _pick(compressed) or _pick(camera),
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
    names = {t.topic for t in topics}
    for role, topic in (overrides or {}).items():
        if role not in ROLES:
            raise ConfigError(f"unknown topic role {role!r} (roles: {', '.join(ROLES)})")
        if topic not in names:
            raise ConfigError(f"role {role!r}: topic {topic!r} is not in the log")
        roles[role] = topic
    return {r: t for r, t in roles.items() if t}
