import polars as pl

from mimic_core.fleet.events import EVENT_COLUMNS, events, mark_events


def _frames():
    t = [i * 100_000_000 for i in range(10)] + [i * 100_000_000 for i in range(5)]
    return pl.DataFrame(
        {
            "log": ["a"] * 10 + ["b"] * 5,
            "t_ns": t,
            "frame": list(range(10)) + list(range(5)),
            "hit": [0, 1, 1, 0, 1, 1, 1, 0, 0, 0, 1, 1, 1, 1, 1],
            "d": [5.0, 4, 3, 5, 2, 1, 3, 5, 5, 5, 1, 0.5, 2, 3, 4],
        }
    )


def test_runs_split_by_log_and_gap_and_peak_is_smallest():
    ev = events(_frames(), pl.col("hit") == 1, merge_gap_s=0.15, peak=pl.col("d"), name="x")
    assert ev.columns == list(EVENT_COLUMNS)
    assert ev.select("log", "start_frame", "end_frame", "peak_frame").rows() == [
        ("a", 1, 2, 2),
        ("a", 4, 6, 5),
        ("b", 0, 4, 1),
    ]
    assert ev["name"].unique().to_list() == ["x"]
    assert ev["duration_s"].to_list() == [0.1, 0.2, 0.4]


def test_short_gaps_merge_and_short_runs_drop():
    ev = events(_frames(), pl.col("hit") == 1, merge_gap_s=0.25, min_duration_s=0.45)
    assert ev.select("log", "start_frame", "end_frame").rows() == [("a", 1, 6)]


def test_mark_events_paints_merged_gaps_too():
    df = _frames()
    ev = events(df, pl.col("hit") == 1, merge_gap_s=0.25)
    marked = mark_events(df, ev, "tag")["tag"].to_list()
    assert marked == [False, True, True, True, True, True, True, False, False, False] + [True] * 5
    assert not any(mark_events(df, ev.clear(), "tag")["tag"].to_list())


def test_nulls_count_as_false():
    df = _frames().with_columns(pl.when(pl.col("frame") == 1).then(None).otherwise(pl.col("hit")).alias("hit"))
    ev = events(df.filter(pl.col("log") == "a"), pl.col("hit") == 1, merge_gap_s=0.15)
    assert ev["start_frame"].to_list() == [2, 4]
