"""Run in the LeRobot environment (lerobot_env.py): read a dataset folder with LeRobot's own LeRobotDataset and
dump every frame it serves to an .npz, for the test to compare with the catalog and the log (the first camera's
frames as ``images``, every other camera's as ``images:<video key>``).

    python read_with_lerobot.py DATASET_DIR OUT.npz

Offline (HF_HUB_OFFLINE=1): the folder is given as ``root``, and LeRobot must find everything in it.
Decodes the video with LeRobot's "pyav" backend (torchvision's PyAV VideoReader), the one it falls back to
without torchcodec.
"""

from __future__ import annotations

import json
import os
import sys

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata  # noqa: E402
from lerobot.datasets.video_utils import get_safe_default_codec  # noqa: E402


def main(root: str, out: str) -> None:
    meta = LeRobotDatasetMetadata("local/mimic", root=root)
    ds = LeRobotDataset("local/mimic", root=root, video_backend="pyav")
    keys = ds.meta.video_keys
    rows: dict[str, list] = {
        k: []
        for k in (
            "episode_index",
            "frame_index",
            "index",
            "task_index",
            "timestamp",
            "observation.state",
            "observation.goal",
            "action",
            "action_valid",
            "is_corrective",
            "t_ns",
        )
    }
    images, tasks, behaviors = [], [], []
    others: dict[str, list] = {k: [] for k in keys[1:]}  # every other camera's frames, as images
    for i in range(len(ds)):
        item = ds[i]
        for k in rows:
            v = item[k]
            rows[k].append(v.numpy() if isinstance(v, torch.Tensor) else np.asarray(v))
        img = item[keys[0]]  # (3, H, W) float32 in [0, 1]
        images.append(np.round(img.numpy().transpose(1, 2, 0) * 255).astype(np.uint8))
        for k, got in others.items():
            got.append(np.round(item[k].numpy().transpose(1, 2, 0) * 255).astype(np.uint8))
        tasks.append(item["task"])
        behaviors.append(item["behavior"])
    # a history window, as a policy reads one: the frames 0.4 and 0.2 s before each probed item, and padding
    hist = LeRobotDataset("local/mimic", root=root, video_backend="pyav", delta_timestamps={keys[0]: [-0.4, -0.2, 0.0]})
    probe = [0, 1, 5, len(ds) - 1]
    hist_images, hist_pad = [], []
    for i in probe:
        item = hist[i]
        hist_images.append(np.round(item[keys[0]].numpy().transpose(0, 2, 3, 1) * 255).astype(np.uint8))
        hist_pad.append(item[f"{keys[0]}_is_pad"].numpy())
    summary = {
        "fps": ds.fps,
        "num_episodes": ds.num_episodes,
        "num_frames": ds.num_frames,
        "video_keys": keys,
        "features": sorted(ds.features),
        "codebase_version": meta.info["codebase_version"],
        "default_decoder": get_safe_default_codec(),
        "episode_lengths": [int(x) for x in ds.meta.episodes["length"]],
        "episode_tasks": [list(x) for x in ds.meta.episodes["tasks"]],
        "tasks": list(ds.meta.tasks.index),
        "stats_keys": sorted(ds.meta.stats),
        "state_mean": np.asarray(ds.meta.stats["observation.state"]["mean"]).tolist(),
        "image_mean_shape": list(np.asarray(ds.meta.stats[keys[0]]["mean"]).shape),
    }
    np.savez_compressed(
        out,
        images=np.stack(images),
        task=np.array(tasks),
        behavior=np.array(behaviors),
        summary=np.array(json.dumps(summary)),
        hist_probe=np.array(probe),
        hist_images=np.stack(hist_images),
        hist_pad=np.stack(hist_pad),
        **{f"images:{k}": np.stack(v) for k, v in others.items()},
        **{k: np.stack(v) for k, v in rows.items()},
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
