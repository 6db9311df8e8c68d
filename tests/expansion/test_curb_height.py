"""Shifted poses stand on the ground under the shifted position (curbs): the audit's truth and the synthesis."""

from types import SimpleNamespace

import numpy as np

from mimic_core.expansion.audit import CONTACT_LEAD_FRAMES, shifted_contact_heights

CURB_H = 0.15


class _StepScene:
    """A sidewalk (raised CURB_H) for y < 0.25 m, the road beyond: a curb running along x."""

    def ground_height(self, x, y):
        return np.where(np.asarray(y) < 0.25, CURB_H, 0.0)


def _straight_drive(n=80, speed=1.0):
    """truth frame -> (x, y, z, yaw) along +x on the sidewalk at 20 Hz; frame times (n,) ns."""
    t = np.arange(n, dtype=np.int64) * 50_000_000
    return {k: (speed * k * 0.05, 0.0, CURB_H, 0.0) for k in range(n)}, t


def test_truth_height_is_the_ground_under_the_shifted_pose():
    truth, t = _straight_drive()
    # a window from frame 20 to 60 whose poses sit 0.5 m to the left throughout (off the curb, y = 0.5)
    wt = t[20:61:4]
    p = SimpleNamespace(t_ns=wt, lateral=np.full(len(wt), 0.5), longitudinal=np.zeros(len(wt)))
    frames = list(range(20, 61, 4))
    z = shifted_contact_heights(_StepScene(), truth, t, p, frames)
    assert sorted(z) == frames
    # the low-pass started CONTACT_LEAD_FRAMES before the first frame has settled on the road
    assert CONTACT_LEAD_FRAMES >= 10
    for k in frames:
        assert abs(z[k] - 0.0) < 1e-3


def test_truth_height_follows_the_shift_onto_and_off_the_curb():
    truth, t = _straight_drive()
    wt = t[20:61:4]
    u = np.linspace(0, 1, len(wt))
    p = SimpleNamespace(t_ns=wt, lateral=0.5 * np.sin(np.pi * u), longitudinal=np.zeros(len(wt)))
    frames = list(range(20, 61, 4))
    z = shifted_contact_heights(_StepScene(), truth, t, p, frames)
    assert abs(z[20] - CURB_H) < 1e-6  # no shift yet: the recorded height
    assert abs(z[40] - 0.0) < 1e-2  # at the peak, 0.5 m left: on the road
    lat = np.interp(t[frames], wt, p.lateral)
    ground = np.where(lat < 0.25, CURB_H, 0.0)
    # away from the ramps (the driver's low-pass), the height is the ground under the shifted centre
    settled = [i for i, k in enumerate(frames) if abs(z[k] - ground[i]) < 1e-2]
    assert len(settled) >= len(frames) - 4


# -- the synthesis' estimate from depth ------------------------------------------------

from mimic_core.expansion.ground import GroundConfig, GroundSamples, footprint_height, ground_step  # noqa: E402
from mimic_core.geometry import SE2, SE3  # noqa: E402
from mimic_core.geometry.camera import coco_front_camera  # noqa: E402
from mimic_core.geometry.mounting import CameraMount  # noqa: E402


def _ray_depth(camera, T_world_cam, step_y=0.25, high=CURB_H):
    """Camera-z depth (H, W) of a world whose ground is ``high`` for y < step_y and 0 beyond (a curb face
    at y = step_y between), ray-cast exactly."""
    from mimic_core.expansion.depth import pixel_rays

    r = pixel_rays(camera) @ np.asarray(T_world_cam.rotation).T  # world directions
    o = np.asarray(T_world_cam.translation)
    H, W = r.shape[:2]
    best = np.full((H, W), np.inf)
    dz = np.where(np.abs(r[..., 2]) > 1e-9, r[..., 2], -1e-9)
    for level, side in ((high, lambda y: y < step_y), (0.0, lambda y: y >= step_y)):
        t = (level - o[2]) / dz
        y = o[1] + t * r[..., 1]
        ok = (t > 0) & side(y)
        best = np.where(ok & (t < best), t, best)
    dy = np.where(np.abs(r[..., 1]) > 1e-9, r[..., 1], 1e-9)
    t = (step_y - o[1]) / dy  # the face: 0 <= z <= high at y = step_y
    z = o[2] + t * r[..., 2]
    best = np.where((t > 0) & (z >= 0) & (z <= high) & (t < best), t, best)
    # camera z of the hit: distance along the ray times the ray's optical-axis component
    rc = pixel_rays(camera)[..., 2]
    return np.where(np.isfinite(best), best * rc, 0.0).astype(np.float32)


