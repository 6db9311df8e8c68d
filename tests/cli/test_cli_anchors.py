"""`mimic anchors`: --help, a bad path, a bad suffix, anchors computed from a catalog."""

from __future__ import annotations

import json

from policyhelpers import help_has_example, one_line_error, run


def test_help_has_an_example(capsys):
    help_has_example(capsys, "anchors")


def test_bad_path_and_suffix_are_one_line(capsys, policy_catalog, tmp_path):
    missing = tmp_path / "missing.parquet"
    rc, _, err = run(capsys, "anchors", missing, "--out", tmp_path / "a.safetensors")
    assert rc == 1
    one_line_error(err, str(missing))
    rc, _, err = run(capsys, "anchors", policy_catalog, "--out", tmp_path / "a.npz")
    assert rc == 1
    one_line_error(err, f"{tmp_path / 'a.npz'}: the anchors file must end in .safetensors")


def test_anchors_of_a_catalog(capsys, policy_catalog, tmp_path):
    out_path = tmp_path / "anchors.safetensors"
    rc, out, err = run(capsys, "anchors", policy_catalog, "--out", out_path, "--preset", "tiny", "--json")
    assert rc == 0, err
    assert json.loads(out)["k"] == 8 and out_path.is_file()
