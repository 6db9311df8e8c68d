"""scripts/typecheck.py: a new type error fails, a fixed one must leave the baseline, which only shrinks."""

import importlib.util
from collections import Counter
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "typecheck.py"


@pytest.fixture()
def typecheck(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("typecheck", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr(mod, "BASELINE", tmp_path / "mypy-baseline.txt")
    mod.BASELINE.write_text("a.py: old  [arg-type]\na.py: old  [arg-type]\nb.py: other  [union-attr]\n")
    return mod


def test_the_baseline_passes_and_a_new_error_fails_even_with_update(typecheck, monkeypatch, capsys):
    base = Counter({"a.py: old  [arg-type]": 2, "b.py: other  [union-attr]": 1})
    monkeypatch.setattr(typecheck, "current_errors", lambda: Counter(base))
    assert typecheck.main([]) == 0
    monkeypatch.setattr(typecheck, "current_errors", lambda: base + Counter({"a.py: old  [arg-type]": 1}))
    assert typecheck.main(["--update"]) == 1  # a third copy of a known error is new too
    assert "1 error(s) not in mypy-baseline.txt" in capsys.readouterr().out
    assert typecheck.BASELINE.read_text().count("a.py: old") == 2  # never grown


def test_a_fixed_error_must_be_taken_out_and_update_shrinks_the_baseline(typecheck, monkeypatch, capsys):
    monkeypatch.setattr(typecheck, "current_errors", lambda: Counter({"a.py: old  [arg-type]": 1}))
    assert typecheck.main([]) == 1
    assert "2 entr(y/ies) fixed" in capsys.readouterr().out
    assert typecheck.main(["--update"]) == 0
    assert typecheck.BASELINE.read_text() == "a.py: old  [arg-type]\n"


def test_a_mypy_error_line_becomes_an_entry_without_its_line_number(typecheck):
    m = typecheck.ERROR.match('mimic_core/x.py:12: error: Item "None" has no attribute "a"  [union-attr]')
    assert f"{m['path']}: {m['message']}" == 'mimic_core/x.py: Item "None" has no attribute "a"  [union-attr]'
