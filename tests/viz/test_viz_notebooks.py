"""The notebooks (jupytext percent scripts) run top to bottom on the tiny test logs and make what they promise."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from rrd import rrd_summary

NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("[0-9][0-9]_*.py"))


def _image(path: Path) -> np.ndarray:
    img = cv2.imread(str(path))
    assert img is not None, f"{path} is not an image"
    assert img.std() > 10, f"{path} is blank"
    return img


def _video_frames(path: Path) -> tuple[float, tuple[int, int], int]:
    cap = cv2.VideoCapture(str(path))
    try:
        assert cap.isOpened(), path
        fps, size = (
            cap.get(cv2.CAP_PROP_FPS),
            (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))),
        )
        n = 0
        while cap.read()[0]:
            n += 1
    finally:
        cap.release()
    return fps, size, n


def check_scrub_a_log(ns: dict, out: Path, sim_dir: Path, catalog) -> None:
    """A recording of the middle half of the first log, with every layer the log supports."""
    from mimic_core.io import open_log

    res = ns["res"]
    assert res.path == out / "scrub.rrd" and res.path.is_file()
    with open_log(sim_dir / "log_000.mcap") as log:
        s = (log.frames.t_ns - log.start_ns) / 1e9
        in_range = int(((s >= ns["start"]) & (s <= ns["end"])).sum())
    assert 0 < in_range < len(s)
    assert res.rows["image"] == in_range
    expected = {"image", "depth", "semantic", "pose", "gps", "future", "cloud", "series", "labels", "goal"}
    assert expected <= {k for k, n in res.rows.items() if n > 0}, res.rows
    entities = rrd_summary(res.path)
    on_frames = [e for e in entities.values() if "frame" in e["timelines"]]
    assert max(e["rows"] for e in on_frames) == in_range  # one row per camera frame in the range, no more


def check_audit_curation(ns: dict, out: Path, sim_dir: Path, catalog) -> None:
    """Per-log agreement with the truth (the catalog's wrong stretch shows) and the curation plot."""
    rows = ns["summary"].to_dicts()
    assert [r["log"] for r in rows] == ["log_000.mcap"]  # the only log in the test's catalog
    assert rows[0]["samples"] == catalog.height
    # the catalog is the truth except a stretch labelled turn_left (flagged abnormal): exactly those disagree
    assert rows[0]["behaviour_accuracy"] == pytest.approx(1.0 - catalog["abnormal"].mean())
    assert ns["png"] == out / "curation_stats.png"
    h, w = _image(ns["png"]).shape[:2]
    assert h > 300 and w > 300


def check_qualitative_figures(ns: dict, out: Path, sim_dir: Path, catalog) -> None:
    """A 2 x 2 grid of panels as PDF and PNG, and a 2 s clip at the camera's rate, twice its size."""
    assert ns["fig"] == out / "qualitative.pdf" and ns["fig"].read_bytes()[:5] == b"%PDF-"
    h, w = _image(ns["png"]).shape[:2]
    assert w > h > 400  # four 16:9 panels in two rows, a legend below
    fps, size, n = _video_frames(ns["clip"])
    assert fps == 20 and size == (320, 180) and n == 40  # 1 s to 3 s of a 160x90, 20 Hz log, scaled by 2


CHECKS = {
    "01_scrub_a_log": check_scrub_a_log,
    "02_audit_curation": check_audit_curation,
    "03_qualitative_figures": check_qualitative_figures,
}


@pytest.mark.parametrize("nb", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_makes_its_outputs(nb, sim_dir, catalog, tmp_path, monkeypatch):
    cat = tmp_path / "catalog.parquet"
    catalog.write_parquet(cat)
    out = tmp_path / "out"
    monkeypatch.setenv("MIMIC_NB_LOGS", str(sim_dir))
    monkeypatch.setenv("MIMIC_NB_OUT", str(out))
    monkeypatch.setenv("MIMIC_NB_CATALOG", str(cat))
    monkeypatch.syspath_prepend(str(nb.parent))
    monkeypatch.setattr(sys, "argv", [str(nb)])
    import matplotlib

    matplotlib.use("Agg")
    ns = runpy.run_path(str(nb), run_name="__main__")
    CHECKS[nb.stem](ns, out, sim_dir, catalog)


def test_every_notebook_has_its_checks():
    assert len(NOTEBOOKS) >= 3, NOTEBOOKS
    assert sorted(p.stem for p in NOTEBOOKS) == sorted(CHECKS)
