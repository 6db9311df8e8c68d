"""Every Rerun layer, declared once: one :class:`Layer` record per layer in :data:`LAYERS`.

A record says what the layer is called and shows (``help``), whether it is on
by default, what data it needs (:class:`Need`), which function logs it
(``logger``, ``"module:function"``, imported only when the layer is logged),
the entity paths it writes and the blueprint views that show them
(:class:`View`). Everything else reads these records: ``mimic view --help``,
``--layers`` parsing, skipping what a log cannot fill, logging, the
blueprint. Adding a layer means adding a record here and its
``log_<layer>(rec, excerpt, opts) -> rows`` function.

No Rerun here (nor numpy): the CLI builds ``mimic view --help`` from these
records at start-up, which every ``mimic`` command pays for.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from mimic_viz.rerun import entities

# -- what a layer needs -----------------------------------------------------------------------


@dataclass(frozen=True)
class Need:
    """Data a layer cannot be drawn without: ``missing(excerpt)`` is why it is absent, or None."""

    name: str
    missing: Callable[[object], str | None]


def _camera(ex) -> str | None:
    return None if ex.log.has_camera else "the log has no camera"


def _other_cameras(ex) -> str | None:
    return None if len(ex.log.cameras) > 1 else "the log has one camera"


def _role(role: str, what: str, camera: bool = False) -> Callable[[object], str | None]:
    def missing(ex) -> str | None:
        ok = role in ex.log.roles and (ex.log.has_camera or not camera)
        return None if ok else f"the log has no {what}"

    return missing


def _trajectory(ex) -> str | None:
    roles = ex.log.roles
    return None if "odometry" in roles or "gps" in roles else "the log has no pose, odometry or GPS"


def _catalog(ex) -> str | None:
    return None if ex.has_catalog else "no --catalog given"


def _catalog_or_truth(ex) -> str | None:
    if ex.has_catalog or ex.has_truth_topic:
        return None
    from mimic_core.io.truth import TRUTH_TOPIC

    return f"no --catalog given and the log has no {TRUTH_TOPIC}"


def _predictions(ex) -> str | None:
    p = ex.policy_source
    if p is None or not p.has_predictions:
        return "no --predictions given"
    return None if p.has_log(str(ex.log.path)) else "the SAMPLES have no sample of this log"


def _horizon_heads(ex) -> str | None:
    p = ex.policy_source
    if p is None or not p.has_predictions:
        return "no --predictions given"
    return None if p.horizon_head_names else "the predictions have only final modes (no I, S, M, L or QF rows)"


def _errors(ex) -> str | None:
    p = ex.policy_source
    if p is None or not p.has_errors:
        return "no --per-sample or --predictions given"
    return None if p.errors_have_log(str(ex.log.path)) else "the per-sample errors have no sample of this log"


def _anchors(ex) -> str | None:
    p = ex.policy_source
    return None if p is not None and p.has_anchors else "no --anchors given"


def _closed_loop(ex) -> str | None:
    from mimic_viz.closed_loop import is_closed_loop_log

    return None if is_closed_loop_log(ex.log) else "the log is not a closed-loop drive (no /closed_loop/step)"


CAMERA = Need("camera", _camera)
OTHER_CAMERAS = Need("other cameras", _other_cameras)
DEPTH = Need("depth", _role("depth", "depth topic", camera=True))
SEMANTIC = Need("semantic", _role("semantic", "semantic topic", camera=True))
TRAJECTORY = Need("trajectory", _trajectory)
GPS = Need("gps", _role("gps", "GPS topic"))
CATALOG = Need("catalog", _catalog)
CATALOG_OR_TRUTH = Need("catalog or truth", _catalog_or_truth)
PREDICTIONS = Need("predictions", _predictions)
HORIZON_HEADS = Need("horizon heads", _horizon_heads)
ERRORS = Need("errors", _errors)
ANCHORS = Need("anchors", _anchors)
CLOSED_LOOP = Need("closed-loop steps", _closed_loop)

#: The policy's inputs a layer can be on by default with (see :attr:`Layer.default_with`), and their options.
INPUT_OPTIONS = {"predictions": "--predictions", "per_sample": "--per-sample", "anchors": "--anchors"}

# -- where a layer is shown ---------------------------------------------------------------------

#: The kinds of view the blueprint can build.
VIEW_KINDS = ("2d", "3d", "time_series", "state_timeline", "text_log", "map")
#: The blueprint's columns, left to right.
COLUMNS = ("left", "right")


@dataclass(frozen=True)
class View:
    """One view of the blueprint, shown when a layer in the recording names it.

    ``origin``: the entity path it shows (with everything below it, unless
    ``contents`` lists the paths). Placement: ``column`` (see :data:`COLUMNS`),
    ``row`` within the column (top first), ``position`` within the row (left
    first); ``tabs``: the views of this row are tabs instead of side by side.
    """

    title: str
    kind: str
    origin: str
    column: str
    row: int
    position: int = 0
    tabs: bool = False
    contents: tuple[str, ...] | None = None
    #: a 3-D view whose eye follows the robot (when the recording holds the pose layer)
    follow: bool = True
    #: a 3-D view that does not follow: where its eye is and looks, in its origin's frame (m); None: Rerun frames
    #: the view's contents itself
    eye: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None


CAMERA_VIEW = View(
    "Camera (fisheye)", "2d", entities.IMAGE, "left", 0, contents=(f"/{entities.IMAGE}", f"/{entities.IMAGE}/**")
)
#: the other cameras' frustums and images on the robot (each camera's own 2-D view: :func:`camera_views`)
#: its eye behind the robot's left shoulder, above it, so every mount, frustum and image is in sight
CAMERAS_VIEW = View(
    "Cameras on the robot",
    "3d",
    entities.EGO_CAMERAS,
    "left",
    1,
    2,
    follow=False,
    eye=((-3.6, 2.6, 2.6), (0.0, 0.0, 0.2)),
)
DEPTH_VIEW = View("Depth", "2d", entities.DEPTH, "left", 1, 0)
SEMANTIC_VIEW = View("Semantics", "2d", entities.SEMANTIC, "left", 1, 1)
EXPANSION_ORIGINAL_VIEW = View("Original", "2d", entities.EXPANSION_ORIGINAL, "left", 2, 0)
EXPANSION_PERTURBED_VIEW = View("Perturbed (holes)", "2d", entities.EXPANSION_PERTURBED, "left", 2, 1)
EXPANSION_RELIT_VIEW = View("Relit", "2d", entities.EXPANSION_RELIT, "left", 2, 2)
WORLD_VIEW = View("World (ENU, follows the robot)", "3d", entities.WORLD, "right", 0)
MOTION_VIEW = View("Speed and yaw rate", "time_series", f"{entities.SERIES}/motion", "right", 1, 0)
GPS_SERIES_VIEW = View("GPS - odometry (m)", "time_series", f"{entities.SERIES}/gps", "right", 1, 1)
LABELS_VIEW = View("Labels: curated vs truth", "state_timeline", entities.LABELS, "right", 2, 0, tabs=True)
LABEL_LOG_VIEW = View("Label log", "text_log", entities.LABEL_LOG, "right", 2, 1, tabs=True)
MAP_VIEW = View("Map", "map", entities.MAP, "right", 3)
CLOSED_LOOP_LOG_VIEW = View(
    "Closed loop: outcome and interventions", "text_log", entities.CLOSED_LOOP_LOG, "right", 2, 2, tabs=True
)
ERRORS_VIEW = View(
    "Policy errors per sample (minADE/minFDE_1s m; TP 1 = hit)", "time_series", entities.ERRORS, "left", 3
)


def camera_views(names) -> list[View]:
    """A 2-D view of each of the log's other cameras (``names``), beside the selected camera's."""
    return [
        View(f"Camera {name}", "2d", entities.camera_entity(name), "left", 0, position=i + 1)
        for i, name in enumerate(names)
    ]


# -- the layers ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Layer:
    """One layer of a recording (see the module docstring).

    ``default_with``: inputs (keys of :data:`INPUT_OPTIONS`) any of which,
    when given, puts the layer among the defaults (a layer off by default
    that is worth seeing whenever its files are given).
    """

    name: str
    help: str
    default: bool
    needs: tuple[Need, ...]
    logger: str
    entities: tuple[str, ...]
    views: tuple[View, ...]
    default_with: tuple[str, ...] = ()

    @property
    def default_label(self) -> str:
        """``default``, ``opt-in``, or ``default with --predictions`` (the help's word for when it is on)."""
        if self.default:
            return "default"
        if self.default_with:
            return "default with " + " or ".join(INPUT_OPTIONS[i] for i in self.default_with)
        return "opt-in"

    def missing(self, excerpt) -> str | None:
        """Why ``excerpt`` cannot fill this layer (the first need it lacks), or None."""
        for need in self.needs:
            why = need.missing(excerpt)
            if why:
                return why
        return None

    def log_function(self) -> Callable:
        """The function that logs this layer, ``(rec, excerpt, opts) -> rows``, imported now."""
        module, _, function = self.logger.partition(":")
        return getattr(importlib.import_module(module), function)


_LAYERS = "mimic_viz.rerun.layers"
_POLICY = "mimic_viz.rerun.policy"

LAYERS: dict[str, Layer] = {
    layer.name: layer
    for layer in (
        Layer(
            "image",
            "the camera stream (encoded JPEG, passed through)",
            True,
            (CAMERA,),
            f"{_LAYERS}:log_image",
            (entities.IMAGE,),
            (CAMERA_VIEW,),
        ),
        Layer(
            "cameras",
            "the log's other cameras (beside the selected one): mount, frustum and frames of each",
            True,
            (OTHER_CAMERAS,),
            f"{_LAYERS}:log_cameras",
            (entities.EGO_CAMERAS,),
            (CAMERAS_VIEW,),
        ),
        Layer(
            "depth",
            "metric depth per frame (16-bit PNG millimetres)",
            True,
            (DEPTH,),
            f"{_LAYERS}:log_depth",
            (entities.DEPTH,),
            (DEPTH_VIEW,),
        ),
        Layer(
            "semantic",
            "semantic classes per frame",
            True,
            (SEMANTIC,),
            f"{_LAYERS}:log_semantic",
            (entities.SEMANTIC,),
            (SEMANTIC_VIEW,),
        ),
        Layer(
            "pose",
            "robot pose, body, camera frustum and odometry path (3-D)",
            True,
            (TRAJECTORY,),
            f"{_LAYERS}:log_pose",
            (
                entities.WORLD,
                entities.EGO,
                entities.EGO_BODY,
                entities.EGO_RING,
                entities.EGO_CAMERA,
                entities.PATH_ODOMETRY,
            ),
            (WORLD_VIEW,),
        ),
        Layer(
            "gps",
            "GPS path and fixes, GPS-odometry disagreement",
            True,
            (GPS,),
            f"{_LAYERS}:log_gps",
            (entities.WORLD, entities.PATH_GPS, entities.GPS_FIX, entities.GPS_ERROR),
            (WORLD_VIEW, GPS_SERIES_VIEW),
        ),
        Layer(
            "future",
            "ground-truth future (8 s) in 3-D and projected into the fisheye",
            True,
            (CAMERA, TRAJECTORY),
            f"{_LAYERS}:log_future",
            (entities.FUTURE, entities.IMAGE_FUTURE, entities.IMAGE_FUTURE_MARKS),
            (CAMERA_VIEW, WORLD_VIEW),
        ),
        Layer(
            "cloud",
            "coloured point cloud from depth, every few frames",
            True,
            (DEPTH,),
            f"{_LAYERS}:log_cloud",
            (entities.CLOUD,),
            (WORLD_VIEW,),
        ),
        Layer(
            "series",
            "speed and yaw rate",
            True,
            (TRAJECTORY,),
            f"{_LAYERS}:log_series",
            (entities.SPEED, entities.YAW_RATE),
            (MOTION_VIEW,),
        ),
        Layer(
            "labels",
            "curation labels and simulator truth as lanes and text",
            True,
            (CATALOG_OR_TRUTH,),
            f"{_LAYERS}:log_labels",
            (
                entities.CURATED_BEHAVIOR,
                entities.CURATED_ABNORMAL,
                entities.CURATED_KEEP,
                entities.TRUTH_BEHAVIOR,
                entities.TRUTH_ABNORMAL,
                entities.CHECK_BEHAVIOR,
                entities.CHECK_ABNORMAL,
                entities.LABEL_LOG,
            ),
            (LABELS_VIEW, LABEL_LOG_VIEW),
        ),
        Layer(
            "goal",
            "the catalog's goal point, in 3-D and in the image",
            True,
            (CATALOG,),
            f"{_LAYERS}:log_goal",
            (entities.GOAL, entities.IMAGE_GOAL),
            (CAMERA_VIEW, WORLD_VIEW),
        ),
        Layer(
            "map",
            "GPS on a map (the viewer needs internet map tiles)",
            False,
            (GPS,),
            f"{_LAYERS}:log_map",
            (entities.MAP_PATH, entities.MAP_EGO),
            (MAP_VIEW,),
        ),
        Layer(
            "expansion",
            "perturbed windows: shifted paths, recovery labels, synthesised views with holes, relit (slow)",
            False,
            (CAMERA,),
            "mimic_viz.rerun.expansion:log_expansion",
            (
                entities.EXPANSION_ORIGINAL,
                entities.EXPANSION_PERTURBED,
                entities.EXPANSION_HOLES,
                entities.EXPANSION_RELIT,
                entities.EXPANSION_RECORDED_PATH,
                entities.EXPANSION_PERTURBED_PATH,
                entities.EXPANSION_LABEL_PATH,
            ),
            (EXPANSION_ORIGINAL_VIEW, EXPANSION_PERTURBED_VIEW, EXPANSION_RELIT_VIEW, WORLD_VIEW),
        ),
        Layer(
            "modes",
            "the policy's final modes at each sample, in 3-D and projected into the fisheye (best green, "
            "the others by score)",
            False,
            (PREDICTIONS, TRAJECTORY),
            f"{_POLICY}:log_modes",
            (entities.MODES, entities.IMAGE_MODES),
            (CAMERA_VIEW, WORLD_VIEW),
            default_with=("predictions",),
        ),
        Layer(
            "heads",
            "each horizon head's modes (I, S, M, L, QF), one entity per head",
            False,
            (PREDICTIONS, HORIZON_HEADS, TRAJECTORY),
            f"{_POLICY}:log_heads",
            tuple(entities.HEAD_MODES.values()),
            (WORLD_VIEW,),
        ),
        Layer(
            "anchors",
            "each horizon's anchor set (ego frame), drawn at the current pose, one entity per head",
            False,
            (ANCHORS, TRAJECTORY),
            f"{_POLICY}:log_anchors",
            (entities.ANCHORS, *entities.HEAD_ANCHORS.values()),
            (WORLD_VIEW,),
            default_with=("anchors",),
        ),
        Layer(
            "errors",
            "minADE_1s, minFDE_1s and the mAP true positive of every sample as time series",
            False,
            (ERRORS,),
            f"{_POLICY}:log_errors",
            (entities.ERROR_MIN_ADE, entities.ERROR_MIN_FDE, entities.ERROR_TP),
            (ERRORS_VIEW,),
            default_with=("predictions", "per_sample"),
        ),
        Layer(
            "closed_loop",
            "a closed-loop drive's policy steps (mimic closed-loop --save-logs): every step's final "
            "modes in 3-D and in the fisheye (the one followed green), the goal, the route, its waypoints and safe "
            "path, the people, and the outcome as text",
            True,
            (CLOSED_LOOP, TRAJECTORY),
            "mimic_viz.rerun.closed_loop:log_closed_loop",
            (
                entities.CLOSED_LOOP_MODES,
                entities.CLOSED_LOOP_GOAL,
                entities.CLOSED_LOOP_ROUTE,
                entities.CLOSED_LOOP_WAYPOINTS,
                entities.CLOSED_LOOP_SAFE_PATH,
                entities.CLOSED_LOOP_PEOPLE,
                entities.CLOSED_LOOP_END,
                entities.IMAGE_CLOSED_LOOP_MODES,
                entities.IMAGE_CLOSED_LOOP_GOAL,
                entities.CLOSED_LOOP_LOG,
            ),
            (CAMERA_VIEW, WORLD_VIEW, CLOSED_LOOP_LOG_VIEW),
        ),
    )
}


def default_layers(given=frozenset()) -> tuple[str, ...]:
    """The layers ``mimic view`` logs without ``--layers``; ``given``: the inputs given (see :data:`INPUT_OPTIONS`)."""
    given = set(given)
    return tuple(name for name, layer in LAYERS.items() if layer.default or given & set(layer.default_with))


def available_layers(excerpt, layers) -> tuple[tuple[str, ...], dict[str, str]]:
    """Split requested layer names into those ``excerpt`` can fill and those skipped (name -> why)."""
    ok, skipped = [], {}
    for name in layers:
        why = LAYERS[name].missing(excerpt)
        if why:
            skipped[name] = why
        else:
            ok.append(name)
    return tuple(ok), skipped


def views_of(layers) -> list[View]:
    """The views that show ``layers`` (names), each once, in the order the layers name them."""
    return list(dict.fromkeys(view for name in layers for view in LAYERS[name].views))


def layers_help() -> str:
    """The layers paragraph of ``mimic view --help``."""
    return "Layers: " + "; ".join(f"{n} ({layer.default_label}): {layer.help}" for n, layer in LAYERS.items()) + "."
