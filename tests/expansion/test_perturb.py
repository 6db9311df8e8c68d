import math

import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_core.expansion.errors import WindowSkipped
from mimic_core.expansion.perturb import (
    PerturbConfig,
    in_frame,
    perturb_window,
    profile_values,
    require_expandable,
    skip_reason,
)


def straight(m=56, speed=1.0, hz=5.0, yaw=0.3):
    s = np.arange(m) * speed / hz
    return np.column_stack([np.cos(yaw) * s, np.sin(yaw) * s, np.full(m, yaw)])


@pytest.mark.parametrize("profile", ["sin", "raised_cosine"])
def test_profiles_zero_at_both_ends_peak_one(profile):
    p = profile_values(profile, 56)
    assert p[0] == pytest.approx(0, abs=1e-12) and p[-1] == pytest.approx(0, abs=1e-12)
    assert p.max() == pytest.approx(1.0, abs=2e-3)
    if profile == "raised_cosine":  # zero slope at the ends
        assert p[1] < profile_values("sin", 56)[1]


def test_sin_matches_paper_formula():
    m = 56
    tau = np.linspace(0, m, m)
    assert np.allclose(0.5 * profile_values("sin", m), 0.5 * np.sin(np.pi * tau / m))


def test_lateral_shift_heading_and_label_return():
    w = straight()
    p = perturb_window(w, 16, PerturbConfig(alpha=0.5))
    # offsets along the left normal of the recorded heading
    rel = np.array([in_frame(p.poses[i : i + 1], w[i])[0] for i in range(len(w))])
    assert np.allclose(rel[:, 0], 0, atol=1e-9)
    assert np.allclose(rel[:, 1], p.lateral, atol=1e-9)
    assert p.lateral[15] == pytest.approx(0.5 * math.sin(math.pi * 15 / 55))
    # heading follows the shifted path: turned left while moving away, right while returning
    assert p.yaw_offset[5] > 0 and p.yaw_offset[45] < 0
    tangent = np.arctan2(np.gradient(p.poses[:, 1]), np.gradient(p.poses[:, 0]))
    assert np.allclose(np.angle(np.exp(1j * (tangent - p.poses[:, 2])))[1:-1], 0, atol=2e-3)
    assert p.yaw_offset[0] == pytest.approx(math.atan(0.5 * math.pi / 11.0))  # exact slope at the start
    # the label ends on the recorded path
    lab = p.label()
    assert lab.shape == (40, 3)
    end_world = in_frame(p.poses[-1:], w[-1])[0]
    assert np.allclose(end_world[:2], 0, atol=1e-9)  # position back on the path
    assert end_world[2] < 0  # sin: still turning back in (its slope is not 0 at the end) ...
    rc = perturb_window(w, 16, PerturbConfig(alpha=0.5, profile="raised_cosine"))
    assert np.allclose(in_frame(rc.poses[-1:], w[-1])[0], 0, atol=1e-9)
    assert rc.yaw_offset[0] == pytest.approx(0, abs=1e-9)  # ... raised cosine: heading too
    # expressed in the shifted ego frame: the recorded path lies to the right (negative y) of the start
    assert lab[0, 1] < 0 and abs(lab[0, 2]) < 0.2
    assert p.history().shape == (16, 3) and np.allclose(p.history()[-1], 0)


def test_heading_on_a_curve_follows_the_shifted_arc():
    R, m = 10.0, 56
    th = np.linspace(0, 1.0, m)
    w = np.column_stack([R * np.sin(th), R - R * np.cos(th), th])  # a left circle of radius 10
    p = perturb_window(w, 16, PerturbConfig(alpha=0.5))
    tangent = np.unwrap(np.arctan2(np.gradient(p.poses[:, 1]), np.gradient(p.poses[:, 0])))
    assert np.allclose(tangent[1:-1], p.poses[1:-1, 2], atol=3e-3)


def test_longitudinal_shift():
    p = perturb_window(straight(), 16, PerturbConfig(alpha=0.0, longitudinal=0.3))
    assert np.allclose(p.lateral, 0) and p.longitudinal.max() == pytest.approx(0.3, abs=1e-3)


def test_skip_rules():
    w = straight()
    m = len(w)
    ok = dict(speed=np.full(m, 1.0), flip=np.zeros(m, bool), valid=np.ones(m, bool))
    cfg = PerturbConfig()
    assert skip_reason(w, cfg=cfg, **ok) is None
    assert skip_reason(w, **{**ok, "speed": np.full(m, 0.1)}, cfg=cfg) == "parked"
    f = ok["flip"].copy()
    f[20] = True
    assert skip_reason(w, **{**ok, "flip": f}, cfg=cfg) == "heading_corrupt"
    v = ok["valid"].copy()
    v[-1] = False
    assert skip_reason(w, **{**ok, "valid": v}, cfg=cfg) == "incomplete"
    back = w.copy()
    back[:, 2] += math.pi
    assert skip_reason(back, cfg=cfg, **ok) == "against_travel"
    slow = straight(speed=0.25)
    p = perturb_window(slow, 16, PerturbConfig(alpha=0.5))
    assert skip_reason(slow, **{**ok, "speed": np.full(m, 0.25)}, cfg=cfg, perturbed=p) == "sharp_turn"
    with pytest.raises(WindowSkipped, match="parked"):
        require_expandable(w, np.full(m, 0.0), ok["flip"], ok["valid"], cfg)


def test_config_validation_quotes_value():
    with pytest.raises(ConfigError, match="'square'"):
        PerturbConfig(profile="square")
    with pytest.raises(ConfigError, match="alpha"):
        PerturbConfig(alpha=float("nan"))
    with pytest.raises(ConfigError):
        perturb_window(straight(5), 5, PerturbConfig())


