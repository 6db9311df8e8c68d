"""A teleoperator-like driver along the scene's route, and the real-log quirks.

:func:`drive` simulates the robot at 20 Hz: cruising 1.0-1.6 m/s with
human-like noise, slowing and waiting at crossings, slowing for corners,
yielding to and sidestepping pedestrians, detouring around obstacles in its
lane. Quirks are injected at the rates of a :class:`QuirkConfig`:

- true motion: parking for seconds (optionally at the start), reversing (up to
  ``reverse_max_mps``);
- recorded state only: spinning while stationary (the recorded heading turns
  while the robot stands still), the recorded heading flipped by 180 degrees
  near the yaw wrap, GPS noise (correlated) and GPS jumps.

Every event is kept in :attr:`SimulatedDrive.events` and per frame in
:attr:`SimulatedDrive.flags`; :func:`behavior_labels` gives the truth labels.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.sim.scene import M_BENCH, M_BIN, M_FOD, M_SCOOTER, Scene

DT_NS = 50_000_000
"""Frame period (20 Hz) in nanoseconds."""
DT = DT_NS * 1e-9
HORIZON_FRAMES = 80
"""Frames of future motion (4 s) that define a frame's behaviour label."""
QUIRK_KINDS = ("parked", "reversing", "spin_in_place", "heading_flip", "gps_jump")
ABNORMAL_KINDS = ("reversing", "spin_in_place", "heading_flip", "gps_jump")
"""Quirks that make a frame abnormal, in the priority used for ``abnormal_kind``."""


@dataclass(frozen=True)
class QuirkConfig:
    """Rates of the real-log quirks (events per minute unless noted).

    park_start_prob: probability that the log starts parked, for
    ``park_start_s`` seconds (range). heading_flip_rate_per_min counts per
    minute spent near the yaw wrap (|yaw| > pi - 0.3). spin_rate_per_min
    events start at the next stop. gps_noise_m: 1-sigma of the correlated GPS
    error.
    """

    park_start_prob: float = 0.5
    park_start_s: tuple = (2.0, 4.5)
    park_rate_per_min: float = 0.6
    park_s: tuple = (2.0, 8.0)
    reverse_rate_per_min: float = 0.4
    reverse_max_mps: float = 2.2
    spin_rate_per_min: float = 0.4
    heading_flip_rate_per_min: float = 3.0
    gps_noise_m: float = 1.2
    gps_jump_rate_per_min: float = 0.4

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in vals):
                raise ConfigError(f"QuirkConfig: {f.name} must be finite and >= 0, got {v!r}")
            if isinstance(v, tuple) and (len(v) != 2 or v[0] > v[1]):
                raise ConfigError(f"QuirkConfig: {f.name} must be a (low, high) range, got {v!r}")
        if self.park_start_prob > 1:
            raise ConfigError(f"QuirkConfig: park_start_prob must be in [0, 1], got {self.park_start_prob!r}")

    @classmethod
    def clean(cls) -> QuirkConfig:
        """No real-log quirks but the GPS noise: never parked at the start, no parking, reversing, spins,
        heading flips or GPS jumps: a clean drive, whose curated samples a test can count on (``none``: the GPS
        perfect too)."""
        return cls(
            park_start_prob=0.0,
            park_rate_per_min=0.0,
            reverse_rate_per_min=0.0,
            spin_rate_per_min=0.0,
            heading_flip_rate_per_min=0.0,
            gps_jump_rate_per_min=0.0,
        )

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def none(cls) -> QuirkConfig:
        """No quirks at all (and perfect GPS): :meth:`clean` without the GPS noise."""
        return replace(cls.clean(), gps_noise_m=0.0)


