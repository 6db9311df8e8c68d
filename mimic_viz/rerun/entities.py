"""Where every layer puts its data: entity paths and the semantic class table.

One place for the paths the layers write and the registry's records and views
name (:mod:`.registry`), so a layer and its view can never drift apart.
"""

from __future__ import annotations

from mimic_core.semantics import CLASSES

# -- camera (2-D) --------------------------------------------------------------
CAMERA = "camera"
IMAGE = "camera/image"  # EncodedImage, the JPEG as stored
IMAGE_FUTURE = "camera/image/future"  # LineStrips2D, ground-truth future projected
IMAGE_FUTURE_MARKS = "camera/image/future_marks"  # Points2D at 1, 2, 4, 8 s
IMAGE_GOAL = "camera/image/goal"  # Points2D, the catalog's goal projected
DEPTH = "camera/depth"  # EncodedDepthImage: 16-bit PNG, millimetres
SEMANTIC = "camera/semantic"  # SegmentationImage (+ static AnnotationContext)

# -- world (3-D, ENU, z up) -------------------------------------------------------
WORLD = "world"
EGO = "world/ego"  # Transform3D per pose sample
EGO_BODY = "world/ego/body"  # Boxes3D, static
#: LineStrips3D, static: a ring on the ground around the robot (scale); the 3-D view's eye tracks it
EGO_RING = "world/ego/ring"
EGO_CAMERA = "world/ego/camera"  # Transform3D (mount) + Pinhole frustum, static
#: the log's other cameras (beside the selected one): per camera NAME, ``EGO_CAMERAS/NAME`` holds its mount
#: (Transform3D) and frustum (Pinhole), static, and ``EGO_CAMERAS/NAME/image`` its frames (EncodedImage)
EGO_CAMERAS = "world/ego/cameras"


def camera_entity(name: str) -> str:
    """The entity of another camera ``name`` (see :data:`EGO_CAMERAS`)."""
    return f"{EGO_CAMERAS}/{name}"


PATH_ODOMETRY = "world/path/odometry"  # LineStrips3D, static
PATH_GPS = "world/path/gps"  # LineStrips3D, static
GPS_FIX = "world/gps"  # Points3D per fix
FUTURE = "world/future"  # LineStrips3D per frame
GOAL = "world/goal"  # Points3D per catalog sample
CLOUD = "world/cloud"  # Points3D every few frames, from depth

# -- map (WGS84) -----------------------------------------------------------------
MAP = "map"
MAP_PATH = "map/path"
MAP_EGO = "map/ego"

# -- series and labels -------------------------------------------------------------
SERIES = "series"
SPEED = "series/motion/speed"
YAW_RATE = "series/motion/yaw_rate"
GPS_ERROR = "series/gps/odometry_disagreement"
LABELS = "labels"
CURATED_BEHAVIOR = "labels/curated/behavior"
CURATED_ABNORMAL = "labels/curated/abnormal"
CURATED_KEEP = "labels/curated/keep"
TRUTH_BEHAVIOR = "labels/truth/behavior"
TRUTH_ABNORMAL = "labels/truth/abnormal"
CHECK_BEHAVIOR = "labels/check/behavior"
CHECK_ABNORMAL = "labels/check/abnormal"
LABEL_LOG = "text/labels"  # TextLog: label changes and disagreements
#: TextLog: moments a recording was made for (a failure's frame, ``mimic failures --out``): one dot each on
#: its row of the time panel, where the viewer cannot be told to open
MARKS = "text/marks"

# -- expansion: perturbed windows beside the recorded ones ---------------------------
EXPANSION = "expansion"
EXPANSION_ORIGINAL = "expansion/original"  # Image: the current history frame at the output size
EXPANSION_PERTURBED = "expansion/perturbed"  # Image: the view synthesised from the shifted pose
EXPANSION_HOLES = "expansion/perturbed/holes"  # SegmentationImage: 1 = filled, 2 = still empty
EXPANSION_RELIT = "expansion/relit"  # Image: the perturbed view relit
EXPANSION_RECORDED_PATH = "world/expansion/recorded"  # LineStrips3D: the window's recorded path
EXPANSION_PERTURBED_PATH = "world/expansion/perturbed"  # LineStrips3D: its shifted history
EXPANSION_LABEL_PATH = "world/expansion/label"  # LineStrips3D: the recovery label

# -- the policy: its predictions, anchors and errors ------------------------------------
MODES = "world/modes"  # LineStrips3D per sample: the final modes, world frame
IMAGE_MODES = "camera/image/modes"  # LineStrips2D per sample: the final modes projected
HEADS = "world/heads"
#: LineStrips3D per sample: each horizon head's modes, one entity per head (toggled one by one)
HEAD_MODES = {h: f"{HEADS}/{h}" for h in ("I", "S", "M", "L", "QF")}
ANCHORS = "world/anchors"  # Transform3D per pose sample: follows the robot
#: LineStrips3D, static, ego frame under ANCHORS: each head's anchor set
HEAD_ANCHORS = {h: f"{ANCHORS}/{h}" for h in ("I", "S", "M", "L")}
ERRORS = "series/errors"
ERROR_MIN_ADE = "series/errors/minADE_1s"  # Scalars per sample, m
ERROR_MIN_FDE = "series/errors/minFDE_1s"  # Scalars per sample, m
ERROR_TP = "series/errors/tp_1s"  # Scalars per sample: 1 a true positive within 1 m at 1 s, 0 none

# -- a closed-loop drive (mimic closed-loop --save-logs): the policy's steps, the route, the outcome ------------
CLOSED_LOOP = "world/closed_loop"
CLOSED_LOOP_MODES = "world/closed_loop/modes"  # LineStrips3D per step: every final mode, the one followed green
CLOSED_LOOP_GOAL = "world/closed_loop/goal"  # Points3D per step: the waypoint the policy headed for
CLOSED_LOOP_ROUTE = "world/closed_loop/route"  # LineStrips3D, static: the route's polyline
CLOSED_LOOP_WAYPOINTS = "world/closed_loop/waypoints"  # Points3D, static
CLOSED_LOOP_SAFE_PATH = "world/closed_loop/safe_path"  # LineStrips3D, static: the route round the obstacles
CLOSED_LOOP_PEOPLE = "world/closed_loop/people"  # Points3D per step: the world's people
CLOSED_LOOP_END = "world/closed_loop/end"  # Points3D at the route's end, labelled with the outcome
IMAGE_CLOSED_LOOP_MODES = "camera/image/closed_loop/modes"  # LineStrips2D per step: the modes projected
IMAGE_CLOSED_LOOP_GOAL = "camera/image/closed_loop/goal"  # Points2D per step: the goal projected
CLOSED_LOOP_LOG = "text/closed_loop"  # TextLog: interventions and the outcome

#: Coco semantic classes: id -> (name, RGB), from the one class table.
SEMANTIC_CLASSES = {c.id: (c.name, c.color) for c in CLASSES}
