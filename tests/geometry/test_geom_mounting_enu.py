"""Camera mounting on the robot and WGS84 <-> ENU."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mimic_core.errors import ConfigError, ShapeError
from mimic_core.geometry import (
    COCO_CAMERA_HEIGHT_M,
    R_EGO_FROM_CAM,
    SE2,
    SE3,
    CameraMount,
    LocalENU,
    camera_to_world,
    coco_front_camera,
    coco_rectified_pinhole,
    ecef_to_geodetic,
    geodetic_to_ecef,
    world_to_camera,
)

# -- mounting ------------------------------------------------------------------------


def test_r_ego_from_cam_axes():
    np.testing.assert_array_equal(R_EGO_FROM_CAM @ [0, 0, 1], [1, 0, 0])  # optical axis = forward
    np.testing.assert_array_equal(R_EGO_FROM_CAM @ [1, 0, 0], [0, -1, 0])  # image right = ego right
    np.testing.assert_array_equal(R_EGO_FROM_CAM @ [0, 1, 0], [0, 0, -1])  # image down = ego down
    assert np.linalg.det(R_EGO_FROM_CAM) == pytest.approx(1.0)


@pytest.mark.parametrize("cam", [coco_front_camera(), coco_rectified_pinhole()])
def test_point_ahead_at_camera_height_hits_principal_point(cam):
    mount = CameraMount()
    assert mount.z == COCO_CAMERA_HEIGHT_M
    pose = SE2(5.0, -3.0, 0.7)
    ahead = pose.apply([2.0, 0.0])
    p_world = np.array([[ahead[0], ahead[1], COCO_CAMERA_HEIGHT_M]])
    p_cam = world_to_camera(p_world, pose, mount)
    np.testing.assert_allclose(p_cam, [[0.0, 0.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(cam.project(p_cam), [[cam.cx, cam.cy]], atol=1e-9)
    # a ground point ahead is below the centre row; one to the left is left of centre
    ground = np.array([[*pose.apply([3.0, 0.0]), 0.0], [*pose.apply([3.0, 1.0]), COCO_CAMERA_HEIGHT_M]])
    uv, valid = cam.project_with_mask(world_to_camera(ground, pose, mount))
    assert valid.all()
    assert uv[0, 1] > cam.cy and uv[0, 0] == pytest.approx(cam.cx)
    assert uv[1, 0] < cam.cx and uv[1, 1] == pytest.approx(cam.cy)


def test_mount_angle_signs():
    ahead = np.array([[2.0, 0.0, COCO_CAMERA_HEIGHT_M]])
    cam = coco_front_camera()
    down = cam.project(world_to_camera(ahead, SE2.identity(), CameraMount(pitch=0.2)))
    assert down[0, 1] < cam.cy  # camera looks down, so the level point moves up the image
    left = cam.project(world_to_camera(ahead, SE2.identity(), CameraMount(yaw=0.2)))
    assert left[0, 0] > cam.cx  # camera turned left, the point straight ahead moves right
    # pitching down by atan(h / d) puts the ground point d ahead on the optical axis
    d = 2.0
    m = CameraMount(pitch=np.arctan2(COCO_CAMERA_HEIGHT_M, d))
    p = world_to_camera(np.array([[d, 0.0, 0.0]]), SE2.identity(), m)
    np.testing.assert_allclose(p[0, :2], 0.0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    m=st.builds(CameraMount, *[st.floats(-1, 1)] * 3, *[st.floats(-0.5, 0.5)] * 3),
    pose=st.builds(SE2, st.floats(-50, 50), st.floats(-50, 50), st.floats(-4, 4)),
    pts=arrays(np.float64, (6, 3), elements=st.floats(-30, 30)),
)
def test_world_camera_roundtrip(m, pose, pts):
    np.testing.assert_allclose(camera_to_world(world_to_camera(pts, pose, m), pose, m), pts, atol=1e-9)
    np.testing.assert_allclose((m.T_ego_cam @ m.T_cam_ego).as_matrix(), np.eye(4), atol=1e-12)
    via_se3 = world_to_camera(pts, SE3.from_se2(pose), m)
    np.testing.assert_allclose(via_se3, world_to_camera(pts, pose, m), atol=1e-12)


def test_mount_dict_and_validation():
    m = CameraMount(x=0.3, y=-0.01, z=0.5, roll=0.01, pitch=0.1, yaw=-0.02)
    assert CameraMount.from_dict(json.loads(json.dumps(m.to_dict()))) == m
    with pytest.raises(ConfigError, match="nan"):
        CameraMount(pitch=float("nan"))
    with pytest.raises(ConfigError, match="unknown keys"):
        CameraMount.from_dict({"height": 0.4})
    with pytest.raises(ConfigError):
        world_to_camera(np.zeros((1, 3)), "pose", m)
    with pytest.raises(ShapeError):
        world_to_camera(np.zeros((1, 2)), SE2.identity(), m)


# -- ENU -----------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    lat0=st.floats(-89.9, 89.9), lon0=st.floats(-180, 180), alt0=st.floats(-100, 3000),
    enu=arrays(np.float64, (10, 3), elements=st.floats(-5000, 5000)),
)  # fmt: skip
def test_enu_roundtrip(lat0, lon0, alt0, enu):
    frame = LocalENU(lat0, lon0, alt0)
    lat, lon, alt = frame.to_geodetic(enu)
    back = frame.to_enu(lat, lon, alt)
    assert back.shape == (10, 3)
    np.testing.assert_allclose(back, enu, atol=1e-3)
    lat2, lon2, alt2 = ecef_to_geodetic(geodetic_to_ecef(lat, lon, alt))
    np.testing.assert_allclose(lat2, lat, atol=1e-6)
    dlon = (lon2 - lon + 180) % 360 - 180
    np.testing.assert_allclose(dlon, 0, atol=1e-6)
    np.testing.assert_allclose(alt2, alt, atol=1e-3)


def test_enu_known_values():
    frame = LocalENU(37.7749, -122.4194)
    e, n, u = frame.to_enu(37.7749 + 1e-5, -122.4194)
    assert n == pytest.approx(1.11, abs=0.01) and abs(e) < 1e-6 and abs(u) < 1e-3
    # 1e-5 deg of longitude at 37.77 deg is cos(lat) times shorter, and east
    e, n, _ = frame.to_enu(37.7749, -122.4194 + 1e-5)
    assert e == pytest.approx(1.11 * np.cos(np.radians(37.7749)), abs=0.01) and abs(n) < 1e-6
    # straight up stays up; the origin maps to zero
    np.testing.assert_allclose(frame.to_enu(37.7749, -122.4194, 10.0), [0, 0, 10.0], atol=1e-6)
    # curvature, not flat earth: 10 km east the ground falls ~7.8 m below the tangent plane
    lat, lon, alt = frame.to_geodetic(10_000.0, 0.0, 0.0)
    assert 7.0 < alt < 8.5
    # ECEF reference values
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 0.0, 0.0), [6378137.0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(geodetic_to_ecef(90.0, 0.0, 0.0), [0, 0, 6356752.314245], atol=1e-5)
    lat, lon, alt = ecef_to_geodetic(np.array([[0.0, 0.0, 6356752.314245 + 5.0]]))
    assert lat[0] == pytest.approx(90.0) and alt[0] == pytest.approx(5.0, abs=1e-6)


def test_enu_vectorised_and_validation():
    frame = LocalENU(48.0, 11.0)
    lat = 48.0 + np.linspace(0, 1e-3, 7)
    out = frame.to_enu(lat, np.full(7, 11.0))
    assert out.shape == (7, 3)
    lat2, lon2, alt2 = frame.to_geodetic(out[:, 0], out[:, 1], out[:, 2])
    np.testing.assert_allclose(lat2, lat, atol=1e-9)
    with pytest.raises(ConfigError, match="91"):
        LocalENU(91.0, 0.0)
    with pytest.raises(ConfigError, match="nan"):
        LocalENU(0.0, float("nan"))
    with pytest.raises(ShapeError):
        frame.to_geodetic(np.zeros((3, 2)))
    with pytest.raises(ShapeError):
        ecef_to_geodetic(np.zeros(4))
