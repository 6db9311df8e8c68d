"""Dataset curation: 5 Hz samples with behaviour classes, abnormal flags, goals, balancing.

- :func:`curate_log` / :func:`curate`: logs -> catalog (parquet, one row per sample; :class:`CurationConfig`);
  :func:`scan_catalog` reads one back
- :func:`audit_labels`: curated labels against the simulator's truth
- :func:`catalog_stats`: hours, km, class histograms, abnormal counts, per-log table
- :func:`sample_window`: a sample's raw and smoothed (T_h + T) window, for inspection
"""

from mimic_core.curation.audit import audit_labels
from mimic_core.curation.catalog import (
    CATALOG_COLUMNS,
    CurateResult,
    catalog_log_roots,
    curate,
    curate_log,
    scan_catalog,
)
from mimic_core.curation.config import ABNORMAL_KINDS, BEHAVIORS, CurationConfig
from mimic_core.curation.smoothing import sample_window
from mimic_core.curation.stats import catalog_stats

__all__ = [
    "ABNORMAL_KINDS",
    "BEHAVIORS",
    "CATALOG_COLUMNS",
    "CurateResult",
    "CurationConfig",
    "audit_labels",
    "catalog_log_roots",
    "catalog_stats",
    "curate",
    "curate_log",
    "sample_window",
    "scan_catalog",
]