@dataclass
class SimulatedDrive:
    """A simulated drive: the true and the recorded robot state, one row per 20 Hz frame, and its quirks.

    True: x, y, z (ground contact height), yaw (wrapped), v (forward m/s),
    w (rad/s). Recorded: yaw_rec, w_rec (with spin and flip quirks).
    GPS (every 4th frame): gps_idx (frame indices), gps_enu (n, 2) east/north
    metres with noise and jumps, gps_std (n,) the reported 1-sigma.
    flags: quirk name -> (N,) bool; events: dicts with kind, start, end frames (end exclusive);
    ``reversing`` is active while the manoeuvre really moves backwards (true v < 0).
    """

    t_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    w: np.ndarray
    yaw_rec: np.ndarray
    w_rec: np.ndarray
    gps_idx: np.ndarray
    gps_enu: np.ndarray
    gps_std: np.ndarray
    flags: dict = field(default_factory=dict)
    events: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.t_ns)

    def abnormal_kind(self, k: int) -> str | None:
        for kind in ABNORMAL_KINDS:
            if self.flags[kind][k]:
                return kind
        return None


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _poisson_times(rng, rate_per_min: float, duration_s: float) -> list[float]:
    out, t = [], 0.0
    if rate_per_min <= 0:
        return out
    while True:
        t += rng.exponential(60.0 / rate_per_min)
        if t >= duration_s:
            return out
        out.append(t)


class _Path:
    """The route as a dense polyline with arc length, tangents and crossing spans."""

    def __init__(self, scene: Scene):
        nodes = scene.route
        pts = [nodes[0]]
        for a, b in zip(nodes[:-1], nodes[1:]):
            n = max(int(np.ceil(np.linalg.norm(b - a) / 0.1)), 1)
            pts.extend(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
        self.p = np.array(pts)
        d = np.linalg.norm(np.diff(self.p, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(d)])
        tang = np.gradient(self.p, axis=0)
        self.t = tang / np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-9)
        self.n = np.stack([-self.t[:, 1], self.t[:, 0]], 1)
        seg_s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(nodes, axis=0), axis=1))])
        mids = (nodes[:-1] + nodes[1:]) / 2
        self.crossings = [(seg_s[k], seg_s[k + 1]) for k in range(len(nodes) - 1) if scene.ground_height(*mids[k]) == 0]
        # node s-values where the route turns (for corner slow-down)
        dirs = np.diff(nodes, axis=0)
        ang = np.arctan2(dirs[:, 1], dirs[:, 0])
        self.turns = [seg_s[k + 1] for k in range(len(ang) - 1) if abs(_wrap(ang[k + 1] - ang[k])) > 0.3]
        self.detour = np.zeros(len(self.p))

    def at(self, s: float) -> int:
        return int(np.clip(np.searchsorted(self.s, s), 0, len(self.s) - 1))

    def project(self, x: float, y: float, i_prev: int) -> int:
        lo, hi = max(i_prev - 40, 0), min(i_prev + 60, len(self.p))
        d = np.sum((self.p[lo:hi] - (x, y)) ** 2, axis=1)
        return lo + int(np.argmin(d))


def _detours(path: _Path, scene: Scene, half_width: float) -> None:
    """Lateral offsets (metres, left +) that take the robot round obstacles in its lane."""
    obs = []
    small = np.isin(scene.box_mat, [M_BIN, M_BENCH, M_SCOOTER, M_FOD])
    for b in scene.boxes[small]:
        obs.append(((b[0] + b[3]) / 2, (b[1] + b[4]) / 2, 0.5 * math.hypot(b[3] - b[0], b[4] - b[1])))
    for c in scene.cyls:
        if c[2] < 0.5:
            obs.append((c[0], c[1], c[2]))
    if not obs:
        return
    obs = np.array(obs)
    off = np.zeros(len(path.p))
    for ox, oy, r in obs:
        d2 = np.sum((path.p - (ox, oy)) ** 2, axis=1)
        i = int(np.argmin(d2))
        if d2[i] > 2.0**2:
            continue
        lat = float(np.dot((ox, oy) - path.p[i], path.n[i]))
        need = r + 0.42
        if abs(lat) >= need:
            continue
        target = lat - need if lat >= 0 else lat + need
        target = float(np.clip(target, -half_width, half_width))
        ds = np.abs(path.s - path.s[i])
        prof = np.clip(1.5 - ds / 2.5, 0.0, 1.0)
        prof = prof * prof * (3 - 2 * prof)
        cand = target * prof
        off = np.where(np.abs(cand) > np.abs(off), cand, off)
    path.detour = off


