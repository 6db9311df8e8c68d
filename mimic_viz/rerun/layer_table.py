"""Names, help and default of every Rerun layer, without importing Rerun.

The CLI builds ``mimic view --help`` from this table at start-up, so every
``mimic`` command would otherwise pay Rerun's import (about 0.4 s). The
functions that log each layer are attached in :mod:`.layers`.
"""

#: (name, help, on by default)
LAYER_TABLE: tuple[tuple[str, str, bool], ...] = (
    ("image", "the camera stream (encoded JPEG, passed through)", True),
    ("depth", "metric depth per frame", True),
    ("semantic", "semantic classes per frame", True),
    ("pose", "robot pose, body, camera frustum and odometry path (3-D)", True),
    ("gps", "GPS path and fixes, GPS-odometry disagreement", True),
    ("future", "ground-truth future (8 s) in 3-D and projected into the fisheye", True),
    ("cloud", "coloured point cloud from depth, every few frames", True),
    ("series", "speed and yaw rate", True),
    ("labels", "curation labels and simulator truth as lanes and text", True),
    ("goal", "the catalog's goal point, in 3-D and in the image", True),
    ("map", "GPS on a map (the viewer needs internet map tiles)", False),
    ("expansion", "perturbed windows: shifted paths, recovery labels, synthesised views with holes, relit (slow)",
     False),
)
