"""``mimic train --ddp N``: one machine's data-parallel run through PyTorch's own launcher (torchrun).

:func:`launch_ddp` writes the :class:`~mimic_core.train.loop.TrainConfig` to a
temporary JSON file and runs ``python -m torch.distributed.run --standalone
--nproc-per-node N -m mimic_core.train --config FILE --json --progress jsonl``.
Rank 0's progress lines come back to ``progress`` / ``cache_progress`` (the
callbacks of :func:`~mimic_core.train.loop.train`), its warnings to
``warn``; its final JSON object is the result. A failure is a
:class:`~mimic_core.train.errors.TrainError` with the first ``error:`` line a
process printed (the launcher's own report is kept out of the way).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from mimic_core.errors import ConfigError
from mimic_core.train.errors import TrainError

if TYPE_CHECKING:
    from mimic_core.train.config import TrainConfig


def torchrun_command(config_file: str, nproc: int, resume: bool = False) -> list[str]:
    """The launcher's argv (this interpreter, one machine, a free rendezvous port)."""
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        f"--nproc-per-node={int(nproc)}",
        "-m",
        "mimic_core.train",
        "--config",
        config_file,
        "--json",
        "--progress",
        "jsonl",
    ]
    return cmd + (["--resume"] if resume else [])


def child_env(nproc: int, threads: int | None) -> dict[str, str]:
    """The environment of the processes: each gets its share of the CPU threads unless told otherwise."""
    env = dict(os.environ)
    if "OMP_NUM_THREADS" not in env:
        env["OMP_NUM_THREADS"] = str(threads or max(1, (os.cpu_count() or 1) // nproc))
    return env


def check_ddp(cfg: TrainConfig, nproc: int) -> None:
    """ConfigError unless ``cfg`` can train in ``nproc`` processes (checked before anything starts)."""
    if isinstance(nproc, bool) or not isinstance(nproc, int) or nproc < 1:
        raise ConfigError(f"--ddp must be an integer >= 1, got {nproc!r}")
    if cfg.batch_size % nproc:
        raise ConfigError(
            f"train config: batch_size={cfg.batch_size} must divide by the {nproc} processes "
            "(each takes an equal share of the global batch)"
        )


def launch_ddp(
    cfg: TrainConfig,
    nproc: int,
    *,
    resume: bool = False,
    progress: Callable[[dict], None] | None = None,
    cache_progress: Callable[[str, int, int], None] | None = None,
    warn: Callable[[str], None] | None = None,
    echo: Callable[[str], None] | None = None,
) -> dict:
    """Train ``cfg`` in ``nproc`` processes on this machine; returns rank 0's summary (see module docstring).

    echo(line): every other line the launcher and the processes print on stderr (default: dropped,
    kept for the error message).
    """
    check_ddp(cfg, nproc)
    with tempfile.TemporaryDirectory(prefix="mimic-ddp-") as tmp:
        config_file = str(Path(tmp) / "train_config.json")
        Path(config_file).write_text(json.dumps(cfg.to_dict()))
        proc = subprocess.Popen(
            torchrun_command(config_file, nproc, resume),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=child_env(nproc, cfg.threads),
        )
        errors: list[str] = []
        other: list[str] = []

        def read_stderr() -> None:
            for line in proc.stderr:
                line = line.rstrip("\n")
                if _dispatch(line, progress, cache_progress):
                    continue
                if line.startswith("error: "):
                    errors.append(line[len("error: ") :])
                elif line.startswith("warning: ") and warn is not None:
                    warn(line[len("warning: ") :])
                else:
                    other.append(line)
                    if echo is not None:
                        echo(line)

        reader = threading.Thread(target=read_stderr, daemon=True)
        reader.start()
        try:
            out = proc.stdout.read()
            rc = proc.wait()
        except BaseException:
            proc.terminate()  # e.g. Ctrl-C: torchrun stops its processes on SIGTERM
            proc.wait()
            raise
        reader.join()
    if rc != 0:
        if errors:
            raise TrainError(errors[0])
        last = next((ln for ln in reversed(other) if ln.strip()), "no output")
        raise TrainError(f"{cfg.out}: the {nproc} training processes failed (exit code {rc}; last line: {last})")
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if not lines:
        raise TrainError(f"{cfg.out}: the training processes ended without a result")
    return json.loads(lines[-1])


def _dispatch(line: str, progress, cache_progress) -> bool:
    """Feed a JSON progress line to its callback; False if the line is not one."""
    if not line.startswith("{"):
        return False
    try:
        obj = json.loads(line)
    except ValueError:
        return False
    if "progress" in obj:
        if progress is not None:
            progress(obj["progress"])
        return True
    if "cache" in obj:
        if cache_progress is not None:
            cache_progress(*obj["cache"])
        return True
    return False


__all__ = ["check_ddp", "child_env", "launch_ddp", "torchrun_command"]
