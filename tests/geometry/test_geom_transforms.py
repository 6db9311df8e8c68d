"""Angles, quaternions, SE(2), SE(3): property tests of the conventions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mimic_core.errors import ConfigError, ShapeError
from mimic_core.geometry import (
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

SETTINGS = settings(max_examples=60, deadline=None)
N = 8
finite = st.floats(-1e3, 1e3, allow_nan=False)
angles = st.floats(-20.0, 20.0, allow_nan=False)


@st.composite
def quats(draw, n=N):
    q = draw(arrays(np.float64, (n, 4), elements=st.floats(-1, 1)))
    q = q[np.linalg.norm(q, axis=-1) > 1e-3]
    if len(q) == 0:
        q = np.array([[1.0, 0, 0, 0]])
    return q


@st.composite
def se2s(draw, n=N):
    a = draw(arrays(np.float64, (n, 3), elements=st.floats(-100, 100)))
    return SE2(a[:, 0], a[:, 1], a[:, 2])


@st.composite
def se3s(draw, n=N):
    q = draw(quats(n))
    t = draw(arrays(np.float64, (len(q), 3), elements=st.floats(-100, 100)))
    return SE3.from_quat_translation(q, t)


# -- angles ------------------------------------------------------------------------


@given(a=arrays(np.float64, 16, elements=st.floats(-1e4, 1e4)))
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-9)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-9)


def test_wrap_angle_edges():
    assert wrap_angle(np.pi) == -np.pi
    assert wrap_angle(-np.pi) == -np.pi
    assert wrap_angle(-1e-20) < np.pi  # np.mod would give exactly 2 pi here
    assert wrap_angle(0.5) == 0.5


def test_unwrap_angles_follows_np_unwrap():
    yaw = np.linspace(0, 6 * np.pi, 50)
    np.testing.assert_allclose(unwrap_angles(wrap_angle(yaw)), yaw, atol=1e-9)
    two = np.stack([yaw, -yaw], axis=1)
    np.testing.assert_allclose(unwrap_angles(wrap_angle(two)), two, atol=1e-9)


# -- quaternions -------------------------------------------------------------------


@SETTINGS
@given(q=quats())
def test_quat_matrix_roundtrip(q):
    R = quat_to_matrix(q)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    q2 = matrix_to_quat(R)
    qn = quat_normalize(q)
    # q and -q are one rotation
    assert np.all(np.minimum(np.abs(q2 - qn).max(-1), np.abs(q2 + qn).max(-1)) < 1e-9)
    assert np.all(q2[:, 0] >= 0)


def test_matrix_to_quat_180_degrees():
    for axis in np.eye(3):
        R = 2 * np.outer(axis, axis) - np.eye(3)  # rotation by pi about axis
        q = matrix_to_quat(R)
        np.testing.assert_allclose(quat_to_matrix(q), R, atol=1e-12)


@SETTINGS
@given(q1=quats(4), q2=quats(4), p=arrays(np.float64, 3, elements=st.floats(-10, 10)))
def test_quat_multiply_matches_matrix_product(q1, q2, p):
    n = min(len(q1), len(q2))
    q1, q2 = q1[:n], q2[:n]
    np.testing.assert_allclose(
        quat_to_matrix(quat_multiply(q1, q2)), quat_to_matrix(q1) @ quat_to_matrix(q2), atol=1e-12
    )
    ident = quat_multiply(quat_normalize(q1), quat_conjugate(quat_normalize(q1)))
    np.testing.assert_allclose(ident, np.tile([1.0, 0, 0, 0], (n, 1)), atol=1e-12)


@given(yaw=arrays(np.float64, 10, elements=angles))
def test_yaw_quat_roundtrip(yaw):
    q = quat_from_yaw(yaw)
    assert q.shape == (10, 4)
    d = wrap_angle(yaw_from_quat(q) - yaw)
    assert np.all(np.minimum(np.abs(d), 2 * np.pi - np.abs(d)) < 1e-9)
    np.testing.assert_allclose(quat_to_matrix(q)[:, :2, 0], np.stack([np.cos(yaw), np.sin(yaw)], -1), atol=1e-12)


@SETTINGS
@given(roll=st.floats(-3.1, 3.1), pitch=st.floats(-1.5, 1.5), yaw=st.floats(-3.1, 3.1))
def test_euler_roundtrip_and_zyx_order(roll, pitch, yaw):
    q = quat_from_euler(roll, pitch, yaw)
    r2, p2, y2 = euler_from_quat(q)
    np.testing.assert_allclose([r2, p2, y2], [roll, pitch, yaw], atol=1e-9)
    Rx = quat_to_matrix(quat_from_euler(roll, 0, 0))
    Ry = quat_to_matrix(quat_from_euler(0, pitch, 0))
    Rz = quat_to_matrix(quat_from_euler(0, 0, yaw))
    np.testing.assert_allclose(quat_to_matrix(q), Rz @ Ry @ Rx, atol=1e-12)


def test_euler_axes():
    # positive pitch about +y tips the +x axis down (-z), positive roll lifts +y to +z
    np.testing.assert_allclose(
        quat_to_matrix(quat_from_euler(0, 0.3, 0))[:, 0], [np.cos(0.3), 0, -np.sin(0.3)], atol=1e-12
    )
    np.testing.assert_allclose(
        quat_to_matrix(quat_from_euler(0.3, 0, 0))[:, 1], [0, np.cos(0.3), np.sin(0.3)], atol=1e-12
    )


@SETTINGS
@given(q0=quats(6), q1=quats(6), t=st.floats(0, 1))
def test_slerp_properties(q0, q1, t):
    n = min(len(q0), len(q1))
    q0, q1 = quat_normalize(q0[:n]), quat_normalize(q1[:n])
    same = lambda a, b: np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1))  # noqa: E731
    assert np.all(same(quat_slerp(q0, q1, 0.0), q0) < 1e-9)
    assert np.all(same(quat_slerp(q0, q1, 1.0), q1) < 1e-9)
    qt = quat_slerp(q0, q1, t)
    np.testing.assert_allclose(np.linalg.norm(qt, axis=-1), 1.0, atol=1e-12)
    # the angle to each end is split t : 1 - t (shortest path: at most pi/2 in quaternion space)
    ang = lambda a, b: np.arccos(np.clip(np.abs(np.sum(a * b, -1)), 0, 1))  # noqa: E731
    total = ang(q0, q1)
    np.testing.assert_allclose(ang(q0, qt), t * total, atol=2e-6)
    np.testing.assert_allclose(ang(qt, q1), (1 - t) * total, atol=2e-6)


def test_slerp_midpoint_and_nearly_equal():
    q0, q1 = quat_from_yaw(0.0), quat_from_yaw(1.0)
    np.testing.assert_allclose(quat_slerp(q0, q1, 0.5), quat_from_yaw(0.5), atol=1e-12)
    # across the wrap: yaw 3.0 -> -3.0 goes the short way, through pi
    mid = quat_slerp(quat_from_yaw(3.0), quat_from_yaw(-3.0), 0.5)
    assert abs(abs(yaw_from_quat(mid)) - np.pi) < 1e-9
    tiny = quat_slerp(q0, quat_from_yaw(1e-12), np.array([0.0, 0.5, 1.0]))
    assert np.all(np.isfinite(tiny)) and np.allclose(np.linalg.norm(tiny, axis=-1), 1)
    batched = quat_slerp(np.stack([q0, q0]), np.stack([q1, q1]), np.array([0.25, 0.75]))
    np.testing.assert_allclose(yaw_from_quat(batched), [0.25, 0.75], atol=1e-12)


# -- SE(2) ---------------------------------------------------------------------------


@SETTINGS
@given(a=se2s(), b=se2s())
def test_se2_compose_inverse_identity(a, b):
    for ident in (a @ a.inverse(), a.inverse() @ a):
        np.testing.assert_allclose(ident.as_matrix(), np.broadcast_to(np.eye(3), (N, 3, 3)), atol=1e-9)
    np.testing.assert_allclose((a @ b).as_matrix(), a.as_matrix() @ b.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(((a @ b) @ b.inverse()).as_matrix(), a.as_matrix(), atol=1e-8)
    np.testing.assert_allclose(b.relative_to(a).as_matrix(), np.linalg.inv(a.as_matrix()) @ b.as_matrix(), atol=1e-8)
    np.testing.assert_allclose(SE2.from_matrix(a.as_matrix()).as_matrix(), a.as_matrix(), atol=1e-12)


@SETTINGS
@given(a=se2s(), p=arrays(np.float64, (N, 2), elements=st.floats(-100, 100)))
def test_se2_apply_matches_matrix(a, p):
    hom = np.concatenate([p, np.ones((N, 1))], -1)
    np.testing.assert_allclose(a.apply(p), np.einsum("nij,nj->ni", a.as_matrix(), hom)[:, :2], atol=1e-9)
    one = a[0]
    np.testing.assert_allclose(one.apply(p), (one.as_matrix() @ hom.T).T[:, :2], atol=1e-9)


def test_se2_batching_and_conventions():
    poses = SE2(np.arange(5.0), np.zeros(5), np.zeros(5))
    assert len(poses) == 5 and poses[2].x == 2.0 and len(poses[1:3]) == 2
    with pytest.raises(TypeError):
        len(SE2.identity())
    assert SE2.identity(3).as_matrix().shape == (3, 3, 3)
    # yaw CCW: a robot facing +y sees a point 1 m ahead at world (0, 1)
    np.testing.assert_allclose(SE2(0.0, 0.0, np.pi / 2).apply([1.0, 0.0]), [0.0, 1.0], atol=1e-12)
    table = np.array([[1.0, 2.0, 0.5, 1.2, 0.0], [3.0, 4.0, -0.5, 0.0, 0.1]])  # (N, 5) pose log
    np.testing.assert_array_equal(SE2.from_array(table).as_array(), table[:, :3])
    assert -np.pi <= (SE2(0, 0, 3.0) @ SE2(0, 0, 3.0)).yaw < np.pi


def test_se2_bad_input():
    with pytest.raises(ShapeError):
        SE2(np.zeros(3), np.zeros(4), 0.0)
    with pytest.raises(ShapeError):
        SE2.identity().apply(np.zeros((3, 3)))
    with pytest.raises(ShapeError):
        SE2.from_matrix(np.eye(4))
    with pytest.raises(ShapeError):
        SE2.identity() @ SE3.identity()


# -- SE(3) ---------------------------------------------------------------------------


@SETTINGS
@given(a=se3s(), b=se3s())
def test_se3_compose_inverse_identity(a, b):
    n = min(len(a), len(b))
    a, b = a[:n], b[:n]
    for ident in (a @ a.inverse(), a.inverse() @ a):
        np.testing.assert_allclose(ident.as_matrix(), np.broadcast_to(np.eye(4), (n, 4, 4)), atol=1e-9)
    np.testing.assert_allclose((a @ b).as_matrix(), a.as_matrix() @ b.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(SE3.from_matrix(a.as_matrix()).as_matrix(), a.as_matrix(), atol=1e-12)
    back = SE3.from_quat_translation(a.as_quat(), a.translation)
    np.testing.assert_allclose(back.as_matrix(), a.as_matrix(), atol=1e-9)


@SETTINGS
@given(a=se3s(), p=arrays(np.float64, (N, 3), elements=st.floats(-100, 100)))
def test_se3_apply_matches_matrix(a, p):
    n = len(a)
    p = p[:n]
    hom = np.concatenate([p, np.ones((n, 1))], -1)
    np.testing.assert_allclose(a.apply(p), np.einsum("nij,nj->ni", a.as_matrix(), hom)[:, :3], atol=1e-9)
    np.testing.assert_allclose(a.inverse().apply(a.apply(p)), p, atol=1e-9)


@SETTINGS
@given(a=se2s(), z=st.floats(-5, 5), p=arrays(np.float64, (N, 2), elements=st.floats(-100, 100)))
def test_se3_from_se2_agrees(a, z, p):
    T = SE3.from_se2(a, z=z)
    p3 = np.concatenate([p, np.zeros((N, 1))], -1)
    out = T.apply(p3)
    np.testing.assert_allclose(out[:, :2], a.apply(p), atol=1e-9)
    np.testing.assert_allclose(out[:, 2], z, atol=1e-12)
    np.testing.assert_allclose(yaw_from_quat(T.as_quat()), wrap_angle(a.yaw), atol=1e-6)


def test_se3_bad_input():
    with pytest.raises(ShapeError):
        SE3(np.eye(3), np.zeros(2))
    with pytest.raises(ShapeError):
        SE3(np.eye(2), np.zeros(3))
    with pytest.raises(ConfigError, match="not a proper rotation"):
        SE3(2 * np.eye(3), np.zeros(3))
    with pytest.raises(ConfigError, match="not a proper rotation"):
        SE3(-np.eye(3), np.zeros(3))
    with pytest.raises(ShapeError):
        SE3.identity().apply(np.zeros((4, 2)))
    with pytest.raises(ConfigError, match="norm"):
        quat_normalize(np.zeros(4))
    with pytest.raises(ShapeError):
        quat_to_matrix(np.zeros(3))
    with pytest.raises(ShapeError):
        matrix_to_quat(np.zeros((2, 3)))