def drive(scene: Scene, seconds: float, seed: int, quirks: QuirkConfig | None = None) -> SimulatedDrive:
    """Simulate ``seconds`` of teleoperated driving along ``scene.route`` (deterministic in ``seed``).

    The phases, in the order they draw from the random stream: the schedule of
    the true-motion quirks, the 20 Hz control loop (the true motion), the
    recorded-only quirks (spin in place, heading flips) and the GPS fixes.
    """
    if not (seconds > 0 and math.isfinite(seconds)):
        raise ConfigError(f"drive: seconds must be > 0, got {seconds!r}")
    q = quirks if quirks is not None else QuirkConfig()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xD21E]))
    N = int(round(seconds / DT))
    path = _Path(scene)
    sidewalk_w = float(scene.layout["sidewalk_w"])
    _detours(path, scene, half_width=max(sidewalk_w / 2 - 0.35, 0.1))
    flags = {k: np.zeros(N, bool) for k in QUIRK_KINDS}
    events: list[dict] = []

    schedule = _schedule_quirks(rng, q, seconds, events)
    X, Y, YAW, V, W, manoeuvres = _true_motion(scene, path, rng, schedule, N, sidewalk_w, flags["parked"], events)
    _reversing_events(V, manoeuvres, flags["reversing"], events)
    Z = ground_contact_height(scene, X, Y)
    yaw_rec = _wrap(YAW + _spin_in_place(rng, V, schedule.spin_times, flags["spin_in_place"], events))
    _heading_flips(rng, YAW, yaw_rec, q.heading_flip_rate_per_min, flags["heading_flip"], events)
    w_rec = _recorded_yaw_rate(yaw_rec, W, flags["heading_flip"])
    gps_idx, gps_enu, gps_std = _gps_fixes(
        rng, seed, q.gps_noise_m, X, Y, schedule.jump_times, flags["gps_jump"], events
    )

    t_ns = scene.t0_ns + np.arange(N, dtype=np.int64) * DT_NS
    events.sort(key=lambda e: (e["start"], e["kind"]))
    return SimulatedDrive(
        t_ns=t_ns,
        x=X,
        y=Y,
        z=Z,
        yaw=_wrap(YAW),
        v=V,
        w=W,
        yaw_rec=yaw_rec,
        w_rec=w_rec,
        gps_idx=gps_idx,
        gps_enu=gps_enu,
        gps_std=gps_std,
        flags=flags,
        events=events,
    )


# -- true-motion quirk schedule ------------------------------------------------------


@dataclass
class _QuirkSchedule:
    """Frames at which the quirks start; the control loop pops the true-motion ones as they fire."""

    park_until: int  # frame until which the log starts parked (-1: it does not)
    park_starts: list[int]
    park_durs: list[int]  # frames
    rev_starts: list[int]
    rev_params: list[tuple[float, float]]  # (peak backward speed m/s, duration s) per reversing manoeuvre
    spin_times: list[int]
    jump_times: list[int]


def _schedule_quirks(rng, q: QuirkConfig, seconds: float, events: list) -> _QuirkSchedule:
    """Draw when every quirk starts (Poisson times); a parked start is recorded in ``events`` now."""
    park_until = -1
    if rng.random() < q.park_start_prob:
        park_until = int(rng.uniform(*q.park_start_s) / DT)
        events.append({"kind": "parked", "start": 0, "end": park_until, "at_start": True})
    park_starts = [int(t / DT) for t in _poisson_times(rng, q.park_rate_per_min, seconds)]
    park_durs = [int(rng.uniform(*q.park_s) / DT) for _ in park_starts]
    rev_starts = [int(t / DT) for t in _poisson_times(rng, q.reverse_rate_per_min, seconds)]
    rev_params = [
        (rng.uniform(0.5, q.reverse_max_mps) if q.reverse_max_mps > 0.5 else q.reverse_max_mps, rng.uniform(1.0, 2.5))
        for _ in rev_starts
    ]
    spin_times = [int(t / DT) for t in _poisson_times(rng, q.spin_rate_per_min, seconds)]
    jump_times = [int(t / DT) for t in _poisson_times(rng, q.gps_jump_rate_per_min, seconds)]
    return _QuirkSchedule(park_until, park_starts, park_durs, rev_starts, rev_params, spin_times, jump_times)


