"""Curation against the simulator's truth, on a small set of simulated logs (the curation's accuracy goals)."""

from __future__ import annotations

import warnings

import pytest

from mimic_core.curation import curate, scan_catalog
from mimic_core.curation.audit import audit_labels


@pytest.fixture(scope="module")
def catalog(quirky_logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("audit")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        curate([quirky_logs], out / "catalog.parquet")
    return scan_catalog(out / "catalog.parquet")


def test_behaviour_and_abnormal_against_truth(catalog):
    a = audit_labels(catalog)
    assert a["logs"] == 4 and a["behavior_samples"] > 600
    assert a["behavior_accuracy"] >= 0.95, a["confusion"]
    assert a["abnormal_truth_samples"] > 40
    assert a["abnormal_recall"] >= 0.95, a["abnormal_by_kind"]
    assert a["abnormal_precision"] >= 0.90
    # several kinds of quirk were present and found
    assert len(a["abnormal_by_kind"]) >= 3
