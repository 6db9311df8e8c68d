"""Every package exports what it says: each ``__all__`` name imports, each name a docstring advertises exists.

Advertised names are the Sphinx roles of a package's docstring
(``:func:`x```, ``:class:`x```, ``:data:`x```, ``:mod:`.x```) and, in
packages with an ``__all__``, double-backquoted identifiers (````open_log````).
An undotted name must be exported by the package itself (be in its
``__all__``); a dotted one (``~mimic_core.io.log.Log``) must import; a
``:mod:`.x``` must be a submodule.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
from pathlib import Path

import pytest

import mimic_core
import mimic_viz

_ROLE = re.compile(r":(func|class|data|mod|meth|attr):`~?([\w.]+)`")
_LITERAL = re.compile(r"``([A-Za-z_]\w*)(?:\([^`]*\))?``")


def _walk() -> list[tuple[str, bool, str]]:
    """(module name, is a package, source file) of every module of mimic_core and mimic_viz."""
    out = []
    for root in (mimic_core, mimic_viz):
        out.append((root.__name__, True, root.__file__))
        for m in pkgutil.walk_packages(root.__path__, prefix=root.__name__ + "."):
            spec = m.module_finder.find_spec(m.name.rpartition(".")[2])
            out.append((m.name, m.ispkg, spec.origin))
    return sorted(out)


PACKAGES = [name for name, ispkg, _ in _walk() if ispkg]
MODULES_WITH_ALL = [name for name, _, path in _walk() if re.search(r"^__all__\b", Path(path).read_text(), re.M)]


def _resolve(dotted: str):
    """The object a dotted path names (a module, or an attribute of one)."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_the_packages_are_found():
    assert {
        "mimic_core.io",
        "mimic_core.sim",
        "mimic_core.curation",
        "mimic_core.expansion",
        "mimic_core.geometry",
        "mimic_viz.rerun",
        "mimic_viz.figures",
        "mimic_viz.commands",
    } <= set(PACKAGES)


@pytest.mark.parametrize("name", MODULES_WITH_ALL)
def test_every_name_in_all_imports(name):
    mod = importlib.import_module(name)
    exported = list(mod.__all__)
    assert len(exported) == len(set(exported)), f"{name}.__all__ lists a name twice"
    missing = [n for n in exported if not hasattr(mod, n)]
    assert not missing, f"{name}.__all__ names what it does not define: {missing}"
    ns: dict = {}
    exec(f"from {name} import *", ns)  # what a star import really gives
    assert set(exported) <= set(ns)


@pytest.mark.parametrize("name", PACKAGES)
def test_the_docstring_advertises_only_what_exists(name):
    pkg = importlib.import_module(name)
    doc = pkg.__doc__ or ""
    exported = set(getattr(pkg, "__all__", ()))
    problems = []
    for role, target in _ROLE.findall(doc):
        if role == "mod":
            full = name + target if target.startswith(".") else target
            try:
                importlib.import_module(full)
            except ModuleNotFoundError:
                problems.append(f":mod:`{target}` is no module")
        elif "." in target and not target.startswith("."):
            if role in ("meth", "attr") and target.count(".") == 1:  # Class.member of this package
                owner, member = target.split(".")
                if not hasattr(getattr(pkg, owner, None), member):
                    problems.append(f":{role}:`{target}` does not exist")
                continue
            try:
                _resolve(target)
            except (ModuleNotFoundError, AttributeError):
                problems.append(f":{role}:`{target}` does not exist")
        elif target not in exported:
            problems.append(f":{role}:`{target}` is not in __all__")
    if exported:
        for ident in _LITERAL.findall(doc):
            if ident not in exported:
                problems.append(f"``{ident}`` is not in __all__")
    assert not problems, f"{name}: " + "; ".join(problems)


def test_every_cli_command_module_registers_itself():
    """mimic_viz.commands advertises one module per command, each with ``register(app)``."""
    from mimic_viz.commands import COMMANDS, module_name

    for command in COMMANDS:
        mod = importlib.import_module(f"mimic_viz.commands.{module_name(command)}")
        assert callable(getattr(mod, "register", None)), command