# -- the 20 Hz control loop ----------------------------------------------------------


@dataclass
class _DriverState:
    """The robot's true state and the teleoperator's slowly drifting habits, advanced frame by frame."""

    x: float
    y: float
    yaw: float
    cruise_mean: float  # m/s this teleoperator likes to cruise at
    crossing_wait: dict[int, float]  # crossing -> seconds to wait at its curb (0: goes straight on)
    park_state: int  # frame until which the robot is parked
    v: float = 0.0
    w: float = 0.0
    i_proj: int = 0  # nearest point of the route polyline
    cruise: float = 0.0
    lat_noise: float = 0.0
    w_noise: float = 0.0
    v_noise: float = 0.0
    dodge: float = 0.0  # lateral offset (m, left +) stepping round pedestrians
    yield_cap: float = math.inf  # speed cap (m/s) for the people about to cross the path, renewed at 5 Hz
    waited: dict[int, float] = field(default_factory=dict)  # crossing -> seconds waited so far
    rev_state: list | None = None  # [frames_left, peak, start frame] of the reversing manoeuvre under way


def _true_motion(
    scene: Scene,
    path: _Path,
    rng,
    schedule: _QuirkSchedule,
    N: int,
    sidewalk_w: float,
    parked_flag: np.ndarray,
    events: list,
):
    """Run the control loop for N frames: (X, Y, YAW, V, W) (N,) each, and the reversing manoeuvres.

    Manoeuvres: (start frame, frame the reverse command ended, peak m/s). Fills
    ``parked_flag`` and appends the park events.
    """
    p0 = path.p[0]
    cruise_mean = rng.uniform(1.15, 1.45)
    st = _DriverState(
        x=float(p0[0]),
        y=float(p0[1]),
        yaw=float(math.atan2(path.t[0, 1], path.t[0, 0])),
        cruise_mean=cruise_mean,
        cruise=cruise_mean,
        crossing_wait={k: (0.0 if rng.random() < 0.3 else rng.uniform(1.0, 5.0)) for k in range(len(path.crossings))},
        park_state=schedule.park_until,
    )
    st.waited = {k: 0.0 for k in st.crossing_wait}
    lat_lim = max(sidewalk_w / 2 - 0.3, 0.1)
    manoeuvres: list[tuple[int, int, float]] = []
    X, Y, YAW, V, W = (np.zeros(N) for _ in range(5))
    for k in range(N):
        X[k], Y[k], YAW[k], V[k], W[k] = st.x, st.y, st.yaw, st.v, st.w
        _drift_habits(st, rng)
        s_now = path.s[st.i_proj]
        v_target = st.cruise + st.v_noise
        _start_motion_quirks(st, k, schedule, events)
        parked = k < st.park_state
        parked_flag[k] = parked
        if parked:
            v_target = 0.0
        v_target = _crossing_speed(path, st, s_now, v_target)
        v_target = _corner_speed(path, s_now, v_target)
        v_target = _yield_to_pedestrians(scene, st, k, lat_lim, v_target)
        _control_speed(st, k, v_target, manoeuvres)
        _steer(path, st)
        _step_pose(path, st)
    if st.rev_state is not None:  # cut off by the end of the log
        manoeuvres.append((st.rev_state[2], N - 1, float(st.rev_state[1])))
    return X, Y, YAW, V, W, manoeuvres


def _drift_habits(st: _DriverState, rng) -> None:
    """Human-like noise processes: cruise speed, lateral wander, steering and speed jitter."""
    st.cruise += (st.cruise_mean - st.cruise) * DT / 6.0 + rng.normal(0, 0.06) * math.sqrt(DT)
    st.cruise = float(np.clip(st.cruise, 1.0, 1.6))
    st.lat_noise += -st.lat_noise * DT / 3.0 + rng.normal(0, 0.08) * math.sqrt(DT)
    st.w_noise += -st.w_noise * DT / 0.5 + rng.normal(0, 0.06) * math.sqrt(DT)
    st.v_noise += -st.v_noise * DT / 1.0 + rng.normal(0, 0.05) * math.sqrt(DT)


