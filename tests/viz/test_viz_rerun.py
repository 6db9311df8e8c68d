"""mimic view / mimic_viz.rerun: saved recordings hold the expected layers, timelines and counts."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import polars as pl
import pytest
from rrd import rrd_index_ranges, rrd_summary, rrd_verify

from mimic_core.errors import ConfigError
from mimic_viz.excerpt import LogExcerpt, load_catalog
from mimic_viz.rerun import Output, entities, parse_layers, view_logs

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")


@pytest.fixture(scope="module")
def full_rrd(sim_log, catalog, tmp_path_factory):
    out = tmp_path_factory.mktemp("rrd") / "full.rrd"
    (res,) = view_logs([sim_log], Output(save=out), layers="all", catalog=catalog)
    return out, res


def _frames(path):
    from mimic_core.io import open_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(path) as log:
            return len(log.frames), log.frames.t_ns.copy(), [log.frames.encoded(k).data for k in range(3)]


def test_saved_recording_verifies_and_holds_every_layer(full_rrd, sim_log):
    out, res = full_rrd
    v = rrd_verify(out)
    assert v.returncode == 0, v.stderr
    s = rrd_summary(out)
    n, _, _ = _frames(sim_log)
    temporal = [
        entities.IMAGE,
        entities.DEPTH,
        entities.SEMANTIC,
        entities.EGO,
        entities.GPS_FIX,
        entities.FUTURE,
        entities.CLOUD,
        entities.SPEED,
        entities.YAW_RATE,
        entities.GPS_ERROR,
        entities.GOAL,
        entities.CURATED_BEHAVIOR,
        entities.TRUTH_BEHAVIOR,
        entities.CHECK_BEHAVIOR,
        entities.LABEL_LOG,
        entities.MAP_EGO,
    ]
    for ent in temporal:
        assert f"/{ent}" in s, f"{ent} missing; have {sorted(s)}"
        assert {"frame", "log_time"} <= s[f"/{ent}"]["timelines"], ent
        assert s[f"/{ent}"]["rows"] > 0, ent
    assert s[f"/{entities.IMAGE}"]["rows"] == n
    assert s[f"/{entities.FUTURE}"]["rows"] == n
    # depth and semantics at about 5 Hz (every 4th frame of the 20 Hz camera)
    assert s[f"/{entities.DEPTH}"]["rows"] == s[f"/{entities.SEMANTIC}"]["rows"] == -(-n // 4)
    # static data logged once, never on a timeline
    for ent in (entities.EGO_CAMERA, entities.EGO_BODY, entities.PATH_ODOMETRY, entities.PATH_GPS, entities.WORLD):
        assert s[f"/{ent}"]["static"] and s[f"/{ent}"]["rows"] == 0, ent
    assert "Pinhole:image_from_camera" in s[f"/{entities.EGO_CAMERA}"]["columns"]
    assert "AnnotationContext:context" in s[f"/{entities.SEMANTIC}"]["columns"]
    assert set(res.rows) == {
        "image",
        "depth",
        "semantic",
        "pose",
        "gps",
        "future",
        "cloud",
        "series",
        "labels",
        "goal",
        "map",
    }


def test_every_index_value_lies_in_the_logs_time_range(full_rrd, sim_log, tmp_path):
    """No row lands at the wall-clock time of logging (the SDK's own log_time): a viewer's time range,
    its Duration, is the log's. Also for a time range cut from the log."""
    from mimic_core.io import open_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(sim_log) as log:
            start, end, frames = int(log.start_ns), int(log.end_ns), len(log.frames)
    out, _ = full_rrd
    cut = tmp_path / "cut.rrd"
    view_logs([sim_log], Output(save=cut), start_s=1.0, end_s=2.5)
    for path, lo, hi in ((out, start, end), (cut, start + 1_000_000_000, start + 2_500_000_000)):
        ranges = rrd_index_ranges(path)
        assert set(ranges) == {"frame", "log_time"}, ranges
        assert lo <= ranges["log_time"][0] <= ranges["log_time"][1] <= hi, (path.name, ranges, lo, hi)
        assert 0 <= ranges["frame"][0] <= ranges["frame"][1] < frames, (path.name, ranges)


def test_future_is_projected_into_the_image(tmp_path):
    """On a log that always moves (synthetic loop), every frame gets its projected future and marks."""
    from mimic_core.io.synthetic import write_synthetic_log

    log = tmp_path / "loop.mcap"
    write_synthetic_log(log, seconds=3.0, width=96, height=54)
    out = tmp_path / "loop.rrd"
    view_logs([log], Output(save=out), layers="image,future")
    s = rrd_summary(out)
    assert s[f"/{entities.IMAGE_FUTURE}"]["rows"] == 60 and s[f"/{entities.IMAGE_FUTURE_MARKS}"]["rows"] == 60


def test_image_is_passed_through_as_stored_with_video_jpeg(sim_log, tmp_path):
    from rerun.chunk import RrdReader

    from mimic_viz.rerun.layers import LayerOptions

    out = tmp_path / "jpeg.rrd"
    view_logs([sim_log], Output(save=out), layers="image", opts=LayerOptions(video="jpeg"))
    _, _, jpegs = _frames(sim_log)
    blobs = []
    for ch in RrdReader(str(out)).stream().collect().stream():
        if ch.entity_path == f"/{entities.IMAGE}":
            rb = ch.to_record_batch()
            col = rb.column(rb.schema.names.index("EncodedImage:blob"))
            for row in col:
                blobs.append(bytes(np.asarray(row.values.flatten().to_numpy(zero_copy_only=False), np.uint8)))
    assert blobs[:3] == jpegs  # byte for byte: no decode / re-encode


def test_depth_is_lossless_png_of_the_kept_frames_and_pixels(full_rrd, sim_log):
    """Depth goes in as 16-bit PNG millimetres at about 5 Hz and every other pixel, and those decode to the
    log's depth there exactly, well under the raw size (bench_view.py reports the bytes per log minute of
    every layer against the log's)."""
    import cv2
    from rerun.chunk import RrdReader

    from mimic_core.io import open_log

    out, _ = full_rrd
    pngs = {}
    for ch in RrdReader(str(out)).stream().collect().stream():
        if ch.entity_path == f"/{entities.DEPTH}" and not ch.is_static:
            rb = ch.to_record_batch()
            kinds = rb.column(rb.schema.names.index("EncodedDepthImage:media_type")).to_pylist()
            blobs = rb.column(rb.schema.names.index("EncodedDepthImage:blob"))
            for frame, kind, row in zip(rb.column("frame").to_pylist(), kinds, blobs):
                assert kind == ["image/png"]
                pngs[frame] = np.asarray(row.values.flatten().to_numpy(zero_copy_only=False), np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(sim_log) as log:
            assert sorted(pngs) == list(range(0, len(log.frames), 4))  # a 20 Hz camera: every 4th frame
            for k in (0, sorted(pngs)[len(pngs) // 2], sorted(pngs)[-1]):
                mm = cv2.imdecode(pngs[k], cv2.IMREAD_UNCHANGED)
                assert mm.dtype == np.uint16
                full = np.clip(np.nan_to_num(log.frames.depth(k)) * 1000.0, 0, 65535).astype(np.uint16)
                assert np.array_equal(mm, full[::2, ::2])
            raw_bytes = len(pngs) * mm.nbytes
    png_bytes = sum(len(p) for p in pngs.values())
    assert png_bytes < 0.6 * raw_bytes, (png_bytes, raw_bytes)


def test_curated_and_truth_disagreement_is_logged(full_rrd):
    from rerun.chunk import RrdReader

    out, _ = full_rrd
    texts = []
    for ch in RrdReader(str(out)).stream().collect().stream():
        if ch.entity_path == f"/{entities.LABEL_LOG}":
            rb = ch.to_record_batch()
            texts += [str(t) for t in rb.column(rb.schema.names.index("TextLog:text")).to_pylist()]
    joined = " ".join(texts)
    assert "curation says turn_left" in joined  # the stretch the test catalog labels wrongly
    assert "curation says gps_jump" in joined


def test_layers_and_time_range(sim_log, tmp_path):
    out = tmp_path / "part.rrd"
    (res,) = view_logs([sim_log], Output(save=out), layers="image,pose,gps", start_s=1.0, end_s=2.5)
    s = rrd_summary(out)
    n, t, _ = _frames(sim_log)
    t0 = t[0]
    # the log's first message may precede the first frame; count frames in [1.0, 2.5) s of the log start
    from mimic_core.io import open_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(sim_log) as log:
            start = log.start_ns
    want = int(((t >= start + 1_000_000_000) & (t < start + 2_500_000_000)).sum())
    assert s[f"/{entities.IMAGE}"]["rows"] == want
    assert f"/{entities.FUTURE}" not in s and f"/{entities.DEPTH}" not in s and f"/{entities.LABEL_LOG}" not in s
    assert set(res.rows) == {"image", "pose", "gps"}
    assert t0 <= t[-1]


def test_directory_gives_one_recording_per_log(sim_dir, tmp_path):
    res = view_logs([sim_dir], Output(save=tmp_path / "out"), layers="pose,series")
    assert [r.path.name for r in res] == ["log_000.rrd", "log_001.rrd"]
    for r in res:
        assert rrd_verify(r.path).returncode == 0
    with pytest.raises(ConfigError, match="folder"):
        view_logs([sim_dir], Output(save=tmp_path / "one.rrd"), layers="pose")


def test_bad_options_are_one_line_errors(sim_log, tmp_path):
    with pytest.raises(ConfigError, match="unknown layer"):
        parse_layers("image,bogus")
    assert "map" in parse_layers("all") and "map" not in parse_layers(None)
    with pytest.raises(ConfigError, match="--save"):
        Output()
    with pytest.raises(ConfigError, match="after --start"):
        view_logs([sim_log], Output(save=tmp_path / "x.rrd"), start_s=3, end_s=1)


def test_catalog_tolerates_missing_optional_columns(sim_log):
    df = pl.DataFrame({"log": ["log_000.mcap", "other.mcap"], "t_ns": [1, 2]})
    cat = load_catalog(df)
    assert {"behavior", "keep", "weight", "goal_x", "abnormal_kind"} <= set(cat.columns)
    assert cat["keep"].to_list() == [True, True]
    with pytest.raises(ConfigError, match="t_ns"):
        load_catalog(pl.DataFrame({"log": ["a"]}))
    from mimic_core.io import open_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(sim_log) as log:
            t = int(log.frames.t_ns[10])
            assert len(LogExcerpt(log, catalog=df).catalog) == 0  # t_ns 1 and 2: outside the log's range
            ex = LogExcerpt(log, catalog=df.with_columns(pl.lit(t).alias("t_ns")))
            assert ex.catalog["log"].to_list() == ["log_000.mcap"] and ex.catalog["t_ns"].to_list() == [t]


def test_cli_view_without_torch(sim_log, tmp_path):
    out = tmp_path / "cli.rrd"
    code = (
        "import sys; from mimic_viz.cli import main; rc = main(sys.argv[1:]); "
        "assert 'torch' not in sys.modules, 'mimic view imported torch'; sys.exit(rc)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, "view", str(sim_log), "--save", str(out), "--layers", "image,pose,gps"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "open with: rerun" in r.stdout
    assert rrd_verify(out).returncode == 0
    r = subprocess.run(
        [sys.executable, "-m", "mimic_viz.cli", "view", str(sim_log), "--save", str(out), "--layers", "nope"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1 and r.stderr.strip().startswith("error:") and len(r.stderr.strip().splitlines()) == 1


def test_rerun_draws_the_palettes_colours(full_rrd):
    """The recording's colours are the palette's (the figures and clips draw from the same one)."""
    from rerun.chunk import RrdReader

    from mimic_viz import style

    def packed(c) -> int:
        r, g, b, a = c.rgba()
        return (r << 24) | (g << 16) | (b << 8) | a

    out, _ = full_rrd
    want = {
        f"/{entities.FUTURE}": style.TRUTH,
        f"/{entities.GOAL}": style.GOAL,
        f"/{entities.PATH_ODOMETRY}": style.ODOMETRY,
        f"/{entities.GPS_FIX}": style.GPS,
    }
    seen = {}
    for ch in RrdReader(str(out)).stream().collect().stream():
        if ch.entity_path in want:
            rb = ch.to_record_batch()
            col = [n for n in rb.schema.names if n.endswith(":colors")]
            if col:
                seen.setdefault(ch.entity_path, set()).update(
                    v for row in rb.column(col[0]).to_pylist() if row for v in row
                )
    assert seen == {path: {packed(c)} for path, c in want.items()}


def test_camera_frames_go_out_in_chunks_of_bounded_bytes(sim_log, tmp_path, monkeypatch):
    """Frames are sent in chunks of about IMAGE_BATCH_BYTES (Rerun's writer is slow on large chunks), every frame
    once, in log-time order, the JPEG bytes as stored."""
    from rerun.chunk import RrdReader

    from mimic_viz.rerun import layers

    n, t, jpegs = _frames(sim_log)
    per_frame = len(jpegs[0])
    monkeypatch.setattr(layers, "IMAGE_BATCH_BYTES", 3 * per_frame)
    out = tmp_path / "image.rrd"
    view_logs([sim_log], Output(save=out), layers="image", opts=layers.LayerOptions(video="jpeg"))
    rows, times, first = [], [], None
    for ch in RrdReader(str(out)).stream():  # the chunks as written (collect() would compact them)
        if ch.entity_path != f"/{entities.IMAGE}" or ch.is_static:
            continue
        rb = ch.to_record_batch()
        rows.append(rb.num_rows)
        times += rb.column("log_time").cast("int64").to_pylist()
        if first is None:
            first = bytes(rb.column("EncodedImage:blob").to_pylist()[0][0])
    assert sum(rows) == n and sorted(times) == [int(x) for x in t]
    assert len(rows) > 1 and max(rows) <= layers.IMAGE_BATCH and max(rows) <= 6  # ~3 frames' bytes per chunk
    assert first == jpegs[0]
