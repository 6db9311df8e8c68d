"""`mimic export-foxglove`: the companion MCAP read back with `mcap` and the Foxglove schemas.

Checked against the log itself and the camera model directly (not through the
export's own helpers): channels and schemas, every time on the log's clock,
annotations paired with the camera frames by time and header stamp, frame ids,
transforms equal to the trajectory and the mount, and annotation points where
the camera projects the recorded future and the predicted modes.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from clihelpers import assert_one_line_error, check_help_and_example, run, viz_helpers

from mimic_core.foxglove import TOPICS

EXTERNAL = (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "external-mcap").resolve()
EXTERNAL_FILES = sorted(EXTERNAL.glob("*.mcap")) if EXTERNAL.is_dir() else []
BASE_TOPICS = {"/mimic/tf", "/mimic/future", "/mimic/image/future"}
CATALOG_TOPICS = {"/mimic/goal", "/mimic/curation", "/mimic/events"}
MODE_TOPICS = {"/mimic/modes", "/mimic/image/modes"}


def read_companion(path):
    """{"channels": {topic: (schema name, schema encoding, message encoding)}, "messages": {topic: [(log_time,
    decoded)]}, "metadata": {name: dict}} of an MCAP, decoded by `mcap` with the Foxglove protobuf schemas."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    factory, decoders = DecoderFactory(), {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {
            c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding, c.message_encoding)
            for c in summary.channels.values()
        }
        messages = {t: [] for t in channels}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.message_encoding == "json":
                decoded = json.loads(message.data)
            else:
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                decoded = decoders[schema.id](message.data)
            messages[channel.topic].append((message.log_time, decoded))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return {"channels": channels, "messages": messages, "metadata": metadata}


def ns(ts) -> int:
    return ts.seconds * 1_000_000_000 + ts.nanos