def _drive_along_curb(y0, z0, n=20, speed=1.0):
    """A camera driving +x at y = y0 on ground z0, every 0.2 s: (poses (n,) T_world_ego, depths (n,))."""
    cam = coco_front_camera(160, 90)
    mount = CameraMount(x=0.3, y=0.0, z=0.456, roll=0.0, pitch=np.radians(3.0), yaw=0.0)
    poses = [SE3.from_se2(SE2(i * 0.2 * speed, y0, 0.0), z0) for i in range(n)]
    depths = [_ray_depth(cam, T @ mount.T_ego_cam) for T in poses]
    return cam, mount, poses, depths


def _samples(cam, mount, poses, depths):
    return GroundSamples(cam, mount, lambda k: depths[k], lambda k: poses[k], cfg=GroundConfig(stride=1))


def test_ground_step_off_the_curb_from_earlier_frames_depth():
    # on the sidewalk 0.25 m from its edge (y = 0.25); shifted 0.5 m left (y = 0.5) it stands on the road
    cam, mount, poses, depths = _drive_along_curb(0.0, CURB_H)
    g = _samples(cam, mount, poses, depths)
    k = 15
    fp = g.footprint(range(k - 10, k), (poses[k].translation[0], 0.0), CURB_H)
    assert abs(fp.height - CURB_H) < 0.01
    x = float(poses[k].translation[0])
    assert abs(fp.step((x, 0.5)) + CURB_H) < 0.02  # a curb lower
    assert abs(fp.step((x, -0.4))) < 0.01  # further onto the sidewalk: no step


def test_ground_step_onto_the_curb_and_the_recorded_height_without_support():
    # on the road 0.3 m beside the curb (y = 0.55); shifted 0.5 m right (y = 0.05) it stands on the sidewalk
    cam, mount, poses, depths = _drive_along_curb(0.55, 0.0)
    g = _samples(cam, mount, poses, depths)
    k = 15
    x = float(poses[k].translation[0])
    fp = g.footprint(range(k - 10, k), (x, 0.55), 0.0)
    assert abs(fp.step((x, 0.05)) - CURB_H) < 0.02
    # frames that never saw the ground there (none before the first): the recorded height
    assert g.footprint([], (x, 0.55), 0.0).step((x, 0.05)) == 0.0
    # a shift beyond the footprint's reach is not estimated
    assert g.footprint(range(k - 10, k), (x, 0.55), 0.0, reach=0.2).step((x, 0.05)) == 0.0


def test_footprint_height_takes_the_hidden_low_level_next_to_an_edge():
    # the road just beyond the edge (y = 0.3, 5 cm off it) is hidden from the sidewalk by the curb:
    # the sidewalk's level there is looked through, the road's is not contradicted
    cam, mount, poses, depths = _drive_along_curb(0.0, CURB_H)
    g = _samples(cam, mount, poses, depths)
    es = [g.entry(j) for j in range(5, 15)]
    pts = np.concatenate([e[0] for e in es])
    views = [(e[1], e[2]) for e in es]
    x = float(poses[15].translation[0])
    cfg = g.cfg
    assert abs(footprint_height(pts, (x, 0.3), cfg, views, cam, prior=CURB_H)) < 0.01
    assert abs(ground_step(pts, (x, 0.0), (x, 0.3), cfg, views, cam, CURB_H) + CURB_H) < 0.01
