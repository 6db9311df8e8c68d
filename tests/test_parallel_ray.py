"""Per-log work as Ray tasks (``mimic_core.parallel_ray``): what a task sends back, failures, a missing Ray."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import polars as pl
import pytest

from mimic_core.errors import LogWarning, MissingDependencyError
from mimic_core.io.hashing import content_hash
from mimic_core.parallel import Task, map_logs
from mimic_core.parallel_ray import decode_outcome, encode_value, import_ray, run_job


def test_rows_travel_as_parquet_and_plain_values_as_they_are():
    df = pl.DataFrame({"log": ["a", "b"], "t_ns": [1, 2], "issues": [["x"], []]})
    kind, payload = encode_value(df)
    assert kind == "parquet" and isinstance(payload, bytes) and payload[:4] == b"PAR1"
    value = ("log.mcap", [{"id": "s", "alpha": np.float32(0.5), "n": np.int64(3), "ok": np.bool_(True)}], [(1, "e")])
    kind, plain = encode_value(value)
    assert kind == "plain" and plain == ("log.mcap", [{"id": "s", "alpha": 0.5, "n": 3, "ok": True}], [(1, "e")])
    assert type(plain[1][0]["n"]) is int and type(plain[1][0]["ok"]) is bool
    with pytest.raises(TypeError, match="a ndarray cannot be sent back from a Ray task"):
        encode_value({"images": np.zeros((2, 2))})


def warn_and_fail(path):
    warnings.warn(LogWarning(f"{path}: file is truncated"), stacklevel=2)
    raise ValueError("no usable trajectory")


def test_a_task_result_is_plain_data_and_comes_back_as_the_outcome():
    job = (3, "log_7.mcap", "log_7.mcap")
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        result = run_job(Task(warn_and_fail), job)
    assert result == {
        "error": "log_7.mcap: ValueError: no usable trajectory",
        "kind": "plain",
        "value": None,
        "warnings": [("mimic_core.errors:LogWarning", "log_7.mcap: file is truncated")],
    }
    o = decode_outcome(job, result)
    assert (o.index, o.item, o.ok) == (3, "log_7.mcap", False)
    assert o.warnings == ((LogWarning, "log_7.mcap: file is truncated"),)  # the category itself, not UserWarning


def test_map_logs_on_ray_gives_what_this_process_gives(local_ray, tmp_path):
    from mimic_core.io.synthetic import write_synthetic_log

    log = tmp_path / "log.mcap"
    write_synthetic_log(log, seconds=1.0, width=32, height=18, fps=10.0, seed=0)
    bad = tmp_path / "bad.mcap"
    bad.write_text("not an mcap file")
    items = [log, bad, log]
    seen = []
    on_ray = list(map_logs(content_hash, items, 2, name=str, backend=local_ray, progress=seen.append))
    assert seen == on_ray and sorted(o.index for o in on_ray) == [0, 1, 2]
    by_index = {o.index: o for o in on_ray}
    serial = list(map_logs(content_hash, items, 1, name=str))
    for o in serial:
        assert (by_index[o.index].value, by_index[o.index].error) == (o.value, o.error)
    assert not by_index[1].ok and str(bad) in by_index[1].error
    # by name: the registered backend, on the Ray this process already holds
    assert [o.value for o in map_logs(content_hash, [log], 1, backend="ray")] == [serial[0].value]


def test_without_ray_installed_the_error_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` meets when the extra is not installed
    with pytest.raises(MissingDependencyError) as e:
        import_ray()
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("--ray needs Ray") and "pip install 'mimic-toolkit[ray]'" in msg


def test_an_address_where_no_head_answers_is_one_line():
    import socket

    from mimic_core.errors import ConfigError
    from mimic_core.parallel_ray import check_reachable

    with socket.socket() as s:  # a port that was free a moment ago: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ConfigError, match=rf"^--ray 127.0.0.1:{port}: no Ray head answers there"):
        check_reachable(f"127.0.0.1:{port}")  # refused at once, where ray.init would retry for minutes
    check_reachable("auto")  # resolved by Ray itself
