"""`mimic figure`: publication panels of chosen camera frames."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import typer

from mimic_core.parsing import parse_list
from mimic_viz.commands._common import camera_option, warn
from mimic_viz.rerun.options import CatalogOpt, PredictionsOpt, SamplesOpt


def register(app: typer.Typer) -> None:
    app.command(
        "figure",
        help="Publication-quality panels of camera frames: the fisheye image with the ground-truth future "
        "projected through the calibrated camera (dots at 1, 2, 4, 8 s), the catalog's goal, a bird's-eye "
        "inset and a caption (log, time, behaviour); several frames make a grid. With a policy's --predictions and "
        "--samples, the final modes of the samples at those frames too (the best green); a recovery sample (--subset "
        "recovery, or the only sample at its frame) is drawn over the view synthesised from its shifted pose, with "
        "its own label, the frame its modes were predicted in.\n\n"
        "Example: mimic figure recordings/sample/log_000.mcap --frames 200,400,600,800 --out figs/log_000.pdf",
    )(figure)


def figure(
    log_path: Path = typer.Argument(..., metavar="LOG", help="An MCAP log file."),
    frames: str = typer.Option(..., "--frames", metavar="F1,F2,...", help="Camera frame numbers."),
    out: Path = typer.Option(..., "--out", metavar="FIG.png|pdf|svg", help="Output figure."),
    catalog: CatalogOpt = None,
    predictions: PredictionsOpt = None,
    samples: SamplesOpt = None,
    subset: str = typer.Option(
        "regular",
        "--subset",
        help="With --predictions: which sample of a frame that has several (regular, or recovery: the shifted one).",
    ),
    cols: int = typer.Option(0, "--cols", help="Panels per row (0: automatic)."),
    no_inset: bool = typer.Option(False, "--no-inset", help="Leave out the bird's-eye inset."),
    augmentation: bool = typer.Option(
        False,
        "--augmentation",
        help="The augmentation comparison instead: original, "
        "perturbed view, relit view, with trajectories (see mimic expand).",
    ),
    alpha: float = typer.Option(0.5, "--alpha", help="With --augmentation: lateral shift, metres."),
    style: str = typer.Option("dusk", "--style", help="With --augmentation: relighting style."),
    camera: str = camera_option(),
) -> None:
    from mimic_viz.figures.panels import frame_figure

    ks = list(parse_list(frames, int, what="--frames"))
    if augmentation:
        from mimic_viz.figures.augmentation import augmentation_figure

        print(f"wrote {augmentation_figure(log_path, ks, out, alpha=alpha, style=style, camera=camera)}")
        return
    if subset not in ("regular", "recovery"):
        raise typer.BadParameter(f"expected regular or recovery, got {subset!r}", param_hint="--subset")
    panels = PolicyPanels()
    if predictions or samples:
        panels = policy_panels(log_path, ks, predictions, samples, subset, camera)
    path = frame_figure(
        log_path,
        ks,
        out,
        catalog=catalog,
        cols=cols or None,
        inset=not no_inset,
        modes=panels.modes or None,
        images=panels.images or None,
        truths=panels.truths or None,
        title=panels.title(),
        camera=camera,
    )
    print(f"wrote {path}")


@dataclass
class PolicyPanels:
    """Per frame: the modes drawn, and for a recovery sample its synthesised view and label."""

    modes: dict = field(default_factory=dict)
    images: dict = field(default_factory=dict)
    truths: dict = field(default_factory=dict)
    shifted: dict = field(default_factory=dict)  # frame -> the recovery sample's id

    def title(self) -> str | None:
        if not self.shifted:
            return None
        return "; ".join(f"frame {k}: {sid}, view synthesised from the shifted pose" for k, sid in self.shifted.items())


def policy_panels(
    log_path: Path, frames: list[int], predictions, samples, subset: str = "regular", camera: str | None = None
) -> PolicyPanels:
    """The modes of the frames that are samples of this log in SAMPLES (a warning for the others); a
    recovery sample's view and label from :func:`mimic_viz.failures.shifted_view` (its modes' frame)."""
    from mimic_core.io import open_log
    from mimic_viz.failures import shifted_view
    from mimic_viz.figures.panels import Modes
    from mimic_viz.predictions import PolicyData, PolicyInputs

    policy = PolicyData(PolicyInputs(predictions or (), samples or ()))
    out = PolicyPanels()
    table = policy.samples.table
    for k in frames:
        row = policy.sample_at_frame(str(log_path), k, subset)
        if row is None:
            warn(
                f"{log_path}: frame {k} is no sample in {', '.join(map(str, policy.inputs.samples))}; "
                f"its panel shows no modes"
            )
            continue
        out.modes[k] = Modes(*policy.final_modes_of(row))
        sample = {"sample_id": table["sample_id"][row], "t_ns": int(table["t_ns"][row])}
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with open_log(log_path, camera=camera) as log:
                view = shifted_view(log, sample, policy)
        for w in caught:  # a view that cannot be synthesised is said once; the log's own warnings are not
            if "shifted view" in str(w.message):
                warn(str(w.message))
        if view is not None:
            out.images[k], out.truths[k] = view
            out.shifted[k] = sample["sample_id"]
    return out
