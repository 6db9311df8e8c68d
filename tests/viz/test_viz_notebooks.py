"""The notebooks (jupytext percent scripts) run top to bottom on the tiny test logs."""

from __future__ import annotations

import os
import runpy
import sys
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("[0-9][0-9]_*.py"))


@pytest.mark.parametrize("nb", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(nb, sim_dir, catalog, tmp_path, monkeypatch):
    cat = tmp_path / "catalog.parquet"
    catalog.write_parquet(cat)
    monkeypatch.setenv("MIMIC_NB_LOGS", str(sim_dir))
    monkeypatch.setenv("MIMIC_NB_OUT", str(tmp_path / "out"))
    monkeypatch.setenv("MIMIC_NB_CATALOG", str(cat))
    monkeypatch.syspath_prepend(str(nb.parent))
    monkeypatch.setattr(sys, "argv", [str(nb)])
    import matplotlib

    matplotlib.use("Agg")
    runpy.run_path(str(nb), run_name="__main__")
    assert any((tmp_path / "out").iterdir())


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 3, NOTEBOOKS
    assert os.path.exists(NOTEBOOKS[0])
