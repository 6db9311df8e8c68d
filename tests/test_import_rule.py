"""scripts/check_imports.py: a function-level import must defer a heavy library or break a cycle."""

import importlib.util
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "check_imports.py"
spec = importlib.util.spec_from_file_location("check_imports", SCRIPT)
check_imports = importlib.util.module_from_spec(spec)
sys.modules["check_imports"] = check_imports  # its dataclasses look their module up
spec.loader.exec_module(check_imports)


def write(root: Path, rel: str, text: str) -> None:
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_the_projects_function_level_imports_each_defer_something():
    graph = check_imports.ImportGraph()
    assert len(graph.inner) > 100  # the check reads the real code
    assert [f"{i.path}:{i.line}: {i.statement}" for i in graph.needless()] == []


def test_needless_deferrals_are_found_and_real_ones_kept(tmp_path):
    write(tmp_path, "pk/__init__.py", "")
    write(tmp_path, "pk/light.py", "X = 1\n")
    write(tmp_path, "pk/heavy.py", "import torch\n")
    write(tmp_path, "pk/back.py", "import pk.user\n")
    write(
        tmp_path,
        "pk/user.py",
        "import numpy as np\n"
        "from pk import light\n"
        "def f():\n"
        "    import json\n"  # standard library: nothing to defer
        "    from pk.light import X\n"  # loaded by the file already
        "    import numpy\n"  # the same
        "def g():\n"
        "    from pk.heavy import torch\n"  # defers torch
        "    import matplotlib.pyplot as plt\n"  # defers matplotlib
        "    from pk import back\n",  # back imports this module: a cycle broken
    )
    write(tmp_path, "pk/other.py", "def h():\n    from pk.light import X\n")  # light: defers nothing
    graph = check_imports.ImportGraph(tmp_path, ("pk",))
    assert sorted((str(i.path), i.line) for i in graph.needless()) == [
        ("pk/other.py", 2),
        ("pk/user.py", 4),
        ("pk/user.py", 5),
        ("pk/user.py", 6),
    ]
    why = {i.line: graph.why_deferred(i) for i in graph.inner if i.module == "pk.user"}
    assert why[8] == "defers torch" and why[9] == "defers matplotlib" and why[10] == "breaks an import cycle"


def test_every_deferred_library_says_why():
    assert all(isinstance(v, str) and len(v) > 8 for v in check_imports.DEFERRED.values())
