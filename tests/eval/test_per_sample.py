"""The per-sample errors file read back, and the worst samples ranked from it."""

from __future__ import annotations

import polars as pl
import pytest
from evalfiles import write_pair

from mimic_core.eval.contract import ContractError, read_eval_inputs
from mimic_core.eval.metrics import PER_SAMPLE_COLUMNS, write_per_sample
from mimic_core.eval.per_sample import read_per_sample, worst_samples


@pytest.fixture
def errors(tmp_path):
    # best modes 0.2, 1.5, 0.7 m off; the last sample has no valid ground truth at 1 s
    specs = [
        {"id": "a", "behavior": "straight", "modes": [(0.9, 0.2), (0.1, 3.0)]},
        {"id": "b", "behavior": "turn_left", "modes": [(0.5, 1.5)]},
        {"id": "c", "behavior": "straight", "subset": "recovery", "modes": [(0.8, 0.7), (0.2, 2.0)]},
        {"id": "d", "behavior": "straight", "valid": 3, "modes": [(0.8, 9.0)]},
    ]
    preds, samples = write_pair(tmp_path, specs)
    s, p = read_eval_inputs(preds, samples, heads=["final"])
    return write_per_sample(tmp_path / "errors.parquet", s, p)


def test_reads_back_what_eval_wrote(errors):
    df = read_per_sample(errors)
    assert df.columns == list(PER_SAMPLE_COLUMNS) and df.height == 4
    assert df["minFDE_1s"].to_list()[:3] == pytest.approx([0.2, 1.5, 0.7]) and df["minFDE_1s"][3] is None


def test_worst_first_and_samples_without_the_metric_left_out(errors):
    df = read_per_sample(errors)
    worst = worst_samples(df, "minFDE_1s", top=10)
    assert worst["sample_id"].to_list() == ["b", "c", "a"] and worst["rank"].to_list() == [1, 2, 3]
    assert worst_samples(df, "minFDE_1s", top=2)["sample_id"].to_list() == ["b", "c"]
    # minADE_1s has the sample whose first steps are valid (its 0.2 ... 0.6 s error is 9 m)
    assert worst_samples(df, "minADE_1s", top=1)["sample_id"].to_list() == ["d"]


def test_missing_optional_columns_are_nulls(tmp_path, errors):
    path = tmp_path / "few.parquet"
    pl.read_parquet(errors).select("sample_id", "log", "t_ns", "minADE_1s", "minFDE_1s", "tp_1s").write_parquet(path)
    df = read_per_sample(path)
    assert df.columns == list(PER_SAMPLE_COLUMNS) and df["L2_2s"].null_count() == 4 and df["frame"].null_count() == 4


def test_bad_files_and_metrics_are_one_line(tmp_path, errors):
    path = tmp_path / "bad.parquet"
    pl.read_parquet(errors).drop("tp_1s", "log").write_parquet(path)
    with pytest.raises(ContractError, match=r"missing column\(s\) log, tp_1s") as e:
        read_per_sample(path)
    assert str(e.value).startswith(f"{path}: ") and "\n" not in str(e.value)
    junk = tmp_path / "junk.parquet"
    junk.write_text("no")
    with pytest.raises(ContractError, match="not a parquet file"):
        read_per_sample(junk)
    with pytest.raises(ContractError, match="no such file"):
        read_per_sample(tmp_path / "missing.parquet")
    with pytest.raises(ContractError, match="unknown metric 'mAP'"):
        worst_samples(read_per_sample(errors), "mAP")
