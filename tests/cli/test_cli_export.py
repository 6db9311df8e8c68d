"""`mimic export`: --help, a bad path, the ONNX graphs of a trained run."""

from __future__ import annotations

import json

from policyhelpers import help_has_example, one_line_error, run


def test_help_has_an_example(capsys):
    help_has_example(capsys, "export")


def test_bad_path_is_one_line(capsys, tmp_path):
    rc, _, err = run(capsys, "export", tmp_path / "no_run", "--onnx", tmp_path / "onnx")
    assert rc == 1
    one_line_error(err, str(tmp_path / "no_run"))


def test_export_a_run(capsys, policy_run, tmp_path):
    rc, out, err = run(capsys, "export", policy_run, "--onnx", tmp_path / "onnx", "--json")
    assert rc == 0, err
    d = json.loads(out)
    names = {f.rsplit("/", 1)[-1] for f in d["files"]}
    assert {"frame_encoder.onnx", "decoder.onnx"} <= names and d["checkpoint"].endswith("step_000004")
