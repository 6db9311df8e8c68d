"""Audit of the expansion on simulated logs: synthesised views against the simulator's true views.

For perturbed windows of a simulated log, every history frame whose pose is
shifted is synthesised as training would see it and compared with the view
the simulator renders from the same shifted pose at the same time (the true
pose from ``/sim/truth`` moved by the frame's offset in its ego frame, standing
on the ground under the shifted position: :func:`shifted_contact_heights`, the
driver's ground contact height along the shifted path, so a shift off a curb
drops the true camera by the curb's height), resized to the output size the
same way originals are:

- PSNR and SSIM over the valid pixels (everything but the holes left after
  filling), PSNR over the directly warped pixels only, the hole fraction
  before filling and the fraction still unfilled after it;
- a noise floor: the original frame against the true view at the recorded
  pose (JPEG and resizing alone);
- for each relighting style, the relit original against the original: edge-
  structure similarity (geometry kept), SSIM and PSNR.

- per frame, the share of pixels no recorded frame saw and the PSNR over the
  pixels one did (:mod:`.seen`): what no method could know, told apart from
  what the synthesis got wrong.

Goals (depth from the log, alpha = 0.5 m): PSNR >= 26 dB over valid pixels,
at most 2 % holes after filling, and the worst frame >= 20 dB over the seen
pixels.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from mimic_core.curation.config import CurationConfig
from mimic_core.expansion import metrics
from mimic_core.expansion.errors import ExpansionError, WindowSkipped
from mimic_core.expansion.perturb import PerturbConfig, Perturbed
from mimic_core.expansion.relight import Relighting
from mimic_core.expansion.seen import SeenMask
from mimic_core.expansion.synth import SynthConfig, WindowSynth, resize_image, resize_labels
from mimic_core.geometry import SE2, SE3
from mimic_core.io import open_log
from mimic_core.io.atomic import atomic_write
from mimic_core.io.truth import TRUTH_TOPIC, read_truth
from mimic_core.sim.driver import ground_contact_height
from mimic_core.sim.scene import Scene
from mimic_core.sim.scene_render import SceneRenderer
from mimic_core.sim.simulate import load_scene

AUDIT_STYLES = ("night", "dusk", "overcast", "low_sun", "rain", "warm", "cool")
PSNR_GOAL_DB = 26.0
UNFILLED_GOAL = 0.02
#: The worst audited frame, over the pixels some recorded frame saw (:mod:`.seen`), in dB.
WORST_SEEN_GOAL_DB = 20.0


def _truth_poses(log) -> dict[int, tuple[float, float, float, float]]:
    """Camera frame -> true ego pose (x, y, z, yaw) in the scene frame, from :func:`read_truth`."""
    truth = read_truth(log)
    if truth is None:
        raise ExpansionError(f"{log.path}: no {TRUTH_TOPIC} messages (the audit needs a simulated log)")
    out = {}
    for k, *pose in truth.select("frame", "x", "y", "z", "yaw").iter_rows():
        if k is not None and all(v is not None and math.isfinite(v) for v in pose):
            out[int(k)] = tuple(pose)  # a later message of the same frame wins
    return out


#: frames of the shifted path driven before the first audited frame, so that the contact height's
#: low-pass (the driver's, 0.35 per frame) has forgotten where it started (0.65^20 < 2e-4)
CONTACT_LEAD_FRAMES = 20


def shifted_contact_heights(
    scene: Scene,
    truth: dict[int, tuple[float, float, float, float]],
    frame_t_ns: np.ndarray,
    p: Perturbed,
    frames: Iterable[int],
) -> dict[int, float]:
    """Camera frame -> the true ground contact height (m) of the robot shifted as window ``p`` shifts it.

    The driver's rule (:func:`mimic_core.sim.driver.ground_contact_height`) along the shifted path:
    the scene's ground height under the shifted centre, low-passed frame by frame, from
    ``CONTACT_LEAD_FRAMES`` frames before the first of ``frames`` to the last. Each
    frame's shift is the window's lateral and longitudinal offsets interpolated at its time (held at
    the window's first offset before it), applied in its true ego frame like the audited view's.

    truth: frame -> (x, y, z, yaw) (:func:`_truth_poses`); frame_t_ns: (N,) the log's camera-frame times;
    p: a :class:`~mimic_core.expansion.perturb.Perturbed` with ``t_ns`` (M,); frames: the audited frames.
    """
    frame_list = [int(k) for k in frames]
    if not frame_list:
        return {}
    if p.t_ns is None:
        raise ValueError("shifted_contact_heights: the window has no times (WindowSynth.perturb gives them)")
    ks = [j for j in range(max(min(frame_list) - CONTACT_LEAD_FRAMES, 0), max(frame_list) + 1) if j in truth]
    if not ks:
        return {}
    pose = np.array([truth[j] for j in ks], np.float64)
    tt = np.asarray(frame_t_ns, np.int64)[ks].astype(np.float64)
    wt = np.asarray(p.t_ns, np.int64).astype(np.float64)
    lat, lon = np.interp(tt, wt, p.lateral), np.interp(tt, wt, p.longitudinal)
    c, s = np.cos(pose[:, 3]), np.sin(pose[:, 3])
    xs, ys = pose[:, 0] + c * lon - s * lat, pose[:, 1] + s * lon + c * lat
    out = dict(zip(ks, ground_contact_height(scene, xs, ys).tolist()))
    return {k: out[k] for k in frame_list if k in out}


def candidate_times(synth: WindowSynth, pcfg: PerturbConfig, n: int, spacing_s: float = 3.0) -> list[int]:
    """Up to ``n`` window times (ns) that expand, spread over the log, ``spacing_s`` apart at least."""
    c = synth.cfg.curation
    t = synth.log.frames.t_ns
    period = int(round(1e9 / c.sample_hz))
    first = int(t[0]) + (c.history_frames - 1) * period
    last = int(t[-1]) - c.future_frames * period
    ok: list[int] = []
    for tt in range(first, last + 1, period):
        try:
            synth.perturb(tt, pcfg)
        except WindowSkipped:
            continue
        if not ok or tt - ok[-1] >= spacing_s * 1e9:
            ok.append(tt)
    if len(ok) <= n:
        return ok
    pick = np.linspace(0, len(ok) - 1, n).round().astype(int)
    return [ok[i] for i in pick]


def audit_log(
    path: str | os.PathLike[str],
    *,
    alpha: float = 0.5,
    profile: str = "sin",
    depth: str = "log",
    windows: int = 6,
    size: tuple[int, int] = (256, 256),
    fuse: tuple[int, ...] | None = None,
    styles: tuple[str, ...] = AUDIT_STYLES,
    dump: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    curation: CurationConfig | None = None,
) -> dict:
    """Audit one simulated log; returns a JSON-ready dict (see the module docstring).

    curation: a :class:`~mimic_core.curation.config.CurationConfig` for the window
    length (default: the paper's 16 + 40 samples at 5 Hz).
    """
    path = Path(path)
    scfg = SynthConfig(size=tuple(size), depth=depth)
    if curation is not None:
        scfg = replace(scfg, curation=curation)
    if fuse is not None:
        scfg = replace(scfg, fuse=tuple(fuse))
    # the full amplitude only: windows whose path would limit it (smaller, easier shifts) are left out
    pcfg = PerturbConfig(alpha=alpha, profile=profile, limit=False)
    dump_dir = Path(dump) if dump else None
    if dump_dir:
        dump_dir.mkdir(parents=True, exist_ok=True)
    with open_log(path) as log:
        auditor = _LogAudit(log, path.stem, scfg, styles)
        times = candidate_times(auditor.synth, pcfg, windows)
        for wi, t_ns in enumerate(times):
            auditor.window(wi, t_ns, pcfg, dump_dir)
            if progress is not None:
                progress(wi + 1, len(times))
    params = {
        "alpha": alpha,
        "profile": profile,
        "depth": depth,
        "size": list(scfg.size),
        "fuse": list(scfg.fuse),
        "windows": len(times),
    }
    return summarize(str(path), auditor.per_frame, auditor.floor_mse, auditor.relit, params)


class _LogAudit:
    """The audit of one open simulated log, window by window: the per-frame rows, the noise floor
    (original against the true view at the recorded pose) and the relit originals' scores."""

    def __init__(self, log, name: str, scfg: SynthConfig, styles: tuple[str, ...]):
        self.log, self.name, self.size, self.styles = log, name, scfg.size, styles
        self.truth = _truth_poses(log)
        self.scene = load_scene(log)
        self.synth = WindowSynth(log, scfg)
        self.renderer = SceneRenderer(log.camera, log.mount)
        self.relighting = Relighting()
        self.seen = SeenMask(log, self.truth)
        self.per_frame: list[dict] = []
        self.floor_mse: list[float] = []
        self.relit: dict[str, list[tuple[float, float, float]]] = {s: [] for s in styles}

    def true_view(self, T, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The simulator's view from pose ``T`` at frame ``k``'s time: RGB (h, w, 3) uint8 at the output size,
        and its camera-z depth (H, W) metres at the camera's."""
        rgb, depth, _sem = self.renderer.render_images(self.scene, T, int(self.log.frames.t_ns[k]))
        return resize_image(rgb, self.size), depth

    def window(self, wi: int, t_ns: int, pcfg: PerturbConfig, dump_dir: Path | None) -> None:
        """Every shifted history frame of the window at ``t_ns``, its synthesised view against the
        true one; the window's current frame also gives the noise floor, relighting and any dump."""
        p = self.synth.perturb(t_ns, pcfg)
        assert p.t_ns is not None  # WindowSynth.perturb sets it
        frames = self.synth.history_frames(p.t_ns[: p.current + 1])
        z_shift = shifted_contact_heights(self.scene, self.truth, self.log.frames.t_ns, p, frames)
        for i, k in enumerate(frames):
            k = int(k)
            lat, lon, dyaw = float(p.lateral[i]), float(p.longitudinal[i]), float(p.yaw_offset[i])
            tr = self.truth.get(k)
            if tr is None or (abs(lat) < 1e-3 and abs(dyaw) < 1e-5):
                continue  # no truth, or not shifted: nothing to audit
            x, y, z, yaw = tr
            zs = z_shift.get(k, z)
            T = SE3.from_se2(SE2(x, y, yaw), zs) @ SE3.from_se2(SE2(lon, lat, dyaw))
            true, true_depth = self.true_view(T, k)
            view = self.synth.render_frame(k, lat, lon, dyaw)
            seen = self.seen.seen(T, true_depth, k, self.size)
            self.per_frame.append(_frame_row(wi, k, lat, dyaw, zs - z, view, true, seen))
            if i == p.current:
                orig = resize_image(self.log.frames.image(k), self.size)
                self.floor_mse.append(metrics.mse(orig, self.true_view(SE3.from_se2(SE2(x, y, yaw), z), k)[0]))
                self._relight_scores(k, orig)
                if dump_dir:
                    _dump_frame(dump_dir / f"{self.name}_w{wi:02d}_f{k:05d}", orig, view, true)

    def _relight_scores(self, k: int, orig: np.ndarray) -> None:
        """Each style's relit original against the original: edge similarity, SSIM, PSNR."""
        sem = self.log.frames.semantic(k)
        dep = self.log.frames.depth(k)
        sem = None if sem is None else resize_labels(sem, self.size)
        dep = None if dep is None else resize_labels(dep, self.size)
        fg = self.relighting.foreground(orig, sem, dep)
        for s in self.styles:
            r = self.relighting(orig, s, fg=fg)
            self.relit[s].append((metrics.edge_similarity(orig, r), metrics.ssim(orig, r), metrics.psnr(orig, r)))


def _frame_row(wi: int, k: int, lat: float, dyaw: float, dz: float, view, true: np.ndarray, seen: np.ndarray) -> dict:
    """One audited frame's row: its shift and the synthesised view's scores against the true view, over the
    filled pixels and over those some recorded frame saw (``seen``, :mod:`.seen`)."""
    valid = ~view.unfilled
    e = metrics.mse(view.image, true, valid)
    return {
        "window": wi,
        "frame": k,
        "lateral_m": lat,
        "yaw_offset_deg": math.degrees(dyaw),
        "truth_dz_m": dz,
        "mse": e,
        "psnr": metrics.psnr_from_mse(e),
        "ssim": metrics.ssim(view.image, true, valid),
        "psnr_warped": metrics.psnr(view.image, true, ~view.hole),
        "hole_fraction": view.hole_fraction,
        "unfilled_fraction": view.unfilled_fraction,
        "psnr_all": metrics.psnr(view.image, true),  # every pixel, the unfilled ones as they are left
        "unseen_fraction": float(1.0 - seen.mean()),
        "mse_seen": metrics.mse(view.image, true, valid & seen),
        "psnr_seen": metrics.psnr(view.image, true, valid & seen),
    }


def _dump_frame(stem: Path, orig: np.ndarray, view, true: np.ndarray) -> None:
    """``STEM_{synth,true,diff,holes,original,panel}.png``: the views, 4x their difference, the holes
    (orange: filled, red: still unfilled) and all five side by side; each written atomically."""
    diff = np.clip(np.abs(view.image.astype(np.int16) - true.astype(np.int16)) * 4, 0, 255).astype(np.uint8)
    hole = np.zeros_like(view.image)
    hole[view.hole] = (255, 160, 0)
    hole[view.unfilled] = (255, 0, 0)
    panel = np.concatenate([orig, view.image, true, diff, hole], 1)
    images = {"synth": view.image, "true": true, "diff": diff, "holes": hole, "original": orig, "panel": panel}
    for name, img in images.items():
        with atomic_write(stem.parent / f"{stem.name}_{name}.png") as tmp:
            cv2.imwrite(str(tmp), img[..., ::-1])


def _finite_mean(values) -> float:
    """Mean of the finite values (None, as json_ready writes non-finite ones, and inf are left out); NaN if none."""
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(xs)) if xs else float("nan")


def summarize(log: str, per_frame: list[dict], floor_mse: list[float], relit: dict, params: dict) -> dict:
    nan = float("nan")

    def agg(key):
        v = np.array([f[key] for f in per_frame], float)
        v = v[np.isfinite(v)]
        return float(v.mean()) if v.size else float("nan")

    per_frame = [{k: (v if v is not None else float("nan")) for k, v in f.items()} for f in per_frame]
    frames = len(per_frame)
    pooled = float(np.mean([f["mse"] for f in per_frame])) if frames else float("nan")
    cur = [
        f
        for f in per_frame
        if abs(f["lateral_m"]) == max((abs(g["lateral_m"]) for g in per_frame if g["window"] == f["window"]), default=0)
    ]
    out = {
        "log": log,
        **params,
        "frames": frames,
        "psnr_db": metrics.psnr_from_mse(pooled) if frames else float("nan"),
        "psnr_db_mean": agg("psnr"),
        "psnr_warped_db": agg("psnr_warped"),
        "ssim": agg("ssim"),
        "hole_fraction": agg("hole_fraction"),
        "unfilled_fraction": agg("unfilled_fraction"),
        "worst_frame_psnr_db": float(min((f["psnr"] for f in per_frame), default=float("nan"))),
        "psnr_all_db_mean": agg("psnr_all"),
        "unseen_fraction": agg("unseen_fraction"),
        "psnr_seen_db": metrics.psnr_from_mse(_finite_mean([f["mse_seen"] for f in per_frame])) if frames else nan,
        "worst_frame_psnr_seen_db": float(
            min((f["psnr_seen"] for f in per_frame if f["psnr_seen"] == f["psnr_seen"]), default=nan)
        ),
        "max_lateral_psnr_db": float(np.mean([f["psnr"] for f in cur])) if cur else float("nan"),
        "noise_floor_psnr_db": metrics.psnr_from_mse(float(np.mean(floor_mse))) if floor_mse else float("nan"),
        "relit": {
            s: {
                "edge_similarity": _finite_mean([a for a, _, _ in v]),
                "ssim": _finite_mean([b for _, b, _ in v]),
                "psnr_db": _finite_mean([c for _, _, c in v]),
            }
            for s, v in relit.items()
            if v
        },
    }
    out["goals"] = {
        "psnr_db>=26": bool(frames and out["psnr_db"] >= PSNR_GOAL_DB),
        "unfilled<=0.02": bool(frames and out["unfilled_fraction"] <= UNFILLED_GOAL),
        "worst_seen_psnr_db>=20": bool(frames and out["worst_frame_psnr_seen_db"] >= WORST_SEEN_GOAL_DB),
    }
    out["per_frame"] = per_frame
    return json_ready(out)


def json_ready(o: Any) -> Any:
    """The same structure with non-finite floats (no frames, identical images) as None."""
    if isinstance(o, dict):
        return {k: json_ready(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_ready(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def combine(results: list[dict]) -> dict:
    """Several logs' audits -> one summary (frames pooled)."""
    frames = [f for r in results for f in r["per_frame"]]
    relit: dict[str, list] = {}
    for r in results:
        for s, d in r["relit"].items():
            relit.setdefault(s, []).append((d["edge_similarity"], d["ssim"], d["psnr_db"]))
    floor = [10 ** (-r["noise_floor_psnr_db"] / 10) * 255**2 for r in results if r["noise_floor_psnr_db"] is not None]
    params = {k: results[0][k] for k in ("alpha", "profile", "depth", "size", "fuse")} if results else {}
    params["windows"] = sum(r["windows"] for r in results)
    out = summarize(",".join(r["log"] for r in results), frames, floor, relit, params)
    out["logs"] = [r["log"] for r in results]
    return out
