import json

import numpy as np
import pytest
from mcap.reader import make_reader

from mimic_core.errors import ConfigError, LogWarning
from mimic_core.geometry import coco_front_camera
from mimic_core.io import open_log
from mimic_core.io.synthetic import write_synthetic_log
from mimic_core.sim import render_scene_images
from mimic_core.sim.driver import ABNORMAL_KINDS
from mimic_core.sim.simulate import SimConfig, default_mount, load_scene, simulate_log, simulate_logs, true_pose


def _topic(path, topic):
    with open(path, "rb") as f:
        return [(m.log_time, m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


def test_same_seed_same_image_bytes(tiny_logs, tmp_path):
    cfg = SimConfig(seconds=2.0, seed=5, encoding="protobuf", width=96, height=54)
    again = simulate_log(tmp_path / "again.mcap", cfg)
    assert not again.skipped
    with open_log(tiny_logs["protobuf"].path) as a, open_log(again.path) as b:
        fa, fb = a.frames, b.frames
        assert len(fa) == len(fb) == 40
        for k in (0, 17, 39):
            assert fa.encoded(k).data == fb.encoded(k).data
            np.testing.assert_array_equal(fa.image(k), fb.image(k))


def test_rerun_skips_complete(tiny_logs):
    r = tiny_logs["protobuf"]
    again = simulate_log(r.path, SimConfig(seconds=2.0, seed=5, encoding="protobuf", width=96, height=54))
    assert again.skipped


def test_encodings_read_back_identically(tiny_logs):
    with open_log(tiny_logs["protobuf"].path) as a, open_log(tiny_logs["ros2"].path) as b:
        assert len(a.frames) == len(b.frames) == 40
        for k in (0, 20, 39):
            np.testing.assert_array_equal(a.frames.image(k), b.frames.image(k))
            np.testing.assert_array_equal(a.frames.depth(k), b.frames.depth(k))
            np.testing.assert_array_equal(a.frames.semantic(k), b.frames.semantic(k))
        ta, tb = a.trajectory.to_polars(), b.trajectory.to_polars()
        for col in ("x", "y", "yaw", "v", "w"):
            np.testing.assert_allclose(ta[col].to_numpy(), tb[col].to_numpy(), atol=1e-6)
        assert a.camera == b.camera


def test_truth_topic(tiny_logs):
    r = tiny_logs["protobuf"]
    msgs = _topic(r.path, "/sim/truth")
    imgs = _topic(r.path, "/camera/front/image")
    assert [t for t, _ in msgs] == [t for t, _ in imgs]
    for t, data in msgs:
        m = json.loads(data)
        assert m["t_ns"] == t
        assert m["behavior"] in ("stopped", "reversing", "turn_left", "turn_right", "straight")
        assert m["abnormal"] == (m["abnormal_kind"] is not None)
        assert m["abnormal_kind"] in ABNORMAL_KINDS + (None,)
        assert set(m["pose"]) >= {"x", "y", "z", "yaw"}


def test_rerender_from_stored_scene(tiny_logs):
    r = tiny_logs["protobuf"]
    scene = load_scene(r.path)
    _, _, sem = render_scene_images(
        scene, true_pose(r.trajectory, 10), int(r.trajectory.t_ns[10]), coco_front_camera(96, 54), default_mount()
    )
    with open_log(r.path) as log:
        np.testing.assert_array_equal(log.frames.semantic(10), sem)


@pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")
def test_the_scene_of_a_truncated_log_is_still_read(tiny_logs, tmp_path):
    """The official reader needs a summary and raised on a cut log (audit failed with an internal error)."""
    r = tiny_logs["protobuf"]
    data = r.path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    with pytest.warns(LogWarning, match="truncated"):
        scene = load_scene(cut)
    assert scene.to_dict() == load_scene(r.path).to_dict()
    with open_log(cut) as log:  # an open log is read as it is, not opened again
        assert load_scene(log).to_dict() == scene.to_dict()
    other = tmp_path / "not_simulated.mcap"
    write_synthetic_log(other, 0.5)
    with pytest.raises(ConfigError, match="no readable /sim/scene message"):
        load_scene(other)


def test_batch_and_config_errors(tmp_path):
    res = simulate_logs(tmp_path, 2, 0.5, seed=1, size="64x36", lighting="mixed", depth=False)
    assert [p.path.name for p in res] == ["log_000.mcap", "log_001.mcap"]
    with open_log(res[0].path) as log:
        assert log.role_channel("depth") is None
    assert all(r.skipped for r in simulate_logs(tmp_path, 2, 0.5, seed=1, size="64x36", lighting="mixed", depth=False))
    with pytest.raises(ConfigError, match="encoding"):
        SimConfig(encoding="json")
    with pytest.raises(ConfigError, match="size"):
        simulate_logs(tmp_path, 1, 1.0, size="big")


def test_truth_reader_gives_what_the_simulator_wrote(tiny_logs):
    from mimic_core.io.truth import read_truth
    from mimic_core.sim.simulate import build, truth_messages

    r = tiny_logs["protobuf"]
    with open_log(r.path) as log:
        df = read_truth(log)
    want = truth_messages(*build(SimConfig(seconds=2.0, seed=5, width=96, height=54)))
    assert df["frame"].to_list() == [m["frame"] for m in want]
    assert df["behavior"].to_list() == [m["behavior"] for m in want]
    assert df["abnormal_kind"].to_list() == [m["abnormal_kind"] for m in want]
    for c in ("x", "y", "z", "yaw"):
        np.testing.assert_allclose(df[c].to_numpy(), [m["pose"][c] for m in want])
    np.testing.assert_allclose(df["v"].to_numpy(), [m["v"] for m in want])


def test_viewer_and_curation_see_the_same_truth(tiny_logs, tmp_path):
    import polars as pl

    from mimic_core.curation import curate
    from mimic_core.curation.truth import truth_at
    from mimic_core.io.truth import read_truth
    from mimic_viz.excerpt import LogExcerpt

    r = tiny_logs["protobuf"]
    with open_log(r.path) as log:
        df = read_truth(log)
        shown = LogExcerpt(log).truth
    assert shown.equals(df)  # the whole log is in range
    cat = pl.read_parquet(curate([r.path], tmp_path / "c.parquet").catalog)
    beh, _, _ = truth_at(cat["t_ns"].to_numpy(), df, 0.5)
    assert cat["truth_behavior"].to_list() == list(beh)


def test_camera_at_the_policy_rate_keeps_the_state_at_20_hz(tmp_path):
    cfg = SimConfig(seconds=2.0, seed=5, width=96, height=54, camera_hz=5)
    res = simulate_log(tmp_path / "five.mcap", cfg)
    assert res.frames == 10 and cfg.n_frames == 40
    with open_log(res.path) as log:
        assert len(log.frames) == 10 and len(log.trajectory) == 40
        assert np.allclose(np.diff(log.frames.t_ns), 200_000_000)
    assert len(_topic(res.path, "/camera/front/depth")) == 10
    assert simulate_log(tmp_path / "five.mcap", cfg).skipped
    # another rate is another log: not taken for complete
    assert not simulate_log(tmp_path / "five.mcap", SimConfig(seconds=2.0, seed=5, width=96, height=54)).skipped
    with pytest.raises(ConfigError, match="camera_hz"):
        SimConfig(camera_hz=3)


def test_logs_written_by_two_workers_are_the_ones_one_writes(tmp_path):
    from mimic_core.io.hashing import content_hash

    one = simulate_logs(tmp_path / "one", 2, 1.0, seed=3, size=(64, 36), camera_hz=5)
    two = simulate_logs(tmp_path / "two", 2, 1.0, seed=3, size=(64, 36), camera_hz=5, workers=2)
    assert [r.frames for r in two] == [r.frames for r in one] == [5, 5]
    assert [content_hash(r.path) for r in two] == [content_hash(r.path) for r in one]
