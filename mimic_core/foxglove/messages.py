"""Foxglove protobuf messages from plain arrays: transforms, 3-D lines, image annotations, log lines.

Pure builders, one message each; times are int64 ns since the epoch, 3-D
points metres in the entity's frame, 2-D points pixels (origin at the top-left
corner of the top-left pixel, as Foxglove and the toolkit's camera models
count them), colours RGBA floats.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
from foxglove_schemas_protobuf.CircleAnnotation_pb2 import CircleAnnotation
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.duration_pb2 import Duration
from google.protobuf.timestamp_pb2 import Timestamp

#: every schema the companion writes, by name
MESSAGE_CLASSES = {
    "foxglove.FrameTransforms": FrameTransforms,
    "foxglove.SceneUpdate": SceneUpdate,
    "foxglove.ImageAnnotations": ImageAnnotations,
    "foxglove.Log": Log,
}
LOG_LEVELS = {"info": Log.Level.INFO, "warning": Log.Level.WARNING}

#: a colour: (r, g, b, a) floats in [0, 1] (a tuple, or any iterable of four numbers)
RGBALike = Iterable[float]
#: one 2-D point, e.g. a pixel position (u, v): a pair or a (2,) array
Point2Like = Sequence[float] | np.ndarray


def stamp(t_ns: int) -> Timestamp:
    return Timestamp(seconds=int(t_ns) // 1_000_000_000, nanos=int(t_ns) % 1_000_000_000)


def duration(seconds: float) -> Duration:
    ns = int(round(seconds * 1e9))
    return Duration(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def color(rgba: RGBALike) -> Color:
    r, g, b, a = (float(v) for v in rgba)
    return Color(r=r, g=g, b=b, a=a)


def frame_transform(
    t_ns: int, parent: str, child: str, translation: Iterable[float], quat_wxyz: Iterable[float]
) -> FrameTransform:
    """The pose of ``child`` in ``parent``: translation (3,) metres, rotation as a (w, x, y, z) quaternion."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    tx, ty, tz = (float(v) for v in translation)
    return FrameTransform(
        timestamp=stamp(t_ns),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=Vector3(x=tx, y=ty, z=tz),
        rotation=Quaternion(x=x, y=y, z=z, w=w),
    )


def frame_transforms(transforms: Iterable[FrameTransform]) -> FrameTransforms:
    return FrameTransforms(transforms=list(transforms))


def line(points_xyz: np.ndarray, rgba: RGBALike, thickness_m: float, loop: bool = False) -> LinePrimitive:
    """A line strip (or closed loop) through (N, 3) points; thickness in metres (it scales with distance)."""
    kind = LinePrimitive.Type.LINE_LOOP if loop else LinePrimitive.Type.LINE_STRIP
    return LinePrimitive(
        type=kind,
        thickness=float(thickness_m),
        scale_invariant=False,
        color=color(rgba),
        points=[Point3(x=x, y=y, z=z) for x, y, z in np.asarray(points_xyz, np.float64).tolist()],
    )


def entity(
    t_ns: int,
    frame_id: str,
    entity_id: str,
    lines: Iterable[LinePrimitive],
    lifetime_s: float,
    metadata: Mapping[str, object] | None = None,
) -> SceneEntity:
    """One scene entity of lines in ``frame_id`` at ``t_ns``; fixed in the world frame from then on (not
    frame-locked: a path ahead of the robot at t stays where it was), gone after ``lifetime_s``."""
    meta = [KeyValuePair(key=str(k), value=str(v)) for k, v in (metadata or {}).items()]
    return SceneEntity(
        timestamp=stamp(t_ns),
        frame_id=frame_id,
        id=entity_id,
        lifetime=duration(lifetime_s),
        frame_locked=False,
        lines=list(lines),
        metadata=meta,
    )


def scene_update(entities: Iterable[SceneEntity]) -> SceneUpdate:
    return SceneUpdate(entities=list(entities))


def polyline_2d(points_uv: np.ndarray, rgba: RGBALike, thickness_px: float) -> PointsAnnotation:
    """An image polyline through (N, 2) pixels."""
    return PointsAnnotation(
        type=PointsAnnotation.Type.LINE_STRIP,
        thickness=float(thickness_px),
        outline_color=color(rgba),
        points=[Point2(x=u, y=v) for u, v in np.asarray(points_uv, np.float64).tolist()],
    )


def circle_2d(center_uv: Point2Like, rgba: RGBALike, diameter_px: float) -> CircleAnnotation:
    """A filled marker centred on one pixel position (2,)."""
    return CircleAnnotation(
        position=Point2(x=float(center_uv[0]), y=float(center_uv[1])),
        diameter=float(diameter_px),
        thickness=1.0,
        fill_color=color(rgba),
        outline_color=color(rgba),
    )


def text_2d(
    position_uv: Point2Like, text: str, rgba: RGBALike, background_rgba: RGBALike, font_px: float
) -> TextAnnotation:
    return TextAnnotation(
        position=Point2(x=float(position_uv[0]), y=float(position_uv[1])),
        text=text,
        font_size=float(font_px),
        text_color=color(rgba),
        background_color=color(background_rgba),
    )


def image_annotations(
    t_ns: int,
    points: Iterable[PointsAnnotation] = (),
    circles: Iterable[CircleAnnotation] = (),
    texts: Iterable[TextAnnotation] = (),
) -> ImageAnnotations:
    """Annotations of the image stamped ``t_ns`` (the image's own header stamp: Foxglove pairs them by it)."""
    return ImageAnnotations(timestamp=stamp(t_ns), points=list(points), circles=list(circles), texts=list(texts))


def log_line(t_ns: int, level: str, text: str, name: str) -> Log:
    return Log(timestamp=stamp(t_ns), level=LOG_LEVELS[level], message=text, name=name)
