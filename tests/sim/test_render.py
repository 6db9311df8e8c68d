import math

import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_core.geometry import SE2, SE3, CameraMount, camera_to_world, coco_front_camera, world_to_camera
import importlib

R = importlib.import_module("mimic_core.sim.render")  # the module (the package exports the function)
from mimic_core.sim import CocoClass, Renderer, Scene, generate_scene, render
from mimic_core.sim.simulate import build, SimConfig, default_mount, true_pose

CAM = coco_front_camera(96, 54)
MOUNT = default_mount()


@pytest.fixture(scope="module")
def scene():
    return generate_scene(11, route_length_m=120)


def _start(scene):
    p, q = scene.route[0], scene.route[1]
    return SE2(p[0], p[1], math.atan2(q[1] - p[1], q[0] - p[0]))


def test_outputs_shapes_and_classes(scene):
    rgb, depth, sem = render(scene, _start(scene), scene.t0_ns, CAM, MOUNT)
    assert rgb.shape == (54, 96, 3) and rgb.dtype == np.uint8
    assert depth.shape == (54, 96) and depth.dtype == np.float32
    assert sem.shape == (54, 96) and sem.dtype == np.uint8
    assert set(np.unique(sem)) <= {int(c) for c in CocoClass}
    assert (sem == CocoClass.SKY).any() and (sem == CocoClass.GROUND_SIDEWALK).any()
    assert np.all(depth[sem == CocoClass.SKY] == 0) and np.all(depth[sem != CocoClass.SKY] > 0)


def test_deterministic(scene):
    a = render(scene, _start(scene), scene.t0_ns + 10**9, CAM, MOUNT)
    b = Renderer(CAM, MOUNT).render(Scene.from_json(scene.to_json()), _start(scene), scene.t0_ns + 10**9)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_rendered_point_lands_where_projection_says(scene):
    """A pole of the scene, projected with the geometry module, is a pole pixel in the render."""
    pose = _start(scene)
    rgb, depth, sem = render(scene, pose, scene.t0_ns, CAM, MOUNT)
    cam = coco_front_camera(96, 54)
    hits = 0
    for cx, cy, r, z0, z1 in scene.cyls:
        p = np.array([[cx, cy, (z0 + z1) / 2]])
        pc = world_to_camera(p, pose, MOUNT)
        if pc[0, 2] < 2.0 or pc[0, 2] > 15.0:
            continue
        uv = cam.project(pc)[0]
        u, v = int(uv[0]), int(uv[1])
        if not (0 <= u < 96 and 0 <= v < 54):
            continue
        # unproject the depth at that pixel: must be the cylinder surface (in front of its axis)
        ray = cam.unproject(np.array([[u + 0.5, v + 0.5]]))[0]
        pw = camera_to_world((ray / ray[2] * depth[v, u])[None], pose, MOUNT)[0]
        d_axis = math.hypot(pw[0] - cx, pw[1] - cy)
        if d_axis < r + 0.05:  # not occluded
            hits += 1
            assert sem[v, u] in (CocoClass.OBJECT_OBSTACLE, CocoClass.VEGETATION_OBSTACLE, CocoClass.OBJECT_TRAFFIC_LIGHT)
    assert hits >= 1


class _RayCamera:
    """A camera whose 'pixels' are given rays (height 1): renders exactly along them."""

    def __init__(self, rays):
        self.rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
        self.width, self.height = len(rays), 1

    def unproject(self, uv):
        return self.rays


def test_depth_consistent_between_poses(scene):
    """World points unprojected from the depth of one pose are found again, exactly, from another pose."""
    p0 = _start(scene)
    p1 = SE2(p0.x + 0.7 * math.cos(p0.yaw), p0.y + 0.7 * math.sin(p0.yaw), p0.yaw + 0.1)
    t = scene.t0_ns
    _, d0, s0 = render(scene, p0, t, CAM, MOUNT)
    u, v = np.meshgrid(np.arange(96) + 0.5, np.arange(54) + 0.5)
    rays = CAM.unproject(np.stack([u, v], -1).reshape(-1, 2))
    ok = (d0.ravel() > 0) & (d0.ravel() < 25) & (s0.ravel() != CocoClass.ACTOR_PERSON)
    pw = camera_to_world(rays[ok] / rays[ok, 2:3] * d0.ravel()[ok, None], p0, MOUNT)
    c1 = world_to_camera(pw, p1, MOUNT)
    front = c1[:, 2] > 0.3
    cam1 = _RayCamera(c1[front])
    _, d1, _ = Renderer(cam1, MOUNT).render(scene, p1, t)
    q = camera_to_world(cam1.rays / cam1.rays[:, 2:3] * d1[0, :, None], p1, MOUNT)
    err = np.linalg.norm(q - pw[front], axis=1)
    assert front.sum() > 2000
    # the same surface points (all but the few newly occluded from the second pose)
    assert np.mean(err < 2e-3 * (1 + c1[front, 2])) > 0.97
    assert np.median(err) < 1e-3


def test_se3_pose_matches_se2(scene):
    pose = _start(scene)
    z = float(scene.ground_height(pose.x, pose.y))
    a = render(scene, pose, scene.t0_ns, CAM, MOUNT)
    b = render(scene, SE3.from_se2(pose, z), scene.t0_ns, CAM, MOUNT)
    np.testing.assert_array_equal(a[2], b[2])
    # a tilted pose takes the general path and still renders
    c, s = math.cos(0.05), math.sin(0.05)
    tilt = SE3(SE3.from_se2(pose, z).rotation @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), [float(pose.x), float(pose.y), z])
    rgb, depth, sem = render(scene, tilt, scene.t0_ns, CAM, MOUNT)
    assert (sem == CocoClass.SKY).any()


def test_numpy_fallback_matches_numba(scene, monkeypatch):
    pose = _start(scene)
    a = Renderer(CAM, MOUNT).render(scene, pose, scene.t0_ns)
    monkeypatch.setattr(R, "USE_NUMBA", False)
    b = Renderer(CAM, MOUNT).render(scene, pose, scene.t0_ns)
    assert np.mean(a[2] == b[2]) > 0.995
    np.testing.assert_allclose(a[1], b[1], rtol=1e-3, atol=1e-3)


def test_lighting_and_bad_pose(scene):
    for light in ("dusk", "night"):
        rgb, _, _ = render(scene.with_lighting(light), _start(scene), scene.t0_ns, CAM, MOUNT)
        assert rgb.mean() > 3
    with pytest.raises(ConfigError, match="pose"):
        render(scene, "nope", scene.t0_ns, CAM, MOUNT)
