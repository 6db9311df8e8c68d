import math

import numpy as np
import pytest
from reference_render import reference_render_images

from mimic_core.errors import ConfigError
from mimic_core.geometry import SE2, SE3, camera_to_world, coco_front_camera, world_to_camera
from mimic_core.semantics import CocoClass
from mimic_core.sim import Scene, SceneRenderer, _kernels, generate_scene, render_scene_images
from mimic_core.sim.simulate import SimConfig, build, default_mount, true_pose

CAM = coco_front_camera(96, 54)
MOUNT = default_mount()


@pytest.fixture(scope="module")
def scene():
    return generate_scene(11, route_length_m=120)


def _start(scene):
    p, q = scene.route[0], scene.route[1]
    return SE2(p[0], p[1], math.atan2(q[1] - p[1], q[0] - p[0]))


def test_outputs_shapes_and_classes(scene):
    rgb, depth, sem = render_scene_images(scene, _start(scene), scene.t0_ns, CAM, MOUNT)
    assert rgb.shape == (54, 96, 3) and rgb.dtype == np.uint8
    assert depth.shape == (54, 96) and depth.dtype == np.float32
    assert sem.shape == (54, 96) and sem.dtype == np.uint8
    assert set(np.unique(sem)) <= {int(c) for c in CocoClass}
    assert (sem == CocoClass.SKY).any() and (sem == CocoClass.GROUND_SIDEWALK).any()
    assert np.all(depth[sem == CocoClass.SKY] == 0) and np.all(depth[sem != CocoClass.SKY] > 0)


def test_deterministic(scene):
    a = render_scene_images(scene, _start(scene), scene.t0_ns + 10**9, CAM, MOUNT)
    b = SceneRenderer(CAM, MOUNT).render_images(Scene.from_json(scene.to_json()), _start(scene), scene.t0_ns + 10**9)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_rendered_point_lands_where_projection_says(scene):
    """A pole of the scene, projected with the geometry module, is a pole pixel in the render."""
    pose = _start(scene)
    rgb, depth, sem = render_scene_images(scene, pose, scene.t0_ns, CAM, MOUNT)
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
            assert sem[v, u] in (
                CocoClass.OBJECT_OBSTACLE,
                CocoClass.VEGETATION_OBSTACLE,
                CocoClass.OBJECT_TRAFFIC_LIGHT,
            )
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
    _, d0, s0 = render_scene_images(scene, p0, t, CAM, MOUNT)
    u, v = np.meshgrid(np.arange(96) + 0.5, np.arange(54) + 0.5)
    rays = CAM.unproject(np.stack([u, v], -1).reshape(-1, 2))
    ok = (d0.ravel() > 0) & (d0.ravel() < 25) & (s0.ravel() != CocoClass.ACTOR_PERSON)
    pw = camera_to_world(rays[ok] / rays[ok, 2:3] * d0.ravel()[ok, None], p0, MOUNT)
    c1 = world_to_camera(pw, p1, MOUNT)
    front = c1[:, 2] > 0.3
    cam1 = _RayCamera(c1[front])
    _, d1, _ = SceneRenderer(cam1, MOUNT).render_images(scene, p1, t)
    q = camera_to_world(cam1.rays / cam1.rays[:, 2:3] * d1[0, :, None], p1, MOUNT)
    err = np.linalg.norm(q - pw[front], axis=1)
    assert front.sum() > 2000
    # the same surface points (all but the few newly occluded from the second pose)
    assert np.mean(err < 2e-3 * (1 + c1[front, 2])) > 0.97
    assert np.median(err) < 1e-3


def test_se3_pose_matches_se2(scene):
    pose = _start(scene)
    z = float(scene.ground_height(pose.x, pose.y))
    a = render_scene_images(scene, pose, scene.t0_ns, CAM, MOUNT)
    b = render_scene_images(scene, SE3.from_se2(pose, z), scene.t0_ns, CAM, MOUNT)
    np.testing.assert_array_equal(a[2], b[2])
    # a tilted pose takes the general path and still renders
    c, s = math.cos(0.05), math.sin(0.05)
    tilt = SE3(
        SE3.from_se2(pose, z).rotation @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), [float(pose.x), float(pose.y), z]
    )
    rgb, depth, sem = render_scene_images(scene, tilt, scene.t0_ns, CAM, MOUNT)
    assert (sem == CocoClass.SKY).any()


_GROUND_OR_SKY = [
    CocoClass.GROUND_CURB,
    CocoClass.GROUND_CROSSWALK,
    CocoClass.GROUND_DRIVEWAY,
    CocoClass.GROUND_NATURAL,
    CocoClass.GROUND_SIDEWALK,
    CocoClass.GROUND_ROAD,
    CocoClass.GROUND_ROAD_GUTTER,
    CocoClass.SKY,
]


