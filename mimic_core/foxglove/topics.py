"""The companion's topics, their schemas, and the frame ids it uses when the log names none."""

from __future__ import annotations

from mimic_core.io.layout import BODY_FRAME_ID, CAMERA_FRAME_ID, WORLD_FRAME_ID

#: topic -> schema name; the order is the order channels are registered (and ties in time are written)
TOPICS: dict[str, str] = {
    "/mimic/tf": "foxglove.FrameTransforms",
    "/mimic/future": "foxglove.SceneUpdate",
    "/mimic/goal": "foxglove.SceneUpdate",
    "/mimic/modes": "foxglove.SceneUpdate",
    "/mimic/image/future": "foxglove.ImageAnnotations",
    "/mimic/image/modes": "foxglove.ImageAnnotations",
    "/mimic/curation": "mimic.CurationSample",
    "/mimic/events": "foxglove.Log",
}
#: the topics written with a catalog / with predictions only
CATALOG_TOPICS = ("/mimic/goal", "/mimic/curation", "/mimic/events")
PREDICTION_TOPICS = ("/mimic/modes", "/mimic/image/modes")
#: the topics written only for a log with a camera
IMAGE_TOPICS = ("/mimic/image/future", "/mimic/image/modes")


def camera_topic(base: str, name: str) -> str:
    """The image annotation topic ``base`` (of :data:`IMAGE_TOPICS`) of the log's other camera ``name``:
    ``/mimic/image/future/left`` (the selected camera's are the plain ones)."""
    return f"{base}/{name}"


def schema_of(topic: str) -> str:
    """The schema name of a companion topic (:data:`TOPICS`, or an other camera's :func:`camera_topic`)."""
    if topic in TOPICS:
        return TOPICS[topic]
    for base in IMAGE_TOPICS:
        if topic.startswith(base + "/"):
            return TOPICS[base]
    raise KeyError(topic)


#: the time base of a log without a camera: its trajectory's samples, at most this often (Hz)
NO_CAMERA_RATE_HZ = 20.0

#: the JSON topic's schema (jsonschema): one message per catalog sample
CURATION_SCHEMA = {
    "title": "mimic.CurationSample",
    "description": "A curation catalog row (one 5 Hz sample) of the log, at the sample's time",
    "type": "object",
    "properties": {
        "t_ns": {"type": "integer", "description": "the sample's time (its camera frame), ns since the epoch"},
        "frame": {"type": ["integer", "null"], "description": "the camera frame number"},
        "behavior": {"type": ["string", "null"]},
        "abnormal": {"type": ["boolean", "null"]},
        "abnormal_kind": {"type": ["string", "null"]},
        "window_abnormal": {"type": ["boolean", "null"]},
        "keep": {"type": ["boolean", "null"], "description": "kept by balancing"},
        "weight": {"type": ["number", "null"]},
        "split": {"type": ["string", "null"]},
        "goal_strategy": {"type": ["string", "null"]},
        "goal_x": {"type": ["number", "null"], "description": "world frame, m"},
        "goal_y": {"type": ["number", "null"], "description": "world frame, m"},
        "goal_d": {"type": ["number", "null"], "description": "distance to the goal, m"},
        "truth_behavior": {"type": ["string", "null"]},
        "truth_abnormal": {"type": ["boolean", "null"]},
        "truth_abnormal_kind": {"type": ["string", "null"]},
    },
}
CURATION_FIELDS = tuple(CURATION_SCHEMA["properties"])

#: the frame ids used when the log's own messages name none: those of the toolkit's log layout
DEFAULT_WORLD_FRAME, DEFAULT_EGO_FRAME, DEFAULT_CAMERA_FRAME = WORLD_FRAME_ID, BODY_FRAME_ID, CAMERA_FRAME_ID
