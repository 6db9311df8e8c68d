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
        "and outputs. With --release, pack it to ship instead (models/): the checkpoint without the frozen "
        "backbone's packaged weights, release.json (run, config, data hash), golden.json (its outputs on a "
        "seeded batch, which a test recomputes) and, with --experiment, that experiment's table.\n\n"
        "Example: mimic export runs/cpu --onnx runs/cpu/onnx",
    )(export_cmd)


def export_cmd(
    source: Path = typer.Argument(..., metavar="RUN_DIR", help="A run directory or a checkpoint."),
    onnx: Path = typer.Option(None, "--onnx", metavar="OUT_DIR", help="Folder for the ONNX graphs."),
    release: Path = typer.Option(
        None, "--release", metavar="OUT_DIR", help="Pack the checkpoint as a released policy into this folder."
    ),
    experiment: Path = typer.Option(
        None,
        "--experiment",
        metavar="DIR",
        help="With --release: the mimic experiment folder whose table goes beside it.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    from mimic_core.model import load_checkpoint
    from mimic_core.train.predict import resolve_checkpoint

    if (onnx is None) == (release is None):
        raise typer.BadParameter("give exactly one of --onnx and --release", param_hint="--onnx / --release")
    if release is not None:
        from mimic_core.model.release import write_release

        out = write_release(source, release, experiment=experiment)
        files = sorted(str(p) for p in out.iterdir() if p.is_file())
        size = sum(Path(f).stat().st_size for f in files)
        if as_json:
            print_json({"source": str(source), "release": str(out), "files": files, "bytes": size})
            return
        print(f"{out}: released {source} ({size / 1e6:.1f} MB): " + ", ".join(Path(f).name for f in files))
        return
    ckpt = resolve_checkpoint(source)
    policy, _anchors, _extra = load_checkpoint(ckpt)
    from mimic_core.model.onnx_export import export_onnx

    result = export_onnx(policy, onnx)
    files = sorted(str(p) for p in Path(onnx).iterdir() if p.is_file())
    if as_json:
        print_json({"checkpoint": str(ckpt), "out": str(onnx), "files": files, "result": result})
        return
    print(f"{onnx}: ONNX export of {ckpt}: " + ", ".join(Path(f).name for f in files))