def _start_motion_quirks(st: _DriverState, k: int, schedule: _QuirkSchedule, events: list) -> None:
    """Quirks that change the true motion: a park or a reversing manoeuvre due at frame ``k`` begins."""
    if schedule.park_starts and k >= schedule.park_starts[0]:
        schedule.park_starts.pop(0)
        d = schedule.park_durs.pop(0)
        st.park_state = max(st.park_state, k + d)
        events.append({"kind": "parked", "start": k, "end": k + d})
    if schedule.rev_starts and k >= schedule.rev_starts[0] and st.rev_state is None and k >= st.park_state:
        schedule.rev_starts.pop(0)
        peak, dur = schedule.rev_params.pop(0)
        st.rev_state = [int(dur / DT) + int(abs(st.v) / 1.5 / DT) + 1, peak, k]


def _crossing_speed(path: _Path, st: _DriverState, s_now: float, v_target: float) -> float:
    """Crossings: slow down, stop at the curb ramp, wait, then go."""
    for ci, (c0, _c1) in enumerate(path.crossings):
        dist = c0 - s_now
        if -0.5 < dist < 4.0 and st.waited[ci] < st.crossing_wait[ci]:
            if dist < 0.9:
                v_target = 0.0
                if abs(st.v) < 0.05:
                    st.waited[ci] += DT
            else:
                v_target = min(v_target, 0.25 + 0.3 * (dist - 0.9))
    return v_target


def _corner_speed(path: _Path, s_now: float, v_target: float) -> float:
    """Corners: slow down before and through every turn of the route."""
    for ts in path.turns:
        dist = ts - s_now
        if -1.5 < dist < 3.0:
            v_target = min(v_target, 0.6 + 0.2 * max(dist, 0.0))
    return v_target


def _yield_to_pedestrians(scene: Scene, st: _DriverState, k: int, lat_lim: float, v_target: float) -> float:
    """Pedestrians ahead: sidestep (``st.dodge``, within ``lat_lim`` m) and yield when there is no room."""
    peds = scene.pedestrian_states(scene.t0_ns + k * DT_NS)
    c, sn = math.cos(st.yaw), math.sin(st.yaw)
    dodge_target = 0.0
    for px, py, _ph, _ in peds:
        fx, fy = c * (px - st.x) + sn * (py - st.y), -sn * (px - st.x) + c * (py - st.y)
        if 0.0 < fx < 7.0 and abs(fy) < 0.95:
            want = fy - math.copysign(0.95, fy if fy != 0 else 1.0)
            dodge_target = float(np.clip(want, -lat_lim, lat_lim))
            if abs(fy) < 0.55:
                room = abs(want - dodge_target) < 0.2
                v_target = min(v_target, max(0.25 if room else 0.0, 0.5 * (fx - 1.2)))
    st.dodge += (dodge_target - st.dodge) * min(1.0, DT / 0.6)
    return _anticipate_crossers(scene, st, k, v_target)


#: look-ahead times (s) at which the driver checks where people will be: someone walking towards the
#: robot's path is yielded to before they step into it (a person crossing at 1.2 m/s needs 1.6 s to cross
#: the corridor, less than the robot needs to stop from cruise after it first sees them in it)
ANTICIPATE_S = (0.75, 1.5, 2.25)


def _anticipate_crossers(scene: Scene, st: _DriverState, k: int, v_target: float) -> float:
    """Slow down, or stop 1.3 m short, for anyone who will be in the corridor ahead when the robot gets there."""
    if not scene.pedestrians or st.v < -0.05:
        return v_target
    if k % 4 == 0:  # a look ahead at 5 Hz is enough for people walking at 1-1.5 m/s
        c, sn = math.cos(st.yaw), math.sin(st.yaw)
        v = max(st.v, 0.0)
        st.yield_cap = math.inf
        now = scene.pedestrian_states(scene.t0_ns + k * DT_NS)
        # only people outside the corridor now: those already in it, or walking along it, are met by the dodge
        outside = np.abs(-sn * (now[:, 0] - st.x) + c * (now[:, 1] - st.y)) >= 0.65
        for tau in ANTICIPATE_S:
            peds = scene.pedestrian_states(scene.t0_ns + k * DT_NS + int(tau * 1e9))
            fx = c * (peds[:, 0] - st.x) + sn * (peds[:, 1] - st.y)
            fy = -sn * (peds[:, 0] - st.x) + c * (peds[:, 1] - st.y)
            hit = outside & (np.abs(fy) < 0.65) & (fx - v * tau > 0.0) & (fx - v * tau < 2.5) & (fx < 6.0)
            if hit.any():
                st.yield_cap = min(st.yield_cap, max(0.0, 0.45 * (float(fx[hit].min()) - 1.3)))
    return min(v_target, st.yield_cap)


