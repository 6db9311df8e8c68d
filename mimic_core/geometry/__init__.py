"""Geometry conventions of the toolkit, written once.

Frames: ego x forward, y left, z up; world ENU (z up, yaw CCW from +x);
camera OpenCV (x right, y down, z forward). Quaternions wxyz. Metres, radians.

- :mod:`.camera`: Kannala-Brandt fisheye and pinhole models (numpy or torch).
- :mod:`.transforms`: angles, quaternions, SE(2), SE(3).
- :mod:`.mounting`: the camera's pose on the robot; world <-> camera.
- :mod:`.enu`: WGS84 geodetic <-> ECEF <-> local ENU.
"""

from mimic_core.geometry.camera import (
    COCO_CAMERA_HEIGHT_M,
    Camera,
    KannalaBrandtCamera,
    PinholeCamera,
    camera_from_dict,
    coco_front_camera,
    coco_rectified_pinhole,
)
from mimic_core.geometry.enu import LocalENU, ecef_to_geodetic, geodetic_to_ecef
from mimic_core.geometry.mounting import (
    R_EGO_FROM_CAM,
    CameraMount,
    camera_to_world,
    world_to_camera,
)
from mimic_core.geometry.transforms import (
    SE2,
    SE3,
    euler_from_quat,
    matrix_to_quat,
    quat_conjugate,
    quat_from_euler,
    quat_from_yaw,
    quat_multiply,
    quat_normalize,
    quat_slerp,
    quat_to_matrix,
    unwrap_angles,
    wrap_angle,
    yaw_from_quat,
)

__all__ = [
    "COCO_CAMERA_HEIGHT_M",
    "Camera",
    "KannalaBrandtCamera",
    "PinholeCamera",
    "camera_from_dict",
    "coco_front_camera",
    "coco_rectified_pinhole",
    "LocalENU",
    "ecef_to_geodetic",
    "geodetic_to_ecef",
    "R_EGO_FROM_CAM",
    "CameraMount",
    "camera_to_world",
    "world_to_camera",
    "SE2",
    "SE3",
    "euler_from_quat",
    "matrix_to_quat",
    "quat_conjugate",
    "quat_from_euler",
    "quat_from_yaw",
    "quat_multiply",
    "quat_normalize",
    "quat_slerp",
    "quat_to_matrix",
    "unwrap_angles",
    "wrap_angle",
    "yaw_from_quat",
]
