import numpy as np
import pytest

from mimic_core.errors import ConfigError, ShapeError
from mimic_core.expansion.cloud import FAR_M, MIN_RAY_Z, PointCloud, depth_points, frame_cloud, fuse_neighbours
from mimic_core.expansion.depth import DepthMap, pixel_rays
from mimic_core.expansion.metrics import psnr
from mimic_core.expansion.warp import forward_warp, splat, warp_reference_torch
from mimic_core.geometry import SE2, SE3, KannalaBrandtCamera, PinholeCamera, coco_front_camera


def wall(cam, z=4.0, seed=0):
    """A fronto-parallel textured wall at camera z: image, depth map."""
    rng = np.random.default_rng(seed)
    H, W = cam.height, cam.width
    img = np.kron(rng.integers(0, 255, (H // 4 + 1, W // 4 + 1, 3)), np.ones((4, 4, 1)))[:H, :W].astype(np.uint8)
    return img, DepthMap.from_depth(np.full((H, W), z, np.float32), "test")


@pytest.mark.parametrize("cam", [coco_front_camera(64, 36), PinholeCamera(48, 32, 30.0, 30.0, 24.0, 16.0, k1=-0.05)])
def test_identity_warp_reproduces_the_image(cam):
    img, dm = wall(cam)
    cloud = frame_cloud(img, dm, cam)
    v = forward_warp(cloud, None, cam)
    assert v.hole.mean() < 0.01 and not v.unfilled.any()
    assert psnr(v.image, img) > 40
    assert np.allclose(v.depth[~v.hole], 4.0, atol=1e-3)


def test_cloud_points_project_back_to_their_pixels():
    cam = coco_front_camera(48, 27)
    img, dm = wall(cam, 3.0)
    c = frame_cloud(img, dm, cam)
    uv = np.asarray(cam.project(c.points.astype(np.float64)))
    u, v = np.meshgrid(np.arange(48) + 0.5, np.arange(27) + 0.5)
    assert np.allclose(uv, np.stack([u, v], -1).reshape(-1, 2), atol=1e-3)
    assert np.allclose(c.points[:, 2], 3.0, atol=1e-4)
    with pytest.raises(ShapeError):
        frame_cloud(img[:5], dm, cam)


def test_a_viewers_cloud_is_the_known_depth_ahead_within_range():
    """depth_points (the Rerun and web UI clouds): frame_cloud's points where the depth is known, nearer than max_m
    and on a ray that looks forward enough; the flat pixels it keeps; a depth image of another size is resized."""
    cam = coco_front_camera(64, 36)
    H, W = 36, 64
    depth = np.full((H, W), 4.0, np.float32)
    depth[:, :8] = 0.0  # unknown
    depth[:5] = np.nan
    depth[-4:, -8:] = 50.0  # beyond max_m
    z = depth.reshape(-1)
    rz = pixel_rays(cam).reshape(-1, 3)[:, 2]
    for min_ray_z in (MIN_RAY_Z, 0.5):
        pts, kept = depth_points(depth, cam, max_m=30.0, min_ray_z=min_ray_z)
        assert kept.tolist() == np.flatnonzero((rz > min_ray_z) & (z > 0) & (z < 30)).tolist()  # NaN fails both
    pts, kept = depth_points(depth, cam, max_m=30.0)
    assert 0 < len(kept) < (rz > MIN_RAY_Z).sum() and pts.dtype == np.float64
    full = frame_cloud(np.zeros((H, W, 3), np.uint8), DepthMap.from_depth(depth, "test"), cam, unknown="drop")
    known = np.flatnonzero(np.isfinite(z) & (z > 0))  # frame_cloud's points, in pixel order
    np.testing.assert_allclose(pts, full.points[np.searchsorted(known, kept)], rtol=1e-6)
    np.testing.assert_allclose(pts[:, 2], z[kept], rtol=1e-6)
    sub, kept7 = depth_points(depth, cam, np.arange(0, H * W, 7), max_m=30.0)
    assert kept7.tolist() == [k for k in kept.tolist() if k % 7 == 0] and np.array_equal(sub, pts[kept % 7 == 0])
    again, kept2 = depth_points(np.kron(depth, np.ones((2, 2), np.float32)), cam, max_m=30.0)
    assert kept2.tolist() == kept.tolist() and np.array_equal(again, pts)


def test_near_point_hides_far_and_matches_the_torch_reference():
    cam = PinholeCamera(16, 16, 10.0, 10.0, 8.0, 8.0)
    pts = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, 2.0], [0.4, 0.0, 2.0]], np.float32)
    col = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], np.uint8)
    c = PointCloud(pts, col, np.zeros(3, bool))
    rgb, z, r, known, _ = splat(c, None, cam, crack=False)
    assert known[8, 8] and rgb[8, 8, 1] > 200 and rgb[8, 8, 0] < 1  # the near green point wins the centre
    ref, hole = warp_reference_torch(c, None, cam)
    assert tuple(ref[8, 8]) == (0, 255, 0) and not hole[8, 8]


