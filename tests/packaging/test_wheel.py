"""The toolkit as a package: the sdist and the wheel build, hold what they must, and the wheel runs on its own.

The build runs on a copy of the working tree (what git tracks, plus untracked files it does not ignore: what a
clean checkout holds), so no ``build/`` or ``*.egg-info`` of the repository takes part and none is written
there. ``python -m build`` without ``--sdist``/``--wheel`` builds the sdist and then the wheel *from the
sdist*, so a file missing from the sdist is missing from the wheel too. ``--no-isolation`` uses the
setuptools and build of this environment (the test extras) instead of downloading them.

The wheel is installed with ``--no-deps`` into a fresh virtual environment. The dependencies already
installed here are made importable there by one ``.pth`` file holding this environment's site-packages
paths: a plain path line is appended to ``sys.path`` but the ``.pth`` files *in* that folder are not
processed, so the editable install's finder (``__editable__.mimic_toolkit-*.pth``, which maps
``mimic_core`` to the repository) is never installed. Every command runs from a folder outside the
repository, without PYTHONPATH, and the test checks where ``mimic_core`` and ``mimic_viz`` were imported
from.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

import mimic_core

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("mimic_core", "mimic_viz")
VERSION = mimic_core.__version__
DIST_NAME = "mimic_toolkit"
# a tree without git: what the copy leaves out (the ignored outputs, caches and environments)
_NOT_SOURCE = {".git", ".venv", "build", "dist", "recordings", "__pycache__", ".pytest_cache", ".hypothesis"}
_NOT_SOURCE |= {".mypy_cache", ".ruff_cache", ".gl"}


def _clean_env() -> dict[str, str]:
    """The environment for every command: no PYTHONPATH (or any other PYTHON* setting), no active venv."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "VIRTUAL_ENV"}
    env["PYTHONNOUSERSITE"] = "1"
    env["COLUMNS"] = "200"  # typer's help is not cut to a narrow pipe
    return env


def _run(argv: list, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    r = subprocess.run(
        [str(a) for a in argv], cwd=cwd, env=_clean_env(), capture_output=True, text=True, timeout=timeout
    )
    assert r.returncode == 0, f"{argv} exited {r.returncode}\n--- stdout\n{r.stdout}\n--- stderr\n{r.stderr}"
    return r


def _source_files() -> list[str]:
    """The working tree's files as a clean checkout has them (paths relative to the repository)."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=REPO,
            capture_output=True,
            check=True,
            timeout=60,
        ).stdout
        names = [os.fsdecode(n) for n in out.split(b"\0") if n]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout
        names = []
        for root, dirs, files in os.walk(REPO):
            dirs[:] = [d for d in dirs if d not in _NOT_SOURCE and not d.endswith(".egg-info")]
            names += [str((Path(root) / f).relative_to(REPO)) for f in files if not f.endswith(".pyc")]
    return sorted(n for n in names if (REPO / n).is_file())  # deleted but not yet committed: gone


def _package_files(src: Path) -> set[str]:
    """Every file under the packages in the copied tree: the modules and whatever data sits beside them."""
    return {
        p.relative_to(src).as_posix()
        for pkg in PACKAGES
        for p in (src / pkg).rglob("*")
        if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"
    }


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(copied source tree, sdist, wheel), built once for the module."""
    base = tmp_path_factory.mktemp("packaging")
    src = base / "src"
    for name in _source_files():
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, src / name)
    dist = base / "dist"
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", dist, src], cwd=src, timeout=300)
    sdists = sorted(dist.glob("*.tar.gz"))
    wheels = sorted(dist.glob("*.whl"))
    assert [p.name for p in sdists] == [f"{DIST_NAME}-{VERSION}.tar.gz"], sdists
    assert [p.name for p in wheels] == [f"{DIST_NAME}-{VERSION}-py3-none-any.whl"], wheels
    return src, sdists[0], wheels[0]


def test_the_wheel_holds_the_packages_with_their_files_and_nothing_else(built):
    src, _sdist, wheel = built
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        info = f"{DIST_NAME}-{VERSION}.dist-info"
        metadata = zf.read(f"{info}/METADATA").decode()
        entry_points = zf.read(f"{info}/entry_points.txt").decode()
    assert {n.split("/")[0] for n in names} == {*PACKAGES, info}
    assert not [n for n in names if n.startswith("tests/") or "/tests/" in n or "__pycache__" in n]
    in_packages = {n for n in names if n.split("/")[0] in PACKAGES}
    expected = _package_files(src)
    assert {"mimic_core/__init__.py", "mimic_viz/cli.py", "mimic_viz/commands/simulate.py"} <= expected
    # every module and every data file of the packages (package data reaches the wheel through the sdist)
    assert expected - in_packages == set(), "files of the packages missing from the wheel"
    assert in_packages - expected == set(), "files in the wheel that the packages do not hold"
    assert "Name: mimic-toolkit\n" in metadata and f"Version: {VERSION}\n" in metadata
    assert "Requires-Dist: torch" in metadata
    assert "mimic = mimic_viz.cli:main" in entry_points


