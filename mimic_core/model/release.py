"""A released policy: a trained checkpoint packed to ship in the repository (``mimic export --release``).

``write_release(source, out)`` writes, into ``out``:

- the checkpoint itself (``config.json``, ``model.safetensors``, ``anchors.safetensors``) without the
  frozen backbone's weights when they ship in a package (``cpu-small``'s efficientnet-lite0:
  :func:`~mimic_core.model.checkpoint.save_checkpoint` ``omit_package_backbone``), so
  :func:`~mimic_core.model.checkpoint.load_checkpoint` reads it like any checkpoint;
- ``release.json``: where it came from (the run, its training config, its step), the model config hash,
  the data it was trained on (the catalog's logs and their content hashes, and a digest of that list)
  and, given ``experiment``, that experiment's command and the file names of its tables copied beside;
- ``golden.json``: the released weights' final modes and scores on the seeded synthetic batch
  (:func:`~mimic_core.model.synthetic.synthetic_batch`), which a test recomputes after loading, so a change
  that alters what the released policy does is caught; and the outcomes of its drives on the first
  ``CHECK_ROUTES`` short routes (without people) of route seed ``CHECK_SEED`` (:func:`closed_loop_check`),
  which a test drives again;
- ``table.md`` (and ``results.json``) of the experiment, when given.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np
import torch

from mimic_core.errors import MimicError
from mimic_core.io.atomic import atomic_write_text
from mimic_core.model.build import PolicyNet
from mimic_core.model.checkpoint import load_checkpoint, save_checkpoint
from mimic_core.model.synthetic import synthetic_batch

RELEASE_FILE = "release.json"
GOLDEN_FILE = "golden.json"
GOLDEN_SEED = 0
GOLDEN_BATCH = 2
GOLDEN_TOLERANCE = 1e-4


def golden_outputs(policy: PolicyNet) -> dict:
    """The policy's final modes and scores on the seeded synthetic batch (JSON-ready lists)."""
    batch = synthetic_batch(policy.config, GOLDEN_BATCH, seed=GOLDEN_SEED)
    policy.eval()
    with torch.no_grad():
        trajs, scores, _idx = policy.final_modes(policy(batch, mask_tokens=False, all_layers=False))
    return {
        "seed": GOLDEN_SEED,
        "batch": GOLDEN_BATCH,
        "trajs": np.round(trajs.numpy().astype(float), 6).tolist(),
        "scores": np.round(scores.numpy().astype(float), 6).tolist(),
    }


#: the closed-loop check a release records and its test repeats: the first short routes of a route seed,
#: without people: a regression check that the policy still drives its turns and crossings (how it
#: does among people is its closed-loop table's, copied beside it)
CHECK_ROUTES = 3
CHECK_SEED = 0
CHECK_SIZE = (240, 135)
CHECK_PEDESTRIANS = False


def closed_loop_check(
    source: str | os.PathLike,
    routes: int = CHECK_ROUTES,
    seed: int = CHECK_SEED,
    pedestrians: bool = CHECK_PEDESTRIANS,
) -> list[dict]:
    """Drive ``routes`` short routes of route seed ``seed`` (with their people if ``pedestrians``;
    rendered at ``CHECK_SIZE``) with the policy at ``source``: per route its index, kind and outcome."""
    from mimic_core.eval.closed_loop import make_policy, run_route
    from mimic_core.eval.closed_loop.runner import RobotCamera
    from mimic_core.eval.closed_loop.suite import suite_route

    policy = make_policy(str(source), threads=1)
    camera = RobotCamera(CHECK_SIZE)
    out = []
    for i in range(routes):
        route = suite_route(seed, i, "short", pedestrians=pedestrians)
        res = run_route(policy, route, camera=camera)
        out.append({"route": i, "kind": route.kind, "outcome": res.outcome, "detail": res.detail})
    return out


def _data_record(run_dir: Path | None) -> dict:
    """The training data the run names: its catalog's logs and content hashes, and their digest."""
    if run_dir is None or not (run_dir / "run.json").is_file():
        return {}
    run = json.loads((run_dir / "run.json").read_text())
    cfg = run.get("train_config") or {}
    catalog = cfg.get("catalog")
    out = {
        "catalog": catalog,
        "expansions": cfg.get("expansions"),
        "relight": cfg.get("relight"),
        "train_samples": run.get("train_data"),
    }
    if catalog and Path(catalog).is_file():
        import polars as pl

        logs = pl.scan_parquet(catalog).select("log", "log_hash", "config_hash").unique().sort("log").collect().rows()
        out["logs"] = [list(r) for r in logs]
        out["data_hash"] = hashlib.sha256(json.dumps(out["logs"]).encode()).hexdigest()[:16]
    return out


def write_release(
    source: str | os.PathLike,
    out: str | os.PathLike,
    *,
    experiment: str | os.PathLike | None = None,
    name: str | None = None,
    check_routes: int = CHECK_ROUTES,
) -> Path:
    """Pack ``source`` (a run directory's newest checkpoint, or a checkpoint) into ``out``; returns ``out``.
    ``check_routes``: the closed-loop check's routes recorded in ``golden.json`` (0: none)."""
    from mimic_core.train.predict import resolve_checkpoint

    ckpt = resolve_checkpoint(source)
    policy, anchors, extra = load_checkpoint(ckpt)
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not (out / RELEASE_FILE).is_file():
        raise MimicError(f"{out}: exists and is not a release folder; refusing to write into it")
    out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, policy, anchors, extra={**extra, "released_from": str(ckpt)}, omit_package_backbone=True)
    run_dir = Path(source) if (Path(source) / "run.json").is_file() else None
    record = {
        "format": "mimic.release/1",
        "name": name or out.name,
        "checkpoint": str(ckpt),
        "step": extra.get("step"),
        "config_hash": policy.config.config_hash(),
        "data": _data_record(run_dir),
    }
    if run_dir is not None:
        record["train_config"] = json.loads((run_dir / "run.json").read_text()).get("train_config")
    if experiment is not None:
        exp = Path(experiment)
        for f in ("table.md", "results.json"):
            if (exp / f).is_file():
                shutil.copyfile(exp / f, out / f)
        res = json.loads((exp / "results.json").read_text()) if (exp / "results.json").is_file() else {}
        record["experiment"] = {"folder": str(exp), "command": res.get("command"), "scale": res.get("scale")}
    golden = golden_outputs(policy)
    if check_routes > 0:
        golden["closed_loop"] = {
            "seed": CHECK_SEED,
            "size": list(CHECK_SIZE),
            "pedestrians": CHECK_PEDESTRIANS,
            "routes": closed_loop_check(out, routes=check_routes),
        }
    atomic_write_text(out / GOLDEN_FILE, json.dumps(golden) + "\n")
    atomic_write_text(out / RELEASE_FILE, json.dumps(record, indent=1, default=str) + "\n")
    return out


__all__ = [
    "CHECK_PEDESTRIANS",
    "CHECK_ROUTES",
    "CHECK_SEED",
    "GOLDEN_FILE",
    "GOLDEN_TOLERANCE",
    "RELEASE_FILE",
    "closed_loop_check",
    "golden_outputs",
    "write_release",
]
