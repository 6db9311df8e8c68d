"""Where the camera sits on the robot: the ego <-> camera frame conventions.

- Ego frame: origin at the robot centre on the ground, x forward, y left, z up.
- Camera frame: OpenCV, x right, y down, z forward (optical axis).
- World frame: ENU-like, z up; an ego pose is ``T_world_ego`` (SE2 or SE3).

With a zero mount rotation the optical axis looks straight ahead, level:
``R_EGO_FROM_CAM`` sends camera z to ego x, camera x to ego -y, camera y to
ego -z.

Mount angles (radians) rotate the camera *in the ego frame*, ZYX intrinsic:
``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``, applied on top of ``R_EGO_FROM_CAM``.
Because ego y points left, a **positive pitch tilts the optical axis DOWN**
toward the ground; positive yaw turns it left; positive roll turns the
camera about the forward axis with its left side up (right side down).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.geometry.camera import COCO_CAMERA_HEIGHT_M
from mimic_core.geometry.transforms import SE2, SE3, quat_from_euler, quat_to_matrix

if TYPE_CHECKING:
    import numpy.typing as npt

R_EGO_FROM_CAM = np.array(
    [
        [0.0, 0.0, 1.0],  # ego x = camera z
        [-1.0, 0.0, 0.0],  # ego y = -camera x
        [0.0, -1.0, 0.0],  # ego z = -camera y
    ]
)
"""(3, 3): maps camera-frame directions to ego-frame directions (level, forward camera)."""
R_EGO_FROM_CAM.setflags(write=False)


@dataclass(frozen=True)
class CameraMount:
    """Camera pose on the robot, in the ego frame.

    x, y, z: camera centre, metres (default: on the robot centre line at the
    Coco camera height). roll, pitch, yaw: radians about ego +x, +y, +z, ZYX
    intrinsic; positive pitch looks down, positive yaw looks left.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = COCO_CAMERA_HEIGHT_M
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ConfigError(f"CameraMount: {f.name} must be a number, got {v!r}") from None
            if not math.isfinite(fv):
                raise ConfigError(f"CameraMount: {f.name} must be finite, got {v!r}")
            object.__setattr__(self, f.name, fv)

    @cached_property  # the mount is frozen; re-rendering asks for this per view
    def T_ego_cam(self) -> SE3:
        """Maps camera-frame points to the ego frame."""
        R_mount = quat_to_matrix(quat_from_euler(self.roll, self.pitch, self.yaw))
        return SE3(R_mount @ R_EGO_FROM_CAM, np.array([self.x, self.y, self.z]))

    @property
    def T_cam_ego(self) -> SE3:
        """Maps ego-frame points to the camera frame."""
        return self.T_ego_cam.inverse()

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CameraMount:
        if not isinstance(d, dict):
            raise ConfigError(f"CameraMount: expected a dict, got {type(d).__name__}")
        extra = sorted(set(d) - {f.name for f in fields(cls)})
        if extra:
            raise ConfigError(f"CameraMount: unknown keys {extra}")
        return cls(**d)


def _T_world_ego(ego_pose: SE2 | SE3) -> SE3:
    if isinstance(ego_pose, SE2):
        return SE3.from_se2(ego_pose)
    if isinstance(ego_pose, SE3):
        return ego_pose
    raise ConfigError(f"ego_pose must be an SE2 or SE3, got {type(ego_pose).__name__}")


def world_to_camera(points_world: npt.ArrayLike, ego_pose: SE2 | SE3, mount: CameraMount) -> np.ndarray:
    """World points (N, 3) -> camera-frame points (N, 3) for a robot at ``ego_pose``.

    ``ego_pose`` is T_world_ego: an SE2 (ground plane, z = 0) or SE3; a single
    pose maps all points, (N,) poses map points pairwise.
    """
    T_cam_world = mount.T_cam_ego @ _T_world_ego(ego_pose).inverse()
    return T_cam_world.apply(points_world)


def camera_to_world(points_cam: npt.ArrayLike, ego_pose: SE2 | SE3, mount: CameraMount) -> np.ndarray:
    """Camera-frame points (N, 3) -> world points (N, 3); inverse of :func:`world_to_camera`."""
    return (_T_world_ego(ego_pose) @ mount.T_ego_cam).apply(points_cam)
