"""`mimic info` and the CLI's error handling: exit codes, one-line errors, warnings on stderr, --help examples."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from clihelpers import UsageError, assert_one_line_error, check_help_and_example, example_argv, parse_example, run

from mimic_core.io.synthetic import write_synthetic_log
from mimic_viz.cli import app
from mimic_viz.commands import COMMANDS, module_name

EXTERNAL = (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "external-mcap").resolve()
EXTERNAL_FILES = sorted(EXTERNAL.glob("*.mcap")) if EXTERNAL.is_dir() else []


@pytest.fixture(scope="module")
def good_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "good.mcap"
    write_synthetic_log(path, 3.0, chunk_size=8 * 1024)
    return path


def test_info_on_a_good_log(capsys, good_log):
    rc, out, err = run(capsys, "info", good_log)
    assert rc == 0, err
    assert err == ""
    for text in (
        "/camera/front/image",
        "foxglove.CompressedImage",
        "/robot/odometry",
        "Camera:",
        "60 frames",
        "kannala_brandt",
        "Trajectory (odometry)",
    ):
        assert text in out, text
    assert "error" not in out.lower()


def test_info_json_is_one_object(capsys, good_log):
    rc, out, err = run(capsys, "info", good_log, "--json")
    assert rc == 0, err
    d = json.loads(out)  # the whole of stdout is one JSON document
    assert isinstance(d, dict)
    assert out.strip().count("\n") == 0
    assert d["has_camera"] is True and d["camera"]["frames"] == 60
    assert d["duration_s"] == pytest.approx(2.95)
    assert {c["topic"]: c["count"] for c in d["channels"]}["/camera/front/image"] == 60
    assert d["trajectory"]["distance_m"] == pytest.approx(1.3 * 2.95, rel=1e-3)
    assert d["warnings"] == []


@pytest.mark.parametrize("kind", ["text", "empty", "missing", "directory"])
def test_unreadable_input_is_exit_1_and_one_line(capsys, tmp_path, kind):
    path = tmp_path / f"{kind}.mcap"
    if kind == "text":
        path.write_text("not an mcap file\n")
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "directory":
        path.mkdir()
    rc, out, err = run(capsys, "info", path)
    assert rc == 1
    assert out == ""
    assert_one_line_error(err, path)
    if kind == "empty":
        assert "empty" in err
    if kind == "missing":
        assert "no such file" in err


@pytest.mark.parametrize(
    "argv",
    [
        ("info", "{missing}.mcap"),  # the MCAP reader
        ("curate", "{missing}", "--out", "{tmp}/catalog.parquet"),  # the search for logs
        ("eval", "{missing}.parquet", "--samples", "{missing}.parquet"),  # the PREDICTIONS/SAMPLES contract
        ("failures", "{missing}.parquet"),  # the per-sample errors file
        ("view", "{missing}", "--save", "{tmp}/out.rrd"),  # a folder of logs
        ("serve", "{missing}"),  # the web UI's root
    ],
    ids=lambda a: a[0],
)
def test_a_missing_path_reads_the_same_in_every_command(capsys, tmp_path, argv):
    from mimic_core.errors import NO_SUCH_FILE

    args = [a.format(missing=tmp_path / "missing", tmp=tmp_path) for a in argv]
    rc, out, err = run(capsys, *args)
    assert rc == 1 and out == ""
    assert err.strip() == f"error: {args[1]}: {NO_SUCH_FILE}", err


def test_an_os_error_about_a_missing_path_reads_as_the_toolkits_own():
    from mimic_core.errors import NO_SUCH_FILE
    from mimic_viz.commands._common import _os_error_line

    assert (
        _os_error_line(FileNotFoundError(2, "No such file or directory", "out/x.png")) == f"out/x.png: {NO_SUCH_FILE}"
    )
    assert _os_error_line(FileExistsError(17, "File exists", "out")) == "out: File exists"


def test_stdout_has_no_stray_blank_lines_or_dangling_separators(capsys, tmp_path, cli_log, cli_catalog):
    """Off a terminal (here, a pipe) a progress bar shows nothing; rich used to print a blank line on stdout when
    one stopped. And no printed line ends in a separator (stats' split line wrapped after its "; ")."""
    cases = [
        ("simulate", tmp_path / "sim", "--logs", "1", "--seconds", "4", "--size", "64x36", "--json"),
        ("curate", cli_log, "--out", tmp_path / "catalog.parquet"),
        ("stats", cli_catalog),
        ("clip", cli_log, "--start", "1", "--end", "2", "--out", tmp_path / "clip.mp4"),
        ("figure", cli_log, "--frames", "10,100", "--out", tmp_path / "figure.png"),
    ]
    for argv in cases:
        rc, out, err = run(capsys, *argv)
        assert rc == 0, err
        lines = out.splitlines()
        assert lines and all(ln.strip() for ln in lines), (argv[0], out)
        assert not any(ln.rstrip().endswith((";", ",")) for ln in lines), (argv[0], out)
        if argv[0] == "stats":
            assert any(ln.startswith("kept samples train ") for ln in lines), out


def test_json_error_is_also_one_line_on_stderr(capsys, tmp_path):
    path = tmp_path / "missing.mcap"
    rc, out, err = run(capsys, "info", path, "--json")
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)


