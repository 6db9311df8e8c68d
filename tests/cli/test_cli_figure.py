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
    rc, out, err = run(
        capsys,
        "figure",
        cli_log,
        "--frames",
        "120,121",
        "--predictions",
        policy.predictions[0],
        "--samples",
        policy.samples[0],
        "--out",
        with_modes,
    )
    assert rc == 0, err
    assert out.strip() == f"wrote {with_modes}"
    assert err.strip() == (
        f"warning: {cli_log}: frame 121 is no sample in {policy.samples[0]}; its panel shows no modes"
    )
    assert best_mode_pixels(plain) == 0 and best_mode_pixels(with_modes) > 100  # the best mode, in green


def test_a_recovery_sample_is_drawn_from_its_shifted_view(capsys, tmp_path, cli_log):
    """Two samples at one frame, the recorded one and a recovery one: --subset recovery draws the
    recovery sample over the view synthesised from its shifted pose with its own label (as mimic
    failures does, through the same shifted_view), --subset regular the recorded frame."""
    import warnings

    import numpy as np

    from mimic_core.eval.contract import prediction_rows, write_predictions, write_samples
    from mimic_core.expansion.dataset import sample_id
    from mimic_core.expansion.errors import WindowSkipped
    from mimic_core.expansion.perturb import PerturbConfig
    from mimic_core.expansion.synth import WindowSynth
    from mimic_core.io import open_log
    from mimic_viz.commands.figure import policy_panels

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(cli_log) as log:
            synth, frame = WindowSynth(log), None
            for k in range(0, len(log.frames), 4):  # the first frame whose window can be shifted
                try:
                    synth.perturb(int(log.frames.t_ns[k]), PerturbConfig(alpha=0.5))
                except WindowSkipped:
                    continue
                frame, t = k, int(log.frames.t_ns[k])
                recorded = log.frames.image(k)
                break
    assert frame is not None
    steps = np.arange(1, 41, dtype=np.float32) * 0.2
    gt = np.stack([np.stack([steps, dy * steps, np.zeros(40, np.float32)], -1) for dy in (0.0, -0.3)])
    ids = [f"{cli_log.stem}_{t}", sample_id(cli_log.name, t, 0.5, "sin", "none")]
    common = {"log": [cli_log.name] * 2, "t_ns": [t, t]}
    samples = write_samples(
        tmp_path / "SAMPLES.parquet",
        {
            "sample_id": ids,
            **common,
            "frame": [frame, frame],
            "split": ["test"] * 2,
            "subset": ["regular", "recovery"],
            "behavior": ["straight"] * 2,
            "gt": gt,
            "valid": np.ones((2, 40), bool),
        },
        {"catalog_hash": "c"},
    )
    preds = write_predictions(
        tmp_path / "PREDICTIONS.parquet",
        prediction_rows(
            "final",
            np.array(ids, object),
            np.array(common["log"], object),
            np.array([t, t]),
            gt[:, None],
            np.ones((2, 1), np.float32),
        ),
        {"config_hash": "h", "catalog_hash": "c"},
    )

    regular = policy_panels(cli_log, [frame], [preds], [samples], "regular")
    assert frame in regular.modes and not regular.images and regular.title() is None
    recovery = policy_panels(cli_log, [frame], [preds], [samples], "recovery")
    image = recovery.images[frame]
    assert image.shape == recorded.shape and np.abs(image.astype(int) - recorded.astype(int)).mean() > 2
    np.testing.assert_allclose(recovery.truths[frame], gt[1, :, :2])
    assert ids[1] in recovery.title()

    pngs = {}
    for subset in ("regular", "recovery"):
        pngs[subset] = tmp_path / f"{subset}.png"
        rc, out, err = run(
            capsys,
            "figure",
            cli_log,
            "--frames",
            frame,
            "--predictions",
            preds,
            "--samples",
            samples,
            "--subset",
            subset,
            "--out",
            pngs[subset],
        )
        assert rc == 0 and err == "" and out.strip() == f"wrote {pngs[subset]}", err
    a, b = cv2.imread(str(pngs["regular"])), cv2.imread(str(pngs["recovery"]))
    assert a.shape != b.shape or np.abs(a.astype(int) - b.astype(int)).mean() > 1


def test_camera_draws_the_panels_of_that_camera(capsys, tmp_path, sim_cameras_log):
    front, rear = tmp_path / "front.png", tmp_path / "rear.png"
    for camera, png in (("front", front), ("rear", rear)):
        rc, _out, err = run(
            capsys, "figure", sim_cameras_log, "--frames", "8", "--no-inset", "--camera", camera, "--out", png
        )
        assert rc == 0, err
    a, b = cv2.imread(str(front)), cv2.imread(str(rear))
    assert a.shape == b.shape and float(abs(a.astype(int) - b.astype(int)).mean()) > 5  # another picture
    rc, _out, err = run(
        capsys, "figure", sim_cameras_log, "--frames", "8", "--camera", "top", "--out", tmp_path / "x.png"
    )
    assert rc == 1
    assert_one_line_error(err, sim_cameras_log)
    assert "(cameras: front, left, right, rear)" in err
