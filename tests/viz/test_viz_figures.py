"""Figures, clips and curation plots: projections land where the camera model says; files are right."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import polars as pl
import pytest

from mimic_core.errors import ConfigError

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")


@pytest.fixture()
def loop_log(tmp_path):
    from mimic_core.io.synthetic import write_synthetic_log

    p = tmp_path / "loop.mcap"
    write_synthetic_log(p, seconds=4.0, width=160, height=90)
    return p


def test_projected_future_lands_where_the_camera_model_puts_it(loop_log):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mimic_core.io import open_log
    from mimic_viz.excerpt import LogExcerpt
    from mimic_viz.figures.panels import _ego_future, draw_frame
    from mimic_viz.style import TRUTH

    with open_log(loop_log) as log:
        excerpt = LogExcerpt(log)
        i = 10
        fut = _ego_future(excerpt, i)
        # independent of the excerpt helpers: ego ground point -> camera frame -> KB fisheye
        s = log.frames.state(int(excerpt.frame_numbers[i]))
        j = 20  # 2 s ahead
        p_ego = np.array([fut[j, 0], fut[j, 1], 0.0])
        expect = log.camera.project(log.mount.T_cam_ego.apply(p_ego[None]))[0]
        # the ego point really is the recorded pose 2 s later, seen from frame i
        later = log.trajectory.states_at(np.array([s.t_ns + 2_000_000_000]))
        dx, dy = later["x"][0] - s.x, later["y"][0] - s.y
        assert np.allclose(
            [np.cos(s.yaw) * dx + np.sin(s.yaw) * dy, -np.sin(s.yaw) * dx + np.cos(s.yaw) * dy], fut[j], atol=1e-6
        )
        fig, ax = plt.subplots()
        draw_frame(ax, excerpt, i, inset=False)
        gt_lines = [ln for ln in ax.lines if matplotlib.colors.to_hex(ln.get_color()) == TRUTH.hex]
        assert gt_lines
        pts = np.concatenate([ln.get_xydata() for ln in gt_lines])
        assert np.min(np.linalg.norm(pts - expect, axis=1)) < 1e-6
        # the 2 s dot of the overlay is at the same pixel
        ov = excerpt.overlay(i)
        assert np.min(np.linalg.norm(ov.marks_uv - expect, axis=1)) < 1e-6
        plt.close(fig)


def test_figure_formats_and_grid(sim_log, catalog, tmp_path):
    from mimic_viz.figures import Modes, frame_figure

    t = np.linspace(0, 1, 21)
    modes = {
        60: Modes(np.stack([np.column_stack([6 * t, a * t**2]) for a in (0.0, 1.0, -1.0)]), np.array([0.5, 0.3, 0.2]))
    }
    for suffix in (".png", ".pdf", ".svg"):
        out = frame_figure(sim_log, [10, 40, 60, 79], tmp_path / f"fig{suffix}", catalog=catalog, modes=modes)
        assert out.exists() and out.stat().st_size > 1000
    img = cv2.imread(str(tmp_path / "fig.png"))
    assert img.shape[1] > img.shape[0]  # 2 x 2 grid of wide panels
    with pytest.raises(ConfigError, match="png"):
        frame_figure(sim_log, [1], tmp_path / "fig.jpg")
    with pytest.raises(ConfigError, match="frame 999"):
        frame_figure(sim_log, [999], tmp_path / "f.png")
    with pytest.raises(ConfigError, match=r"\(M, T, 2\)"):
        Modes(np.zeros((3, 2)), np.zeros(3))


def test_clip_has_every_frame(loop_log, tmp_path):
    from mimic_viz.figures import render_clip

    out = render_clip(loop_log, tmp_path / "c.mp4", start_s=1.0, end_s=2.0, scale=1.0)
    cap = cv2.VideoCapture(str(out))
    n = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        n += 1
        assert frame.shape[:2] == (90, 160)
    assert n == 20


def test_curation_plot_from_a_small_catalog(catalog, tmp_path):
    from mimic_viz.figures import plot_curation_stats

    out = plot_curation_stats(catalog, tmp_path / "stats.png")
    img = cv2.imread(str(out))
    assert out == tmp_path / "stats.png" and img is not None and min(img.shape[:2]) > 300 and img.std() > 10
    # only the required columns: still a plot
    out = plot_curation_stats(pl.DataFrame({"log": ["a", "a", "b"], "t_ns": [0, 200_000_000, 0]}), tmp_path / "s.svg")
    svg = out.read_text()
    assert out == tmp_path / "s.svg" and "<svg" in svg and svg.rstrip().endswith("</svg>")
    with pytest.raises(ConfigError, match="empty"):
        plot_curation_stats(catalog.head(0), tmp_path / "e.png")


def test_cli_figure_and_clip(sim_log, tmp_path):
    from mimic_viz.cli import main

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["figure", str(sim_log), "--frames", "5,50", "--out", str(tmp_path / "f.png")]) == 0
        assert main(["clip", str(sim_log), "--start", "0", "--end", "0.5", "--out", str(tmp_path / "c.mp4")]) == 0
        assert main(["figure", str(sim_log), "--frames", "a,b", "--out", str(tmp_path / "g.png")]) == 1
    panels = cv2.imread(str(tmp_path / "f.png"))
    assert panels is not None and panels.shape[1] > panels.shape[0] and panels.std() > 10  # two panels in a row
    cap = cv2.VideoCapture(str(tmp_path / "c.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n == 10  # 0.5 s at 20 Hz
    assert not (tmp_path / "g.png").exists()


def test_clip_interrupted_leaves_no_temporary_file(loop_log, tmp_path, monkeypatch):
    from mimic_viz.figures import clip

    real, calls = clip.render_frame, []

    def failing(excerpt, i, scale=2.0, image=None):
        calls.append(i)
        if len(calls) > 3:
            raise KeyboardInterrupt
        return real(excerpt, i, scale, image)

    monkeypatch.setattr(clip, "render_frame", failing)
    with pytest.raises(KeyboardInterrupt):
        clip.render_clip(loop_log, tmp_path / "out" / "c.mp4", start_s=1.0, end_s=2.0, scale=1.0)
    assert list((tmp_path / "out").iterdir()) == []