def _control_speed(st: _DriverState, k: int, v_target: float, manoeuvres: list) -> None:
    """Speed control with accel limits, or the reversing manoeuvre (recorded in ``manoeuvres`` when it ends)."""
    if st.rev_state is not None:
        _left, peak, k0 = st.rev_state
        if abs(st.v) > 0.05 and st.v > 0 and k - k0 < int(1.5 / DT):
            v_target = 0.0  # brake to a stop first
        else:
            v_target = -peak
        st.rev_state[0] -= 1
        if st.rev_state[0] <= 0:  # done: the robot now brakes back to zero (still moving backwards)
            manoeuvres.append((k0, k, float(peak)))
            st.rev_state = None
    a_max, d_max = (0.7, 1.6) if st.rev_state is None else (1.6, 1.6)
    dv = float(np.clip(v_target - st.v, -d_max * DT, a_max * DT))
    st.v = st.v + dv
    if st.rev_state is None and st.v < 0:
        st.v = min(st.v + 1.6 * DT, 0.0)


def _steer(path: _Path, st: _DriverState) -> None:
    """Steering: pure pursuit onto the route plus the detour, dodge and lateral-wander offsets."""
    st.i_proj = path.project(st.x, st.y, st.i_proj)
    if st.v > 0.02:
        la = 1.0 + 0.6 * st.v
        j = path.at(path.s[st.i_proj] + la)
        lat = path.detour[j] + st.dodge + 0.6 * st.lat_noise
        tx, ty = path.p[j] + path.n[j] * lat
        alpha = _wrap(math.atan2(ty - st.y, tx - st.x) - st.yaw)
        kappa = 2.0 * math.sin(alpha) / la
        st.w = float(np.clip(st.v * kappa + st.w_noise * min(st.v, 1.0), -1.1, 1.1))
    elif st.v < -0.02:
        st.w = 0.3 * st.w_noise
    else:
        st.w = 0.0


def _step_pose(path: _Path, st: _DriverState) -> None:
    """Integrate one frame of motion; stop at the end of the route."""
    st.yaw = float(_wrap(st.yaw + st.w * DT))
    st.x += st.v * math.cos(st.yaw) * DT
    st.y += st.v * math.sin(st.yaw) * DT
    if st.i_proj >= len(path.p) - 5:
        st.v = 0.0