def test_numba_warp_agrees_with_torch_reference_on_a_scene():
    cam = coco_front_camera(64, 36)
    img, dm = wall(cam, 5.0)
    c = frame_cloud(img, dm, cam)
    T = SE3.from_se2(SE2(0.0, 0.0, 0.05)).inverse()
    v = forward_warp(c, T, cam, fill_radius=0)
    ref, hole = warp_reference_torch(c, T, cam)
    both = ~v.hole & ~hole
    assert both.mean() > 0.8
    assert psnr(v.image, ref, both) > 20


def test_far_points_move_by_rotation_only():
    cam = PinholeCamera(32, 32, 20.0, 20.0, 16.0, 16.0)
    c = PointCloud(np.array([[0.0, 0.0, 1.0]], np.float32) * FAR_M, np.full((1, 3), 200, np.uint8), np.array([True]))
    T = SE3(np.eye(3), np.array([5.0, 0.0, 0.0]))  # a big sideways move: a far point must not shift
    rgb, z, r, known, _ = splat(c, T, cam)
    assert known[15:17, 15:17].any()
    v = forward_warp(c, T, cam, fill_radius=0)
    assert np.all(v.depth == 0)  # depth of far points is unknown


def test_holes_are_reported_and_filled_within_the_radius():
    cam = PinholeCamera(32, 32, 20.0, 20.0, 16.0, 16.0)
    img, dm = wall(cam, 4.0)
    dm.valid[:, 10:18] = False  # an 8-pixel-wide gap of no points
    dm.depth[:, 10:18] = 0
    c = frame_cloud(img, dm, cam, unknown="drop")
    v = forward_warp(c, None, cam, fill_radius=1)
    assert v.hole[:, 12:16].all() and v.unfilled[:, 13:15].all()
    v2 = forward_warp(c, None, cam, fill_radius=4)
    assert v2.hole[:, 12:16].all() and not v2.unfilled.any()
    assert v2.image[:, 12:16].std() > 0  # filled from the neighbours, not a constant


def test_lateral_shift_opens_disocclusion_behind_a_near_object():
    cam = PinholeCamera(64, 32, 30.0, 30.0, 32.0, 16.0)
    img, dm = wall(cam, 10.0)
    dm.depth[8:24, 28:36] = 2.0  # a near box in front of the wall
    img[8:24, 28:36] = (250, 0, 0)
    c = frame_cloud(img, dm, cam)
    T = SE3(np.eye(3), np.array([-0.4, 0.0, 0.0]))  # camera 0.4 m to the right: near things move left more
    v = forward_warp(c, T, cam, fill_radius=0)
    assert v.hole.any()
    red = (v.image[..., 0] > 200) & (v.image[..., 1] < 50)
    cols = np.flatnonzero(red.any(0))
    assert cols.min() < 28  # the box moved left by about 30 * 0.4 / 2 = 6 px minus the wall's 1.2 px
    assert 0 < v.hole.mean() < 0.2


def test_fusion_drops_moving_classes_and_far_points():
    cam = coco_front_camera(32, 18)
    img, dm = wall(cam, 4.0)
    sem = np.full((18, 32), 10, np.uint8)
    sem[:, :8] = 2  # a person
    dm.valid[0, :] = False
    c = frame_cloud(img, dm, cam, semantic=sem)
    T = SE3.identity()
    f = fuse_neighbours(T, [(c, T)])
    assert len(f) == int((sem != 2).sum() - (sem[0] != 2).sum())
    assert not f.far.any()


