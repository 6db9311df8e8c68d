"""`mimic figure`: help, a missing log, bad frames, panels as PNG and PDF."""

from __future__ import annotations

import cv2
from clihelpers import assert_one_line_error, best_mode_pixels, check_help_and_example, run, viz_helpers


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "figure")


def test_a_missing_log_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "missing.mcap"
    rc, out, err = run(capsys, "figure", path, "--frames", "1", "--out", tmp_path / "f.png")
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)
    assert not (tmp_path / "f.png").exists()


def test_bad_frames_are_one_error_line(capsys, tmp_path, cli_log):
    rc, _out, err = run(capsys, "figure", cli_log, "--frames", "1,x", "--out", tmp_path / "f.png")
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "--frames" in err and "'1,x'" in err
    rc, _out, err = run(capsys, "figure", cli_log, "--frames", "99999", "--out", tmp_path / "f.png")
    assert rc == 1
    assert_one_line_error(err, cli_log)
    assert "99999" in err and "0..319" in err
    assert not (tmp_path / "f.png").exists()


def test_panels_as_png_and_pdf(capsys, tmp_path, cli_log, cli_catalog):
    png = tmp_path / "figs" / "panels.png"
    rc, out, err = run(capsys, "figure", cli_log, "--frames", "60,200", "--catalog", cli_catalog, "--out", png)
    assert rc == 0, err
    assert out.strip() == f"wrote {png}"
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] > img.shape[0] > 100  # two panels side by side
    assert img.std() > 10
    pdf = tmp_path / "panels.pdf"
    rc, out, err = run(capsys, "figure", cli_log, "--frames", "60", "--no-inset", "--out", pdf)
    assert rc == 0, err
    assert pdf.read_bytes()[:5] == b"%PDF-"
    assert not list(tmp_path.rglob("*.tmp.*"))


def test_panels_with_a_policys_modes(capsys, tmp_path, cli_log):
    policy, frames = viz_helpers().write_policy_files(cli_log, tmp_path / "policy")
    assert 120 in frames
    plain, with_modes = tmp_path / "plain.png", tmp_path / "modes.png"
    rc, _out, err = run(capsys, "figure", cli_log, "--frames", "120", "--out", plain)
    assert rc == 0, err
    rc, out, err = run(capsys, "figure", cli_log, "--frames", "120,121", "--predictions", policy.predictions[0],
                       "--samples", policy.samples[0], "--out", with_modes)
    assert rc == 0, err
    assert out.strip() == f"wrote {with_modes}"
    assert err.strip() == (f"warning: {cli_log}: frame 121 is no sample in {policy.samples[0]}; "
                           f"its panel shows no modes")
    assert best_mode_pixels(plain) == 0 and best_mode_pixels(with_modes) > 100  # the best mode, in green
