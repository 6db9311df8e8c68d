"""Every colour and line width the viewers draw with, defined once.

Rerun, the matplotlib figures and the OpenCV clips all take their colours
from here, each in its own format (:class:`Color`: ``.rgb`` uint8 for Rerun,
``.hex`` / ``.mpl`` for matplotlib, ``.bgr`` for OpenCV), so the ground truth
is the same amber in a recording, a figure and a clip. Line widths are per
medium, since their units differ: :data:`RERUN` (metres in the 3-D world,
pixels in the camera image), :data:`PANEL` (matplotlib points), :data:`CLIP`
(OpenCV pixels). Plain Python: importing it loads no drawing library.

The semantic classes' colours live with the class table
(:data:`mimic_viz.rerun.entities.SEMANTIC_CLASSES`).
"""

from __future__ import annotations

from dataclasses import dataclass

from mimic_core.eval.mode_rank import mode_ramp


@dataclass(frozen=True)
class Color:
    """An sRGB colour, channels in [0, 1]."""

    red: float
    green: float
    blue: float

    @classmethod
    def from_rgb(cls, r: int, g: int, b: int) -> Color:
        """From 8-bit channels (0..255)."""
        return cls(r / 255, g / 255, b / 255)

    @classmethod
    def from_hex(cls, code: str) -> Color:
        """From ``"#RRGGBB"``."""
        h = code.lstrip("#")
        if len(h) != 6:
            raise ValueError(f"colour {code!r}: expected #RRGGBB")
        return cls.from_rgb(int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16))

    @property
    def rgb(self) -> tuple[int, int, int]:
        """8-bit (r, g, b), as Rerun takes it."""
        return (round(self.red * 255), round(self.green * 255), round(self.blue * 255))

    def rgba(self, alpha: float = 1.0) -> tuple[int, int, int, int]:
        """8-bit (r, g, b, a)."""
        return (*self.rgb, round(alpha * 255))

    @property
    def hex(self) -> str:
        """``"#rrggbb"`` (lower case, as matplotlib's ``to_hex`` writes it)."""
        return "#{:02x}{:02x}{:02x}".format(*self.rgb)

    @property
    def mpl(self) -> tuple[float, float, float]:
        """Float (r, g, b) in [0, 1], as matplotlib takes it."""
        return (self.red, self.green, self.blue)

    def mpl_rgba(self, alpha: float) -> tuple[float, float, float, float]:
        """Float (r, g, b, a) in [0, 1]."""
        return (self.red, self.green, self.blue, alpha)

    @property
    def bgr(self) -> tuple[int, int, int]:
        """8-bit (b, g, r), as OpenCV takes it."""
        r, g, b = self.rgb
        return (b, g, r)


_c = Color.from_rgb
_h = Color.from_hex

# -- what the method shows: trajectories and goals ---------------------------------------
TRUTH = _h("#FFC400")  # the recorded (ground-truth) future: amber, visible on grey pavement
GOAL = _h("#00E5FF")  # the catalog's goal point
BEST_MODE = _h("#00E676")  # the best predicted mode: green (the paper's convention)
OTHER_MODES = _h("#90CAF9")  # the other predicted modes
PAST = _h("#9E9E9E")  # where the robot came from (figure and clip insets)
RECOVERY = _h("#00E676")  # the expansion's recovery label (the shifted window's future)
PERTURBED_HISTORY = _h("#888888")  # the expansion's shifted history
HOLE_FILLED = _c(255, 160, 0)  # synthesised pixels the warp left empty and the filler filled
HOLE_UNFILLED = _c(255, 0, 255)  # synthesised pixels still empty
# the other predicted modes in the viewer: a ramp by score, from the sample's lowest to just below the best
MODE_RAMP_LOW = _h("#5C6BC0")  # indigo: the least likely mode
MODE_RAMP_HIGH = _h("#B3E5FC")  # pale blue: the runner-up
#: each horizon head's modes (the heads layer) and anchors (the anchors layer)
HEAD_COLORS = {
    "I": _h("#F06292"),
    "S": _h("#FFB74D"),
    "M": _h("#AED581"),
    "L": _h("#4FC3F7"),
    "QF": _h("#E0E0E0"),
}
# the policy's errors per sample (time series)
MIN_ADE = _h("#42A5F5")
MIN_FDE = _h("#EF5350")
TRUE_POSITIVE = _h("#66BB6A")

