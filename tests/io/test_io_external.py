"""Real MCAP files written by other tools (rosbag2 test bags: Go and C++ writers, zstd and uncompressed)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from mimic_core.errors import NoCameraError
from mimic_core.io import open_log
from mimic_core.io.describe import describe_log

EXTERNAL = (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "external-mcap").resolve()
FILES = sorted(EXTERNAL.glob("*.mcap")) if EXTERNAL.is_dir() else []

pytestmark = [
    pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning"),
    pytest.mark.skipif(not FILES, reason=f"no external MCAP files at {EXTERNAL} (../shared/data/external-mcap)"),
]


def _official(path):
    """topic -> (schema name, message count, [decoded messages]); and (first, last) log time."""
    out, times = {}, []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[Ros2DecoderFactory()])
        summary = reader.get_summary()
        for ch in summary.channels.values():
            out[ch.topic] = [summary.schemas[ch.schema_id].name if ch.schema_id else "", 0, []]
        for _s, ch, m, decoded in reader.iter_decoded_messages():
            out[ch.topic][1] += 1
            out[ch.topic][2].append((m.log_time, decoded))
            times.append(m.log_time)
    return out, (min(times), max(times)) if times else (None, None)


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_describe_matches_the_official_reader(path):
    official, (t0, t1) = _official(path)
    with open_log(path) as log:
        d = describe_log(log)
        assert {c["topic"] for c in d["channels"]} == set(official)
        for c in d["channels"]:
            schema, count, _msgs = official[c["topic"]]
            assert c["schema"] == schema, c["topic"]
            assert c["count"] == count, c["topic"]
            assert c["decodable"], (c["topic"], c["problem"])
        assert d["message_count"] == sum(v[1] for v in official.values())
        assert d["start_ns"] == t0 and d["end_ns"] == t1
        assert d["duration_s"] == pytest.approx((t1 - t0) / 1e9, abs=1e-3)
        assert d["has_camera"] is False and d["camera"] is None
        assert not log.has_camera
        with pytest.raises(NoCameraError):
            _ = log.frames
        assert d["trajectory"]["samples"] == 0
        assert not [i for i in log.issues if i.kind in ("truncated", "bad_chunk", "bad_summary")], log.issues


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_every_message_decodes_like_the_official_decoder(path):
    official, _span = _official(path)
    with open_log(path) as log:
        for topic, (_schema, count, msgs) in official.items():
            got = list(log.messages(topic))
            assert len(got) == count, topic
            assert [t for t, _m in got] == [t for t, _m in msgs], topic
            for (_t, a), (_t2, b) in zip(got, msgs):
                assert _fields(a) == _fields(b), topic
        assert not [i for i in log.issues if i.kind == "bad_message"]


def _fields(msg):
    """Comparable plain values of a decoded ROS 2 message (its __slots__, recursively)."""
    slots = getattr(msg, "__slots__", None)
    if slots is None:
        if isinstance(msg, (list, tuple)):
            return [_fields(m) for m in msg]
        return msg
    return {s: _fields(getattr(msg, s)) for s in slots}


def test_external_files_cover_both_compressions():
    comps = Counter()
    for p in FILES:
        with open_log(p) as log:
            comps.update({c.compression for c in log.file.chunks})
    assert "zstd" in comps and "" in comps
