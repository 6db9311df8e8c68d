"""Logs in Rerun: one ``log_<layer>`` function per layer, one blueprint, one set of outputs.

Public surface (imported lazily, so importing the package does not load the
Rerun SDK). What is shown of a log, :class:`~mimic_viz.excerpt.LogExcerpt`,
lives beside this package in :mod:`mimic_viz.excerpt`: figures use it too.

- :data:`LAYERS`: one :class:`Layer` record per layer, :func:`available_layers` (:mod:`.registry`, no Rerun).
- :class:`LayerOptions`, ``log_image``, ``log_pose``, ... (:mod:`.layers`); the policy's ``log_modes``,
  ``log_heads``, ``log_anchors``, ``log_errors`` (:mod:`.policy`).
- :func:`time_columns`, :func:`set_time`, :func:`use_log_clock`: the frame-number and log-time timelines,
  :data:`FRAME_TIMELINE` and :data:`LOG_TIME_TIMELINE` (:mod:`.timeline`).
- :func:`make_blueprint` (:mod:`.blueprint`).
- :class:`Output`, :func:`record_log`, :func:`view_logs` (:mod:`.recording`).
- :func:`record_hits`: one recording of a few seconds around each of a fleet query's hits, one after another
  on :data:`HITS_TIMELINE` (:mod:`.hits`).

Example::

    from mimic_viz.rerun import Output, view_logs
    view_logs(["recordings/sample/log_000.mcap"], Output(save="recordings/log_000.rrd"),
              layers="image,pose,gps,future", start_s=10, end_s=30)
"""

from __future__ import annotations

from mimic_core._lazy import lazy_getattr

_EXPORTS = {
    "LAYERS": "registry",
    "Layer": "registry",
    "View": "registry",
    "Need": "registry",
    "default_layers": "registry",
    "available_layers": "registry",
    "LayerOptions": "layers",
    "log_image": "layers",
    "log_depth": "layers",
    "log_semantic": "layers",
    "log_pose": "layers",
    "log_gps": "layers",
    "log_future": "layers",
    "log_cloud": "layers",
    "log_series": "layers",
    "log_labels": "layers",
    "log_goal": "layers",
    "log_map": "layers",
    "log_expansion": "expansion",
    "time_columns": "timeline",
    "set_time": "timeline",
    "FRAME_TIMELINE": "timeline",
    "LOG_TIME_TIMELINE": "timeline",
    "HITS_TIMELINE": "timeline",
    "use_log_clock": "timeline",
    "make_blueprint": "blueprint",
    "Output": "recording",
    "RecordResult": "recording",
    "record_log": "recording",
    "view_logs": "recording",
    "parse_layers": "recording",
    "serve_web": "recording",
    "policy_data": "recording",
    "record_hits": "hits",
    "log_modes": "policy",
    "log_heads": "policy",
    "log_anchors": "policy",
    "log_errors": "policy",
}

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_getattr(__name__, _EXPORTS)