# -- the robot and its sensors ---------------------------------------------------------------
ODOMETRY = _c(30, 136, 229)  # odometry path and speed
GPS = _c(255, 112, 67)  # GPS path, fixes and GPS-odometry disagreement
EGO = _c(38, 198, 218)  # the robot's body, camera frustum and map position
CAMERAS = _c(255, 202, 40)  # the frustums of a log's other cameras (beside the selected one's, EGO)
EGO_RING = _c(96, 104, 116)  # the ring on the ground around the robot in Rerun's 3-D view
YAW_RATE = _c(142, 36, 170)
UNDECODED_POINT = _c(180, 180, 180)  # point-cloud colour where the frame's image does not decode

# -- labels ---------------------------------------------------------------------------------
UNKNOWN_LABEL = _c(158, 158, 158)  # a label value without a colour of its own
BEHAVIOR_COLORS = {
    "straight": _c(120, 144, 156),
    "turn_left": _c(255, 152, 0),
    "turn_right": _c(156, 39, 176),
    "stopped": _c(229, 57, 53),
    "reversing": _c(121, 85, 72),
}
ABNORMAL_COLORS = {
    "normal": _c(200, 230, 201),
    "spin_in_place": _c(244, 67, 54),
    "reversing": _c(121, 85, 72),
    "heading_flip": _c(233, 30, 99),
    "gps_jump": _c(33, 150, 243),
    "time_gap": _c(96, 125, 139),
}
#: the fleet report's lighting conditions
LIGHTING_COLORS = {"day": _h("#F2C14E"), "dusk": _h("#C2724B"), "night": _h("#2C3E73"), "unknown": _h("#9AA0A6")}
#: the fleet report's failure-rate line
FAILURE_RATE = _h("#C0392B")
KEEP_COLORS = {"kept": _c(67, 160, 71), "dropped": _c(189, 189, 189)}
CHECK_COLORS = {"agree": _c(129, 199, 132), "disagree": _c(229, 57, 53)}


def mix(a: Color, b: Color, t: float) -> Color:
    """The colour ``t`` of the way from ``a`` (t = 0) to ``b`` (t = 1), channel by channel in sRGB."""
    t = min(1.0, max(0.0, float(t)))
    return Color(a.red + (b.red - a.red) * t, a.green + (b.green - a.green) * t, a.blue + (b.blue - a.blue) * t)


def mode_colors(scores) -> list[Color]:
    """One colour per mode of a sample: the highest score :data:`BEST_MODE`, the others on the ramp
    :data:`MODE_RAMP_LOW` -> :data:`MODE_RAMP_HIGH` by score (min-max over the sample; ties with the best:
    the lower index is the best)."""
    return [BEST_MODE if t is None else mix(MODE_RAMP_LOW, MODE_RAMP_HIGH, t) for t in mode_ramp(scores)]


def label_color(table: dict[str, Color], value: str | None) -> Color:
    """The colour of a label value in one of the tables above (:data:`UNKNOWN_LABEL` when it has none)."""
    return table.get(value or "", UNKNOWN_LABEL)


# -- backgrounds, outlines, text -------------------------------------------------------------------
BLACK = _c(0, 0, 0)  # outlines under lines and markers
WHITE = _c(255, 255, 255)
VIEWER_BACKGROUND = _c(24, 26, 30)  # Rerun's 3-D world view
INSET_BACKGROUND = Color(0.07, 0.08, 0.1)  # bird's-eye insets and caption tags over the camera image
INSET_RING = _c(90, 90, 90)  # range rings of the clip's inset (the figure's are white, faint)
INSET_TEXT = _c(220, 220, 220)  # the clip inset's scale
TITLE_TEXT = _h("#212121")  # figure panel titles
MUTED_TEXT = _h("#616161")  # counts over the curation plot's bars
ALL_SAMPLES = _h("#90A4AE")  # curation plot: every sample
KEPT_SAMPLES = _h("#1E88E5")  # curation plot: the samples balancing kept
CLOSED_LOOP_SIDE = _h("#F4511E")  # distributions figure: what the closed loop hands the policy
LANE_BACKGROUND = _h("#E0E0E0")  # curation plot: a log's timeline lane
WEB_GRID = _c(62, 66, 74)  # the web UI's ground grid: cells
WEB_GRID_SECTION = _c(96, 102, 112)  # ... and every 5 m

