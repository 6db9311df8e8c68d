"""`mimic audit`: help, a missing log, a log without simulator truth, no usable window, the audit itself."""

from __future__ import annotations

import json

from clihelpers import assert_one_line_error, check_help_and_example, run

from mimic_core.io.synthetic import write_synthetic_log
from mimic_core.sim.simulate import SimConfig, simulate_log


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "audit")


def test_a_missing_log_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "missing.mcap"
    rc, out, err = run(capsys, "audit", path)
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)


def test_a_log_without_simulator_truth_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "recorded.mcap"
    write_synthetic_log(path, 1.0)
    rc, out, err = run(capsys, "audit", path)
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)
    assert "/sim/truth" in err


def test_a_log_too_short_for_a_window_is_one_error_line(capsys, tmp_path):
    path = simulate_log(tmp_path / "short.mcap", SimConfig(seconds=1.0, seed=2, width=32, height=18)).path
    rc, out, err = run(capsys, "audit", path, "--size", "32x32")
    assert rc == 1 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: audit: no window of ") and str(path) in lines[0], err


def test_audits_synthesised_views_against_the_simulator(capsys, tmp_path, cli_log):
    dump = tmp_path / "dump"
    rc, out, err = run(
        capsys,
        "audit",
        cli_log,
        "--windows",
        "1",
        "--size",
        "32x32",
        "--alpha",
        "0.2",
        "--no-fuse",
        "--dump",
        dump,
        "--json",
    )
    assert rc == 0, err
    d = json.loads(out)
    assert d["log"] == str(cli_log) and d["alpha"] == 0.2 and d["size"] == [32, 32] and d["windows"] == 1
    assert d["frames"] == len(d["per_frame"]) == 16  # every history frame of a sin window is shifted
    assert 15 < d["psnr_db"] < 60 and 0 < d["ssim"] <= 1
    assert 0 <= d["unfilled_fraction"] <= d["hole_fraction"] <= 1
    assert d["noise_floor_psnr_db"] > d["psnr_db"]  # the synthesised view is worse than JPEG alone
    assert set(d["relit"]) == {"night", "dusk", "overcast", "low_sun", "rain", "warm", "cool"}
    assert all(0 < r["edge_similarity"] <= 1 for r in d["relit"].values())
    assert set(d["goals"]) == {"psnr_db>=26", "unfilled<=0.02", "worst_seen_psnr_db>=20"}
    kinds = sorted(p.name.rsplit("_", 1)[1] for p in dump.glob("*.png"))
    assert kinds == sorted(f"{k}.png" for k in ("synth", "true", "diff", "holes", "original", "panel"))


def test_text_output(capsys, cli_log):
    rc, out, err = run(capsys, "audit", cli_log, "--windows", "1", "--size", "32x32", "--alpha", "0.2", "--no-fuse")
    assert rc == 0, err
    lines = out.strip().splitlines()
    assert lines[0].startswith("1 log(s), 1 windows, 16 frames, alpha 0.2 m (sin), depth log")
    assert "PSNR" in lines[1] and "holes" in lines[2] and sum(ln.strip().startswith("relit") for ln in lines) == 7
