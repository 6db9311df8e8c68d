import json

import numpy as np
import polars as pl
import pytest

from mimic_core.curation.config import CurationConfig
from mimic_core.expansion.audit import audit_log
from mimic_core.expansion.dataset import SAMPLE_KEYS, ExpandConfig, expand, load_sample
from mimic_core.expansion.perturb import PerturbConfig
from mimic_core.expansion.synth import SynthConfig, WindowSynth
from mimic_core.io import open_log
from mimic_viz.cli import main

SHORT = CurationConfig(history_frames=4, future_frames=6)


def catalog_for(log_path, every_s=0.6):
    with open_log(log_path) as log:
        t = log.frames.t_ns
    ts = np.arange(int(t[0]) + int(1.0e9), int(t[-1]) - int(1.5e9), int(every_s * 1e9))
    n = len(ts)
    return pl.DataFrame(
        {
            "log": [log_path.name] * n,
            "t_ns": ts,
            "frame": np.arange(n),
            "keep": [True] * n,
            "full_window": [True] * n,
            "window_abnormal": [False] * n,
            "split": ["train"] * n,
            "behavior": ["straight"] * n,
            "weight": [1.0] * n,
            "goal_x": [np.nan] * n,
            "goal_y": [np.nan] * n,
        }
    )


def small_cfg(**kw):
    return ExpandConfig(
        synth=SynthConfig(size=(32, 32), curation=SHORT, fuse=(-4,)), min_speed_mps=0.05, max_yaw_offset_deg=60.0, **kw
    )


def test_expand_writes_samples_an_index_and_resumes(tmp_path, tiny_log):
    cat = catalog_for(tiny_log)
    out = tmp_path / "out"
    cfg = small_cfg(alphas=(-0.3, 0.3), styles=("none", "dusk"))
    res = expand(cat, out, cfg, logs=[tiny_log.parent])
    idx = pl.read_parquet(res.index)
    assert len(idx) == 4 * len(cat) and res.ok > 0 and not res.failed
    ok = idx.filter(pl.col("status") == "ok")
    s = load_sample(out / ok["path"][0])
    assert set(SAMPLE_KEYS) <= set(s)
    Th, T = SHORT.history_frames, SHORT.future_frames
    assert s["images"].shape == (Th, 32, 32, 3) and s["images"].dtype == np.uint8
    assert s["hole"].shape == (Th, 32, 32) and s["future"].shape == (T, 3) and s["history"].shape == (Th, 3)
    assert s["camera"].shape == (16,) and s["goal"].shape == (3,)
    meta = s["meta"]
    assert meta["perturb"]["alpha"] in (-0.3, 0.3) and meta["style"] in ("none", "dusk")
    # the shift is recorded and returns to zero; it starts at zero unless the history stands (it then
    # starts further along the profile, off the path); the label ends on the recorded path
    assert 0.0 <= meta["start_phase"] <= 0.5
    assert (s["lateral"][0] == 0) == (meta["start_phase"] == 0) and abs(s["lateral"][-1]) < 1e-9
    assert np.allclose(s["poses"][-1, :2], s["recorded"][-1, :2])
    assert not list(out.rglob(".tmp-*"))
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*.npz")}
    res2 = expand(cat, out, cfg, logs=[tiny_log.parent])
    assert res2.ok == res.ok and {p: p.stat().st_mtime_ns for p in out.rglob("*.npz")} == before


def test_expand_reports_missing_logs_and_skips(tmp_path, tiny_log):
    cat = catalog_for(tiny_log).with_columns(pl.lit("gone.mcap").alias("log"))
    res = expand(cat, tmp_path / "o", small_cfg(), logs=[tiny_log.parent])
    assert res.failed and "not found" in res.failed[0][2]
    # the paper's 16 + 40 window (11 s) hardly fits a 12 s log: windows are skipped, most as incomplete
    res = expand(
        catalog_for(tiny_log), tmp_path / "o2", ExpandConfig(synth=SynthConfig(size=(32, 32))), logs=[tiny_log.parent]
    )
    assert res.ok < res.skipped and res.reasons["incomplete"] > res.skipped / 2