# -- closed-loop drives (mimic closed-loop --failures, the closed_loop layers) ------------------------
ROUTE = _h("#263238")  # the route's polyline (dashed) and its waypoints' edges, over the figure's ground
ROUTE_ON_DARK = _h("#EA80FC")  # ... in the viewers' dark 3-D scenes (Rerun, the web UI)
WAYPOINT = _h("#FFFFFF")  # the route's waypoints
SAFE_PATH = _h("#AB47BC")  # the route shifted round the obstacles in the lane
DRIVEN_COLORMAP = "viridis"  # the driven path, coloured by time (a matplotlib colormap)
OUTCOME_FAILED = _h("#E53935")  # where a route ended without reaching its goal
OUTCOME_REACHED = _h("#43A047")  # ... where it reached it
PERSON = _h("#FF8A65")  # a person walking along the route
PERSON_CROSSING = _h("#D81B60")  # a person crossing it
OBSTACLE_COLORS = {  # the world's solids by collision kind (bird's-eye figure)
    "building": _h("#5D4037"),
    "vehicle": _h("#37474F"),
    "pole": _h("#212121"),
    "obstacle": _h("#FB8C00"),
}


# -- line widths -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RerunWidths:
    """Radii of Rerun's lines and points: ``_m`` metres in the 3-D world, ``_px`` camera-image pixels,
    ``_ui`` Rerun UI points."""

    odometry_m: float = 0.04
    ego_ring_m: float = 0.02
    gps_path_m: float = 0.03
    gps_fix_m: float = 0.15
    future_m: float = 0.06
    goal_m: float = 0.25
    cloud_point_m: float = 0.03
    expansion_recorded_m: float = 0.03
    expansion_path_m: float = 0.05
    future_px: float = 2.0
    future_mark_px: float = 4.0
    goal_px: float = 6.0
    map_path_ui: float = 2.0
    mode_m: float = 0.035  # the predicted modes in 3-D
    best_mode_m: float = 0.06
    mode_px: float = 1.2  # ... projected into the camera image
    best_mode_px: float = 2.2
    head_mode_m: float = 0.02  # each head's modes (many per sample)
    head_best_m: float = 0.045
    anchor_m: float = 0.012


@dataclass(frozen=True)
class PanelWidths:
    """matplotlib line widths (points) of the figures. Lines over the camera image scale with it:
    :meth:`over_image` is the truth line's width, the modes' are factors of it."""

    over_image_min: float = 1.2
    over_image_px_per_pt: float = 260.0  # one point of width per this many image pixels
    other_mode_factor: float = 0.8
    best_mode_factor: float = 1.1
    outline_extra: float = 1.6  # the dark outline under a line is this much wider
    marker_edge: float = 0.5
    inset_past: float = 1.2
    inset_other_mode: float = 0.9
    inset_best_mode: float = 1.5
    inset_truth: float = 1.6
    inset_ring: float = 0.4
    inset_goal_edge: float = 0.4
    frame: float = 0.6  # axes and inset spines
    legend_line: float = 2.0
    augmentation_path: float = 2.0  # recorded and recovery paths of the augmentation figure
    augmentation_seen_from_shift: float = 1.0  # the recorded path seen from the shifted pose
    augmentation_history: float = 3.0
    stats_zero_line: float = 0.6
    stats_lane: float = 6.0
    stats_legend: float = 5.0

    def over_image(self, image_width_px: int) -> float:
        """Width (points) of the truth line over an image ``image_width_px`` wide."""
        return max(self.over_image_min, image_width_px / self.over_image_px_per_pt)


@dataclass(frozen=True)
class ClipWidths:
    """OpenCV line thicknesses (pixels of the output video) of the clips."""

    min_thickness: int = 2
    outline_extra: int = 2  # the black outline under a line is this much thicker
    inset_path: int = 2
    inset_frame: int = 1
    inset_ring: int = 1
    text: int = 1

    def over_image(self, scale: float) -> int:
        """Thickness of the truth line over the camera image upscaled by ``scale``."""
        return max(self.min_thickness, int(round(2 * scale)))


@dataclass(frozen=True)
class WebWidths:
    """Sizes in the web UI's 3-D scene (viser), metres: line thicknesses, point sizes, the goal's radius."""

    path_m: float = 0.05
    future_m: float = 0.08
    mode_m: float = 0.04
    best_mode_m: float = 0.09
    anchor_m: float = 0.015
    whatif_m: float = 0.07
    cloud_point_m: float = 0.05
    goal_radius_m: float = 0.18
    frustum_m: float = 0.015
    waypoint_m: float = 0.25  # a closed-loop route's waypoints
    end_radius_m: float = 0.35  # where a closed-loop drive ended


RERUN = RerunWidths()
WEB = WebWidths()
PANEL = PanelWidths()
CLIP = ClipWidths()

#: matplotlib settings of every figure (fonts, resolution, tight bounding box).
MATPLOTLIB_RC = {
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.linewidth": PANEL.frame,
    "savefig.dpi": 200,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.04,
}
