"""Where every layer puts its data: entity paths, timelines, colours, class tables.

One place for the names the layers write and the blueprint reads, so a layer
and its view can never drift apart.
"""

from __future__ import annotations

#: Timelines of every recording: camera frame number and the log's own clock.
FRAME_TIMELINE = "frame"
TIME_TIMELINE = "log_time"

# -- camera (2-D) --------------------------------------------------------------
CAMERA = "camera"
IMAGE = "camera/image"  # EncodedImage, the JPEG as stored
IMAGE_FUTURE = "camera/image/future"  # LineStrips2D, ground-truth future projected
IMAGE_FUTURE_MARKS = "camera/image/future_marks"  # Points2D at 1, 2, 4, 8 s
IMAGE_GOAL = "camera/image/goal"  # Points2D, the catalog's goal projected
DEPTH = "camera/depth"  # DepthImage
SEMANTIC = "camera/semantic"  # SegmentationImage (+ static AnnotationContext)

# -- world (3-D, ENU, z up) -------------------------------------------------------
WORLD = "world"
EGO = "world/ego"  # Transform3D per pose sample
EGO_BODY = "world/ego/body"  # Boxes3D, static
EGO_CAMERA = "world/ego/camera"  # Transform3D (mount) + Pinhole frustum, static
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

# -- colours (RGB), shared with the figures ------------------------------------------
BEHAVIOR_COLORS = {
    "straight": (120, 144, 156),
    "turn_left": (255, 152, 0),
    "turn_right": (156, 39, 176),
    "stopped": (229, 57, 53),
    "reversing": (121, 85, 72),
}
ABNORMAL_COLORS = {
    "normal": (200, 230, 201),
    "spin_in_place": (244, 67, 54),
    "reversing": (121, 85, 72),
    "heading_flip": (233, 30, 99),
    "gps_jump": (33, 150, 243),
    "time_gap": (96, 125, 139),
}
KEEP_COLORS = {"kept": (67, 160, 71), "dropped": (189, 189, 189)}
CHECK_COLORS = {"agree": (129, 199, 132), "disagree": (229, 57, 53)}
TRUTH_FUTURE_COLOR = (255, 214, 0)  # ground-truth future line (yellow, visible on grey pavement)
GOAL_COLOR = (0, 229, 255)
ODOMETRY_COLOR = (30, 136, 229)
GPS_COLOR = (255, 112, 67)
EGO_COLOR = (38, 198, 218)

#: Coco semantic classes (docs/log-layout.md): id -> (name, RGB).
SEMANTIC_CLASSES = {
    0: ("UNKNOWN", (0, 0, 0)),
    1: ("EGO_OCCLUSION", (60, 60, 60)),
    2: ("ACTOR_PERSON", (220, 20, 60)),
    3: ("ACTOR_RIDER", (255, 0, 0)),
    4: ("ACTOR_VEHICLE", (0, 0, 142)),
    6: ("GROUND_CURB", (196, 196, 196)),
    7: ("GROUND_CROSSWALK", (255, 255, 255)),
    8: ("GROUND_DRIVEWAY", (170, 120, 50)),
    9: ("GROUND_NATURAL", (107, 142, 35)),
    10: ("GROUND_SIDEWALK", (244, 35, 232)),
    11: ("GROUND_ROAD", (128, 64, 128)),
    12: ("GROUND_ROAD_GUTTER", (90, 40, 90)),
    14: ("OBJECT_TRAFFIC_LIGHT", (250, 170, 30)),
    15: ("OBJECT_OBSTACLE", (220, 220, 0)),
    16: ("OBJECT_FOD", (255, 128, 0)),
    17: ("VEGETATION_OBSTACLE", (0, 160, 0)),
    19: ("STATIC_STRUCTURE", (70, 70, 70)),
    20: ("SKY", (70, 130, 180)),
}