def test_bad_camera_and_pose():
    c = PointCloud(np.zeros((1, 3), np.float32), np.zeros((1, 3), np.uint8), np.zeros(1, bool))
    with pytest.raises(ConfigError):
        forward_warp(c, None, object())
    with pytest.raises(ConfigError):
        forward_warp(c, "pose", PinholeCamera(8, 8, 5.0, 5.0, 4.0, 4.0))


def test_pixel_rays_are_unit_and_cached():
    cam = coco_front_camera(20, 10)
    r = pixel_rays(cam)
    assert r.shape == (10, 20, 3) and np.allclose(np.linalg.norm(r, axis=-1), 1)
    assert pixel_rays(cam) is r


@pytest.mark.parametrize(
    "cam",
    [
        coco_front_camera(256, 256),
        KannalaBrandtCamera(64, 64, 10.0, 10.0, 32.0, 32.0, k1=0.01),  # about 200 deg: rays behind the camera
        PinholeCamera(48, 32, 30.0, 30.0, 24.0, 16.0, k1=-0.05, p1=0.001, p2=-0.002),
    ],
)
def test_branch_free_projection_matches_the_camera_model(cam):
    """The kernel's float32 projection (polynomial atan2, selects) is within 0.01 px of ``camera.project``."""
    from mimic_core.expansion import warp

    rng = np.random.default_rng(1)
    W, H = cam.width, cam.height
    uv = rng.uniform([0.0, 0.0], [W, H], (5000, 2))
    rays = np.asarray(cam.unproject(uv))
    # pixels the model reaches (the wide fisheye's corners lie beyond theta_max: unproject clamps them)
    reach = np.abs(np.asarray(cam.project(rays)) - uv).max(1) < 1e-6
    pts = (rays[reach] * rng.uniform(0.5, 50.0, (int(reach.sum()), 1))).astype(np.float32)
    if isinstance(cam, KannalaBrandtCamera) and cam.fx < 20:
        assert (pts[:, 2] < 0).sum() > 100  # the half of atan2 behind the camera is exercised
    model, args, d = warp._camera_args(cam)
    q0 = np.empty(len(pts), np.int32)
    pt = np.empty((len(pts), 4), np.float32)
    warp._project(
        pts.reshape(-1),
        np.zeros(len(pts), bool),
        np.eye(3, dtype=np.float32),
        np.zeros(3, np.float32),
        model,
        args,
        d,
        W,
        H,
        q0,
        pt.reshape(-1),
    )
    want = np.asarray(cam.project(pts.astype(np.float64)))
    seen = q0 >= 0
    inside = (want[:, 0] > 0.01) & (want[:, 0] < W - 0.01) & (want[:, 1] > 0.01) & (want[:, 1] < H - 0.01)
    assert seen.sum() > 1000 and seen[inside].all()
    got = np.stack([q0 % (W + 2) - 1 + pt[:, 0], q0 // (W + 2) - 1 + pt[:, 1]], -1) + 0.5
    assert np.abs(got[seen] - want[seen]).max() < 0.01
    assert np.allclose(pt[seen, 2], np.linalg.norm(pts[seen], axis=1), rtol=1e-5)


def test_source_lookup_keeps_the_source_sharp_and_edges_unmixed():
    cam = coco_front_camera(64, 36)
    img, dm = wall(cam)
    cloud = frame_cloud(img, dm, cam)
    # identity: the lookup lands on the pixel centres, so the source comes back exactly
    v = forward_warp(cloud, None, cam, source=(img, dm.depth))
    known = ~v.hole
    assert np.abs(v.image[known].astype(int) - img[known]).max() <= 1
    # a near square in front of the wall: after a sideways move no background pixel takes its colour
    depth = dm.depth.copy()
    depth[12:24, 26:38] = 1.0
    fg = np.repeat(img[..., :1], 3, -1)  # a grey wall: magenta can only come from the square
    fg[12:24, 26:38] = (255, 0, 255)
    c2 = frame_cloud(fg, DepthMap.from_depth(depth, "test"), cam)
    T = SE3(np.eye(3), np.array([0.05, 0.0, 0.0]))  # camera moves 5 cm to its left (points shift right)
    w = forward_warp(c2, T, cam, source=(fg, depth), fill_radius=0)
    far = (w.depth > 2.0) & ~w.hole
    tint = w.image[..., 0].astype(int) - w.image[..., 1]  # 0 on the grey wall, 255 on the square
    assert far.sum() > 1000 and np.abs(tint[far]).max() <= 2 and (tint > 250).sum() > 100
    with pytest.raises(ConfigError, match="do not match"):
        forward_warp(cloud, None, cam, source=(img[:10], dm.depth))


def test_already_seen_keeps_only_what_the_frame_cannot_see():
    from mimic_core.expansion.warp import already_seen

    cam = coco_front_camera(64, 36)
    img, dm = wall(cam)
    own = frame_cloud(img, dm, cam)
    assert already_seen(own, dm.depth, cam).all()  # its own points: all seen
    behind = PointCloud(own.points * np.float32(1.5), own.colors, own.far)  # hidden behind the wall
    assert not already_seen(behind, dm.depth, cam).any()
    side = PointCloud(own.points + np.float32([40.0, 0.0, 0.0]), own.colors, own.far)  # mostly out of view
    seen = already_seen(side, dm.depth, cam)
    assert seen.mean() < 0.5 and not seen[own.points[:, 0] > -10].any()


def test_mesh_closes_the_gaps_of_a_magnified_surface_and_keeps_disocclusions_open():
    """Moving 1.2 m toward a wall 2 m away magnifies it 2.5x: one point per source pixel leaves gaps
    (holes, or background showing through); the grid's mesh closes them with the wall's own colours,
    while the gap a sideways move opens beside a near box stays a hole."""
    cam = PinholeCamera(48, 32, 30.0, 30.0, 24.0, 16.0)
    H, W = 32, 48
    img = np.zeros((H, W, 3), np.uint8)
    img[..., 0] = (np.arange(W) * 5)[None, :]  # a horizontal and a vertical ramp
    img[..., 1] = (np.arange(H) * 7)[:, None]
    depth = np.full((H, W), 2.0, np.float32)
    c = frame_cloud(img, DepthMap.from_depth(depth, "test"), cam)
    T = SE3(np.eye(3), np.array([0.0, 0.0, -1.2]))
    plain = forward_warp(c, T, cam, fill_radius=0)
    meshed = forward_warp(c, T, cam, fill_radius=0, grid=(H, W))
    assert plain.hole.mean() > 0.2 and not meshed.hole.any()
    # pixel x of the target sees the wall where source pixel 24 + (x + 0.5 - 24) / 2.5 - 0.5 did
    xs = 24 + (np.arange(W) + 0.5 - 24) * 0.4 - 0.5
    ys = 16 + (np.arange(H) + 0.5 - 16) * 0.4 - 0.5
    assert np.abs(meshed.image[..., 0].astype(float) - 5 * xs[None, :]).max() <= 2.5
    assert np.abs(meshed.image[..., 1].astype(float) - 7 * ys[:, None]).max() <= 2.5
    assert np.allclose(meshed.depth, 0.8, atol=1e-3)
    # a near box in front of a far wall: no triangle bridges the depth edge
    depth2 = np.full((H, W), 8.0, np.float32)
    depth2[8:24, 16:32] = 1.0
    c2 = frame_cloud(img, DepthMap.from_depth(depth2, "test"), cam)
    side = SE3(np.eye(3), np.array([0.2, 0.0, 0.0]))  # the box shifts 6 px right, the wall under 1
    v = forward_warp(c2, side, cam, fill_radius=0, grid=(H, W))
    assert v.hole[10:22, 17:21].all()  # uncovered wall: nothing of the source shows it
    assert not v.hole[10:22, 24:36].any() and np.allclose(v.depth[10:22, 24:36], 1.0, atol=1e-3)


def test_background_between_a_magnified_surfaces_points_takes_that_surface():
    """A red pole 1.3 m away before the sky (no depth); the camera moves 0.3 m toward it and 0.3 m
    right: the pole, magnified 1.3x, moves 12 px left over sky pixels the source sees beside it (far:
    they do not move). Its points land about 1.3 px apart, too close for the mesh (left to their
    footprints), so some pixels are the own pixels of those sky points: background seen through a
    crack that the pole's footprints cover. They take the pole (they were holes filled with the sky)."""
    cam = PinholeCamera(64, 48, 40.0, 40.0, 32.0, 24.0)
    img = np.full((48, 64, 3), 200, np.uint8)
    depth = np.zeros((48, 64), np.float32)
    depth[4:44, 24:40] = 1.3
    img[4:44, 24:40] = (250, 0, 0)
    c = frame_cloud(img, DepthMap.from_depth(depth, "test"), cam)
    T = SE3(np.eye(3), np.array([-0.3, 0.0, -0.3]))
    rgb, z, r, known, _ = splat(c, T, cam, crack=False, grid=(48, 64))
    inner = np.s_[6:42, 12:29]  # within the moved pole (x 10 - 30, y 0 - 48)
    assert (r[inner] > 100).any()  # without the crack test the sky shows through
    rgb, z, r, known, _ = splat(c, T, cam, grid=(48, 64))
    assert known[inner].all() and np.allclose(z[inner], 1.0, atol=1e-3)
    v = forward_warp(c, T, cam, grid=(48, 64))
    assert not v.hole[inner].any() and (v.image[inner] == (250, 0, 0)).all()


@pytest.mark.parametrize("sky", [False, True])
def test_disocclusion_is_filled_from_the_background_not_the_occluder(sky):
    """A red box 1 m away in front of a grey wall 10 m away (or the sky: no depth), camera 0.2 m to
    the right: the box moves about 6 px left and uncovers a gap at its right. The filling takes the
    gap's colour from the background side only; the old rule painted its half next to the box red."""
    cam = PinholeCamera(64, 32, 30.0, 30.0, 32.0, 16.0)
    img = np.full((32, 64, 3), 120, np.uint8)
    depth = np.full((32, 64), 0.0 if sky else 10.0, np.float32)
    depth[8:24, 20:40] = 1.0
    img[8:24, 20:40] = (250, 0, 0)
    c = frame_cloud(img, DepthMap.from_depth(depth, "test"), cam)
    T = SE3(np.eye(3), np.array([-0.2, 0.0, 0.0]))
    raw = forward_warp(c, T, cam, fill_radius=0)
    v = forward_warp(c, T, cam, fill_radius=8)
    gap = raw.hole[10:22]
    assert gap.sum() > 40 and not v.unfilled.any()
    filled = v.image[10:22][gap].astype(int)
    assert np.abs(filled - 120).max() <= 2  # grey, not red
    assert ((v.image[..., 0] > 200) & (v.image[..., 1] < 50)).sum() == (raw.image[..., 0] > 200).sum()


def test_silhouette_background_pixels_leave_no_outline_where_the_occluder_was():
    """The wall's pixels next to a near box carry part of the box's colour (as a resized or anti-aliased
    image has them) and the wall's depth: after a move they would stay with the wall, an outline of
    the box where it no longer is. Looked up from the source they become holes, filled from the wall."""
    from mimic_core.expansion.warp import background_edges

    cam = PinholeCamera(64, 32, 30.0, 30.0, 32.0, 16.0)
    img = np.full((32, 64, 3), 120, np.uint8)
    depth = np.full((32, 64), 10.0, np.float32)
    depth[8:24, 20:40] = 1.0
    img[8:24, 20:40] = (250, 0, 0)
    img[8:24, 19] = img[8:24, 40] = (185, 60, 60)  # the mixed silhouette columns, wall depth
    edges = background_edges(depth)
    assert edges[8:24, 19].all() and edges[8:24, 40].all() and not edges[8:24, 21:39].any()
    assert not edges[:, :18].any()  # the wall itself: no edge
    c = frame_cloud(img, DepthMap.from_depth(depth, "test"), cam)
    T = SE3(np.eye(3), np.array([-0.2, 0.0, 0.0]))  # the box moves ~6 px left, the wall under 1
    v = forward_warp(c, T, cam, source=(img, depth))
    mixed = (v.image[..., 0] > 160) & (v.image[..., 0] < 215) & (v.image[..., 1] > 40)
    box = np.flatnonzero(((v.image[..., 0] > 240) & (v.image[..., 1] < 10)).any(0))
    assert not mixed[:, box.max() + 2 :].any()  # right of the moved box: the wall only, no outline
