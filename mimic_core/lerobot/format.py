"""The LeRobotDataset v3.0 layout as the toolkit writes and reads it (see docs/lerobot.md).

A dataset is a folder::

    meta/info.json                                   fps, features (dtype, shape, names), paths, totals, splits
    meta/stats.json                                  min, max, mean, std, count, q01..q99 per feature
    meta/tasks.parquet                               the task texts (index ``task``) and their ``task_index``
    meta/episodes/chunk-000/file-000.parquet         one row per episode: length, tasks, where its rows and
                                                     video are, its own stats (``stats/<feature>/<stat>``)
    data/chunk-CCC/file-FFF.parquet                  one row per frame
    videos/<video key>/chunk-CCC/file-FFF.mp4        a camera, one file per episode (H.264, yuv420p); one
                                                     video key per camera

The names here are those of LeRobot 0.4.4's ``lerobot.datasets.utils``, whose reader the test suite opens
the export with.
"""

from __future__ import annotations

import os
from pathlib import Path

#: the format version LeRobot 0.4.x reads (``meta/info.json`` ``codebase_version``)
CODEBASE_VERSION = "v3.0"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_DIR = "meta/episodes"
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
EPISODES_PATH = EPISODES_DIR + "/" + CHUNK_FILE + ".parquet"
DATA_PATH = "data/" + CHUNK_FILE + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE + ".mp4"
#: files per chunk folder, and the size a data file grows to before the next one (LeRobot's defaults)
CHUNKS_SIZE = 1000
DATA_FILES_SIZE_MB = 100
VIDEO_FILES_SIZE_MB = 200
#: the stats LeRobot keeps per feature (``compute_stats.get_feature_stats``), quantiles as q01 .. q99
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
STAT_NAMES = ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99")
#: the per-frame bookkeeping columns every LeRobot dataset has
DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
#: the video key prefix of a camera
IMAGES_PREFIX = "observation.images."
#: the feature name of a log's camera whose topic names none
DEFAULT_CAMERA = "front"
#: with several cameras, per other camera NAME: ``log_frame.NAME`` (its frame's number in its stream) and
#: ``camera_dt_ms.NAME`` (its frame's time minus the row's ``t_ns``, ms)
LOG_FRAME_PREFIX = "log_frame."
CAMERA_DT_PREFIX = "camera_dt_ms."
STATE_KEY = "observation.state"
GOAL_KEY = "observation.goal"
ACTION_KEY = "action"
ACTION_VALID_KEY = "action_valid"
#: observation.state: what each of its 5 numbers is (the units are in the names)
STATE_NAMES = ("v_mps", "w_radps", "x_m", "y_m", "yaw_rad")
#: observation.goal: the catalog's goal in the frame's ego frame
GOAL_NAMES = ("goal_d_m", "goal_cos", "goal_sin")
#: the task text of a frame, by the catalog's behaviour over the next 4 s
TASKS = {
    "straight": "drive to the goal, going straight",
    "turn_left": "drive to the goal, turning left",
    "turn_right": "drive to the goal, turning right",
    "stopped": "drive to the goal, stopped",
    "reversing": "drive to the goal, reversing",
}
#: the task of a frame whose behaviour is unknown (no catalog row near it)
DEFAULT_TASK = "drive to the goal"


def action_names(steps: int, step_s: float) -> list[str]:
    """The names of the flattened future: ``x_m@+0.2s, y_m@+0.2s, yaw_rad@+0.2s, x_m@+0.4s, ...``."""
    out = []
    for k in range(1, steps + 1):
        at = f"@+{k * step_s:g}s"
        out += [f"x_m{at}", f"y_m{at}", f"yaw_rad{at}"]
    return out


def video_key(camera: str) -> str:
    """The video feature of a camera name: ``observation.images.<camera>``."""
    return IMAGES_PREFIX + camera


def is_lerobot_folder(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a folder holding ``meta/info.json`` (a LeRobot dataset's, by its layout)."""
    p = Path(path)
    return p.is_dir() and (p / INFO_PATH).is_file()


def camera_of_key(key: str) -> str:
    """The camera name of a video feature: ``observation.images.left`` -> ``left`` (another key as it is)."""
    return key[len(IMAGES_PREFIX) :] if key.startswith(IMAGES_PREFIX) else key
