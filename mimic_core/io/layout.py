"""Topic names and message definitions of the two log layouts the toolkit writes.

``protobuf``: Foxglove protobuf schemas (what Foxglove and Rerun show natively).
``ros2``: ROS 2 CDR messages (``ros2msg`` schemas), as rosbag2 writes them.
Both carry the same content; the reader finds topics by schema, not by these
names, so logs from other writers work as well.
"""

from __future__ import annotations

LAYOUTS = ("protobuf", "ros2")

#: role -> topic, per layout.
TOPICS = {
    "protobuf": {
        "camera": "/camera/front/image",
        "calibration": "/camera/front/calibration",
        "depth": "/camera/front/depth",
        "semantic": "/camera/front/semantic",
        "odometry": "/robot/odometry",
        "gps": "/gps/fix",
    },
    "ros2": {
        "camera": "/camera/front/image/compressed",
        "calibration": "/camera/front/camera_info",
        "depth": "/camera/front/depth/image",
        "semantic": "/camera/front/semantic/image",
        "odometry": "/odom",
        "gps": "/gps/fix",
    },
}

CAMERA_FRAME_ID = "camera_front"

#: the simulator's scene (one JSON message at the start of a simulated log or a saved closed-loop drive)
SCENE_TOPIC = "/sim/scene"
#: a saved closed-loop drive's steps, events and outcome (:mod:`mimic_core.eval.closed_loop.logs`)
STEP_TOPIC = "/closed_loop/step"
EVENT_TOPIC = "/closed_loop/event"
OUTCOME_TOPIC = "/closed_loop/outcome"


def camera_topics(layout: str, name: str) -> tuple[str, str, str]:
    """Camera ``name``'s image topic, calibration topic and frame id in a layout: the front camera's with its
    side word replaced (``/camera/left/image/compressed``, ``/camera/left/camera_info``, ``camera_left``)."""
    t = TOPICS[layout]
    return (
        t["camera"].replace("/front/", f"/{name}/"),
        t["calibration"].replace("/front/", f"/{name}/"),
        CAMERA_FRAME_ID.replace("front", name),
    )


BODY_FRAME_ID = "base_link"
WORLD_FRAME_ID = "world"

_SEP = "\n" + "=" * 80 + "\n"

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"


def _msgdef(main: str, *deps: tuple[str, str]) -> str:
    """A rosbag2-style concatenated message definition."""
    return main + "".join(f"{_SEP}MSG: {name}\n{text}" for name, text in deps)


ROS2_MSGDEFS = {
    "sensor_msgs/msg/CompressedImage": _msgdef(
        "std_msgs/Header header\nstring format\nuint8[] data\n",
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
    ),
    "sensor_msgs/msg/Image": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data\n",
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
    ),
    "sensor_msgs/msg/CameraInfo": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
        "uint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
        (
            "sensor_msgs/RegionOfInterest",
            "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
        ),
    ),
    "nav_msgs/msg/Odometry": _msgdef(
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
        ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance\n"),
        ("geometry_msgs/Pose", "Point position\nQuaternion orientation\n"),
        ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
        ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
        ("geometry_msgs/TwistWithCovariance", "Twist twist\nfloat64[36] covariance\n"),
        ("geometry_msgs/Twist", "Vector3 linear\nVector3 angular\n"),
        ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ),
    "sensor_msgs/msg/NavSatFix": _msgdef(
        "std_msgs/Header header\nsensor_msgs/NavSatStatus status\nfloat64 latitude\n"
        "float64 longitude\nfloat64 altitude\nfloat64[9] position_covariance\n"
        "uint8 position_covariance_type\n",
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
        ("sensor_msgs/NavSatStatus", "int8 status\nuint16 service\n"),
    ),
}
