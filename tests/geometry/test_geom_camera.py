"""Camera models: round trips, agreement with OpenCV, torch path, validation."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mimic_core.errors import ConfigError, ShapeError
from mimic_core.geometry import (
    KannalaBrandtCamera,
    PinholeCamera,
    camera_from_dict,
    coco_front_camera,
    coco_rectified_pinhole,
)

SETTINGS = settings(max_examples=40, deadline=None)


@st.composite
def kb_cameras(draw):
    w = draw(st.integers(64, 1920))
    h = draw(st.integers(64, 1080))
    f = math.hypot(w, h) / 2 / draw(st.floats(0.8, 1.5))  # image corner at theta_d in [0.8, 1.5]
    cam = KannalaBrandtCamera(
        w, h, f, f * draw(st.floats(0.95, 1.05)),
        w / 2 + draw(st.floats(-5, 5)), h / 2 + draw(st.floats(-5, 5)),
        k1=draw(st.floats(-0.05, 0.05)), k2=draw(st.floats(-0.01, 0.01)),
        k3=draw(st.floats(-0.002, 0.002)), k4=draw(st.floats(-0.0005, 0.0005)),
    )  # fmt: skip
    # every pixel must be reachable by the model (theta_d still increasing at the corners)
    corner = max(math.hypot(x - cam.cx, y - cam.cy) for x in (0, w) for y in (0, h)) / min(cam.fx, cam.fy)
    assume(cam._theta_d(cam.theta_max) > 1.05 * corner)
    # the shifted centre and fy can push the corner past 1.5; near 90 degrees x/z (what OpenCV's
    # undistortPoints returns) blows up, so keep the corner where the comparison means something
    assume(corner <= 1.5)
    return cam


@st.composite
def pinhole_cameras(draw):
    w = draw(st.integers(64, 1920))
    h = draw(st.integers(64, 1080))
    f = math.hypot(w, h) / 2 / draw(st.floats(0.3, 0.9))  # corner at normalised radius 0.3..0.9
    cam = PinholeCamera(
        w, h, f, f * draw(st.floats(0.95, 1.05)),
        w / 2 + draw(st.floats(-5, 5)), h / 2 + draw(st.floats(-5, 5)),
        k1=draw(st.floats(-0.2, 0.1)), k2=draw(st.floats(-0.03, 0.03)),
        p1=draw(st.floats(-0.002, 0.002)), p2=draw(st.floats(-0.002, 0.002)),
        k3=draw(st.floats(-0.005, 0.005)),
    )  # fmt: skip
    corner = max(math.hypot(x - cam.cx, y - cam.cy) for x in (0, w) for y in (0, h)) / min(cam.fx, cam.fy)
    rm = min(cam.r_max, 10.0)
    assume(rm * (1 + cam.k1 * rm**2 + cam.k2 * rm**4 + cam.k3 * rm**6) > 1.3 * corner)
    return cam


def _pixels(cam, n=200, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform([0, 0], [cam.width, cam.height], size=(n, 2))


def _points(n, max_theta_deg, seed):
    """Random points in front of the camera within ``max_theta_deg`` of the axis."""
    rng = np.random.default_rng(seed)
    theta = np.radians(rng.uniform(0, max_theta_deg, n))
    phi = rng.uniform(-np.pi, np.pi, n)
    rng_m = rng.uniform(0.2, 50.0, n)
    d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    return d * rng_m[:, None]


def _cv2_project(cam, pts):
    obj = pts.reshape(-1, 1, 3).astype(np.float64)
    r = t = np.zeros(3)
    if cam.model == "kannala_brandt":
        uv, _ = cv2.fisheye.projectPoints(obj, r, t, cam.K, cam.distortion)
    else:
        uv, _ = cv2.projectPoints(obj, r, t, cam.K, cam.distortion)
    return uv.reshape(-1, 2)


_CRIT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)


def _cv2_undistort(cam, uv):
    src = uv.reshape(-1, 1, 2).astype(np.float64)
    if cam.model == "kannala_brandt":
        out = cv2.fisheye.undistortPoints(src, cam.K, cam.distortion, criteria=_CRIT)
    else:
        out = cv2.undistortPoints(src, cam.K, cam.distortion, criteria=_CRIT)
    return out.reshape(-1, 2)


# -- round trips -------------------------------------------------------------------


@pytest.mark.parametrize("cam", [coco_front_camera(), coco_rectified_pinhole(), coco_front_camera(1920, 1080)])
def test_pixels_rays_pixels_over_whole_image(cam):
    u, v = np.meshgrid(np.linspace(0, cam.width, 49), np.linspace(0, cam.height, 28))
    uv = np.stack([u, v], -1)
    rays = cam.unproject(uv)
    assert rays.shape == uv.shape[:-1] + (3,)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(cam.project(rays), uv, atol=1e-8)


@SETTINGS
@given(cam=kb_cameras(), seed=st.integers(0, 2**31))
def test_kb_roundtrips(cam, seed):
    uv = _pixels(cam, seed=seed)
    np.testing.assert_allclose(cam.project(cam.unproject(uv)), uv, atol=1e-6)
    pts = _points(100, 80, seed)
    rays = pts / np.linalg.norm(pts, axis=-1, keepdims=True)
    np.testing.assert_allclose(cam.unproject(cam.project(pts)), rays, atol=1e-9)


@SETTINGS
@given(cam=pinhole_cameras(), seed=st.integers(0, 2**31))
def test_pinhole_roundtrips(cam, seed):
    uv = _pixels(cam, seed=seed)
    np.testing.assert_allclose(cam.project(cam.unproject(uv)), uv, atol=1e-6)
    pts = _points(100, 35, seed)
    rays = pts / np.linalg.norm(pts, axis=-1, keepdims=True)
    np.testing.assert_allclose(cam.unproject(cam.project(pts)), rays, atol=1e-9)


# -- OpenCV agreement ------------------------------------------------------------


@SETTINGS
@given(cam=kb_cameras(), seed=st.integers(0, 2**31))
def test_kb_matches_cv2_fisheye(cam, seed):
    pts = _points(100, 85, seed)
    np.testing.assert_allclose(cam.project(pts), _cv2_project(cam, pts), atol=1e-6, rtol=0)
    uv = _pixels(cam, seed=seed)
    rays = cam.unproject(uv)
    np.testing.assert_allclose(rays[:, :2] / rays[:, 2:], _cv2_undistort(cam, uv), atol=1e-7)


@SETTINGS
@given(cam=pinhole_cameras(), seed=st.integers(0, 2**31))
def test_pinhole_matches_cv2(cam, seed):
    pts = _points(100, 40, seed)
    np.testing.assert_allclose(cam.project(pts), _cv2_project(cam, pts), atol=1e-6, rtol=0)
    uv = _pixels(cam, seed=seed)
    rays = cam.unproject(uv)
    np.testing.assert_allclose(rays[:, :2] / rays[:, 2:], _cv2_undistort(cam, uv), atol=1e-7)


def test_coco_matches_cv2():
    for cam in (coco_front_camera(), coco_rectified_pinhole()):
        pts = _points(500, 60, 1)
        np.testing.assert_allclose(cam.project(pts), _cv2_project(cam, pts), atol=1e-6, rtol=0)


# -- torch path ------------------------------------------------------------------


@pytest.mark.parametrize(
    "cam", [coco_front_camera(), PinholeCamera(480, 270, 300, 310, 241, 133, -0.1, 0.01, 1e-3, -1e-3, 1e-3)]
)
def test_torch_equals_numpy_and_keeps_dtype(cam):
    pts = _points(300, 60, 2)
    pts[0] = [0.0, 0.0, 2.0]  # on the optical axis: the safe-division branch
    uv_np = cam.project(pts)
    for dtype, tol in ((torch.float64, 1e-9), (torch.float32, 1e-3)):
        t = torch.tensor(pts, dtype=dtype)
        uv_t = cam.project(t)
        assert isinstance(uv_t, torch.Tensor) and uv_t.dtype == dtype
        np.testing.assert_allclose(uv_t.numpy(), uv_np, atol=tol)
        rays_t = cam.unproject(uv_t)
        assert rays_t.dtype == dtype
        np.testing.assert_allclose(rays_t.numpy(), cam.unproject(uv_np), atol=tol)
        mask_t = cam.in_image(uv_t)
        assert isinstance(mask_t, torch.Tensor) and mask_t.dtype == torch.bool


@pytest.mark.parametrize(
    "cam", [coco_front_camera(), PinholeCamera(480, 270, 300, 300, 240, 135, -0.1, 0.01, 1e-3, -1e-3)]
)
def test_torch_autograd(cam):
    pts = torch.tensor(np.r_[[[0.0, 0.0, 2.0]], _points(6, 60, 3)], dtype=torch.float64, requires_grad=True)
    uv = cam.project(pts)
    uv.sum().backward()
    assert torch.isfinite(pts.grad).all()
    assert torch.autograd.gradcheck(cam.project, (pts[1:].detach().requires_grad_(),))
    px = torch.tensor(_pixels(cam, 6, 4), dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(cam.unproject, (px,))
    centre = torch.tensor([[cam.cx, cam.cy]], dtype=torch.float64, requires_grad=True)
    cam.unproject(centre).sum().backward()
    assert torch.isfinite(centre.grad).all()


# -- derived cameras, masks, serialisation ---------------------------------------


@SETTINGS
@given(cam=st.one_of(kb_cameras(), pinhole_cameras()), w=st.integers(32, 4000), h=st.integers(32, 4000))
def test_scaled_camera_is_consistent(cam, w, h):
    s = cam.scaled(w, h)
    assert (s.width, s.height, s.model) == (w, h, cam.model)
    np.testing.assert_array_equal(s.distortion, cam.distortion)
    pts = _points(50, 30, 5)
    ratio = np.array([w / cam.width, h / cam.height])
    np.testing.assert_allclose(s.project(pts), cam.project(pts) * ratio, rtol=1e-10, atol=1e-8)
    back = s.scaled(cam.width, cam.height)
    assert back.model == cam.model
    for k, v in cam.to_dict().items():
        if k != "model":
            assert back.to_dict()[k] == pytest.approx(v, rel=1e-12, abs=1e-12)


def test_coco_cameras():
    kb = coco_front_camera()
    assert (kb.fx, kb.fy, kb.cx, kb.cy, kb.k1, kb.k2, kb.k3, kb.k4) == (
        200.75,
        200.75,
        240.0,
        135.0,
        -0.027864114,
        0.002959364,
        0.0,
        0.0,
    )
    assert kb.model == "kannala_brandt" and kb.distortion.shape == (4,) and kb.K.shape == (3, 3)
    big = coco_front_camera(1920, 1080)
    assert big.fx == pytest.approx(803.0) and big.cx == pytest.approx(960.0)
    pin = coco_rectified_pinhole()
    assert pin.model == "pinhole" and pin.distortion.shape == (5,)
    assert (pin.fx, pin.cx, pin.cy) == (166.656, 240.0, 135.0)
    assert pin.fov_deg() == pytest.approx(110.4, abs=0.1)
    assert coco_rectified_pinhole(256, 256).cx == 128.0
    assert 130 < kb.fov_deg() < 150  # a fisheye sees much more than the rectified view


def test_project_with_mask():
    for cam in (coco_front_camera(), coco_rectified_pinhole()):
        pts = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.3, 0.0, -1.0], [100.0, 0.0, 1.0], [0.1, 0.1, 5.0]])
        uv, valid = cam.project_with_mask(pts)
        assert uv.shape == (5, 2) and valid.dtype == bool
        assert valid.tolist() == [True, False, False, False, True]
    # a strongly distorted pinhole folds back past r_max: those points must not count as seen
    cam = PinholeCamera(480, 270, 200, 200, 240, 135, k1=-0.3)
    assert cam.r_max == pytest.approx(1 / math.sqrt(0.9))
    far = np.array([[1.9, 0.0, 1.0]])  # r = 1.9 > r_max, folds back inside the image
    uv, valid = cam.project_with_mask(far)
    assert cam.in_image(uv)[0] and not valid[0]


def test_in_image_bounds():
    cam = coco_front_camera()
    uv = np.array([[0, 0], [479.999, 269.999], [480, 10], [-0.001, 10], [10, 270]])
    assert cam.in_image(uv).tolist() == [True, True, False, False, False]


def test_dict_roundtrip_json():
    for cam in (coco_front_camera(), PinholeCamera(640, 480, 500, 501, 320, 240, 0.1, -0.01, 1e-3, 2e-3, 1e-4)):
        d = json.loads(json.dumps(cam.to_dict()))
        assert d["model"] == cam.model
        assert camera_from_dict(d) == cam


# -- bad input -------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, quoted",
    [
        (dict(width=0), "0"),
        (dict(height=-3), "-3"),
        (dict(width=480.5), "480.5"),
        (dict(fx=-1.0), "-1.0"),
        (dict(fy=0.0), "0.0"),
        (dict(cx=float("nan")), "nan"),
        (dict(k1=float("inf")), "inf"),
        (dict(fx="abc"), "abc"),
    ],
)
@pytest.mark.parametrize("cls", [KannalaBrandtCamera, PinholeCamera])
def test_bad_camera_parameters(cls, kwargs, quoted):
    base = dict(width=480, height=270, fx=200.0, fy=200.0, cx=240.0, cy=135.0)
    with pytest.raises(ConfigError, match=quoted):
        cls(**{**base, **kwargs})


def test_bad_dicts():
    with pytest.raises(ConfigError, match="'equidistant'"):
        camera_from_dict({"model": "equidistant"})
    d = coco_front_camera().to_dict()
    with pytest.raises(ConfigError, match="unknown keys"):
        camera_from_dict({**d, "p1": 0.0})
    del d["fx"]
    with pytest.raises(ConfigError, match="fx"):
        camera_from_dict(d)
    with pytest.raises(ConfigError):
        camera_from_dict([1, 2])


def test_bad_arrays():
    cam = coco_front_camera()
    with pytest.raises(ShapeError, match=r"\(\.\.\., 3\)"):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(ShapeError, match=r"\(\.\.\., 2\)"):
        cam.unproject(np.zeros((4, 3)))
    with pytest.raises(ShapeError):
        cam.project(np.array([["a", "b", "c"]]))
    with pytest.raises(ShapeError):
        cam.project(np.float64(1.0))
    with pytest.raises(ShapeError, match="floating"):
        cam.project(torch.zeros((2, 3), dtype=torch.int64))


def test_unreachable_pixels_stay_finite():
    # the image corners lie beyond what these distortions can reach: rays stay sane
    kb = KannalaBrandtCamera(64, 64, 20.0, 20.0, 32, 32, k4=-0.0005)
    pin = PinholeCamera(64, 64, 30.0, 30.0, 32, 32, k1=-0.2, k2=-0.02)
    for cam in (kb, pin):
        rays = cam.unproject(np.array([[0.0, 0.0], [64.0, 64.0], [32.0, 32.0]]))
        assert np.all(np.isfinite(rays))
        np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-12)
    assert np.arccos(kb.unproject(np.array([0.0, 0.0]))[2]) == pytest.approx(kb.theta_max)