def test_amplitude_is_limited_to_what_a_slow_path_allows():
    from mimic_core.expansion.perturb import perturb_within_limits

    slow = straight(speed=0.25)  # 2.75 m of path: a 0.5 m sine shift turns the heading ~30 deg
    cfg = PerturbConfig(alpha=-0.5)
    p = perturb_within_limits(slow, 16, cfg)
    limit = math.radians(cfg.max_yaw_offset_deg)
    assert -0.5 < p.alpha < -cfg.min_alpha and p.longitudinal_amp == 0.0
    assert np.max(np.abs(p.yaw_offset)) <= limit
    assert np.max(np.abs(p.yaw_offset)) > 0.99 * limit  # the largest amplitude that fits, not just any
    assert np.allclose(p.lateral, p.alpha * profile_values("sin", len(slow)))
    assert (
        skip_reason(slow, np.full(len(slow), 0.25), np.zeros(len(slow), bool), np.ones(len(slow), bool), cfg, p) is None
    )
    # a path that takes the full amplitude keeps it; limiting off skips as before
    full = perturb_within_limits(straight(), 16, cfg)
    assert full.alpha == -0.5
    unlimited = perturb_within_limits(slow, 16, PerturbConfig(alpha=0.5, limit=False))
    assert unlimited.alpha == 0.5 and np.max(np.abs(unlimited.yaw_offset)) > limit  # skip_reason says sharp_turn
    # nearly standing: not even min_alpha fits
    with pytest.raises(WindowSkipped, match="sharp_turn"):
        perturb_within_limits(straight(speed=0.02), 16, PerturbConfig(alpha=0.5, min_speed_mps=0.0))


def test_a_stop_inside_the_window_keeps_the_offset_and_the_heading():
    # drive 4 m, stand for 3 s (15 samples), drive on: the shift follows the distance travelled
    v = np.concatenate([np.full(20, 1.0), np.zeros(15), np.full(21, 1.0)])
    s = np.concatenate([[0.0], np.cumsum(v[:-1] / 5.0)])
    w = np.column_stack([s, np.zeros_like(s), np.zeros_like(s)])
    p = perturb_window(w, 16, PerturbConfig(alpha=0.5))
    still = slice(21, 34)
    assert np.ptp(p.lateral[still]) < 1e-9  # no sideways step while standing
    assert np.max(np.abs(p.yaw_offset)) < math.radians(20)  # a time profile needs ~90 deg here
    assert np.ptp(p.yaw_offset[still]) < 1e-9
    assert p.lateral.max() == pytest.approx(0.5, abs=0.01) and abs(p.lateral[-1]) < 1e-9
    # time profile would make the robot slide sideways at a standstill: the sample grid shows it
    assert not np.allclose(p.lateral, 0.5 * profile_values("sin", len(w)))


def _stand_then_drive(standing: int, m: int = 56, speed: float = 1.2, hz: float = 5.0) -> np.ndarray:
    v = np.concatenate([np.zeros(standing), np.full(m - standing, speed)])
    s = np.concatenate([[0.0], np.cumsum(v[:-1] / hz)])
    return np.column_stack([s, np.zeros_like(s), np.zeros_like(s)])


@pytest.mark.parametrize("profile", ["sin", "raised_cosine"])
def test_a_history_standing_still_stands_off_the_path_parallel_to_it(profile):
    # the robot waits through its whole history (16 samples) and 3 more, then drives off
    w = _stand_then_drive(19)
    p = perturb_window(w, 16, PerturbConfig(alpha=0.5, profile=profile))
    assert p.start_phase == pytest.approx(0.5)
    hist = slice(0, 16)
    # standing: no sideways step and no turn on the spot, at the profile's peak offset ...
    # (the offset a constant-speed window has at its current frame: the same corrective states)
    at_current = 0.5 * profile_values(profile, 56)[15]
    assert np.ptp(p.lateral[hist]) < 1e-9 and p.lateral[15] == pytest.approx(at_current)
    assert np.max(np.abs(p.yaw_offset[hist])) < math.radians(1.0)
    # ... and the label leads straight back onto the recorded path: never further out than now
    assert np.all(np.diff(p.lateral[15:]) <= 1e-9) and abs(p.lateral[-1]) < 1e-9
    assert np.all(p.yaw_offset[19:-1] <= 1e-9)  # turning back in, not away
    lab = p.label()
    assert lab[-1, 1] == pytest.approx(-at_current, abs=1e-6)


def test_the_start_phase_blends_from_the_paper_profile_to_the_peak():
    from mimic_core.expansion.perturb import start_phase

    u_c = 15 / 55
    assert start_phase(u_c, u_c) == 0.0 and start_phase(0.5 * u_c, u_c) == 0.0  # enough travelled: the paper's
    assert start_phase(0.0, u_c) == 0.5
    assert 0.0 < start_phase(0.2 * u_c, u_c) < 0.5
    # moving windows are untouched; partly standing ones start off the path with a small heading change
    assert perturb_window(straight(), 16, PerturbConfig()).start_phase == 0.0
    p = perturb_window(_stand_then_drive(12), 16, PerturbConfig(alpha=0.5))
    assert 0.0 < p.start_phase < 0.5
    assert 0.0 < p.lateral[0] < p.lateral[15] and np.max(np.abs(p.yaw_offset[:16])) < math.radians(8.0)
    # half the history standing still travels enough: the paper's start
    assert perturb_window(_stand_then_drive(8), 16, PerturbConfig(alpha=0.5)).start_phase == 0.0
