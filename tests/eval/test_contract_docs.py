"""docs/eval.md's column tables name the contract's columns with the contract's dtypes (one definition: the code's).

The tables are parsed from the markdown: in each section, every ``| `name` | dtype | ... |`` row of a table
whose header has a ``dtype`` column; a cell may name several columns (``| `goal_cos`, `goal_sin` | Float64 |``).
"""

from __future__ import annotations

import re
from pathlib import Path

import polars as pl
import pytest

from mimic_core.eval.contract import PREDICTIONS_SCHEMA, SAMPLES_OPTIONAL_SCHEMA, SAMPLES_SCHEMA

DOCS = Path(__file__).resolve().parents[2] / "docs"
#: the polars names a doc's dtype may use, e.g. ``List(Array(Float32, 3))``
_DTYPES = {
    name: getattr(pl, name) for name in ("String", "Int32", "Int64", "Float32", "Float64", "Boolean", "List", "Array")
}


def _section(text: str, heading: str) -> str:
    """The markdown under ``## heading``, up to the next heading of level 2 or higher."""
    m = re.search(rf"^## {re.escape(heading)}\s*$(.*?)(?=^#{{1,2}} |\Z)", text, re.M | re.S)
    assert m, f"no section '## {heading}'"
    return m.group(1)


def _tables(section: str) -> list[list[list[str]]]:
    """The markdown tables of a section: rows of cells, the header first, the --- row left out."""
    tables, cur = [], []
    for line in [*section.splitlines(), ""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(re.fullmatch(r":?-+:?", c) for c in cells):
                cur.append(cells)
        elif cur:
            tables.append(cur)
            cur = []
    return tables


def _dtype(text: str, where: str) -> pl.DataType:
    try:
        return eval(text, {"__builtins__": {}}, _DTYPES)  # noqa: S307 - a restricted namespace of polars dtypes
    except Exception as e:  # noqa: BLE001
        raise AssertionError(f"{where}: dtype {text!r} is not a polars dtype ({e})") from None


def doc_columns(table: list[list[str]], where: str) -> dict[str, pl.DataType]:
    """{column: dtype} of a table with ``column`` and ``dtype`` header cells."""
    header = [h.lower() for h in table[0]]
    assert "column" in header and "dtype" in header, f"{where}: table header {table[0]} lacks column/dtype"
    ci, di = header.index("column"), header.index("dtype")
    out = {}
    for row in table[1:]:
        names = re.findall(r"`([^`]+)`", row[ci])
        assert names, f"{where}: row {row} names no `column`"
        for name in names:
            assert name not in out, f"{where}: column {name} is listed twice"
            out[name] = _dtype(row[di], f"{where}, column {name}")
    return out


def mismatches(doc: dict[str, pl.DataType], schema: pl.Schema) -> list[str]:
    """What differs between a doc's table and a schema: missing, extra columns, dtypes, order."""
    out = [f"{c} ({t}) is in the contract, not the doc" for c, t in schema.items() if c not in doc]
    out += [f"{c} is in the doc, not the contract" for c in doc if c not in schema]
    out += [f"{c}: the doc says {doc[c]}, the contract {t}" for c, t in schema.items() if c in doc and doc[c] != t]
    if not out and list(doc) != schema.names():
        out.append(f"order: the doc has {list(doc)}, the contract {schema.names()}")
    return out


def _eval_md_tables() -> dict[str, dict[str, pl.DataType]]:
    text = (DOCS / "eval.md").read_text()
    pred = [t for t in _tables(_section(text, "PREDICTIONS.parquet")) if "dtype" in [h.lower() for h in t[0]]]
    samples = [t for t in _tables(_section(text, "SAMPLES.parquet")) if "dtype" in [h.lower() for h in t[0]]]
    assert len(pred) == 1 and len(samples) == 2, (
        "eval.md: one PREDICTIONS table, two SAMPLES tables (required, optional) with a dtype column"
    )
    return {
        "PREDICTIONS_SCHEMA": doc_columns(pred[0], "eval.md PREDICTIONS"),
        "SAMPLES_SCHEMA": doc_columns(samples[0], "eval.md SAMPLES"),
        "SAMPLES_OPTIONAL_SCHEMA": doc_columns(samples[1], "eval.md SAMPLES (optional)"),
    }


SCHEMAS = {
    "PREDICTIONS_SCHEMA": PREDICTIONS_SCHEMA,
    "SAMPLES_SCHEMA": SAMPLES_SCHEMA,
    "SAMPLES_OPTIONAL_SCHEMA": SAMPLES_OPTIONAL_SCHEMA,
}


@pytest.mark.parametrize("name", list(SCHEMAS))
def test_eval_md_tables_match_the_contract(name):
    assert mismatches(_eval_md_tables()[name], SCHEMAS[name]) == []


def test_a_column_added_to_the_contract_only_is_caught():
    doc = _eval_md_tables()["PREDICTIONS_SCHEMA"]
    grown = pl.Schema({**PREDICTIONS_SCHEMA, "extra": pl.Float32})
    assert mismatches(doc, grown) == ["extra (Float32) is in the contract, not the doc"]
    retyped = pl.Schema({**PREDICTIONS_SCHEMA, "score": pl.Float64})
    assert mismatches(doc, retyped) == ["score: the doc says Float32, the contract Float64"]


def test_policy_files_md_names_only_contract_columns():
    """policy-files.md says what ``mimic predict`` writes per column (no dtypes: those are eval.md's)."""
    text = (DOCS / "policy-files.md").read_text()
    tables = _tables(_section(text, "PREDICTIONS.parquet and SAMPLES.parquet"))
    assert tables
    known = {*PREDICTIONS_SCHEMA, *SAMPLES_SCHEMA, *SAMPLES_OPTIONAL_SCHEMA}
    named = [n for t in tables for row in t[1:] for n in re.findall(r"`([^`]+)`", row[0])]
    assert named and [n for n in named if n not in known] == []
    assert all("dtype" not in [h.lower() for h in t[0]] and "type" not in [h.lower() for h in t[0]] for t in tables)
