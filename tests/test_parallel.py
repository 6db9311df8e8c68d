"""The per-log worker pool (``mimic_core.parallel.map_logs``): outcomes, failures, backends."""

import os
import warnings

import numpy as np
import pytest

from mimic_core.errors import ConfigError, LogError, LogWarning
from mimic_core.parallel import Outcome, SerialBackend, map_logs, register_backend


def square_or_fail(x):
    if x == "mimic":
        raise LogError("some.mcap", "not an MCAP file")
    if x < 0:
        raise ValueError(f"negative: {x}\nsecond line")
    return x * x


def die_on_three(x):
    if x == 3:
        os._exit(7)  # a worker that crashes outright (as a segfault or the OOM killer would)
    return x


def warn_then_maybe_fail(x):
    warnings.warn(LogWarning(f"log{x}.mcap: file is truncated"), stacklevel=2)
    if x == 2:
        raise LogError(f"log{x}.mcap", "no usable trajectory")
    return x


ITEMS = [1, -2, "mimic", 4]


def _check(outcomes):
    by_item = {o.item: o for o in outcomes}
    assert sorted(o.index for o in outcomes) == [0, 1, 2, 3]
    assert by_item[1].ok and by_item[1].value == 1 and by_item[4].value == 16
    # a toolkit error is kept as it is (it names its file); anything else is one line naming the item
    assert by_item["mimic"].error == "some.mcap: not an MCAP file"
    assert by_item[-2].error == "item -2: ValueError: negative: -2" and by_item[-2].value is None
    return by_item


@pytest.mark.parametrize("workers", [1, 2])
def test_failures_are_reported_per_item_and_never_lose_the_others(workers):
    seen = []
    out = list(map_logs(square_or_fail, ITEMS, workers, name=lambda x: f"item {x}", progress=seen.append))
    _check(out)
    assert seen == out  # progress saw every outcome, in the order they were yielded


def test_serial_keeps_the_order_of_the_items():
    assert [o.item for o in map_logs(square_or_fail, ITEMS, 1, name=str)] == ITEMS


def test_a_worker_that_dies_is_a_failure_not_a_hang():
    out = list(map_logs(die_on_three, [1, 2, 3, 4], 2, name=lambda x: f"log{x}"))
    assert sorted(o.index for o in out) == [0, 1, 2, 3]
    dead = [o for o in out if o.item == 3][0]
    assert not dead.ok and dead.error.startswith("log3: worker failed (")


def test_a_backend_plugs_in_by_name():
    calls = []

    class Recording(SerialBackend):
        def run(self, task, jobs, workers):
            calls.append((len(jobs), workers))
            yield from reversed(list(super().run(task, jobs, workers)))

    register_backend("recording-test", Recording)
    out = list(map_logs(square_or_fail, ITEMS, 3, name=lambda x: f"item {x}", backend="recording-test"))
    _check(out)
    assert calls == [(4, 3)] and [o.item for o in out] == ITEMS[::-1]
    assert list(map_logs(square_or_fail, [2], backend=Recording())) == [Outcome(0, 2, 4)]


def test_bad_arguments_are_refused_before_any_work():
    with pytest.raises(ConfigError, match="workers"):
        map_logs(square_or_fail, ITEMS, 0)
    with pytest.raises(ConfigError, match="backend must be one of"):
        map_logs(square_or_fail, ITEMS, 2, backend="nope")
    assert list(map_logs(square_or_fail, [], 4)) == []


def test_process_results_equal_serial_results():
    xs = list(np.arange(6))
    serial = {o.item: o.value for o in map_logs(square_or_fail, xs, 1)}
    pooled = {o.item: o.value for o in map_logs(square_or_fail, xs, 3, backend="process")}
    assert serial == pooled


@pytest.mark.parametrize("workers", [1, 2])
def test_warnings_of_an_item_travel_back_and_are_issued_in_the_caller(workers):
    """A log's recovered damage, warned in a worker process, reaches the caller (failed items' too)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = {o.item: o for o in map_logs(warn_then_maybe_fail, [1, 2, 3], workers)}
    assert out[1].warnings == ((LogWarning, "log1.mcap: file is truncated"),)
    assert not out[2].ok and out[2].warnings == ((LogWarning, "log2.mcap: file is truncated"),)
    assert sorted(str(w.message) for w in caught if w.category is LogWarning) == [
        f"log{x}.mcap: file is truncated" for x in (1, 2, 3)
    ]


def test_warnings_the_caller_ignores_are_not_collected():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        (o,) = map_logs(warn_then_maybe_fail, [1], 1)
    assert o.ok and o.warnings == ()
