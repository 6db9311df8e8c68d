"""The PREDICTIONS/SAMPLES contract: round trips, and bad files -> one line naming the file and first bad row."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from evalfiles import GT, offset_traj, write_pair

from mimic_core.errors import MimicError
from mimic_core.eval.contract import (
    PREDICTIONS_SCHEMA,
    SAMPLES_OPTIONAL_SCHEMA,
    SAMPLES_SCHEMA,
    ContractError,
    prediction_rows,
    read_eval_inputs,
    read_metadata,
    read_predictions,
    read_samples,
    sample_rows,
    write_predictions,
    write_samples,
)

SPECS = [
    {"id": "a", "behavior": "straight", "modes": [(0.9, 0.5), (0.1, 0.2)], "heads": {"I": [(0.3, 0.0)]}},
    {
        "id": "b",
        "behavior": "stopped",
        "subset": "recovery",
        "valid": 12,
        "modes": [(0.4, 1.0)],
        "heads": {"I": [(0.7, 0.1), (0.2, 0.4), (0.5, 0.3)]},
    },
]


@pytest.fixture()
def pair(tmp_path):
    return write_pair(tmp_path, SPECS)


def test_round_trip_dense_arrays_with_padding(pair):
    preds_path, samples_path = pair
    samples, preds = read_eval_inputs(preds_path, samples_path)
    assert samples.sample_id.tolist() == ["a", "b"] and samples.subset.tolist() == ["regular", "recovery"]
    assert samples.gt.shape == (2, 40, 3) and samples.valid.sum(axis=1).tolist() == [40, 12]
    np.testing.assert_array_equal(samples.gt[0], GT)
    assert np.isnan(samples.gt[1, 12:]).all()
    fin = preds.heads["final"]
    assert fin.traj.shape == (2, 2, 40, 3) and fin.mask.tolist() == [[True, True], [True, False]]
    assert np.isnan(fin.traj[1, 1]).all() and np.isnan(fin.score[1, 1]) and fin.mode[1, 1] == -1
    np.testing.assert_allclose(fin.traj[0, 1], offset_traj(0.2))
    assert fin.score[0].tolist() == pytest.approx([0.9, 0.1])
    i_head = preds.heads["I"]
    assert i_head.traj.shape == (2, 3, 5, 3) and i_head.anchor[1].tolist() == [0, 1, 2]
    assert set(preds.heads) == {"I", "final"}
    assert read_metadata(preds_path) == {"config_hash": "hand", "catalog_hash": "hand", "contract": "predictions/1"}
    assert read_metadata(samples_path)["catalog_hash"] == "hand"


def test_max_modes_keeps_the_highest_scores_and_heads_filter(pair):
    preds_path, samples_path = pair
    samples = read_samples(samples_path)
    preds = read_predictions(preds_path, samples, heads=["I"], max_modes=2)
    assert list(preds.heads) == ["I"]
    i_head = preds.heads["I"]
    assert i_head.mode[1].tolist() == [0, 2]  # scores 0.7, 0.2, 0.5: modes 0 and 2 kept, in mode order
    assert i_head.mode[0].tolist() == [0, -1]


def test_prediction_rows_from_dense_arrays(tmp_path, pair):
    _, samples_path = pair
    samples = read_samples(samples_path)
    traj = np.stack([np.stack([offset_traj(0.1 * (k + 1)) for k in range(3)])] * 2)
    mask = np.array([[True, True, True], [True, False, True]])
    df = prediction_rows(
        "final",
        np.array(["a", "b"]),
        np.array(["hand.mcap"] * 2),
        np.array([0, 200_000_000]),
        traj,
        np.array([[0.1, 0.2, 0.3]] * 2),
        mask=mask,
    )
    assert df.schema == PREDICTIONS_SCHEMA and df.height == 5
    path = write_predictions(tmp_path / "P.parquet", df, {"config_hash": "x", "catalog_hash": "hand"})
    fin = read_predictions(path, samples).heads["final"]
    assert fin.mode[1].tolist() == [0, 2, -1]
    np.testing.assert_allclose(fin.traj[1, 1], offset_traj(0.3))


def test_sample_rows_from_dense_arrays(tmp_path):
    n = 2
    gt = np.stack([offset_traj(0.1), offset_traj(0.2)])
    valid = np.ones((n, 40), bool)
    valid[1, 30:] = False
    cols = {
        "sample_id": ["a", "b"],
        "log": np.array(["hand.mcap"] * n),
        "t_ns": np.array([0, 200_000_000]),
        "frame": [0, 1],
        "split": ["test"] * n,
        "subset": ["regular", "recovery"],
        "behavior": ["straight"] * n,
        "gt": gt,
        "valid": valid,
        "w": np.array([0.1, 0.2], np.float32),
        "v": [1.0, 1.5],
    }
    df = sample_rows(cols)
    # SAMPLES_SCHEMA, then the optional columns given in the schema's order
    assert df.schema == pl.Schema({**SAMPLES_SCHEMA, "v": pl.Float64, "w": pl.Float64})
    path = write_samples(tmp_path / "S.parquet", df, {"catalog_hash": "hand"})
    s = read_samples(path)
    np.testing.assert_allclose(s.gt, gt)
    assert s.valid.tolist() == valid.tolist() and s.column("w").tolist() == pytest.approx([0.1, 0.2])
    empty = sample_rows(
        {
            c: np.zeros((0, 40, 3)) if c == "gt" else np.zeros((0, 40), bool) if c == "valid" else []
            for c in (*SAMPLES_SCHEMA.names(), *SAMPLES_OPTIONAL_SCHEMA.names())
        }
    )
    assert empty.height == 0 and empty.schema == pl.Schema({**SAMPLES_SCHEMA, **SAMPLES_OPTIONAL_SCHEMA})
    with pytest.raises(ContractError, match="missing valid, unknown extra"):
        sample_rows({**{k: v for k, v in cols.items() if k != "valid"}, "extra": [1, 2]})


def test_nested_lists_are_accepted(tmp_path, pair):
    _, samples_path = pair
    rows = [
        {
            "sample_id": s,
            "log": "hand.mcap",
            "t_ns": t,
            "head": "final",
            "mode": 0,
            "anchor": -1,
            "score": 1.0,
            "traj": [[float(k), 0.0, 0.0] for k in range(40)],
        }
        for s, t in (("a", 0), ("b", 200_000_000))
    ]
    path = write_predictions(tmp_path / "P.parquet", rows, {"config_hash": "x", "catalog_hash": "hand"})
    fin = read_predictions(path, read_samples(samples_path)).heads["final"]
    assert fin.traj[1, 0, 39, 0] == 39.0


def test_writer_needs_the_metadata(tmp_path):
    with pytest.raises(ContractError, match="metadata needs config_hash, catalog_hash"):
        write_predictions(tmp_path / "P.parquet", pl.DataFrame(schema=PREDICTIONS_SCHEMA), {"config_hash": "x"})
    assert not (tmp_path / "P.parquet").exists()


def _one_line(e: pytest.ExceptionInfo, path) -> str:
    msg = str(e.value)
    assert isinstance(e.value, MimicError) and "\n" not in msg
    assert msg.startswith(f"{path}: "), msg
    return msg


def _bad_predictions(tmp_path, pair, edit):
    preds_path, samples_path = pair
    df = edit(pl.read_parquet(preds_path))
    bad = tmp_path / "bad_predictions.parquet"
    df.write_parquet(bad)
    return bad, samples_path


def _row(df: pl.DataFrame, i: int, col: str, value) -> pl.DataFrame:
    return df.with_columns(pl.when(pl.int_range(pl.len()) == i).then(value).otherwise(pl.col(col)).alias(col))


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda df: df.drop("score", "anchor"), "missing column(s) anchor, score"),
        (
            lambda df: _row(df, 3, "sample_id", pl.lit("zz")),
            "row 3 (sample_id 'zz', head 'final', mode 0): sample_id is not in SAMPLES",
        ),
        (
            lambda df: _row(df, 4, "traj", pl.lit([[np.nan, 0.0, 0.0]] * 5, pl.List(pl.Array(pl.Float32, 3)))),
            "row 4 (sample_id 'b', head 'I', mode 0): traj has NaN or infinite values",
        ),
        (
            lambda df: _row(df, 1, "traj", pl.lit([[0.0, 0.0, 0.0]] * 39, pl.List(pl.Array(pl.Float32, 3)))),
            "row 1 (sample_id 'a', head 'final', mode 1): traj has 39 steps, head final has 40",
        ),
        (lambda df: _row(df, 2, "head", pl.lit("X")), "row 2 (sample_id 'a', head 'X', mode 0): unknown head 'X'"),
        (lambda df: _row(df, 5, "mode", pl.lit(0, pl.Int32)), "row 5 (sample_id 'b', head 'I', mode 0): repeats"),
        (
            lambda df: _row(df, 3, "t_ns", pl.lit(7, pl.Int64)),
            "row 3 (sample_id 'b', head 'final', mode 0): log 'hand.mcap' / t_ns 7 differ from SAMPLES's",
        ),
        (
            lambda df: _row(df, 2, "score", pl.lit(float("nan"), pl.Float32)),
            "row 2 (sample_id 'a', head 'I', mode 0): score is nan",
        ),
        (
            lambda df: _row(df, 0, "anchor", pl.lit(3, pl.Int32)),
            "row 0 (sample_id 'a', head 'final', mode 0): anchor 3",
        ),
        (
            lambda df: _row(df, 0, "log", pl.lit(None, pl.String)),
            "row 0 (sample_id 'a', head 'final', mode 0): log is null",
        ),
        (lambda df: df.with_columns(pl.col("t_ns").cast(pl.String) + "x"), "column 't_ns' has dtype String"),
        (
            lambda df: df.filter(~((pl.col("sample_id") == "b") & (pl.col("head") == "I"))),
            "head I has no row for sample_id 'b' (SAMPLES row 1)",
        ),
    ],
)
def test_bad_predictions_name_the_first_bad_row(tmp_path, pair, edit, words):
    bad, samples_path = _bad_predictions(tmp_path, pair, edit)
    with pytest.raises(ContractError) as e:
        read_eval_inputs(bad, samples_path)
    assert words in _one_line(e, bad)


def _bad_samples(tmp_path, pair, edit):
    preds_path, samples_path = pair
    bad = tmp_path / "bad_samples.parquet"
    edit(pl.read_parquet(samples_path)).write_parquet(bad)
    return preds_path, bad


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda df: df.drop("gt"), "missing column(s) gt"),
        (
            lambda df: _row(df, 1, "gt", pl.col("gt").list.head(39)),
            "row 1 (sample_id 'b'): gt has 39 steps, expected 40",
        ),
        (lambda df: _row(df, 0, "valid", pl.col("valid").list.head(30)), "row 0 (sample_id 'a'): valid has 30 steps"),
        (lambda df: _row(df, 1, "subset", pl.lit("test")), "row 1 (sample_id 'b'): unknown subset 'test'"),
        (lambda df: _row(df, 1, "sample_id", pl.lit("a")), "row 1 (sample_id 'a'): repeats an earlier row's sample_id"),
        (
            lambda df: _row(df, 0, "gt", pl.lit([[np.nan, 0.0, 0.0]] * 40, pl.List(pl.Array(pl.Float32, 3)))),
            "row 0 (sample_id 'a'): gt has NaN or infinite values at a valid step",
        ),
    ],
)
def test_bad_samples_name_the_first_bad_row(tmp_path, pair, edit, words):
    _, bad = _bad_samples(tmp_path, pair, edit)
    with pytest.raises(ContractError) as e:
        read_samples(bad)
    assert words in _one_line(e, bad)


def test_nan_ground_truth_at_an_invalid_step_is_fine(pair):
    assert np.isnan(read_samples(pair[1]).gt[1, 20]).all()


def test_missing_and_non_parquet_files(tmp_path, pair):
    with pytest.raises(ContractError) as e:
        read_samples(tmp_path / "nope.parquet")
    assert "no such file" in _one_line(e, tmp_path / "nope.parquet")
    text = tmp_path / "text.parquet"
    text.write_text("hello")
    with pytest.raises(ContractError) as e:
        read_eval_inputs(text, pair[1])
    assert "not a parquet file" in _one_line(e, text)


def test_catalog_hash_mismatch(tmp_path, pair):
    preds_path, samples_path = pair
    other = tmp_path / "other.parquet"
    write_predictions(other, pl.read_parquet(preds_path), {"config_hash": "x", "catalog_hash": "elsewhere"})
    with pytest.raises(ContractError) as e:
        read_eval_inputs(other, samples_path)
    assert "catalog hash elsewhere differs" in _one_line(e, other)


def test_several_files_concatenate_and_ids_stay_unique(tmp_path):
    p1, s1 = write_pair(tmp_path, SPECS[:1], "_1")
    p2, s2 = write_pair(tmp_path, [{**SPECS[1], "id": "c"}], "_2")
    samples, preds = read_eval_inputs([p1, p2], [s1, s2])
    assert samples.sample_id.tolist() == ["a", "c"] and preds.heads["final"].mask.sum() == 3
    p3, s3 = write_pair(tmp_path, SPECS[:1], "_3")  # sample "a" again
    with pytest.raises(ContractError) as e:
        read_samples([s1, s3])
    assert "row 0 (sample_id 'a'): sample_id is also in an earlier SAMPLES file" in _one_line(e, s3)


def test_write_samples_from_arrays_keeps_optional_columns(tmp_path):
    n = 3
    path = write_samples(
        tmp_path / "S.parquet",
        {
            "sample_id": np.array(["x", "y", "z"]),
            "log": ["l"] * n,
            "t_ns": np.arange(n),
            "frame": np.arange(n),
            "split": ["test"] * n,
            "subset": ["regular"] * n,
            "behavior": ["straight"] * n,
            "gt": np.zeros((n, 40, 3)),
            "valid": np.ones((n, 40), bool),
            "v": np.array([1.0, 2.0, 3.0]),
            "w": [0.0, 0.1, None],
            "junk": [1, 2, 3],
        },
        {"catalog_hash": "c"},
    )
    s = read_samples(path)
    assert "junk" not in s.table.columns
    assert s.column("v").tolist() == [1.0, 2.0, 3.0] and np.isnan(s.column("w")[2])
    with pytest.raises(ContractError, match="no column 'goal_d'"):
        s.column("goal_d")


def test_provenance_metadata_says_where_the_logs_are(tmp_path):
    """What mimic predict records of the catalog and its logs, what the copies take, and the folders read back."""
    import json

    from mimic_core.eval.contract import copied_provenance, log_dirs_of, provenance_metadata

    meta = provenance_metadata(
        tmp_path / "catalog.parquet", [tmp_path / "b" / "x.mcap", tmp_path / "a" / "y.mcap", tmp_path / "a" / "z.mcap"]
    )
    assert meta == {
        "catalog": str(tmp_path / "catalog.parquet"),
        "log_dirs": json.dumps([str(tmp_path / "a"), str(tmp_path / "b")]),
    }
    assert log_dirs_of(meta) == [tmp_path / "a", tmp_path / "b", tmp_path]  # then the catalog's folder
    assert copied_provenance([{"catalog_hash": "h"}, {**meta, "split": "test"}, {"catalog": "other"}]) == meta
    assert copied_provenance([{"catalog_hash": "h"}]) == {}
    assert log_dirs_of({}) == [] and log_dirs_of({"log_dirs": "not json"}) == []
