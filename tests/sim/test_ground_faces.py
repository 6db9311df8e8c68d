"""Curb faces of the ground: the renderer's depth against a brute-force ray march over the ground raster.

The ground is a raster of codes, each at road level or raised (``RAISED_H``);
the raised ground sits inside the block boxes, with road-level notches (curb
ramps) cut into them. A ray that comes down onto such ground between the two
planes meets a vertical face: the block's outer edge (outer curb) or a
notch's side or back wall (inner curb). The march steps along each ray in
steps of a few millimetres and stops at the first point at or below the
ground surface, so it needs no idea of faces at all.
"""

import math

import numpy as np
import pytest
from reference_render import reference_render_images

from mimic_core.geometry import SE2, coco_front_camera
from mimic_core.sim import Scene, SceneRenderer, generate_scene
from mimic_core.sim.scene import G_RAMP, RAISED_H, RASTER_RES
from mimic_core.sim.simulate import default_mount

CAM = coco_front_camera(128, 72)
MOUNT = default_mount()
STEP = 0.002  # march step, metres along the ground
MAX_DEPTH = 12.0


@pytest.fixture(scope="module")
def bare():
    """Scene 11 with the ground only (no solids, no people): every pixel is ground or sky."""
    d = generate_scene(11, route_length_m=120).to_dict()
    for k in ("boxes", "box_mat", "box_rgb", "cyls", "cyl_mat", "cyl_rgb", "spheres", "sph_mat", "sph_rgb"):
        d[k] = []
    d["pedestrians"] = []
    return Scene.from_dict(d)


def _march(scene, o, d, step=STEP):
    """(n,) first ray parameter at or below the ground surface (inf: none before the road plane).

    Above the raised plane no ground can be met, so the march runs from where
    the ray crosses it to where it crosses the road plane.
    """
    dt = step / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-6)
    t1 = (RAISED_H - o[2]) / d[:, 2]
    t0 = -o[2] / d[:, 2]
    out = np.full(len(d), np.inf)
    t = t1 - 0.5 * dt
    act = d[:, 2] < 0
    while act.any():
        t[act] += dt[act]
        p = o + t[:, None] * d
        below = act & (p[:, 2] <= scene.ground_height(p[:, 0], p[:, 1]) + 1e-9)
        out[below] = np.maximum(t[below] - 0.5 * dt[below], t1[below])
        act &= ~below & (t < t0 + dt)
    return out


def _rays(scene, pose):
    """Camera origin (3,), world ray directions (P, 3) and camera z of each ray (P,), pixel order."""
    u, v = np.meshgrid(np.arange(CAM.width) + 0.5, np.arange(CAM.height) + 0.5)
    rays = CAM.unproject(np.stack([u, v], -1).reshape(-1, 2))
    T = MOUNT.T_ego_cam
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    Rw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    o = Rw @ np.asarray(T.translation) + np.array([pose.x, pose.y, float(scene.ground_height(pose.x, pose.y))])
    return o, rays @ np.asarray(T.rotation).T @ Rw.T, rays[:, 2]


def _on_grid_line(p, tol):
    """Points (n, 2) within ``tol`` metres of a raster cell edge (where a grazing ray may go either way)."""
    f = np.abs(p / RASTER_RES - np.rint(p / RASTER_RES)) * RASTER_RES
    return (f < tol).any(axis=1)


def _outer(scene, p, tol=2e-3):
    """Points (n, 2) on the outer edge of a block box (else: inside it, on a notch wall)."""
    L = scene.layout
    ox, oy = L["origin"]
    px, py = L["block_w"] + L["road_w"], L["block_h"] + L["road_w"]
    lx, ly = (p[:, 0] - ox) % px, (p[:, 1] - oy) % py
    return (np.minimum(np.abs(lx), np.abs(lx - L["block_w"])) < tol) | (
        np.minimum(np.abs(ly), np.abs(ly - L["block_h"])) < tol
    )


def _poses(scene):
    """Poses looking at a curb ramp (from the road and from the sidewalk) and at a plain curb."""
    ramps = scene.ground_rects[scene.ground_rects[:, 0] == G_RAMP]
    p0 = scene.route[0]
    k = np.argmin(np.hypot((ramps[:, 1] + ramps[:, 3]) / 2 - p0[0], (ramps[:, 2] + ramps[:, 4]) / 2 - p0[1]))
    cx, cy = (ramps[k, 1] + ramps[k, 3]) / 2, (ramps[k, 2] + ramps[k, 4]) / 2
    poses = []
    for dist, ang in ((6.0, 0.0), (4.0, 0.5), (3.0, -1.2)):
        for q in range(4):
            yaw = q * math.pi / 2 + ang
            poses.append(SE2(cx - dist * math.cos(yaw), cy - dist * math.sin(yaw), yaw))
    # the middle of the south side of block (1, 1), from the road: at the curb, and along it
    L = scene.layout
    bx = L["origin"][0] + (L["block_w"] + L["road_w"]) + L["block_w"] / 2
    by = L["origin"][1] + (L["block_h"] + L["road_w"])
    poses += [SE2(bx, by - 3.0, math.pi / 2 - 0.6), SE2(bx, by - 1.5, 0.25), SE2(bx, by - 2.5, math.pi / 2 + 0.3)]
    return poses


def test_curb_faces_match_a_brute_force_ray_march(bare):
    """Depth where rays meet curb faces (ramp walls and block edges) is where a fine march meets the ground."""
    r = SceneRenderer(CAM, MOUNT)
    n_face = {"inner": 0, "outer": 0}
    for pose in _poses(bare):
        _, depth, _ = r.render_images(bare, pose, bare.t0_ns)
        o, d, zc = _rays(bare, pose)
        dep = depth.ravel()
        ok = (dep > 0) & (dep < MAX_DEPTH) & (zc > 0.05)
        t_r = dep[ok] / zc[ok]
        t_m = _march(bare, o, d[ok])
        p_m = o + t_m[:, None] * d[ok]
        p_r = o + t_r[:, None] * d[ok]
        err = np.abs(t_r - t_m) * zc[ok]  # metres of depth
        # a ray that grazes a cell edge within the march step may be counted on either side of it
        agree = (err < 0.01) | _on_grid_line(p_r[:, :2], 1.5 * STEP)
        face = (p_m[:, 2] > 0.005) & (p_m[:, 2] < RAISED_H - 0.005)
        outer = _outer(bare, p_m[:, :2])
        for name, m in (("inner", face & ~outer), ("outer", face & outer)):
            n_face[name] += int(m.sum())
            assert agree[m].all(), (name, pose, np.sort(err[m & ~agree])[-5:])
            assert np.mean(err[m] < 0.01) > 0.98, (name, pose)
        assert np.mean(agree) > 0.998, pose
    assert n_face["inner"] > 300 and n_face["outer"] > 300, n_face


def test_curb_faces_kernels_match_the_numpy_reference(bare):
    """At the ramps, the numba kernels and the numpy reference give the same depth, to the bit."""
    r = SceneRenderer(CAM, MOUNT)
    for pose in _poses(bare)[:6]:
        a = r.render_images(bare, pose, bare.t0_ns)
        b = reference_render_images(SceneRenderer(CAM, MOUNT), bare, pose, bare.t0_ns)
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])
        assert np.abs(a[0].astype(int) - b[0].astype(int)).max() <= 1