def test_synthesised_views_against_truth(tmp_path, tiny_log):
    r = audit_log(
        tiny_log, alpha=0.2, windows=2, size=(48, 48), curation=SHORT, dump=tmp_path / "dump", styles=("night",)
    )
    assert r["frames"] > 0 and r["windows"] >= 1
    assert r["psnr_db"] > 18 and 0 <= r["unfilled_fraction"] <= r["hole_fraction"] <= 1
    assert r["ssim"] > 0.4 and r["relit"]["night"]["edge_similarity"] > 0.8
    assert list((tmp_path / "dump").glob("*_panel.png"))


def test_window_synth_zero_offset_frames_are_originals(tiny_log):
    with open_log(tiny_log) as log:
        s = WindowSynth(log, SynthConfig(size=(32, 32), curation=SHORT, fuse=()))
        p = s.perturb(
            int(log.frames.t_ns[180]),
            PerturbConfig(alpha=0.3, profile="raised_cosine", min_speed_mps=0.05, max_yaw_offset_deg=60),
        )
        w = s.render_history(p)
        assert len(w.views) == SHORT.history_frames
        # raised cosine: no offset and no heading change at u = 0, so the first view is the original
        assert np.array_equal(w.views[0].image, w.originals[0])
        assert not np.array_equal(w.views[-1].image, w.originals[-1])