def test_the_sdist_holds_the_project_docs_and_packages_but_not_the_tests(built):
    src, sdist, _wheel = built
    root = f"{DIST_NAME}-{VERSION}/"
    with tarfile.open(sdist) as tf:
        names = {m.name[len(root) :] for m in tf.getmembers() if m.isfile() and m.name.startswith(root)}
    assert {"pyproject.toml", "README.md", "CHANGELOG.md", "PKG-INFO", "MANIFEST.in"} <= names
    assert {n for n in ("LICENSE", "LICENSE.txt", "LICENSE.md") if (src / n).is_file()} <= names
    assert _package_files(src) <= names
    assert "docs/conventions.md" in names  # what the README links to
    assert not [n for n in names if n.startswith("tests/") or "__pycache__" in n or n.endswith(".pyc")]


def test_the_wheel_installs_into_a_clean_venv_and_mimic_runs_without_the_repository(built, tmp_path):
    _src, _sdist, wheel = built
    venv = tmp_path / "venv"
    elsewhere = tmp_path / "elsewhere"  # the commands' working directory: not the repository
    elsewhere.mkdir()
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=elsewhere)
    py = venv / "bin" / "python"
    _run(
        [sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "--no-index", "-q", wheel],
        cwd=elsewhere,
    )
    purelib = _run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], elsewhere).stdout
    site_dir = Path(purelib.strip()).resolve()
    assert site_dir.is_relative_to(venv.resolve())
    # this environment's dependencies, as plain path lines (their folder's own .pth files are not processed)
    deps = list(dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib")))
    (site_dir / "_mimic_test_deps.pth").write_text("".join(f"{d}\n" for d in deps))

    mimic = venv / "bin" / "mimic"
    assert mimic.is_file(), "the wheel installed no mimic console script"
    assert _run([mimic, "--version"], elsewhere).stdout == f"mimic-toolkit {VERSION}\n"
    help_text = _run([mimic, "--help"], elsewhere).stdout
    assert "--version" in help_text and "simulate" in help_text and "serve" in help_text
    made = json.loads(
        _run(
            [mimic, "simulate", "logs", "--seconds", "0.5", "--size", "32x18", "--no-depth", "--json"], elsewhere
        ).stdout
    )
    assert [(m["path"], m["frames"]) for m in made["logs"]] == [("logs/log_000.mcap", 10)]
    info = json.loads(_run([mimic, "info", "logs/log_000.mcap", "--json"], elsewhere).stdout)
    assert info["camera"]["frames"] == 10 and info["library"] == "mimic-toolkit"

    # Where the toolkit came from, in a process that ran a command: the new venv, and no editable finder.
    probe = f"""
import importlib.metadata, json, sys
from mimic_viz.cli import main
rc = main(["--version"])
heavy = sorted({{"torch", "rerun", "polars", "cv2"}} & set(sys.modules))
from mimic_core.io import open_log
with open_log("logs/log_000.mcap") as log:
    frames = len(log.frames)
report = {{
    "rc": rc,
    "heavy_after_version": heavy,
    "frames": frames,
    "files": {{n: m.__file__ for n, m in sys.modules.items() if n.split(".")[0] in {PACKAGES!r}}},
    "finders": [getattr(f, "__name__", type(f).__name__) for f in sys.meta_path],
    "editable_modules": [n for n in sys.modules if "editable" in n.lower()],
    "metadata_version": importlib.metadata.version("mimic-toolkit"),
    "dist_info": str(importlib.metadata.distribution("mimic-toolkit")._path),
}}
import site
for d in {deps!r}:
    site.addsitedir(d)  # the control: what processing the deps folders' own .pth files would install
report["finders_if_processed"] = [getattr(f, "__name__", type(f).__name__) for f in sys.meta_path]
print(json.dumps(report))
"""
    r = _run([py, "-c", probe], elsewhere)
    report = json.loads(r.stdout.strip().splitlines()[-1])
    assert report["rc"] == 0 and report["frames"] == 10
    assert report["heavy_after_version"] == [], "mimic --version imported heavy libraries"
    files = {n: Path(f).resolve() for n, f in report["files"].items() if f}
    assert {"mimic_core", "mimic_viz", "mimic_viz.cli", "mimic_core.io"} <= set(files)
    outside = {n: str(f) for n, f in files.items() if not f.is_relative_to(site_dir)}
    assert outside == {}, "toolkit modules imported from outside the new venv"
    assert not [n for n, f in files.items() if f.is_relative_to(REPO.resolve())]
    assert not [f for f in report["finders"] if "editable" in f.lower()], report["finders"]
    assert report["editable_modules"] == []
    assert report["metadata_version"] == VERSION
    assert Path(report["dist_info"]).resolve().is_relative_to(site_dir)
    # Here the dependencies come from an editable install of the repository (scripts/_env.sh), so the control
    # shows that its finder is only kept out by the plain path lines.
    if any(next(Path(d).glob("__editable__*mimic_toolkit*.pth"), None) for d in deps):
        assert [f for f in report["finders_if_processed"] if "editable" in f.lower()], report
