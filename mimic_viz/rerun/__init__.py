"""Logs in Rerun: one ``log_<layer>`` function per layer, one blueprint, one set of outputs.

Public surface (imported lazily, so ``LogScene`` and the catalog helpers work
without loading the Rerun SDK):

- :class:`LogScene` (:mod:`.scene`): a log with a time range, its catalog rows and truth labels.
- :data:`LAYERS`, :class:`LayerOptions`, ``log_image``, ``log_pose``, ... (:mod:`.layers`).
- :func:`make_blueprint` (:mod:`.blueprint`).
- :class:`Output`, :func:`record_log`, :func:`view_logs` (:mod:`.recording`).

Example::

    from mimic_viz.rerun import Output, view_logs
    view_logs(["recordings/sample/log_000.mcap"], Output(save="recordings/log_000.rrd"),
              layers="image,pose,gps,future", start_s=10, end_s=30)
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "LogScene": "scene", "load_catalog": "scene", "catalog_rows": "scene",
    "LAYERS": "layers", "DEFAULT_LAYERS": "layers", "LayerOptions": "layers", "time_columns": "layers",
    "log_image": "layers", "log_depth": "layers", "log_semantic": "layers", "log_pose": "layers",
    "log_gps": "layers", "log_future": "layers", "log_cloud": "layers", "log_series": "layers",
    "log_labels": "layers", "log_goal": "layers", "log_map": "layers",
    "make_blueprint": "blueprint",
    "Output": "recording", "RecordResult": "recording", "record_log": "recording", "view_logs": "recording",
    "parse_layers": "recording", "available_layers": "recording", "serve_web": "recording",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{mod}"), name)
