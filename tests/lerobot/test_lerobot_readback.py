"""The export read back with LeRobot's own ``LeRobotDataset`` (lerobot 0.4.4), frame by frame.

LeRobot runs in its own environment (``lerobot_env.py``: the project's packages plus a pinned, --no-deps
layer), made on first use (about 15 s with a warm pip cache) and kept in ``.venv-lerobot/``. A subprocess
there opens the folder offline, reads every item (``ds[i]``: LeRobot's parquet loading, its episode index,
its video decoding at the item's timestamp through its "pyav" backend, and history windows through
``delta_timestamps``) and dumps them; the test compares each frame with the export's rows, the catalog, the
policy's own dataset and the log's camera frames.

In CI the environment must be made (a failure fails the test); elsewhere, without network, it is skipped.
"""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import polars as pl
from lrhelpers import IMAGE_TOLERANCE, data_rows, log_images, mean_abs_diff, policy_futures, resized

from mimic_core.lerobot.format import TASKS

READER = os.path.join(os.path.dirname(__file__), "read_with_lerobot.py")


def test_lerobot_reads_every_frame(lerobot, small_export, tmp_path):
    from mimic_core.expansion.dataset import load_sample

    res, catalog, exp = small_export
    dump = tmp_path / "dump.npz"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "HF_HOME": str(tmp_path / "hf")}
    env.pop("PYTHONPATH", None)  # the LeRobot side sees the project's installed packages, not a checkout
    p = subprocess.run([str(lerobot), READER, str(res.path), str(dump)], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    with np.load(dump) as z:
        got = {k: z[k] for k in z.files}
    summary = json.loads(str(got["summary"]))
    assert summary["codebase_version"] == "v3.0" and summary["fps"] == 5
    assert summary["default_decoder"] == "pyav"  # the decoding below is LeRobot's PyAV path
    assert summary["num_episodes"] == 3 and summary["num_frames"] == 112
    assert summary["video_keys"] == ["observation.images.front"]
    assert summary["episode_lengths"] == [80, 16, 16]
    assert summary["image_mean_shape"] == [3, 1, 1] and "observation.state" in summary["stats_keys"]

    rows = data_rows(res.path)
    # frame by frame, LeRobot's items are the export's rows
    for k in ("episode_index", "frame_index", "index", "task_index", "t_ns", "is_corrective"):
        np.testing.assert_array_equal(got[k].reshape(-1), rows[k].to_numpy(), err_msg=k)
    np.testing.assert_allclose(got["timestamp"].reshape(-1), rows["frame_index"].to_numpy() / 5, atol=1e-6)
    for k in ("observation.state", "observation.goal", "action"):
        np.testing.assert_array_equal(got[k], np.stack(rows[k].to_list()).astype(np.float32), err_msg=k)
    np.testing.assert_array_equal(got["action_valid"], np.stack(rows["action_valid"].to_list()))
    assert got["task"].tolist() == [TASKS[b] for b in rows["behavior"].to_list()]
    assert got["behavior"].tolist() == rows["behavior"].to_list()

    # history windows (delta_timestamps): each probed item's frames 0.4 and 0.2 s back are the frames LeRobot
    # gives for the items two and one before it in the episode, padded (repeating the first) before its start
    frame_index = got["frame_index"].reshape(-1)
    for j, i in enumerate(got["hist_probe"]):
        for d, offset in enumerate((-2, -1, 0)):
            pad = frame_index[i] + offset < 0
            assert got["hist_pad"][j][d] == pad
            want = got["images"][i + offset] if not pad else got["images"][i - frame_index[i]]
            assert mean_abs_diff(got["hist_images"][j][d][None], want[None])[0] < 0.5, (i, offset)

    # the log's episode against the catalog, the policy's own futures and the log's camera
    cat = pl.read_parquet(catalog).sort("t_ns")
    ep0 = got["episode_index"].reshape(-1) == 0
    np.testing.assert_array_equal(got["t_ns"].reshape(-1)[ep0], cat["t_ns"].to_numpy())
    np.testing.assert_allclose(
        got["observation.state"][ep0], cat.select("v", "w", "x", "y", "yaw").to_numpy(), atol=1e-5
    )
    expect = policy_futures(catalog)
    for i in np.flatnonzero(ep0):
        f, v, g = expect[int(got["t_ns"].reshape(-1)[i])]
        a = got["action"][i].reshape(40, 3)
        np.testing.assert_allclose(a[v], f[v], atol=1e-5)
        np.testing.assert_allclose(got["observation.goal"][i], g, atol=1e-5)
    truth = log_images(catalog.parent / "log_000.mcap", cat["frame"].to_numpy())
    diff = mean_abs_diff(got["images"][ep0], truth)
    assert diff.max() < IMAGE_TOLERANCE, diff.max()
    assert (mean_abs_diff(got["images"][ep0][1:], truth[:-1]) > diff[1:]).all()  # not a frame off

    # the corrective episodes against their samples' views and labels
    idx = pl.read_parquet(exp / "index.parquet").filter(pl.col("status") == "ok").sort("t_ns")
    for e, path in zip((1, 2), idx["path"].to_list(), strict=True):
        s = load_sample(exp / path)
        sel = got["episode_index"].reshape(-1) == e
        assert got["is_corrective"].reshape(-1)[sel].all()
        np.testing.assert_allclose(got["action"][sel][-1].reshape(40, 3), s["future"], atol=1e-4)
        np.testing.assert_allclose(got["observation.state"][sel][:, 2:], s["poses"][:16], atol=1e-4)
        diff = mean_abs_diff(got["images"][sel], resized(s["images"], 64, 36))
        assert diff.max() < IMAGE_TOLERANCE, diff.max()
