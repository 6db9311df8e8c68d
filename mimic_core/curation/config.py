"""Curation settings, validated on creation (bad values are quoted)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from mimic_core.errors import ConfigError

BEHAVIORS = ("straight", "turn_left", "turn_right", "stopped", "reversing")
ABNORMAL_KINDS = ("spin_in_place", "reversing", "heading_flip", "gps_jump", "time_gap")


@dataclass(frozen=True)
class CurationConfig:
    """How logs become 5 Hz training samples (paper defaults; see docs/method.md).

    Times in seconds, distances in metres, angles in degrees.
    """

    sample_hz: float = 5.0
    #: behaviour horizon: the class describes the motion over the next ``behavior_horizon_s``
    behavior_horizon_s: float = 4.0
    stopped_max_m: float = 0.5
    reversing_max_mps: float = -0.1
    turn_min_deg: float = 30.0
    #: history and future frames at ``sample_hz`` (T_h, T)
    history_frames: int = 16
    future_frames: int = 40
    #: fraction of straight samples kept by balancing
    straight_keep: float = 0.35
    #: goal strategies: the route's current waypoint (``waypoint``: the closed loop's and a deployed
    #: robot's goal, with probability ``goal_waypoint_probability``), else the paper's two: a point 5-20
    #: frames ahead (``ahead``, with probability ``goal_ahead_probability``) or the nearest endpoint of
    #: N in [3, 7] route segments (``segment``)
    goal_ahead_min: int = 5
    goal_ahead_max: int = 20
    goal_segments_min: int = 3
    goal_segments_max: int = 7
    goal_ahead_probability: float = 0.5
    goal_waypoint_probability: float = 0.5
    #: ``ahead`` goals as far along the path as 5-20 samples cover at cruise speed (True), or the pose
    #: 5-20 samples later (False, the paper: a parked robot's goal lies under it, and near goals come to
    #: mean "stop", which the closed loop's waypoints never do)
    goal_ahead_by_distance: bool = True
    #: a sample is abnormal if a detected quirk lies within this of it
    abnormal_margin_s: float = 0.5
    #: split fractions (train, val, test), assigned by log name
    split: tuple[float, float, float] = (0.8, 0.1, 0.1)
    seed: int = 0
    #: the camera whose frames the samples use (a name ``Log.cameras`` lists, e.g. ``left``); None: each log's
    #: default (front) camera
    camera: str | None = None

    def __post_init__(self) -> None:
        def bad(name, why):
            raise ConfigError(f"curation config: {name}={getattr(self, name)!r} {why}")

        if not 0.5 <= self.sample_hz <= 50:
            bad("sample_hz", "must be in [0.5, 50]")
        for name in ("behavior_horizon_s", "stopped_max_m", "turn_min_deg", "abnormal_margin_s"):
            if not getattr(self, name) > 0:
                bad(name, "must be > 0")
        if not 0.0 < self.straight_keep <= 1.0:
            bad("straight_keep", "must be in (0, 1]")
        if not 1 <= self.goal_ahead_min <= self.goal_ahead_max:
            bad("goal_ahead_min", f"must be >= 1 and <= goal_ahead_max={self.goal_ahead_max}")
        if not 1 <= self.goal_segments_min <= self.goal_segments_max:
            bad("goal_segments_min", f"must be >= 1 and <= goal_segments_max={self.goal_segments_max}")
        for name in ("goal_ahead_probability", "goal_waypoint_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                bad(name, "must be in [0, 1]")
        if self.history_frames < 1 or self.future_frames < 1:
            bad("history_frames", "and future_frames must be >= 1")
        if len(self.split) != 3 or min(self.split) < 0 or abs(sum(self.split) - 1.0) > 1e-6:
            bad("split", "must be three non-negative fractions summing to 1")

    def to_dict(self) -> dict:
        """The settings (``camera`` only when one is named: a default config's dict, and hash, are as before)."""
        d = asdict(self)
        if d["camera"] is None:
            del d["camera"]
        return d
