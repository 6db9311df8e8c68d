"""A LeRobotDataset v3.0 folder read without LeRobot: its metadata and rows with pyarrow / polars, its videos
with PyAV. What ``mimic info`` and ``mimic view`` show of a dataset (any v3.0 dataset, the toolkit's exports
and others: episodes play the part of logs).

Bad input is one line naming the file: a folder without ``meta/info.json``, an ``info.json`` that is not
JSON or of another ``codebase_version``, missing episode files, a missing video file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from functools import cached_property
from pathlib import Path

import numpy as np
import polars as pl

from mimic_core.errors import LogError
from mimic_core.lerobot import format as fmt
from mimic_core.lerobot.video import decode_video


def open_lerobot(path: str | os.PathLike) -> LeRobotFolder:
    """A LeRobot dataset folder, its metadata read and checked (LogError naming the file otherwise)."""
    return LeRobotFolder(path)


class LeRobotFolder:
    """One LeRobotDataset v3.0 folder: ``info`` (meta/info.json), ``episodes`` (the episodes' rows, without
    their stats), ``tasks`` (task texts by task_index), an episode's ``rows`` and ``images``."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        info_path = self.path / fmt.INFO_PATH
        if not self.path.is_dir():
            raise LogError(self.path, "not a folder (a LeRobot dataset is a folder with meta/info.json)")
        if not info_path.is_file():
            raise LogError(self.path, "not a LeRobot dataset (no meta/info.json) and not a log")
        try:
            info = json.loads(info_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise LogError(info_path, f"not JSON ({e})") from None
        if not isinstance(info, dict):
            raise LogError(info_path, "not a LeRobot info.json (not a JSON object)")
        version = str(info.get("codebase_version"))
        if not version.startswith("v3."):
            raise LogError(
                info_path, f"codebase_version {version}: only LeRobot's v3.0 layout is read (LeRobot 0.4 and later)"
            )
        for k in ("fps", "features", "data_path"):
            if k not in info:
                raise LogError(info_path, f"not a LeRobot info.json (no {k!r})")
        self.info: dict = info

    # -- metadata -----------------------------------------------------------------------------------------
    @property
    def fps(self) -> float:
        return float(self.info["fps"])

    @property
    def features(self) -> dict[str, dict]:
        return dict(self.info["features"])

    @property
    def video_keys(self) -> list[str]:
        """The video features (one per camera), in info.json's order (the toolkit's: the selected camera first)."""
        return [k for k, f in self.features.items() if f.get("dtype") == "video"]

    @cached_property
    def episodes(self) -> pl.DataFrame:
        """One row per episode (``stats/...`` columns left out), by ``episode_index``."""
        files = sorted((self.path / fmt.EPISODES_DIR).glob("*/*.parquet"))
        if not files:
            raise LogError(self.path / fmt.EPISODES_DIR, "no episode files (chunk-*/file-*.parquet)")
        frames = []
        for f in files:
            try:
                frames.append(pl.read_parquet(f, columns=_non_stats_columns(f)))
            except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
                raise LogError(f, f"not a parquet file ({type(e).__name__})") from None
        eps = pl.concat(frames, how="diagonal_relaxed").sort("episode_index")
        for c in ("episode_index", "length", "dataset_from_index", "dataset_to_index"):
            if c not in eps.columns:
                raise LogError(files[0], f"not LeRobot episodes (no column {c!r})")
        return eps

    @cached_property
    def tasks(self) -> list[str]:
        """The task texts, by task_index ([] without meta/tasks.parquet)."""
        p = self.path / fmt.TASKS_PATH
        if not p.is_file():
            return []
        try:
            t = pl.read_parquet(p)
        except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
            raise LogError(p, f"not a parquet file ({type(e).__name__})") from None
        text = next((c for c in ("task", "__index_level_0__") if c in t.columns), None)
        if text is None or "task_index" not in t.columns:
            raise LogError(p, "not LeRobot tasks (no task and task_index columns)")
        return [s for _, s in sorted(zip(t["task_index"].to_list(), t[text].to_list(), strict=True))]

    def episode(self, index: int) -> dict:
        """The episode's row; LogError when there is none of that index."""
        e = self.episodes.filter(pl.col("episode_index") == index)
        if not e.height:
            n = self.episodes.height
            raise LogError(self.path, f"no episode {index} (the dataset has {n}: 0 to {n - 1})")
        return e.row(0, named=True)

    # -- content ------------------------------------------------------------------------------------------
    def rows(self, index: int) -> pl.DataFrame:
        """The frame rows of episode ``index`` (every non-video feature), in frame order."""
        ep = self.episode(index)
        chunk, file = ep.get("data/chunk_index", 0), ep.get("data/file_index", 0)
        p = self.path / self.info["data_path"].format(chunk_index=chunk, file_index=file)
        if not p.is_file():
            raise LogError(p, f"missing data file (episode {index})")
        try:
            df = pl.read_parquet(p)
        except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
            raise LogError(p, f"not a parquet file ({type(e).__name__})") from None
        return df.filter(pl.col("episode_index") == index).sort("frame_index")

    def video_path(self, index: int, key: str) -> Path:
        """The video file of episode ``index``'s camera ``key``; LogError naming it when it is missing."""
        ep = self.episode(index)
        template = self.info.get("video_path") or fmt.VIDEO_PATH
        p = self.path / template.format(
            video_key=key,
            chunk_index=ep.get(f"videos/{key}/chunk_index", 0),
            file_index=ep.get(f"videos/{key}/file_index", 0),
        )
        if not p.is_file():
            raise LogError(p, f"missing video file (episode {index}, {key})")
        return p

    def images(self, index: int, key: str) -> Iterator[tuple[float, np.ndarray]]:
        """(timestamp in the episode s, RGB frame (H, W, 3) uint8) of episode ``index``'s camera ``key``."""
        ep = self.episode(index)
        path = self.video_path(index, key)
        start = float(ep.get(f"videos/{key}/from_timestamp") or 0.0)
        end = ep.get(f"videos/{key}/to_timestamp")
        for t, img in decode_video(path, start):
            if end is not None and t >= float(end) - 0.5 / self.fps:
                break
            yield t - start, img

    def describe(self) -> dict:
        """What ``mimic info`` prints of the dataset (its ``--json``); LogError naming a missing video file."""
        eps = self.episodes
        tasks = self.tasks
        for e in eps["episode_index"].to_list():
            for k in self.video_keys:
                self.video_path(int(e), k)
        videos = []
        for k in self.video_keys:
            vi = self.features[k].get("info") or {}
            videos.append(
                {
                    "key": k,
                    "codec": vi.get("video.codec"),
                    "pix_fmt": vi.get("video.pix_fmt"),
                    "width": vi.get("video.width"),
                    "height": vi.get("video.height"),
                    "fps": vi.get("video.fps"),
                    "files": len(list((self.path / "videos" / k).glob("*/*.mp4"))),
                }
            )
        episodes = []
        for e in eps.iter_rows(named=True):
            episodes.append(
                {
                    "index": int(e["episode_index"]),
                    "length": int(e["length"]),
                    "duration_s": round(int(e["length"]) / self.fps, 3),
                    "tasks": list(e.get("tasks") or []),
                    **{k: e[k] for k in ("source", "log", "split", "sample_id") if e.get(k) is not None},
                }
            )
        return {
            "path": str(self.path),
            "format": "lerobot",
            "codebase_version": self.info["codebase_version"],
            "robot_type": self.info.get("robot_type"),
            "fps": self.info["fps"],
            "total_episodes": self.info.get("total_episodes", eps.height),
            "total_frames": self.info.get("total_frames", int(eps["length"].sum())),
            "total_tasks": self.info.get("total_tasks", len(tasks)),
            "splits": self.info.get("splits", {}),
            "features": [
                {"name": k, "dtype": f.get("dtype"), "shape": list(f.get("shape") or []), "names": f.get("names")}
                for k, f in self.features.items()
            ],
            "cameras": [fmt.camera_of_key(k) for k in self.video_keys],
            "videos": videos,
            "tasks": tasks,
            "episodes": episodes,
        }


def _non_stats_columns(path: Path) -> list[str]:
    import pyarrow.parquet as pq

    return [n for n in pq.read_schema(path).names if not n.startswith("stats/")]