def test_truncated_log_is_a_warning_and_exit_0(capsys, tmp_path, good_log):
    data = good_log.read_bytes()
    path = tmp_path / "truncated.mcap"
    path.write_bytes(data[: int(len(data) * 0.6)])
    rc, out, err = run(capsys, "info", path)
    assert rc == 0, err
    warn_lines = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert any("truncated" in ln and str(path) in ln for ln in warn_lines), err
    assert all(ln.startswith("warning:") for ln in err.splitlines()), err  # nothing but one-line warnings
    assert "Traceback" not in err
    assert "Camera:" in out
    # and in --json mode the same warning is in the object
    rc, out, _err = run(capsys, "info", path, "--json")
    assert rc == 0 and any("truncated" in w for w in json.loads(out)["warnings"])


def test_debug_shows_the_traceback(capsys, tmp_path):
    path = tmp_path / "bad.mcap"
    path.write_text("nope")
    rc, _out, err = run(capsys, "--debug", "info", path)
    assert rc == 1
    assert "Traceback (most recent call last)" in err
    assert "NotMcapError" in err
    assert err.strip().splitlines()[-1].startswith(f"error: {path}: ")


def test_internal_error_with_a_multiline_message_is_still_one_line(capsys, good_log, monkeypatch):
    import mimic_core.io.describe as describe

    def boom(log):
        raise RuntimeError("first line\n\nResolved plan until failure:\n  ...")

    monkeypatch.setattr(describe, "describe_log", boom)
    rc, _out, err = run(capsys, "info", good_log)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "RuntimeError: first line" in lines[0] and "--debug" in lines[0], err


def _help_text(capsys, *argv):
    rc, out, err = run(capsys, *argv, "--help")
    assert rc == 0, err
    return out


def test_every_command_help_has_an_example_that_parses(capsys):
    """Each command's help shows an example, and it parses as the command's arguments (not run); so does the
    top-level help's."""
    import typer.main

    assert "Example: mimic info" in " ".join(_help_text(capsys).split())
    commands = typer.main.get_command(app).commands
    root = example_argv(typer.main.get_command(app).help, "info")
    commands["info"].make_context("info", root[1:])
    names = [c.name or c.callback.__name__ for c in app.registered_commands]
    assert set(COMMANDS) <= set(names)
    for name in names:
        check_help_and_example(capsys, name)


def test_a_broken_example_fails_the_check():
    """The example check parses: an unknown option, a bad value or a missing argument in an example fails it."""
    import typer
    import typer.main

    def command_with(example: str):
        demo = typer.Typer()

        @demo.command(help=f"Demo.\n\nExample: mimic demo {example}")
        def demo_cmd(path: str, k: int = typer.Option(1, "--k", min=1)) -> None:
            raise AssertionError("the example must not run")

        return typer.main.get_command(demo)

    parse_example(command_with("a.parquet --k 3"), "demo")
    for broken in ["a.parquet --kk 3", "a.parquet --k three", "a.parquet --k 0", "--k 3"]:
        with pytest.raises(UsageError):
            parse_example(command_with(broken), "demo")


def test_info_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "info")


def test_every_command_has_its_own_cli_tests():
    """A command added to the CLI comes with tests/cli/test_cli_<command>.py."""
    here = Path(__file__).resolve().parent
    assert [n for n in COMMANDS if not (here / f"test_cli_{module_name(n)}.py").is_file()] == []