def _tilted(scene):
    pose = _start(scene)
    z = float(scene.ground_height(pose.x, pose.y))
    c, s = math.cos(0.05), math.sin(0.05)
    return SE3(
        SE3.from_se2(pose, z).rotation @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), [float(pose.x), float(pose.y), z]
    )


@pytest.mark.parametrize("light", ["day", "dusk", "night"])
@pytest.mark.parametrize("tilt", [False, True], ids=["se2", "tilted"])
def test_kernels_match_the_numpy_reference(scene, light, tilt):
    """The numba kernels and the numpy reference (reference_render.py) render the same images.

    Ground and sky: the same float32 arithmetic in the same order, so depth is
    bit-identical and colour within one level (libm rounding of exp). Solids:
    the reference's hit tests run in float32, the kernels in float64, so a
    few silhouette and coplanar-face pixels may differ.
    """
    sc = scene.with_lighting(light) if light != scene.lighting else scene
    pose = _tilted(sc) if tilt else _start(sc)
    t = sc.t0_ns + 10**9
    a = SceneRenderer(CAM, MOUNT).render_images(sc, pose, t)
    b = reference_render_images(SceneRenderer(CAM, MOUNT), sc, pose, t)
    rgb_diff = np.abs(a[0].astype(int) - b[0].astype(int)).max(-1)
    assert np.mean(a[2] == b[2]) > 0.999
    g = (a[2] == b[2]) & np.isin(a[2], _GROUND_OR_SKY)
    assert g.sum() > 0.4 * g.size
    assert rgb_diff[g].max() <= 1
    np.testing.assert_array_equal(a[1][g], b[1][g])
    assert np.mean(rgb_diff <= 2) > 0.995
    assert np.mean(np.isclose(a[1], b[1], rtol=1e-3, atol=1e-3)) > 0.999


def test_reused_buffers_do_not_leak_between_frames(scene):
    """A renderer reuses its work arrays; frames in any order, and from threads, render the same."""
    import threading

    r = SceneRenderer(CAM, MOUNT)
    p0, p1 = _start(scene), _tilted(scene)
    a = r.render_images(scene, p0, scene.t0_ns)
    r.render_images(scene, p1, scene.t0_ns + 5 * 10**8)
    r.render_images(scene.with_lighting("night"), p0, scene.t0_ns + 10**9)
    b = r.render_images(scene, p0, scene.t0_ns)
    out = {}

    def work(i):
        out[i] = r.render_images(scene, p0, scene.t0_ns)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for other in [b, *out.values()]:
        for x, y in zip(a, other):
            np.testing.assert_array_equal(x, y)
    assert not np.shares_memory(a[0], b[0]) and not np.shares_memory(a[1], b[1])


def test_lighting_and_bad_pose(scene):
    for light in ("dusk", "night"):
        rgb, _, _ = render_scene_images(scene.with_lighting(light), _start(scene), scene.t0_ns, CAM, MOUNT)
        assert rgb.mean() > 3
    with pytest.raises(ConfigError, match="pose"):
        render_scene_images(scene, "nope", scene.t0_ns, CAM, MOUNT)


def test_kernels_are_cached_on_disk():
    """The kernels compile once per checkout (numba cache=True), not in every test session."""
    for name in ("frame_rays_kernel", "ground_kernel", "boxes_kernel", "cyls_kernel", "spheres_kernel", "shade_kernel"):
        assert type(getattr(_kernels, name)._cache).__name__ == "FunctionCache", name


@pytest.mark.parametrize("reference", [False, True], ids=["kernels", "numpy_reference"])
def test_lit_windows_at_night_are_not_blown_out(reference):
    """Night: lit windows read as warm lit rooms (tone-mapped), not clipped white patches."""
    scene, traj = build(SimConfig(seconds=1.0, seed=3))
    cam = coco_front_camera(160, 90)
    renderer = SceneRenderer(cam, MOUNT)
    night, pose, t = scene.with_lighting("night"), true_pose(traj, 0), int(traj.t_ns[0])
    render = reference_render_images if reference else SceneRenderer.render_images
    rgb, _, sem = render(renderer, night, pose, t)
    facade = sem == CocoClass.STATIC_STRUCTURE
    px = rgb[facade].astype(int)
    lit = (px[:, 0] > 150) & (px[:, 0] > px[:, 2] + 40)
    assert facade.sum() > 1000 and lit.sum() > 0.03 * facade.sum()  # plenty of lit window pixels...
    assert np.mean(px.max(1) >= 254) < 0.002  # ...and hardly a saturated one (they were ~15 % before)