def camera_truth(log_path):
    """What the log says, read with `mcap` alone: the camera messages' (log times, header stamps, frame id)."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(log_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        rows = [
            (m.log_time, ns(msg.timestamp), msg.frame_id)
            for _s, _c, m, msg in reader.iter_decoded_messages(topics=["/camera/front/image"])
        ]
    return np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), {r[2] for r in rows}


def projected_future(log, t_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """The recorded 8 s ahead of t, every 0.1 s, in the ego frame at t, through the camera: pixels (H, 2), seen (H,)."""
    from mimic_core.geometry import SE2

    tr = log.trajectory
    now = tr.states_at(np.array([t_ns]))
    ahead = tr.states_at(t_ns + np.round(np.arange(0, 8.0 + 1e-9, 0.1) * 1e9).astype(np.int64))
    ego = SE2(now["x"][0], now["y"][0], now["yaw"][0]).inverse().apply(np.column_stack([ahead["x"], ahead["y"]]))
    return project_ground(log, ego, ahead["valid"])


def project_ground(log, ego_xy: np.ndarray, valid=None) -> tuple[np.ndarray, np.ndarray]:
    cam = log.mount.T_cam_ego.apply(np.column_stack([ego_xy, np.zeros(len(ego_xy))]))
    uv, ok = log.camera.project_with_mask(cam)
    return uv, ok if valid is None else ok & valid


def points_of(annotation) -> np.ndarray:
    return np.array([[p.x, p.y] for p in annotation.points]).reshape(-1, 2)


@pytest.fixture(scope="module")
def opened(cli_log):
    from mimic_core.io import open_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = open_log(cli_log)
        _ = log.frames
    yield log
    log.close()


@pytest.fixture(scope="module")
def policy(cli_log, tmp_path_factory):
    files, frames = viz_helpers().write_policy_files(cli_log, tmp_path_factory.mktemp("fox_policy"))
    return files, frames


@pytest.fixture(scope="module")
def plain(cli_log, tmp_path_factory):
    from mimic_viz.cli import main

    out = tmp_path_factory.mktemp("fox_plain") / "log_000.companion.mcap"
    assert main(["export-foxglove", str(cli_log), "--out", str(out)]) == 0
    return read_companion(out)


@pytest.fixture(scope="module")
def full(cli_log, cli_catalog, policy, tmp_path_factory):
    from mimic_viz.cli import main

    files, _frames = policy
    out = tmp_path_factory.mktemp("fox_full") / "companion.mcap"
    assert (
        main(
            [
                "export-foxglove",
                str(cli_log),
                "--catalog",
                str(cli_catalog),
                "--predictions",
                str(files.predictions[0]),
                "--out",
                str(out),
            ]
        )
        == 0
    )  # SAMPLES.parquet found beside PREDICTIONS
    return read_companion(out)


def test_help_and_example(capsys):
    check_help_and_example(capsys, "export-foxglove")


def test_a_log_alone_gives_transforms_the_future_and_its_annotations(capsys, cli_log, tmp_path):
    out = tmp_path / "c.mcap"
    rc, stdout, err = run(capsys, "export-foxglove", cli_log, "--out", out, "--json")
    assert rc == 0, err
    summary = json.loads(stdout)
    assert summary["frames"] == 320 and summary["companion"] == str(out)
    assert set(summary["messages"]) == BASE_TOPICS
    assert not list(tmp_path.glob(".tmp-*"))
    back = read_companion(out)
    assert set(back["channels"]) == BASE_TOPICS
    for topic, (schema, schema_encoding, encoding) in back["channels"].items():
        assert (schema, schema_encoding, encoding) == (TOPICS[topic], "protobuf", "protobuf")
    assert back["metadata"]["mimic.companion"]["log"] == "log_000.mcap"


def test_times_lie_in_the_log_and_annotations_pair_with_the_camera_frames(plain, cli_log, opened):
    frame_t, frame_stamp, _ids = camera_truth(cli_log)
    assert len(frame_t) == 320
    for topic, msgs in plain["messages"].items():
        t = np.array([m[0] for m in msgs])
        assert len(t) and opened.start_ns <= t.min() and t.max() <= opened.end_ns, topic
        assert np.all(np.isin(t, frame_t)), f"{topic}: a message at no camera frame's time"
    ann = plain["messages"]["/mimic/image/future"]
    assert np.array_equal([m[0] for m in ann], frame_t)  # one per frame, at its log time
    assert np.array_equal([ns(m[1].timestamp) for m in ann], frame_stamp)  # and its header stamp


def test_transforms_place_the_robot_and_the_camera_in_the_logs_frames(plain, cli_log, opened):
    _t, _s, camera_ids = camera_truth(cli_log)
    assert camera_ids == {"camera_front"}  # the log's own camera frame, which the transform's child names
    tf = plain["messages"]["/mimic/tf"]
    assert len(tf) == 320
    st = opened.frames.states
    mount = opened.mount.T_ego_cam
    for i in (0, 137, 319):
        t, msg = tf[i]
        world, cam = msg.transforms
        assert (world.parent_frame_id, world.child_frame_id) == ("world", "base_link")
        assert (cam.parent_frame_id, cam.child_frame_id) == ("base_link", "camera_front")
        assert ns(world.timestamp) == t == opened.frames.t_ns[i]
        assert np.allclose(
            [world.translation.x, world.translation.y, world.translation.z], [st["x"][i], st["y"][i], st["z"][i]]
        )
        yaw = 2 * np.arctan2(world.rotation.z, world.rotation.w)
        assert np.isclose(np.angle(np.exp(1j * (yaw - st["yaw"][i]))), 0, atol=1e-9)
        assert np.allclose([cam.translation.x, cam.translation.y, cam.translation.z], mount.translation)
        q = np.array([cam.rotation.w, cam.rotation.x, cam.rotation.y, cam.rotation.z])
        from mimic_core.geometry.transforms import quat_to_matrix

        assert np.allclose(quat_to_matrix(q), mount.rotation, atol=1e-9)
    for _t, update in plain["messages"]["/mimic/future"]:
        (e,) = update.entities
        assert e.frame_id == "base_link" and e.id == "future" and not e.frame_locked


def test_the_future_lines_are_the_recorded_path_in_the_ego_frame(plain, opened):
    from mimic_core.geometry import SE2

    by_time = dict(plain["messages"]["/mimic/future"])
    tr = opened.trajectory
    moving = np.flatnonzero(tr.states_at(opened.frames.t_ns)["v"] > 0.8)
    for i in (10, int(moving[moving > 100][0])):  # while it starts, and once it cruises
        t = int(opened.frames.t_ns[i])
        (ln,) = by_time[t].entities[0].lines
        pts = np.array([[p.x, p.y] for p in ln.points])
        now = tr.states_at(np.array([t]))
        ahead = tr.states_at(t + np.round(np.arange(len(pts)) * 0.1e9).astype(np.int64))
        ego = SE2(now["x"][0], now["y"][0], now["yaw"][0]).inverse().apply(np.column_stack([ahead["x"], ahead["y"]]))
        assert np.allclose(pts, ego, atol=1e-6)
        assert pts[0] == pytest.approx([0, 0], abs=1e-6) and np.linalg.norm(pts[-1]) > 3  # from the robot on


def test_annotations_land_where_the_camera_projects_the_future(plain, opened):
    ann = plain["messages"]["/mimic/image/future"]
    cam = opened.camera
    checked = 0
    for i in (0, 60, 160, 300):
        msg = ann[i][1]
        uv, seen = projected_future(opened, int(opened.frames.t_ns[i]))
        got = np.concatenate([points_of(a) for a in msg.points])
        assert np.allclose(got, uv[seen], atol=1e-6)  # every seen point, in order, nothing else
        assert (got[:, 0] >= 0).all() and (got[:, 0] <= cam.width).all()
        assert (got[:, 1] >= 0).all() and (got[:, 1] <= cam.height).all()
        marks = np.array([[c.position.x, c.position.y] for c in msg.circles]).reshape(-1, 2)
        want = uv[[k for k in (10, 20, 40, 80) if seen[k]]]
        assert np.allclose(marks, want, atol=1e-6)  # the 1, 2, 4, 8 s marks in view
        checked += len(got)
    assert checked > 40


def test_a_catalog_adds_labels_abnormal_flags_and_goals(full, cli_catalog, opened):
    import polars as pl

    cat = pl.read_parquet(cli_catalog).sort("t_ns")
    assert set(full["channels"]) >= CATALOG_TOPICS
    assert full["channels"]["/mimic/curation"] == ("mimic.CurationSample", "jsonschema", "json")
    assert full["channels"]["/mimic/events"][0] == "foxglove.Log"
    rows = full["messages"]["/mimic/curation"]
    assert [t for t, _ in rows] == cat["t_ns"].to_list()
    assert [r["behavior"] for _, r in rows] == cat["behavior"].to_list()
    assert [r["abnormal"] for _, r in rows] == cat["abnormal"].to_list()
    assert [r["frame"] for _, r in rows] == cat["frame"].to_list()
    events = full["messages"]["/mimic/events"]
    assert events and events[0][1].message == f"behavior: {cat['behavior'][0]}"
    changes = int((cat["behavior"] != cat["behavior"].shift(1)).sum()) + 1
    flips = int((cat["abnormal"] != cat["abnormal"].shift(1, fill_value=False)).sum())
    assert len(events) == changes + flips
    # the goal: a line from the robot to the catalog's goal, in the ego frame at the sample's time
    goals = dict(full["messages"]["/mimic/goal"])
    row = cat.row(40, named=True)
    (e,) = goals[row["t_ns"]].entities
    end = e.lines[0].points[-1]
    st = opened.trajectory.states_at(np.array([row["t_ns"]]))
    c, s = np.cos(st["yaw"][0]), np.sin(st["yaw"][0])
    dx, dy = row["goal_x"] - st["x"][0], row["goal_y"] - st["y"][0]
    assert np.allclose([end.x, end.y], [c * dx + s * dy, -s * dx + c * dy], atol=1e-6)
    # the label over the image at that frame
    ann = dict(full["messages"]["/mimic/image/future"])[row["t_ns"]]
    assert ann.texts and ann.texts[0].text.startswith(row["behavior"])
    # the goal's marker, where the camera projects the goal of the sample in effect (the same frame's here)
    from mimic_viz import style

    seen = 0
    for j in range(0, cat.height, 7):
        r = cat.row(j, named=True)
        msg = dict(full["messages"]["/mimic/image/future"])[r["t_ns"]]
        marks = [
            c
            for c in msg.circles
            if (c.fill_color.r, c.fill_color.g, c.fill_color.b)
            == pytest.approx((style.GOAL.red, style.GOAL.green, style.GOAL.blue))
        ]
        st = opened.trajectory.states_at(np.array([r["t_ns"]]))
        c, s = np.cos(st["yaw"][0]), np.sin(st["yaw"][0])
        dx, dy = r["goal_x"] - st["x"][0], r["goal_y"] - st["y"][0]
        uv, ok = project_ground(opened, np.array([[c * dx + s * dy, -s * dx + c * dy]]))
        assert len(marks) == int(ok[0])
        if ok[0]:
            assert np.allclose([marks[0].position.x, marks[0].position.y], uv[0], atol=1e-6)
            seen += 1
    assert seen


def test_predictions_add_the_modes_coloured_by_score(full, policy, opened):
    from mimic_core.eval.contract import read_predictions, read_samples
    from mimic_viz import style

    files, _frames = policy
    assert set(full["channels"]) >= MODE_TOPICS
    samples = read_samples(files.samples)
    final = read_predictions(files.predictions, samples, heads=["final"], max_modes=6).heads["final"]
    t_samples = samples.table["t_ns"].to_numpy()
    scenes = full["messages"]["/mimic/modes"]
    assert sorted(t for t, _ in scenes) == sorted(t_samples.tolist())
    j = int(np.flatnonzero(samples.table["frame"].to_numpy() == 120)[0])
    t = int(t_samples[j])
    (e,) = dict(scenes)[t].entities
    slots = np.flatnonzero(final.mask[j])
    scores = final.score[j, slots]
    assert len(e.lines) == len(slots)
    best = e.lines[-1]  # drawn last, on top, wider
    assert (best.color.r, best.color.g, best.color.b) == pytest.approx(
        (style.BEST_MODE.red, style.BEST_MODE.green, style.BEST_MODE.blue)
    )
    assert best.thickness > e.lines[0].thickness
    pts = np.array([[p.x, p.y] for p in best.points])
    assert np.allclose(pts[1:], final.traj[j, slots[np.argmax(scores)], :, :2], atol=1e-6)
    want_colors = {c.rgb for c in style.mode_colors(scores)}
    assert {tuple(round(v * 255) for v in (ln.color.r, ln.color.g, ln.color.b)) for ln in e.lines} == want_colors
    # in the image of that sample's own frame: each mode densified from the robot on, through the camera
    ann = dict(full["messages"]["/mimic/image/modes"])[t]
    k = int(slots[np.argmax(scores)])
    path = np.concatenate([[[0.0, 0.0]], final.traj[j, k, :, :2].astype(np.float64)])
    s = np.linspace(0, len(path) - 1, (len(path) - 1) * 4 + 1)
    dense = np.column_stack(
        [np.interp(s, np.arange(len(path)), path[:, 0]), np.interp(s, np.arange(len(path)), path[:, 1])]
    )
    uv, seen = project_ground(opened, dense)
    assert np.allclose(points_of(ann.points[-1]), uv[seen][: len(points_of(ann.points[-1]))], atol=1e-6)
    assert len(points_of(ann.points[-1])) >= 2


def test_a_ros2_log_keeps_its_own_frame_ids(capsys, tmp_path):
    from mimic_core.sim.simulate import SimConfig, simulate_log

    log = simulate_log(tmp_path / "ros.mcap", SimConfig(seconds=3.0, seed=1, width=48, height=27, encoding="ros2")).path
    out = tmp_path / "ros.companion.mcap"
    rc, stdout, err = run(capsys, "export-foxglove", log, "--out", out, "--json")
    assert rc == 0, err
    assert json.loads(stdout)["frame_ids"] == {"world": "world", "ego": "base_link", "camera": "camera_front"}
    back = read_companion(out)
    assert len(back["messages"]["/mimic/image/future"]) == json.loads(stdout)["frames"] > 0


def test_a_catalog_without_this_log_is_a_warning(capsys, cli_log, tmp_path):
    import polars as pl

    other = tmp_path / "other.parquet"
    pl.DataFrame({"log": ["elsewhere.mcap"], "t_ns": [0], "behavior": ["straight"]}).write_parquet(other)
    rc, stdout, err = run(capsys, "export-foxglove", cli_log, "--catalog", other, "--out", tmp_path / "c.mcap")
    assert rc == 0, err
    assert err.strip() == f"warning: {other}: no catalog rows of log_000.mcap; the companion has no labels or goals"
    assert "/mimic/curation 0" in stdout


def test_predictions_without_this_log_are_a_warning_and_no_mode_topics(capsys, cli_log, tmp_path, policy):
    import polars as pl

    files, _frames = policy
    moved = {}
    for src in (files.predictions[0], files.predictions[0].parent / "SAMPLES.parquet"):
        moved[src.name] = tmp_path / src.name
        pl.read_parquet(src).with_columns(pl.lit("elsewhere.mcap").alias("log")).write_parquet(moved[src.name])
    rc, stdout, err = run(
        capsys,
        "export-foxglove",
        cli_log,
        "--predictions",
        moved[files.predictions[0].name],
        "--out",
        tmp_path / "c.mcap",
    )
    assert rc == 0, err
    assert "no samples of log_000.mcap; the companion has no modes" in err
    assert "/mimic/modes" not in stdout and "/mimic/image/modes" not in stdout  # not "1200 mode messages"
    assert "/mimic/image/future" in stdout


def test_bad_input_is_one_line(capsys, cli_log, tmp_path, policy):
    files, _ = policy
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello")
    lone = tmp_path / "lone" / "PREDICTIONS.parquet"
    lone.parent.mkdir()
    lone.write_bytes(files.predictions[0].read_bytes())
    cases = [
        (["export-foxglove", tmp_path / "missing.mcap", "--out", tmp_path / "o.mcap"], tmp_path / "missing.mcap"),
        (["export-foxglove", not_mcap, "--out", tmp_path / "o.mcap"], not_mcap),
        (["export-foxglove", cli_log, "--out", tmp_path / "o.txt"], tmp_path / "o.txt"),
        (["export-foxglove", cli_log, "--out", cli_log], cli_log),
        (["export-foxglove", cli_log, "--out", tmp_path], tmp_path),
        (["export-foxglove", cli_log, "--catalog", not_mcap, "--out", tmp_path / "o.mcap"], not_mcap),
        (["export-foxglove", cli_log, "--predictions", lone, "--out", tmp_path / "o.mcap"], lone),
        (["export-foxglove", cli_log, "--samples", files.samples[0], "--out", tmp_path / "o.mcap"], files.samples[0]),
    ]
    for argv, where in cases:
        rc, _out, err = run(capsys, *argv)
        assert rc == 1, (argv, err)
        assert_one_line_error(err, where)
    assert not (tmp_path / "o.mcap").exists() and not list(tmp_path.glob(".tmp-*"))


def test_abnormal_segments_are_warnings_in_the_events_and_the_image_label(capsys, cli_log, cli_catalog, tmp_path):
    import polars as pl

    cat = pl.read_parquet(cli_catalog).sort("t_ns").with_row_index("i")
    flagged = (pl.col("i") >= 10) & (pl.col("i") < 20)
    cat = cat.with_columns(abnormal=flagged, abnormal_kind=pl.when(flagged).then(pl.lit("spin_in_place"))).drop("i")
    path = tmp_path / "flagged.parquet"
    cat.write_parquet(path)
    out = tmp_path / "c.mcap"
    rc, _stdout, err = run(capsys, "export-foxglove", cli_log, "--catalog", path, "--out", out)
    assert rc == 0, err
    back = read_companion(out)
    from foxglove_schemas_protobuf.Log_pb2 import Log

    t = cat["t_ns"].to_list()
    events = [(tt, m.level, m.message) for tt, m in back["messages"]["/mimic/events"] if "abnormal" in m.message]
    assert events == [
        (t[10], Log.Level.WARNING, "abnormal: spin_in_place"),
        (t[20], Log.Level.INFO, "abnormal segment ends"),
    ]
    rows = dict(back["messages"]["/mimic/curation"])
    assert rows[t[12]]["abnormal"] is True and rows[t[12]]["abnormal_kind"] == "spin_in_place"
    assert rows[t[25]]["abnormal"] is False and rows[t[25]]["abnormal_kind"] is None
    labels = dict(back["messages"]["/mimic/image/future"])
    assert "abnormal: spin_in_place" in labels[t[12]].texts[0].text
    assert "abnormal" not in labels[t[25]].texts[0].text


def test_a_log_without_a_camera_gets_transforms_and_the_future_at_its_poses(capsys, tmp_path):
    from mimic_core.io import LogWriter

    log = tmp_path / "poses.mcap"
    t0, n = 1_700_000_000_000_000_000, 150  # 3 s of odometry at 50 Hz, driving along x at 1 m/s
    with LogWriter(log) as w:
        for k in range(n):
            w.write_odometry(t0 + k * 20_000_000, x=0.02 * k, y=0.0, yaw=0.0, v=1.0, w=0.0)
    out = tmp_path / "poses.companion.mcap"
    rc, stdout, err = run(capsys, "export-foxglove", log, "--out", out, "--json")
    assert rc == 0, err
    assert "Traceback" not in err
    back = read_companion(out)
    assert set(back["channels"]) == {"/mimic/tf", "/mimic/future"}  # nothing to annotate without a camera
    t = np.array([m[0] for m in back["messages"]["/mimic/tf"]])
    assert t[0] == t0 and t[-1] <= t0 + (n - 1) * 20_000_000 and np.all(np.diff(t) == 60_000_000)  # <= 20 Hz
    (only,) = back["messages"]["/mimic/tf"][0][1].transforms
    assert (only.parent_frame_id, only.child_frame_id) == ("world", "base_link")
    assert json.loads(stdout)["frame_ids"]["camera"] == ""


@pytest.mark.skipif(not EXTERNAL_FILES, reason=f"no external MCAP files in {EXTERNAL}")
@pytest.mark.parametrize("path", EXTERNAL_FILES, ids=lambda p: p.name)
def test_other_writers_logs_without_poses_are_one_line_errors(capsys, path, tmp_path):
    out = tmp_path / "x.companion.mcap"
    rc, _out, err = run(capsys, "export-foxglove", path, "--out", out)
    assert rc == 1
    assert_one_line_error(err, path)
    assert "no pose or GPS" in err and not out.exists()


def test_each_camera_is_annotated_with_its_own_model_mount_and_frame(capsys, sim_cameras_log, tmp_path):
    from mimic_core.geometry.transforms import quat_to_matrix
    from mimic_core.io import open_log

    out = tmp_path / "cameras.companion.mcap"
    rc, stdout, err = run(capsys, "export-foxglove", sim_cameras_log, "--out", out, "--json")
    assert rc == 0, err
    back = read_companion(out)
    for name in ("left", "right", "rear"):
        assert back["channels"][f"/mimic/image/future/{name}"][0] == "foxglove.ImageAnnotations"
    assert back["metadata"]["mimic.companion"]["other_cameras"] == "left,right,rear"
    tf = back["messages"]["/mimic/tf"]
    children = [t.child_frame_id for t in tf[0][1].transforms]
    assert children == ["base_link", "camera_front", "camera_left", "camera_right", "camera_rear"]
    for name in ("front", "left", "rear"):
        with open_log(sim_cameras_log, camera=name) as log:
            topic = "/mimic/image/future" + ("" if name == "front" else f"/{name}")
            ann = back["messages"][topic]
            assert [m[0] for m in ann] == log.frames.t_ns.tolist()  # one per frame of that camera
            mount = log.mount.T_ego_cam
            (cam_tf,) = [t for t in tf[5][1].transforms if t.child_frame_id == f"camera_{name}"]
            q = np.array([cam_tf.rotation.w, cam_tf.rotation.x, cam_tf.rotation.y, cam_tf.rotation.z])
            assert np.allclose(quat_to_matrix(q), mount.rotation, atol=1e-9)
            for i in (0, 8, 15):
                uv, seen = projected_future(log, int(log.frames.t_ns[i]))
                pts = [points_of(a) for a in ann[i][1].points]
                got = np.concatenate(pts) if pts else np.zeros((0, 2))
                assert np.allclose(got, uv[seen], atol=1e-6), name  # drawn through this camera's model and mount
            if name == "rear":  # the rear camera looks away from the path ahead
                assert all(not m[1].points for m in ann)
    # --camera rear: the rear camera on the plain topics, the front one on its own
    rc, stdout, err = run(capsys, "export-foxglove", sim_cameras_log, "--out", out, "--camera", "rear", "--json")
    assert rc == 0, err
    back = read_companion(out)
    assert (
        json.loads(stdout)["frame_ids"]["camera"] == "camera_rear" and "/mimic/image/future/front" in back["channels"]
    )
