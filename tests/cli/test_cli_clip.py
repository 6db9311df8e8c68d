"""`mimic clip`: help, a missing log, an MP4 of the asked time range."""

from __future__ import annotations

import cv2
from clihelpers import assert_one_line_error, check_help_and_example, run


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "clip")


def test_a_missing_log_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "missing.mcap"
    rc, _out, err = run(capsys, "clip", path, "--out", tmp_path / "c.mp4")
    assert rc == 1
    assert_one_line_error(err, path)
    assert not (tmp_path / "c.mp4").exists()


def test_an_mp4_of_the_time_range(capsys, tmp_path, cli_log, cli_catalog):
    mp4 = tmp_path / "clips" / "c.mp4"
    rc, out, err = run(
        capsys, "clip", cli_log, "--start", "2", "--end", "3", "--catalog", cli_catalog, "--out", mp4, "--scale", "2"
    )
    assert rc == 0, err
    assert out.strip() == f"wrote {mp4}"
    cap = cv2.VideoCapture(str(mp4))
    try:
        assert cap.get(cv2.CAP_PROP_FPS) == 20
        assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (128, 72)  # 64x36 x 2
        frames = []
        while True:
            ok, f = cap.read()
            if not ok:
                break
            frames.append(f)
    finally:
        cap.release()
    assert len(frames) == 20  # 1 s at 20 Hz
    assert frames[0].std() > 10 and not (frames[0] == frames[-1]).all()  # real images, and they move
    assert not list(mp4.parent.glob("*.tmp.*"))
