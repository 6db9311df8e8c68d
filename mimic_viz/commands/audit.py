"""`mimic audit`: synthesised perturbed views against the simulator's true views."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_core.parsing import parse_size
from mimic_viz.commands._common import print_json


def register(app: typer.Typer) -> None:
    app.command(
        "audit",
        help="Audit the corrective expansion on simulated logs: for perturbed windows, render the true view "
        "from each shifted pose with the simulator and compare it with the synthesised view (PSNR, SSIM over "
        "valid pixels, hole fractions), and relit against original (edge-structure similarity).\n\n"
        "Example: mimic audit recordings/sim/log_000.mcap --alpha 0.5 --dump recordings/audit",
    )(audit_cmd)


def audit_cmd(
    logs: list[Path] = typer.Argument(
        ..., metavar="LOG_OR_DIR...", help="Simulated MCAP logs (with /sim/scene) or folders of them."
    ),
    alpha: float = typer.Option(0.5, "--alpha", help="Lateral amplitude, metres."),
    profile: str = typer.Option("sin", "--profile", help="sin or raised_cosine."),
    depth: str = typer.Option("log", "--depth", help="Depth: log, ground, auto or mono:PATH."),
    windows: int = typer.Option(6, "--windows", min=1, help="Windows per log."),
    size: str = typer.Option("256x256", "--size", help="Output size WxH."),
    no_fuse: bool = typer.Option(False, "--no-fuse", help="Do not fuse neighbour frames."),
    dump: Path = typer.Option(None, "--dump", metavar="DIR", help="Write synthesised, true, difference and hole PNGs."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (with per-frame rows)."),
) -> None:
    from mimic_core.expansion.audit import audit_log, combine
    from mimic_core.io.discover import find_logs

    wh = parse_size(size, what="--size")
    res = [
        audit_log(
            p,
            alpha=alpha,
            profile=profile,
            depth=depth,
            windows=windows,
            size=wh,
            fuse=() if no_fuse else None,
            dump=dump,
        )
        for p in find_logs(logs)
    ]
    out = combine(res) if len(res) > 1 else res[0]
    if as_json:
        print_json(out)
        return
    g = out["goals"]
    if not out["frames"]:
        from mimic_core.expansion.errors import ExpansionError

        raise ExpansionError(
            f"audit: no window of {', '.join(map(str, logs))} can be perturbed "
            f"(parked, turning or too short for alpha {alpha} m)"
        )
    print(
        f"{len(res)} log(s), {out['windows']} windows, {out['frames']} frames, alpha {alpha} m ({profile}), "
        f"depth {depth}"
    )
    print(
        f"  PSNR {out['psnr_db']:.2f} dB over valid pixels (goal >= 26: {'met' if g['psnr_db>=26'] else 'NOT met'}); "
        f"warped pixels only {out['psnr_warped_db']:.2f} dB; SSIM {out['ssim']:.3f}; noise floor "
        f"{out['noise_floor_psnr_db']:.2f} dB"
    )
    print(
        f"  holes {100 * out['hole_fraction']:.2f}% before filling, {100 * out['unfilled_fraction']:.2f}% after "
        f"(goal <= 2%: {'met' if g['unfilled<=0.02'] else 'NOT met'})"
    )
    worst = out["worst_frame_psnr_seen_db"]
    print(
        f"  PSNR over every pixel (unfilled ones too) {out['psnr_all_db_mean']:.2f} dB per frame; "
        f"{100 * out['unseen_fraction']:.2f}% of pixels seen by no recorded frame; over the seen ones PSNR "
        f"{out['psnr_seen_db']:.2f} dB, worst frame {worst if worst is None else round(worst, 2)} dB "
        f"(goal >= 20: {'met' if g['worst_seen_psnr_db>=20'] else 'NOT met'})"
    )
    for s, d in out["relit"].items():
        print(
            f"  relit {s:9s} edge similarity {d['edge_similarity']:.3f}  SSIM {d['ssim']:.3f}"
            f"  PSNR {d['psnr_db']:.1f} dB"
        )
