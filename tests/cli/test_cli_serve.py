"""`mimic serve`: help, bad inputs, the host warning, and a real server stopped by Ctrl-C."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from clihelpers import assert_one_line_error, check_help_and_example, run

REPO = Path(__file__).resolve().parents[2]


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "serve")


def test_a_missing_path_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "missing"
    rc, out, err = run(capsys, "serve", path)
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)


def test_a_folder_without_logs_is_one_error_line(capsys, tmp_path):
    rc, _out, err = run(capsys, "serve", tmp_path)
    assert rc == 1
    assert_one_line_error(err, tmp_path)
    assert "no .mcap logs" in err


def test_predictions_need_samples(capsys, cli_log, tmp_path):
    preds = tmp_path / "PREDICTIONS.parquet"
    rc, _out, err = run(capsys, "serve", cli_log, "--predictions", preds, "--port", "0")
    assert rc == 1
    assert_one_line_error(err, preds)
    assert "--samples" in err


def test_a_host_that_is_not_loopback_is_warned_about(capsys, tmp_path):
    rc, _out, err = run(capsys, "serve", tmp_path / "missing", "--host", "0.0.0.0")
    lines = err.strip().splitlines()
    assert rc == 1 and len(lines) == 2
    assert lines[0].startswith("warning: --host 0.0.0.0 is not a loopback address")
    assert lines[1].startswith("error: ")


def test_serves_the_page_and_stops_on_ctrl_c(cli_log):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(
        [sys.executable, "-m", "mimic_viz.cli", "serve", str(cli_log), "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=REPO,
    )
    try:
        url = None
        deadline = time.monotonic() + 60
        seen = []
        while url is None and time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            seen.append(line)
            m = re.search(r"at (http://127\.0\.0\.1:(\d+))", line)
            if m:
                url, port = m.group(1), int(m.group(2))
        assert url is not None, "".join(seen)
        page = urllib.request.urlopen(url, timeout=20).read().decode("utf-8", "replace")
        assert "<html" in page.lower() and "viser" in page.lower()
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert f"stopped; port {port} is free" in err and "Traceback" not in err
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
