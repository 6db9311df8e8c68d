"""mimic_core's public API is typed: every public function and method of a public module says the types of
its parameters and what it returns (mypy, through scripts/typecheck.py, then checks the bodies against them).

Public: a module whose path has no part starting with ``_`` (``__init__`` aside), a function or class whose
name does not start with ``_``, and ``__init__`` of a public class. ``self`` and ``cls`` need no annotation,
nor ``__init__`` a return."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _missing(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[str]:
    args = [a for a in fn.args.posonlyargs + fn.args.args + fn.args.kwonlyargs if a.arg not in ("self", "cls")]
    missing = [a.arg for a in args if a.annotation is None]
    missing += [f"*{a.arg}" for a in (fn.args.vararg,) if a is not None and a.annotation is None]
    missing += [f"**{a.arg}" for a in (fn.args.kwarg,) if a is not None and a.annotation is None]
    if fn.returns is None and fn.name != "__init__":
        missing.append("return")
    return missing


def untyped_public_api(package: Path) -> list[str]:
    """``file:line: name: what lacks a type`` for each public function and method of ``package``."""
    out = []
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package.parent)
        if any(p.startswith("_") and p != "__init__.py" for p in rel.parts[1:]):
            continue
        tree = ast.parse(path.read_text(), str(path))
        functions = []
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
                functions.append(node)
            elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                functions += [
                    m
                    for m in node.body
                    if isinstance(m, (ast.FunctionDef, ast.AsyncFunctionDef))
                    and (not m.name.startswith("_") or m.name == "__init__")
                ]
        out += [f"{rel}:{fn.lineno}: {fn.name}: {', '.join(m)}" for fn in functions if (m := _missing(fn))]
    return out


def test_every_public_function_of_mimic_core_is_typed():
    assert untyped_public_api(ROOT / "mimic_core") == []


def test_the_check_finds_what_lacks_a_type(tmp_path):
    pkg = tmp_path / "pk"
    (pkg / "_private").mkdir(parents=True)
    (pkg / "__init__.py").write_text("def f(a: int) -> int:\n    return a\n")
    (pkg / "_private" / "m.py").write_text("def g(a):\n    return a\n")  # a private module: not checked
    (pkg / "m.py").write_text(
        "class C:\n"
        "    def __init__(self, x):\n"
        "        self.x = x\n"
        "    def get(self, *a: int, **k) -> int:\n"
        "        return self.x\n"
        "    def _hidden(self, y):\n"
        "        return y\n"
        "def h(a: int, b=1):\n"
        "    return a\n"
    )
    assert untyped_public_api(pkg) == [
        "pk/m.py:2: __init__: x",
        "pk/m.py:4: get: **k",
        "pk/m.py:8: h: b, return",
    ]