def test_no_arguments_shows_help_not_a_traceback(capsys):
    rc, out, err = run(capsys)
    assert "Traceback" not in out + err
    assert "info" in out + err
    assert rc in (0, 2)


def test_version_is_the_one_the_package_states(capsys):
    """`mimic --version` prints mimic_core.__version__ (the one place it is stated) and imports no heavy library."""
    import mimic_core

    rc, out, err = run(capsys, "--version")
    assert (rc, out, err) == (0, f"mimic-toolkit {mimic_core.__version__}\n", "")
    code = (
        "import sys; from mimic_viz.cli import main; main(['--version']); "
        "heavy = {'torch', 'rerun', 'polars', 'numpy', 'cv2', 'matplotlib', 'multiprocessing'}; "
        "print(sorted(heavy & set(sys.modules)))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.splitlines()[-1] == "[]", r.stdout + r.stderr


@pytest.mark.parametrize("bad", ["camera", "=/camera/front/image", "camera="])
def test_malformed_role_is_a_usage_error(capsys, good_log, bad):
    rc, _out, err = run(capsys, "info", good_log, "--role", bad)
    assert rc != 0
    assert "--role" in err and "ROLE=TOPIC" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "pair, words", [("wheels=/robot/odometry", "unknown topic role"), ("camera=/no/such/topic", "not in the log")]
)
def test_bad_role_value_is_a_one_line_error(capsys, good_log, pair, words):
    rc, _out, err = run(capsys, "info", good_log, "--role", pair)
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], err


def test_role_override_is_used(capsys, tmp_path):
    path = tmp_path / "two_cams.mcap"
    write_synthetic_log(path, 1.0, semantic=True)
    rc, out, err = run(capsys, "info", path, "--json", "--role", "camera=/camera/front/semantic")
    assert rc == 0, err
    d = json.loads(out)
    assert d["roles"]["camera"] == "/camera/front/semantic"  # detected: /camera/front/image
    assert d["camera"]["topic"] == "/camera/front/semantic" and d["camera"]["frames"] == 20


def test_gps_role_on_a_topic_without_fixes_is_a_warning(capsys, good_log):
    # gps_row raised TypeError on a calibration message: an internal error instead of a warning.
    rc, out, err = run(capsys, "info", good_log, "--json", "--role", "gps=/camera/front/calibration")
    assert rc == 0, err
    assert "/camera/front/calibration is not a GPS fix" in err and "internal error" not in err
    assert json.loads(out)["trajectory"]["source"] == "odometry"