def test_cli_expand_and_audit(tmp_path, tiny_log, capsys):
    cat = catalog_for(tiny_log)
    cat_path = tmp_path / "catalog.parquet"
    cat.write_parquet(cat_path)
    rc = main(
        [
            "expand",
            str(cat_path),
            "--out",
            str(tmp_path / "x"),
            "--logs",
            str(tiny_log.parent),
            "--size",
            "32x32",
            "--alpha",
            "0.5",
            "--json",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] < out["skipped"] and out["skip_reasons"]["incomplete"] > 0
    rc = main(["audit", str(tiny_log), "--windows", "1", "--size", "32x32", "--alpha", "2.0", "--json"])
    # the paper's 16 + 40 window hardly fits the 12 s log, and the one that does cannot take a full 2 m
    # shift (the audit does not limit amplitudes): --json still gives the object, with no figures
    got = json.loads(capsys.readouterr().out)
    assert rc == 0 and got["windows"] == got["frames"] == 0 and got["psnr_db"] is None
    assert got["goals"] == {"psnr_db>=26": False, "unfilled<=0.02": False, "worst_seen_psnr_db>=20": False}
    assert main(["expand", str(cat_path), "--out", str(tmp_path / "y"), "--alpha", "x"]) == 1
    assert "--alpha" in capsys.readouterr().err


def test_viewer_expansion_layer_without_a_full_window_is_reported_skipped(tmp_path, capsys):
    # (the layer's content, on a log long enough, is tested with `mimic view` in tests/cli)
    from mimic_core.sim.simulate import SimConfig, simulate_log

    short = simulate_log(tmp_path / "short.mcap", SimConfig(seconds=6.0, seed=4, width=64, height=36)).path
    rrd = tmp_path / "x.rrd"
    assert main(["view", str(short), "--layers", "pose,expansion", "--save", str(rrd), "--json"]) == 0
    (res,) = json.loads(capsys.readouterr().out)
    assert "expansion" not in res["rows"] and res["skipped"] == {"expansion": "nothing in range"}
    assert res["rows"]["pose"] > 0 and rrd.is_file()


def test_audit_max_lateral_psnr_uses_the_largest_shift_for_negative_alpha():
    from mimic_core.expansion.audit import summarize

    def row(lat, psnr):
        return {
            "window": 0,
            "frame": 0,
            "lateral_m": lat,
            "yaw_offset_deg": 0.0,
            "mse": 1.0,
            "psnr": psnr,
            "ssim": 1.0,
            "psnr_warped": psnr,
            "hole_fraction": 0.0,
            "unfilled_fraction": 0.0,
            "psnr_all": psnr,
            "unseen_fraction": 0.1,
            "mse_seen": 1.0,
            "psnr_seen": psnr + 1.0,
        }

    for sign in (1.0, -1.0):
        out = summarize("x", [row(sign * 0.1, 40.0), row(sign * 0.5, 20.0)], [], {}, {})
        assert out["max_lateral_psnr_db"] == 20.0
        assert out["worst_frame_psnr_seen_db"] == 21.0 and out["unseen_fraction"] == 0.1


def test_cli_augmentation_figure_rejects_a_bad_suffix_up_front(tmp_path, tiny_log, capsys):
    rc = main(["figure", str(tiny_log), "--frames", "100", "--augmentation", "--out", str(tmp_path / "f.xyz")])
    err = capsys.readouterr().err
    assert rc == 1 and "must be .png, .pdf or .svg" in err and "internal error" not in err


def test_index_keeps_samples_of_earlier_runs(tmp_path, tiny_log):
    cat = catalog_for(tiny_log)
    out = tmp_path / "out"
    cfg = small_cfg(alphas=(0.3,), styles=("none",))
    first = expand(cat, out, cfg, logs=[tiny_log.parent], limit=1)
    assert len(pl.read_parquet(first.index)) == 1
    # a second run over other samples must not drop the first run's rows from the index
    rest = expand(cat.slice(1), out, cfg, logs=[tiny_log.parent])
    idx = pl.read_parquet(rest.index)
    assert len(idx) == len(cat) and idx["id"].n_unique() == len(cat)


def test_combine_pools_relit_metrics_with_missing_values():
    from mimic_core.expansion.audit import combine

    base = {
        "per_frame": [],
        "noise_floor_psnr_db": None,
        "alpha": 0.5,
        "profile": "sin",
        "depth": "log",
        "size": [32, 32],
        "fuse": [],
        "windows": 1,
    }
    a = dict(base, log="a", relit={"dusk": {"edge_similarity": 0.9, "ssim": 0.8, "psnr_db": None}})
    b = dict(base, log="b", relit={"dusk": {"edge_similarity": 0.7, "ssim": 0.6, "psnr_db": 30.0}})
    out = combine([a, b])
    d = out["relit"]["dusk"]
    assert d["edge_similarity"] == pytest.approx(0.8) and d["psnr_db"] == pytest.approx(30.0)


def test_limited_amplitudes_are_recorded_and_views_stored_as_jpeg(tmp_path, tiny_log):
    from mimic_core.expansion.dataset import amplitude_summary, coverage, decode_images, encode_images

    cat = catalog_for(tiny_log)
    # a 10 deg heading limit: the 0.3 m shift does not fit the 2 s windows, smaller ones do
    cfg = ExpandConfig(
        synth=SynthConfig(size=(32, 32), curation=SHORT, fuse=()),
        min_speed_mps=0.05,
        max_yaw_offset_deg=10.0,
        min_alpha=0.02,
        alphas=(0.3,),
    )
    res = expand(cat, tmp_path / "o", cfg, logs=[tiny_log.parent])
    idx = pl.read_parquet(res.index)
    ok = idx.filter(pl.col("status") == "ok")
    assert ok.height > 0 and (ok["alpha_used"] < 0.3).all() and (ok["alpha_used"] >= 0.02).all()
    turns = idx.filter(pl.col("reason") == "sharp_turn").height
    assert res.coverage == coverage(idx.to_dicts()) == ok.height / (ok.height + turns)
    assert res.amplitudes == amplitude_summary(idx.to_dicts()) and res.amplitudes["+0.30"]["limited"] == ok.height
    s = load_sample(tmp_path / "o" / ok["path"][0])
    assert s["meta"]["alpha_used"] == ok["alpha_used"][0] and abs(s["lateral"]).max() <= ok["alpha_used"][0] + 1e-9
    assert s["images"].shape == (SHORT.history_frames, 32, 32, 3)
    # JPEG round trip: shape kept, close to the raw views
    raw = np.stack(
        [np.roll(np.tile(np.linspace(0, 255, 64, dtype=np.uint8)[None, :, None], (48, 1, 3)), i, 1) for i in range(3)]
    )
    enc = encode_images(raw, 92)
    back = decode_images(enc["images_jpeg"], enc["images_jpeg_offsets"])
    assert back.shape == raw.shape and np.abs(back.astype(int) - raw).mean() < 2
    # with limiting off, the same windows are skipped as sharp_turn
    res_off = expand(cat, tmp_path / "off", replace_cfg(cfg, limit_amplitude=False), logs=[tiny_log.parent])
    assert res_off.reasons.get("sharp_turn", 0) >= ok.height and res_off.ok == 0


def replace_cfg(cfg, **kw):
    from dataclasses import replace

    return replace(cfg, **kw)
