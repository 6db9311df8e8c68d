"""Dataset curation: 5 Hz samples with behaviour classes, abnormal flags, goals, balancing.

- :func:`curate_log` / :func:`curate`: logs -> catalog (parquet, one row per sample)
- :func:`audit_labels`: curated labels against the simulator's truth
- :func:`catalog_stats`: hours, km, class histograms, abnormal counts, per-log table
- :func:`sample_window`: a sample's raw and smoothed (T_h + T) window, for inspection
"""

from mimic_core.curation.catalog import CATALOG_COLUMNS, CurateResult, curate, curate_log, scan_catalog
from mimic_core.curation.config import ABNORMAL_KINDS, BEHAVIORS, CurationConfig

__all__ = ["ABNORMAL_KINDS", "BEHAVIORS", "CATALOG_COLUMNS", "CurateResult", "CurationConfig", "curate",
           "curate_log", "scan_catalog"]
