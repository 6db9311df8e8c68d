"""`mimic export`: a trained policy as ONNX graphs (per-frame encoder + decoder) for deployment."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_viz.commands._common import print_json


def register(app: typer.Typer) -> None:
    app.command(
        "export",
        help="Export a run's newest checkpoint (or a checkpoint directory) to ONNX: a per-frame encoder graph and "
        "a decoder graph that together reproduce streaming inference, plus a JSON description of their inputs "
        "and outputs.\n\n"
        "Example: mimic export runs/cpu --onnx runs/cpu/onnx",
    )(export_cmd)


def export_cmd(
    source: Path = typer.Argument(..., metavar="RUN_DIR", help="A run directory or a checkpoint."),
    onnx: Path = typer.Option(..., "--onnx", metavar="OUT_DIR", help="Folder for the ONNX graphs."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    from mimic_core.model import load_checkpoint
    from mimic_core.train.predict import resolve_checkpoint

    ckpt = resolve_checkpoint(source)
    policy, _anchors, _extra = load_checkpoint(ckpt)
    from mimic_core.model.onnx_export import export_onnx
    result = export_onnx(policy, onnx)
    files = sorted(str(p) for p in Path(onnx).iterdir() if p.is_file())
    if as_json:
        print_json({"checkpoint": str(ckpt), "out": str(onnx), "files": files, "result": result})
        return
    print(f"{onnx}: ONNX export of {ckpt}: " + ", ".join(Path(f).name for f in files))
