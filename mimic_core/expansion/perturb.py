"""Corrective perturbation of a (T_h + T) window: shifted poses, skip rules, recovery labels.

A window is M = T_h + T poses at ``sample_hz`` (x, y, yaw in the world frame),
history first, the current frame at index ``T_h - 1``. With u = s / L, the
distance travelled since the first history pose over the window's path length,
running from 0 at the first pose to 1 at the last (u = i / (M - 1) at constant
speed; a window that does not move at all uses that):

- ``sin``: Delta(u) = alpha * sin(pi u) (the paper's Delta(tau) =
  alpha sin(pi tau / (T_h + T)), zero at both ends);
- ``raised_cosine``: Delta(u) = alpha * (1 - cos(2 pi u)) / 2 (the authors'
  code's alternative, also zero at both ends, with zero slope there).

Each pose moves by Delta(u) along the left normal of its recorded heading (and
optionally by ``longitudinal`` * profile along it); the heading turns with the
shifted path's tangent (the recorded heading plus the tangent's change), so
the robot looks where it goes. The profile follows the distance travelled, not
the time: a robot that stops inside the window keeps its offset while it stands
(it cannot step sideways), and its heading change while standing is held from
the moving poses around it. The label is the shifted future expressed in
the shifted current ego frame: it leads back onto the recorded path.

A window whose robot stands through most of its history (waiting at a curb,
starting from a stop) has travelled almost nothing by its current frame, so
over the distance its current frame would sit at u = 0: on the recorded path,
turned on the spot by the profile's starting slope (up to the 20 degree limit),
with a label that swerves out to the full amplitude before it comes back, a
swerve, not a correction, and history views that show only the turn. Such a
window starts further along the profile instead (:func:`start_phase`): where
the history has travelled less than half of the share of the path it would at
constant speed, u runs from u0 to 1, with u0 rising to 0.5 (the profile's peak,
zero slope) for a history that has not moved at all, and the profile is scaled
so that a history that has not moved stands at the offset a constant-speed
window has at its current frame (sin: 0.76 alpha), not at the full amplitude.
The robot then stands off the path at the offset it reached before the window,
parallel to it, and the label leads back.

Skip rules (:func:`skip_reason`): parked (mean speed under ``min_speed_mps``),
a corrupt heading (a detected flip) or a heading against the direction of
travel (reversing, or a flip not caught) inside the window, an incomplete
window, or a heading change from the
perturbation above ``max_yaw_offset_deg`` (slow windows: the shift would turn
the robot more than the views can show).

Amplitude limiting (:func:`perturb_within_limits`, on by default): a window
whose path cannot take the full amplitude within ``max_yaw_offset_deg`` (slow
or turning windows) is shifted by the largest amplitude it can take instead
(the lateral and longitudinal amplitudes scaled together, the amplitude used
recorded in :attr:`Perturbed.alpha`); only a window that cannot take even
``min_alpha`` (or the asked amplitude, if smaller) is skipped as ``sharp_turn``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from mimic_core.errors import ConfigError, check_shape
from mimic_core.expansion.errors import WindowSkipped
from mimic_core.geometry import SE2

PROFILES = ("sin", "raised_cosine")


@dataclass(frozen=True)
class PerturbConfig:
    """One perturbation: lateral amplitude ``alpha`` (m, + = left), ``profile``, optional ``longitudinal`` (m).

    Skip rules: ``min_speed_mps`` (mean speed over the window), ``max_yaw_offset_deg``.
    limit: shift a window that cannot take ``alpha`` within ``max_yaw_offset_deg`` by the largest
    amplitude it can take, down to ``min_alpha`` m (below: skipped as ``sharp_turn``); False: skip it.
    """

    alpha: float = 0.5
    profile: str = "sin"
    longitudinal: float = 0.0
    min_speed_mps: float = 0.2
    max_yaw_offset_deg: float = 20.0
    limit: bool = True
    min_alpha: float = 0.1

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ConfigError(f"PerturbConfig: profile must be one of {PROFILES}, got {self.profile!r}")
        for name in ("alpha", "longitudinal"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and abs(v) <= 5.0):
                raise ConfigError(f"PerturbConfig: {name} must be a number in [-5, 5] m, got {v!r}")
        if not self.min_speed_mps >= 0:
            raise ConfigError(f"PerturbConfig: min_speed_mps must be >= 0, got {self.min_speed_mps!r}")
        if not 0 < self.max_yaw_offset_deg <= 90:
            raise ConfigError(f"PerturbConfig: max_yaw_offset_deg must be in (0, 90], got {self.max_yaw_offset_deg!r}")
        if not (isinstance(self.min_alpha, (int, float)) and 0 <= self.min_alpha <= 5.0):
            raise ConfigError(f"PerturbConfig: min_alpha must be in [0, 5] m, got {self.min_alpha!r}")

    def to_dict(self) -> dict:
        return asdict(self)


#: a pose moving less than this per sample (m; 1 cm/s at 5 Hz) stands: its curvature is not used
STILL_M = 0.002
#: a history that has travelled less than this share of what it would at constant speed starts
#: further along the profile (:func:`start_phase`)
STANDING_SHARE = 0.5


def start_phase(travelled_share: float, constant_share: float) -> float:
    """Where on the profile a window starts, u0 in [0, 0.5].

    travelled_share: the share of the window's path travelled by its current frame (s_c / L);
    constant_share: the same at constant speed ((T_h - 1) / (M - 1)). 0 (the paper's start, on the
    recorded path) for a history that travelled at least ``STANDING_SHARE`` of ``constant_share``,
    rising linearly to 0.5 (the peak: standing off the path, parallel to it) for one that did not move.
    """
    ref = STANDING_SHARE * constant_share
    if ref <= 0:
        return 0.0
    return 0.5 * float(np.clip(1.0 - travelled_share / ref, 0.0, 1.0))


def _profile_at(profile: str, u: np.ndarray) -> np.ndarray:
    if profile == "sin":
        return np.sin(np.pi * u)
    if profile == "raised_cosine":
        return 0.5 * (1.0 - np.cos(2.0 * np.pi * u))
    raise ConfigError(f"profile must be one of {PROFILES}, got {profile!r}")


def _slope_at(profile: str, u: np.ndarray) -> np.ndarray:
    if profile == "sin":
        return np.pi * np.cos(np.pi * u)
    if profile == "raised_cosine":
        return np.pi * np.sin(2.0 * np.pi * u)
    raise ConfigError(f"profile must be one of {PROFILES}, got {profile!r}")


def profile_values(profile: str, m: int) -> np.ndarray:
    """The unit profile (M,) over M evenly spaced poses: 0 at both ends, peak 1."""
    if m < 2:
        raise ConfigError(f"profile_values: a window needs at least 2 poses, got {m}")
    return _profile_at(profile, np.linspace(0.0, 1.0, m))


def profile_slope(profile: str, m: int) -> np.ndarray:
    """d(profile)/du (M,) of :func:`profile_values`."""
    return _slope_at(profile, np.linspace(0.0, 1.0, m))


@dataclass
class Perturbed:
    """A perturbed window.

    poses (M, 3) and recorded (M, 3): x, y, yaw world; lateral (M,) and
    longitudinal (M,) offsets (m); yaw_offset (M,) rad; current: index of
    the current frame (T_h - 1); alpha, longitudinal_amp: the amplitudes used
    (m, signed; smaller than asked where the window's path limited them);
    start_phase: u0, where on the profile the window starts (0 but for standing histories); t_ns (M,): the
    window's times, ns (set by :meth:`~mimic_core.expansion.synth.WindowSynth.perturb`; None from
    :func:`perturb_window` alone).
    """

    poses: np.ndarray
    recorded: np.ndarray
    lateral: np.ndarray
    longitudinal: np.ndarray
    yaw_offset: np.ndarray
    current: int
    alpha: float = math.nan
    longitudinal_amp: float = math.nan
    start_phase: float = 0.0
    t_ns: np.ndarray | None = None

    def label(self) -> np.ndarray:
        """The shifted future (T, 3) x, y, yaw in the shifted current ego frame."""
        return in_frame(self.poses[self.current + 1 :], self.poses[self.current])

    def history(self) -> np.ndarray:
        """The shifted history (T_h, 3) in the shifted current ego frame (last row = 0)."""
        return in_frame(self.poses[: self.current + 1], self.poses[self.current])


def in_frame(poses: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """World poses (K, 3) expressed in the frame of ``origin`` (3,): (K, 3), yaw wrapped to [-pi, pi)."""
    rel = SE2.from_array(poses).relative_to(SE2(*origin))
    return rel.as_array()


def perturb_window(window: np.ndarray, history_frames: int, cfg: PerturbConfig) -> Perturbed:
    """Shift a recorded window (M, 3) by ``cfg``; see the module docstring."""
    check_shape("window", window, (None, 3))
    w = np.asarray(window, np.float64)
    m = len(w)
    if not 1 <= history_frames < m:
        raise ConfigError(f"perturb_window: history_frames must be in [1, {m - 1}], got {history_frames}")
    x, y, yaw = w[:, 0], w[:, 1], np.unwrap(w[:, 2])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    length = float(arc[-1])
    u0 = 0.0
    if length > 1e-3:
        u0 = start_phase(arc[history_frames - 1] / length, (history_frames - 1) / (m - 1))
        u, du_ds = u0 + (1.0 - u0) * arc / length, np.full(m, (1.0 - u0) / length)
    else:  # a window that does not move: over its samples
        u, du_ds = np.linspace(0.0, 1.0, m), None
    # a standing history stands at the offset a constant-speed window reaches by its current frame,
    # not at the full amplitude: the same corrective states as moving windows (blended with u0)
    u_c = (history_frames - 1) / (m - 1)
    gain = 1.0 - 2.0 * u0 * (1.0 - float(_profile_at(cfg.profile, np.array([u_c]))[0]))
    prof = gain * _profile_at(cfg.profile, u)
    dprof = gain * _slope_at(cfg.profile, u)  # d(profile)/du, exact
    lat = cfg.alpha * prof
    lon = cfg.longitudinal * prof
    c, s = np.cos(yaw), np.sin(yaw)
    xs = x + c * lon - s * lat
    ys = y + s * lon + c * lat
    # the shifted path p + lon t + lat n has tangent (1 - k lat + lon') t + (lat' + k lon) n, with ' = d/ds
    # and k the path's curvature: its angle to t is the heading change (exact profile slopes, so the
    # raised cosine's zero slope at the ends gives no heading change there)
    ds_di = np.hypot(np.gradient(x), np.gradient(y))
    moving = ds_di > STILL_M
    dyaw = np.zeros(m)
    if du_ds is not None and moving.any():
        k = np.gradient(yaw)[moving] / ds_di[moving]
        lat_s, lon_s = cfg.alpha * dprof[moving] * du_ds[moving], cfg.longitudinal * dprof[moving] * du_ds[moving]
        dyaw[moving] = np.arctan2(lat_s + k * lon[moving], 1.0 - k * lat[moving] + lon_s)
        # standing poses: the heading offset of the moving poses around them (their own curvature is noise)
        i = np.arange(m)
        dyaw[~moving] = np.interp(i[~moving], i[moving], dyaw[moving])
    return Perturbed(
        np.column_stack([xs, ys, yaw + dyaw]),
        np.column_stack([x, y, yaw]),
        lat,
        lon,
        dyaw,
        history_frames - 1,
        float(cfg.alpha),
        float(cfg.longitudinal),
        u0,
    )


def perturb_within_limits(window: np.ndarray, history_frames: int, cfg: PerturbConfig) -> Perturbed:
    """:func:`perturb_window` at the largest amplitude (up to ``cfg``'s) whose heading change stays within
    ``cfg.max_yaw_offset_deg``; raises :class:`WindowSkipped` (``sharp_turn``) below ``cfg.min_alpha``.

    The lateral and longitudinal amplitudes are scaled by one factor, found by bisection (the heading
    change grows with the factor; the result is checked, never assumed).
    """
    limit = math.radians(cfg.max_yaw_offset_deg)

    def at(f: float) -> Perturbed:
        return perturb_window(
            window, history_frames, replace(cfg, alpha=cfg.alpha * f, longitudinal=cfg.longitudinal * f)
        )

    def fits(p: Perturbed) -> bool:
        return float(np.max(np.abs(p.yaw_offset))) <= limit

    full = at(1.0)
    if fits(full) or not cfg.limit:
        return full
    amp = max(abs(cfg.alpha), abs(cfg.longitudinal))
    lo, hi = 0.0, 1.0
    best = None
    for _ in range(24):  # 2^-24 of the amplitude: far below a millimetre
        mid = 0.5 * (lo + hi)
        p = at(mid)
        if fits(p):
            lo, best = mid, p
        else:
            hi = mid
        if (hi - lo) * amp < 1e-4:
            break
    floor = min(cfg.min_alpha, amp)
    if best is None or lo * amp < floor - 1e-9:
        raise WindowSkipped(
            "sharp_turn", f"even a {floor:.2f} m shift turns the heading more than {cfg.max_yaw_offset_deg} deg"
        )
    return best


def skip_reason(
    window: np.ndarray,
    speed: np.ndarray,
    flip: np.ndarray,
    valid: np.ndarray,
    cfg: PerturbConfig,
    perturbed: Perturbed | None = None,
) -> str | None:
    """Why a window must not be expanded, or None.

    Reasons: ``incomplete``, ``parked``, ``heading_corrupt``, ``against_travel``, ``sharp_turn``.

    window (M, 3); speed, flip, valid (M,): speed (m/s), heading-flip flags, state valid.
    """
    if not np.all(valid):
        return "incomplete"
    if float(np.mean(np.abs(speed))) < cfg.min_speed_mps:
        return "parked"
    if np.any(flip):
        return "heading_corrupt"
    # recorded heading against the direction of travel (a flip the de-flipper did not catch, or reversing)
    x, y, yaw = window[:, 0], window[:, 1], window[:, 2]
    dx, dy = np.gradient(x), np.gradient(y)
    moving = np.hypot(dx, dy) > 0.02
    if moving.any():
        dev = np.abs(np.angle(np.exp(1j * (np.arctan2(dy, dx) - yaw))))[moving]
        if np.any(dev > math.radians(100.0)):
            return "against_travel"
    if perturbed is not None and np.max(np.abs(perturbed.yaw_offset)) > math.radians(cfg.max_yaw_offset_deg):
        return "sharp_turn"
    return None


def require_expandable(
    window: np.ndarray,
    speed: np.ndarray,
    flip: np.ndarray,
    valid: np.ndarray,
    cfg: PerturbConfig,
    perturbed: Perturbed | None = None,
) -> None:
    """Raise :class:`WindowSkipped` if :func:`skip_reason` gives a reason."""
    why = skip_reason(window, speed, flip, valid, cfg, perturbed)
    if why is not None:
        detail = {
            "parked": f"mean speed under {cfg.min_speed_mps} m/s",
            "heading_corrupt": "heading flip in the window",
            "incomplete": "window leaves the trajectory or crosses a gap",
            "against_travel": "heading against the direction of travel (reversing, or a flip not caught)",
            "sharp_turn": f"perturbation turns the heading more than {cfg.max_yaw_offset_deg} deg",
        }[why]
        raise WindowSkipped(why, detail)