def ground_contact_height(scene: Scene, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """(N,) ground contact height (m) along a 20 Hz path (N,) x, (N,) y: the scene's ground height under
    the centre, low-passed at the curb ramps (starting on the ground under the first point)."""
    zg = scene.ground_height(X, Y).astype(np.float64)
    Z = np.empty(len(X))
    zf = zg[0]
    for k in range(len(X)):
        zf += (zg[k] - zf) * 0.35
        Z[k] = zf
    return Z


# -- recorded-only quirks ------------------------------------------------------------


def _spin_in_place(rng, V: np.ndarray, spin_times: list[int], flag: np.ndarray, events: list) -> np.ndarray:
    """(N,) offset (rad) of the recorded heading: it turns while the robot stands still.

    Each spin starts at the first stop after its scheduled time; flags (in
    place) and records every spin.
    """
    N = len(V)
    yaw_off = np.zeros(N)
    moving = np.abs(V) > 0.03
    for start in spin_times:
        k = start
        while k < N and moving[k]:
            k += 1
        if k >= N:
            continue
        e = k
        while e < N and not moving[e]:
            e += 1
        dur = min(e - k, int(rng.uniform(1.0, 4.0) / DT))
        if dur < 4:
            continue
        rate = rng.choice([-1, 1]) * rng.uniform(0.5, 1.4)
        half = dur / 2.0
        tt = np.arange(dur)
        yaw_off[k : k + dur] += rate * DT * np.where(tt < half, tt, dur - tt)
        flag[k : k + dur] = True
        events.append({"kind": "spin_in_place", "start": k, "end": k + dur, "rate_radps": round(float(rate), 3)})
    return yaw_off


def _heading_flips(
    rng, YAW: np.ndarray, yaw_rec: np.ndarray, rate_per_min: float, flag: np.ndarray, events: list
) -> None:
    """Flip the recorded heading (in place) by 180 degrees for short spells near the yaw wrap."""
    N = len(YAW)
    near = np.abs(_wrap(YAW)) > math.pi - 0.3
    p_frame = rate_per_min * DT / 60.0
    k = 0
    while k < N:
        if near[k] and rng.random() < p_frame:
            dur = int(rng.uniform(0.2, 1.0) / DT)
            e = k
            while e < min(N, k + dur) and near[e]:
                e += 1
            yaw_rec[k:e] = _wrap(yaw_rec[k:e] + math.pi)
            flag[k:e] = True
            events.append({"kind": "heading_flip", "start": k, "end": e})
            k = e + 1
        else:
            k += 1


def _recorded_yaw_rate(yaw_rec: np.ndarray, W: np.ndarray, flip: np.ndarray) -> np.ndarray:
    """(N,) recorded yaw rate (rad/s): the recorded heading's rate, the true one across a flip's edges."""
    w_rec = np.concatenate([[0.0], _wrap(np.diff(np.unwrap(yaw_rec)))]) / DT
    return np.where(flip | np.roll(flip, 1), W, w_rec)


def _gps_fixes(
    rng,
    seed: int,
    gps_noise_m: float,
    X: np.ndarray,
    Y: np.ndarray,
    jump_times: list[int],
    flag: np.ndarray,
    events: list,
):
    """GPS at 5 Hz, correlated noise plus jumps: (frame indices (n,), ENU (n, 2) m, reported 1-sigma (n,) m)."""
    N = len(X)
    gps_idx = np.arange(0, N, 4)
    n = len(gps_idx)
    err = np.zeros((n, 2))
    e_ = rng.normal(0, gps_noise_m, 2)
    dt_g = 4 * DT
    for i in range(n):
        e_ += -e_ * dt_g / 8.0 + rng.normal(0, gps_noise_m * math.sqrt(2 * dt_g / 8.0), 2)
        err[i] = e_ + rng.normal(0, 0.15 * gps_noise_m, 2)
    std = np.full(n, max(gps_noise_m, 0.05)) * rng.uniform(0.85, 1.25, n)
    # the reported covariance of a jump (own stream: the jumps themselves stay as they were)
    rng_cov = np.random.default_rng(np.random.SeedSequence([int(seed), 0xC0F]))
    for jt in jump_times:
        dur = int(rng.uniform(1.0, 5.0) / DT)
        mag, ang = rng.uniform(5.0, 20.0), rng.uniform(-math.pi, math.pi)
        flag[jt : jt + dur] = True
        sel = (gps_idx >= jt) & (gps_idx < jt + dur)
        err[sel] += (mag * math.cos(ang), mag * math.sin(ang))
        std = np.maximum(std, _jump_std(gps_idx, jt, dur, mag, rng_cov))
        events.append({"kind": "gps_jump", "start": jt, "end": min(jt + dur, N), "offset_m": round(float(mag), 3)})
    gps_enu = np.stack([X[gps_idx], Y[gps_idx]], 1) + err
    return gps_idx, gps_enu, std


GPS_JUMP_STD_SHARE = 0.5
"""During a GPS jump the reported 1-sigma inflates to about this share of the jump's offset."""
GPS_JUMP_STD_DECAY_S = 1.0
"""Time constant (s) of the reported 1-sigma relaxing back after a jump."""


def _jump_std(gps_idx: np.ndarray, start: int, dur: int, mag: float, rng) -> np.ndarray:
    """(n,) reported GPS 1-sigma (m) that a jump of ``mag`` metres over frames [start, start + dur) implies.

    A receiver whose solution jumps (multipath, a bad satellite) inflates its
    covariance, though not all at once and never quite to the true error: the
    first fix of the jump reports about half the final value, the rest about
    ``GPS_JUMP_STD_SHARE x mag`` (+-25 %, fix to fix); afterwards it relaxes
    back with time constant ``GPS_JUMP_STD_DECAY_S``. Zero away from the jump.
    """
    out = np.zeros(len(gps_idx))
    level = GPS_JUMP_STD_SHARE * mag
    inside = np.flatnonzero((gps_idx >= start) & (gps_idx < start + dur))
    if len(inside):
        out[inside] = level * rng.uniform(0.75, 1.25, len(inside))
        out[inside[0]] *= 0.5
    after = np.flatnonzero((gps_idx >= start + dur) & (gps_idx < start + dur + int(5 * GPS_JUMP_STD_DECAY_S / DT)))
    if len(after):
        dt_s = (gps_idx[after] - (start + dur)) * DT + 4 * DT
        out[after] = level * np.exp(-dt_s / GPS_JUMP_STD_DECAY_S)
    return out


def _reversing_events(V: np.ndarray, manoeuvres: list, flag: np.ndarray, events: list) -> None:
    """Flag (in place) and record the frames in which each reversing manoeuvre really moves backwards.

    A manoeuvre brakes to a stop, reverses towards its peak speed, then brakes
    back to zero; the quirk is active from its first frame with a true forward
    speed below zero until the first frame that no longer moves backwards
    (``end``, exclusive, like the other events), the final deceleration
    included. Manoeuvres whose backward runs touch are one event.
    """
    N = len(V)
    back = V < 0.0
    runs: list[list] = []  # [start, end, peak]
    for k0, k1, peak in manoeuvres:
        s = k0
        while s < min(k1 + 2, N) and not back[s]:  # V[k1 + 1] is the first speed after the last command
            s += 1
        if s >= min(k1 + 2, N):
            continue  # never moved backwards (e.g. stopped by the end of the route)
        while s > 0 and back[s - 1]:  # already moving backwards: the run began earlier
            s -= 1
        e = s
        while e < N and back[e]:
            e += 1
        if runs and s <= runs[-1][1]:
            runs[-1][1] = max(runs[-1][1], e)
            runs[-1][2] = max(runs[-1][2], peak)
        else:
            runs.append([s, e, peak])
    for s, e, peak in runs:
        flag[s:e] = True
        events.append(
            {
                "kind": "reversing",
                "start": int(s),
                "end": int(e),
                "peak_mps": round(float(peak), 3),
                "max_mps": round(float(-V[s:e].min()), 3),
            }
        )


def behavior_labels(traj: SimulatedDrive, horizon: int = HORIZON_FRAMES) -> list[str]:
    """The true motion over the next ``horizon`` frames (4 s) of every frame.

    ``stopped`` (< 0.5 m travelled), ``reversing`` (mean forward speed <
    -0.1 m/s), ``turn_left`` / ``turn_right`` (heading change > 30 degrees),
    else ``straight``. Near the end the window is what is left of the log.
    """
    N = len(traj)
    step = np.hypot(np.diff(traj.x), np.diff(traj.y))
    cum = np.concatenate([[0.0], np.cumsum(step)])
    uy = np.unwrap(traj.yaw)
    cv = np.concatenate([[0.0], np.cumsum(traj.v)])
    out = []
    lim = math.radians(30.0)
    for k in range(N):
        e = min(k + horizon, N - 1)
        travelled = cum[e] - cum[k]
        mean_v = (cv[e + 1] - cv[k]) / (e + 1 - k)
        dyaw = uy[e] - uy[k]
        if travelled < 0.5:
            out.append("stopped")
        elif mean_v < -0.1:
            out.append("reversing")
        elif dyaw > lim:
            out.append("turn_left")
        elif dyaw < -lim:
            out.append("turn_right")
        else:
            out.append("straight")
    return out
