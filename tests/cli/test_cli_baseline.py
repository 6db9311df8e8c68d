"""`mimic baseline`: help, the analytic baselines end to end through `mimic eval`, usage errors."""

from __future__ import annotations

import json

import polars as pl
import pytest
from clihelpers import check_help_and_example
from evalhelpers import _one_error_line, make_files, run


@pytest.fixture()
def files(tmp_path):
    return make_files(tmp_path)


def test_help_has_an_example(capsys):
    check_help_and_example(capsys, "baseline")


@pytest.mark.parametrize("kind", ["cv", "goal-line"])
def test_baseline_then_eval(capsys, tmp_path, files, kind):
    out_path = tmp_path / f"{kind}.parquet"
    rc, out, err = run(capsys, "baseline", kind, files[1], "--out", out_path)
    assert rc == 0, err
    assert str(out_path) in out
    rc, out, err = run(capsys, "eval", out_path, "--samples", files[1], "--json", "--long")
    assert rc == 0, err
    d = json.loads(out)["all"]
    # both samples drive straight at 5 m/s: both baselines are exact
    for name in ("minADE_1s", "minFDE_1s", "L2_1s", "L2_8s"):
        assert d[name] == pytest.approx(0.0, abs=1e-5), name
    assert d["mAP"] == 1.0


def test_baseline_usage_and_missing_columns(capsys, tmp_path, files):
    rc, _out, err = run(capsys, "baseline", "nope", files[1], "--out", tmp_path / "p.parquet")
    assert rc == 2 and "cv, goal-line" in err
    bare = tmp_path / "bare.parquet"
    pl.read_parquet(files[1]).drop("w").write_parquet(bare)
    rc, _out, err = run(capsys, "baseline", "cv", bare, "--out", tmp_path / "p.parquet")
    assert rc == 1 and "needs the optional SAMPLES column(s) w" in _one_error_line(err, bare)
    assert not (tmp_path / "p.parquet").exists()
