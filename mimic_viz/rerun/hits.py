"""One recording of a fleet query's hits: a few seconds around each hit's peak, one after another.

``mimic query FLEET "..." --view OUT.rrd`` writes it. Each hit is a
:class:`~mimic_viz.excerpt.LogExcerpt` of its log, logged by the same layer
functions as ``mimic view`` (:data:`~.registry.LAYERS`), but stamped on one
timeline, :data:`~.timeline.HITS_TIMELINE`, where the clips follow each other
with a second between them (the logs' own frame numbers and times overlap).
At each clip's start the hit's name is written on :data:`HIT_ENTITY` (a text
document: what is shown now) and on :data:`~.entities.MARKS` (a text log: every
hit, click to jump), and its peak is marked there too. What a layer logs once
for its log (the driven path, the camera's frustum) is logged at the clip's
start instead, so each clip shows its own.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mimic_core.errors import ConfigError
from mimic_core.io import open_log
from mimic_core.io.atomic import atomic_write
from mimic_viz.excerpt import LogExcerpt
from mimic_viz.rerun import entities
from mimic_viz.rerun.blueprint import make_blueprint
from mimic_viz.rerun.recording import APPLICATION_ID, log_layers, parse_layers
from mimic_viz.rerun.registry import LAYERS, available_layers
from mimic_viz.rerun.timeline import HITS_TIMELINE, set_time, use_log_clock

#: the text document that names the hit shown now
HIT_ENTITY = "text/hit"
#: seconds between two clips on the hits timeline
CLIP_GAP_S = 1.0


@dataclass
class Clip:
    """One hit's clip: where it lies on the hits timeline (seconds), and what of it was logged."""

    label: str
    log: str
    start_s: float  # on the hits timeline
    end_s: float
    peak_s: float
    log_start_s: float  # the clip's start, seconds from the log's start
    rows: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)


class _ClipStream:
    """A recording stream for one clip: ``log(..., static=True)`` is logged at the clip's start on the hits
    timeline (static rows cannot differ between clips), then the time set before is set again."""

    def __init__(self, rec, start_ns: int):
        self._rec = rec
        self._start_ns = start_ns
        self._times: dict[str, dict] = {}

    def set_time(self, timeline: str, **kw) -> None:
        self._times[timeline] = kw
        self._rec.set_time(timeline, **kw)

    def log(self, entity, *args, static: bool = False, **kw) -> None:
        if not static:
            self._rec.log(entity, *args, **kw)
            return
        self._rec.set_time(HITS_TIMELINE, duration=np.timedelta64(self._start_ns, "ns"))
        self._rec.log(entity, *args, **kw)
        for timeline, t in self._times.items():
            self._rec.set_time(timeline, **t)

    def __getattr__(self, name):
        return getattr(self._rec, name)


def hit_label(number: int, hit: Mapping, log_start_ns: int) -> str:
    """``#3 crossing_street · robot1/log_000.mcap at 12.3 s`` (the peak, seconds from the log's start)."""
    at = (int(hit["peak_ns"]) - log_start_ns) / 1e9
    return f"#{number} {hit.get('name') or 'hit'} · {hit['log']} at {at:.1f} s"


def record_hits(
    hits: list[Mapping],
    paths: Mapping[str, Path],
    save: Path,
    *,
    window_s: float = 3.0,
    layers=None,
    opts=None,
    progress: Callable[[Clip], None] | None = None,
) -> list[Clip]:
    """Write one recording of ``hits`` (rows of events: ``log``, ``name``, ``peak_ns``, ``start_ns``,
    ``end_ns``) to ``save``: ``window_s`` either side of each peak (module docstring). ``paths``: the log
    file of each log key. Hits whose log has no path are a :class:`~mimic_core.errors.ConfigError` (say
    where the logs are first)."""
    from mimic_viz.rerun.layers import LayerOptions

    missing = sorted({str(h["log"]) for h in hits if h["log"] not in paths})
    if missing:
        raise ConfigError(f"{len(missing)} log(s) of the hits not found: {', '.join(missing[:3])} (--logs DIR)")
    if window_s <= 0:
        raise ConfigError(f"--window must be positive, got {window_s}")
    opts = opts or LayerOptions()
    wanted = parse_layers(layers)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id="hits", make_default=False, make_thread_default=False)
    use_log_clock(rec)
    clips: list[Clip] = []
    used: set[str] = set()
    with atomic_write(save) as tmp:
        rec.save(tmp)
        try:
            rec.send_recording_name(f"{len(hits)} hits")
            at_ns = 0
            for number, hit in enumerate(hits, 1):
                with open_log(paths[hit["log"]]) as log:
                    log_start = int(log.start_ns)
                    peak_s = (int(hit["peak_ns"]) - log_start) / 1e9
                    start_s = max(0.0, peak_s - window_s)
                    end_s = min(float(log.duration_s), peak_s + window_s)
                    if end_s <= start_s:
                        end_s = start_s + 1e-3
                    excerpt = LogExcerpt(log, start_s, end_s)
                    excerpt.clip_shift_ns = at_ns - excerpt.start_ns
                    label = hit_label(number, hit, log_start)
                    clip = Clip(
                        label,
                        str(hit["log"]),
                        at_ns / 1e9,
                        (at_ns + excerpt.end_ns - excerpt.start_ns) / 1e9,
                        (at_ns + int(hit["peak_ns"]) - excerpt.start_ns) / 1e9,
                        start_s,
                    )
                    stream = _ClipStream(rec, at_ns)
                    use, clip.skipped = available_layers(excerpt, wanted)
                    used.update(use)
                    set_time(stream, excerpt, excerpt.start_ns)
                    stream.log(HIT_ENTITY, rr.TextDocument(label))
                    stream.log(entities.MARKS, rr.TextLog(f"{label}: start", level=rr.TextLogLevel.INFO))
                    log_layers(stream, excerpt, use, opts, clip.rows, clip.skipped)
                    set_time(stream, excerpt, int(hit["peak_ns"]))
                    stream.log(entities.MARKS, rr.TextLog(f"{label}: peak", level=rr.TextLogLevel.WARN))
                    at_ns += excerpt.end_ns - excerpt.start_ns + int(CLIP_GAP_S * 1e9)
                clips.append(clip)
                if progress:
                    progress(clip)
            header = (
                rrb.TextDocumentView(name="Hit", origin=f"/{HIT_ENTITY}"),
                rrb.TextLogView(name="Hits", origin=f"/{entities.MARKS}"),
            )
            layers_used = tuple(n for n in LAYERS if n in used)
            rec.send_blueprint(make_blueprint(layers_used, timeline=HITS_TIMELINE, header=header))
            rec.flush()
        finally:
            rec.disconnect()
    return clips


__all__ = ["CLIP_GAP_S", "HIT_ENTITY", "Clip", "hit_label", "record_hits"]
