"""The virtual environment the LeRobot read-back test runs LeRobot in (``.venv-lerobot/`` at the repository root).

LeRobot 0.4.4 (the newest for Python 3.11) pins torch<2.11, torchvision<0.26 and av<16, which the project's
environment (torch 2.13, av 18) does not meet, and a second torch is gigabytes. So the environment is the
project's own plus a thin layer: a venv without pip whose site-packages holds a ``.pth`` file naming the
project venv's site-packages (torch, numpy, pyarrow, av, pillow, requests, ... are found there), and on top
the pinned packages of ``requirements-lerobot.txt``, every one installed with ``--no-deps`` by the project's
pip (``pip --python``), so nothing else is resolved or fetched. A package the layer holds (huggingface-hub
0.35, fsspec 2025.10) shadows the project's, as its own site-packages comes first on ``sys.path``.

One patch: torchvision's wheels on PyPI are CUDA builds whose compiled ops (``torchvision/_C.so``) cannot load
beside the project's CPU torch; torchvision then still imports, except that ``torchvision/_meta_registrations``
registers fake kernels for those missing ops and fails. It is replaced by an empty module (the dataset reader
uses no torchvision op: it decodes video through torchvision's pure-Python PyAV ``VideoReader``, LeRobot's
``pyav`` backend, and uses no transform).

The venv is made once and kept: a stamp records the requirements, the Python and the project's torch it was
made for, and a changed stamp remakes it. ``python tests/lerobot/lerobot_env.py`` makes it by hand.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
REQUIREMENTS = Path(__file__).with_name("requirements-lerobot.txt")
VENV = Path(os.environ.get("MIMIC_LEROBOT_VENV", ROOT / ".venv-lerobot"))
STAMP_NAME = ".mimic-lerobot-stamp"
EMPTY_META_REGISTRATIONS = (
    '"""Emptied by tests/lerobot/lerobot_env.py: the fake kernels of torchvision\'s compiled ops, which do not\n'
    'load here (a CUDA build of _C.so beside the CPU torch)."""\n'
)


class LeRobotEnvError(RuntimeError):
    """The environment could not be made (the message says which step, and pip's last lines)."""


def _stamp() -> str:
    import torch

    h = hashlib.sha256(REQUIREMENTS.read_bytes())
    h.update(f"{sys.version}|{torch.__version__}|{sysconfig.get_paths()['purelib']}".encode())
    return h.hexdigest()


def _venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def _site_packages(python: Path) -> Path:
    out = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    )
    return Path(out.stdout.strip())


def lerobot_python(venv: Path = VENV, *, log=None) -> Path:
    """The Python of the LeRobot environment, made first if it is missing or stale; LeRobotEnvError if that
    fails (no network, a package gone from PyPI)."""
    want = _stamp()
    stamp = venv / STAMP_NAME
    python = _venv_python(venv)
    if python.exists() and stamp.is_file() and stamp.read_text() == want:
        return python
    t0 = time.monotonic()
    tmp = venv.with_name(venv.name + ".building")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        subprocess.run(
            [sys.executable, "-m", "venv", "--without-pip", str(tmp)], check=True, capture_output=True, text=True
        )
        site = _site_packages(_venv_python(tmp))
        paths = dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
        (site / "_mimic_project_venv.pth").write_text("".join(f"{p}\n" for p in paths))
        pip = subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "--python",
                str(_venv_python(tmp)),
                "install",
                "--quiet",
                "--no-deps",
                "--disable-pip-version-check",
                "-r",
                str(REQUIREMENTS),
            ],
            capture_output=True,
            text=True,
        )
        if pip.returncode != 0:
            tail = "\n".join((pip.stdout + pip.stderr).strip().splitlines()[-15:])
            raise LeRobotEnvError(f"pip install -r {REQUIREMENTS.name} failed:\n{tail}")
        meta = site / "torchvision" / "_meta_registrations.py"
        if not meta.is_file():
            raise LeRobotEnvError(f"{meta}: not there; the torchvision patch needs revisiting")
        meta.write_text(EMPTY_META_REGISTRATIONS)
        (tmp / STAMP_NAME).write_text(want)
        # the venv's scripts name its own path: move it into place by renaming, then fix nothing (only
        # bin/python, a symlink to the base interpreter, is used, and site-packages is found relative to it)
        shutil.rmtree(venv, ignore_errors=True)
        tmp.rename(venv)
    except subprocess.CalledProcessError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise LeRobotEnvError(f"{' '.join(map(str, e.cmd[:4]))} failed: {(e.stderr or '').strip()[-800:]}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if log is not None:
        log(f"made {venv} in {time.monotonic() - t0:.0f} s")
    return python


if __name__ == "__main__":
    print(lerobot_python(log=print))