@pytest.mark.skipif(not EXTERNAL_FILES, reason=f"no external MCAP files at {EXTERNAL}")
@pytest.mark.parametrize("path", EXTERNAL_FILES, ids=[p.name for p in EXTERNAL_FILES])
def test_info_on_external_files_says_there_is_no_camera(capsys, path):
    rc, out, err = run(capsys, "info", path)
    assert rc == 0, err
    assert "no camera" in out.lower()
    assert "Traceback" not in err and "error" not in err
    rc, out, err = run(capsys, "info", path, "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["has_camera"] is False and d["camera"] is None
    assert d["message_count"] > 0


def _console_script() -> str | None:
    cand = Path(sys.executable).parent / "mimic"
    if cand.exists():
        return str(cand)
    return shutil.which("mimic")


@pytest.mark.skipif(_console_script() is None, reason="the `mimic` console script is not installed")
def test_console_script_end_to_end(tmp_path, good_log):
    exe = _console_script()
    env = {**os.environ, "COLUMNS": "200"}
    ok = subprocess.run([exe, "info", str(good_log), "--json"], capture_output=True, text=True, env=env, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["camera"]["frames"] == 60
    missing = tmp_path / "missing.mcap"
    bad = subprocess.run([exe, "info", str(missing)], capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 1
    assert bad.stdout == ""
    assert_one_line_error(bad.stderr, missing)


def _flip_a_chunk(src, dst) -> int:
    """Copy ``src`` to ``dst`` with 16 bytes flipped in the records of its middle chunk; returns that chunk's number."""
    from mimic_core.io.mcap_file import McapFile

    with McapFile(src) as f:
        i = len(f.chunks) // 2
        ch = f.chunks[i]
        mid = ch.records_offset + ch.records_size // 2
    data = bytearray(Path(src).read_bytes())
    for k in range(mid, mid + 16):
        data[k] ^= 0xFF
    Path(dst).write_bytes(bytes(data))
    return i


def test_chunks_are_crc_checked_when_first_read_and_all_with_check(capsys, tmp_path):
    import warnings

    from mimic_core.errors import FrameIndexError
    from mimic_core.io import open_log

    src = tmp_path / "src.mcap"
    write_synthetic_log(src, 3.0, chunk_size=8 * 1024, compression="none")
    bad = tmp_path / "bad.mcap"
    i = _flip_a_chunk(src, bad)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(bad) as log:
            frames = log.frames
            assert not any(ch.verified or ch.bad for ch in log.file.chunks)  # opening and indexing read no chunk
            assert len(frames) == 60
            in_bad = np.flatnonzero(log.file.opened_channel_index(frames.channel.id).chunk == i)
            assert len(in_bad)
            with pytest.raises(FrameIndexError, match="damaged chunk"):
                frames.encoded(int(in_bad[0]))
            assert [x.kind for x in log.issues] == ["bad_chunk"]
            assert frames.encoded(0).data  # the others still read
    rc, out, err = run(capsys, "info", bad, "--check", "--json")
    assert rc == 0
    assert f"warning: {bad}: skipped the chunk at byte" in err and "fails its CRC" in err
    d = json.loads(out)
    assert d["check"] == {"chunks": d["chunks"], "with_crc": d["chunks"], "bad": 1}
    assert d["camera"]["frames"] == 60
    rc, out, err = run(capsys, "info", src, "--check")
    assert rc == 0 and err == ""
    assert "CRC-checked" in out and "all pass" in out


# -- several cameras ------------------------------------------------------------------------------


def test_info_lists_every_camera_of_another_writers_log(capsys, ros2_two_camera_log):
    rc, out, err = run(capsys, "info", ros2_two_camera_log, "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert [
        (c["name"], c["topic"], c["calibration_topic"], c["width"], c["height"], c["frames"]) for c in d["cameras"]
    ] == [
        ("front", "/front_camera/image_raw/compressed", "/front_camera/camera_info", 64, 48, 20),
        ("left", "/left_camera/image_raw/compressed", "/left_camera/camera_info", 80, 60, 20),
    ]
    assert [c["rate_hz"] for c in d["cameras"]] == [10.0, 10.0] and [c["selected"] for c in d["cameras"]] == [
        True,
        False,
    ]
    assert d["roles"]["camera"] == d["roles"]["camera:front"] and d["roles"]["camera:left"].startswith("/left_camera")
    rc, out, err = run(capsys, "info", ros2_two_camera_log)
    assert rc == 0, err
    assert "Cameras" in out
    for line in (
        "front (selected) │ /front_camera/image_raw/compressed │ /front_camera/camera_info │ 64x48",
        "left             │ /left_camera/image_raw/compressed  │ /left_camera/camera_info  │ 80x60",
    ):
        assert line in out, out
    assert "│ camera:left " in out and "│ calibration:left " in out  # the channel table's role column


def test_info_camera_selects_one_and_an_unknown_name_is_one_line(capsys, sim_cameras_log):
    rc, out, err = run(capsys, "info", sim_cameras_log, "--camera", "rear", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["camera"]["topic"] == "/camera/rear/image" and d["roles"]["calibration"] == "/camera/rear/calibration"
    assert [c["name"] for c in d["cameras"] if c["selected"]] == ["rear"] and len(d["cameras"]) == 4
    rc, out, err = run(capsys, "info", sim_cameras_log, "--camera", "top")
    assert rc == 1 and out == ""
    assert_one_line_error(err, sim_cameras_log)
    assert "no camera 'top' (cameras: front, left, right, rear)" in err


def test_info_of_a_single_camera_log_has_no_cameras_table(capsys, good_log):
    rc, out, err = run(capsys, "info", good_log, "--json")
    assert rc == 0, err
    assert [c["name"] for c in json.loads(out)["cameras"]] == ["front"]
    rc, out, err = run(capsys, "info", good_log)
    assert "Cameras" not in out and "Camera: /camera/front/image" in out
