""" "What if": the current window shifted sideways, its views re-synthesised, and the policy asked.

:class:`WhatIf` holds one log's :class:`~mimic_core.expansion.synth.WindowSynth`
(its per-frame clouds cached, so moving the alpha slider re-renders from
memory). ``what_if.run(t_ns, alpha, profile)`` perturbs the (T_h + T) window
at ``t_ns`` as the expansion does (:meth:`WindowSynth.perturb`: the same
profiles and skip rules, a skipped window raises
:class:`~mimic_core.expansion.errors.WindowSkipped`), re-renders the views
the answer needs with the expansion's warp (the current frame; with a policy,
the model's history frames too) and returns a :class:`WhatIfResult`: the
original and the perturbed current view side by side (the recorded future
drawn over the first, the recovery label over the second), the paths in the
web UI's local frame and, with a policy (:class:`PolicyRunner`, from
``--checkpoint``), the final modes it predicts from the perturbed history.

``what_if.run_goal(frame, goal_xy)`` asks the policy the other question: the
frame's recorded inputs (built as training builds a sample,
:func:`mimic_core.eval.probe.frame_inputs`, kept for the last few frames so a
dragged goal re-runs only the model) with the goal moved to ``goal_xy`` (the
local frame); a :class:`GoalWhatIfResult` holds the modes it predicts.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from mimic_core.eval.mode_rank import best_last, best_mode
from mimic_core.eval.probe import ProbeError, frame_inputs, mode_bearings
from mimic_core.io.futures import ego_to_world, with_origin
from mimic_viz import style
from mimic_viz.web.logscene import Modes, draw_ground_line

#: the views are synthesised at the camera's size, at most this wide (pixels)
MAX_SYNTH_WIDTH = 480
#: the images in the panel are this wide (small simulated logs are upscaled)
PANEL_WIDTH = 480
#: without a catalog goal, the goal gizmo starts this far ahead of the robot, m
DEFAULT_GOAL_AHEAD_M = 6.0
#: frames whose model inputs the goal what-if keeps
INPUTS_KEPT = 4


@dataclass
class WhatIfResult:
    """One "what if" answer.

    original, perturbed: (H, W, 3) uint8 current views (panel size) with the
    recorded future / the recovery label (and the policy's modes) drawn;
    recorded_xy (M, 2), history_xy (T_h, 2), label_xy (T + 1, 2): the
    recorded window, the shifted history and the recovery label (from the
    shifted current pose) in the local frame; modes: the policy's final
    modes on the perturbed history (local frame), or None without a policy;
    hole_fraction: of the perturbed view's pixels the warp left empty (before filling); unfilled_fraction:
    those still empty after the hole filling;
    synth_s / policy_s: seconds spent re-rendering / running the policy.
    """

    t_ns: int
    frame: int
    alpha: float
    profile: str
    original: np.ndarray
    perturbed: np.ndarray
    recorded_xy: np.ndarray
    history_xy: np.ndarray
    label_xy: np.ndarray
    modes: Modes | None
    hole_fraction: float
    unfilled_fraction: float
    synth_s: float
    policy_s: float
    views_rendered: int


@dataclass
class GoalWhatIfResult:
    """One "what if the goal were here" answer.

    frame: the camera frame; goal_xy (2,): the goal in the local frame; goal (3,): the model's goal input
    (d m, cos phi, sin phi) in the current ego frame; modes: the final modes for it (local frame);
    ego_modes (M, T, 3): the same in the ego frame; best_bearing_deg: the best mode's endpoint bearing
    (None for a mode that does not move); policy_s: seconds spent running the policy.
    """

    t_ns: int
    frame: int
    goal_xy: np.ndarray
    goal: np.ndarray
    modes: Modes
    ego_modes: np.ndarray
    best_bearing_deg: float | None
    policy_s: float

    @property
    def distance_m(self) -> float:
        return float(self.goal[0])

    @property
    def bearing_deg(self) -> float:
        return math.degrees(math.atan2(float(self.goal[2]), float(self.goal[1])))


def default_goal(scene, i: int) -> np.ndarray:
    """Where the goal what-if starts at frame ``i`` of a :class:`~mimic_viz.web.logscene.LogScene` (local frame):
    the catalog's goal of the sample, else :data:`DEFAULT_GOAL_AHEAD_M` ahead of the robot."""
    g = scene.goal(i)
    if g is not None:
        return np.asarray(g, np.float64)
    p = scene.pose(i)
    return np.array([p.x + DEFAULT_GOAL_AHEAD_M * math.cos(p.yaw), p.y + DEFAULT_GOAL_AHEAD_M * math.sin(p.yaw)])


class PolicyRunner:
    """A trained policy from ``--checkpoint`` (a run folder or a checkpoint folder), run on one window at a time.

    Shared by every session of a :class:`~mimic_viz.web.app.WebApp`: one forward pass at a time (its own
    lock; scrubbing never takes it)."""

    def __init__(self, checkpoint, device: str = "cpu"):
        from mimic_core.model import load_checkpoint
        from mimic_core.train.predict import resolve_checkpoint

        self.path = resolve_checkpoint(checkpoint)
        self.policy, self.anchors, _extra = load_checkpoint(self.path, map_location=device)
        self.config = self.policy.config
        self.device = device
        self._lock = threading.Lock()

    @property
    def history(self) -> int:
        return int(self.config.history)

    def final_modes(self, batch: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """One sample's arrays (no batch axis; see :mod:`mimic_core.train.data`) -> final modes (M, T, 3),
        scores (M,)."""
        import torch

        b = {k: torch.from_numpy(np.ascontiguousarray(v)[None]).to(self.device) for k, v in batch.items()}
        with self._lock, torch.no_grad():
            out = self.policy(b, mask_tokens=False, all_layers=False)
            trajs, scores, _ = self.policy.final_modes(out)
        return trajs[0].cpu().numpy().astype(np.float64), scores[0].cpu().numpy().astype(np.float64)


class WhatIf:
    """Perturbed windows of one open log (see the module docstring).

    ``scene``: the log's :class:`~mimic_viz.web.logscene.LogScene` (its
    catalog's goals and its local frame); ``runner``: a :class:`PolicyRunner` or None.
    """

    def __init__(self, scene, runner: PolicyRunner | None = None, depth="auto"):
        from mimic_core.expansion.synth import SynthConfig, WindowSynth

        self.scene = scene
        self.log = scene.log
        self.runner = runner
        self._inputs: dict = {}  # camera frame -> its FrameInputs (the last few)
        cam = self.log.camera
        w = min(int(cam.width), MAX_SYNTH_WIDTH)
        h = max(1, int(round(cam.height * w / cam.width)))
        self.synth = WindowSynth(self.log, SynthConfig(size=(w, h), depth=depth))

    def run(self, t_ns: int, alpha: float, profile: str = "sin") -> WhatIfResult:
        """The window at ``t_ns`` shifted by ``alpha`` metres (+ = left) with ``profile`` (``sin``,
        ``raised_cosine``)."""
        from mimic_core.expansion.perturb import PerturbConfig

        t0 = time.perf_counter()
        p = self.synth.perturb(int(t_ns), PerturbConfig(alpha=float(alpha), profile=profile))
        c = p.current
        need = 1 if self.runner is None else max(1, min(self.runner.history, c + 1))
        idx = list(range(c + 1 - need, c + 1))
        frames = self.synth.history_frames(p.t_ns[idx])  # type: ignore[attr-defined]
        views = [self._render(int(k), p, j) for j, k in zip(idx, frames)]
        synth_s = time.perf_counter() - t0
        current = views[-1]
        k_now = int(frames[-1])
        original = self._original(k_now)

        modes, policy_s = None, 0.0
        if self.runner is not None:
            t1 = time.perf_counter()
            trajs, scores = self.runner.final_modes(self._batch(p, idx, frames, views))
            policy_s = time.perf_counter() - t1
            world = ego_to_world(with_origin(trajs[:, :, :2]), *p.poses[c])
            modes = Modes(self.scene.local(world), scores, best_mode(scores), "what-if")
            ego_modes = with_origin(trajs[:, :, :2])
        cam, mount = self.synth.target_camera, self.synth.mount
        left = self._panel(original)
        right = self._panel(current.image)
        scale = left.shape[1] / original.shape[1]
        width = max(2, int(round(left.shape[1] / 200)))
        from mimic_core.expansion.perturb import in_frame

        recorded_future = in_frame(p.recorded[c:], p.recorded[c])[:, :2]
        draw_ground_line(left, cam, mount, recorded_future, scale, style.TRUTH.rgb, width)
        if modes is not None:
            colors = style.mode_colors(modes.scores)
            for k in best_last(scores):
                draw_ground_line(right, cam, mount, ego_modes[k], scale, colors[k].rgb, width)
        label = np.vstack([[0.0, 0.0], p.label()[:, :2]])
        draw_ground_line(right, cam, mount, label, scale, style.RECOVERY.rgb, width + 1)
        return WhatIfResult(
            t_ns=int(t_ns),
            frame=k_now,
            alpha=float(alpha),
            profile=profile,
            original=left,
            perturbed=right,
            recorded_xy=self.scene.local(p.recorded[:, :2]),
            history_xy=self.scene.local(p.poses[: c + 1, :2]),
            label_xy=self.scene.local(p.poses[c:, :2]),
            modes=modes,
            hole_fraction=float(current.hole.mean()) if current.hole.size else 0.0,
            unfilled_fraction=float(current.unfilled.mean()) if current.unfilled.size else 0.0,
            synth_s=synth_s,
            policy_s=policy_s,
            views_rendered=len(views),
        )

    def frame_inputs(self, frame: int):
        """Camera frame ``frame``'s model inputs (:func:`mimic_core.eval.probe.frame_inputs`; the catalog's
        frames of the log join the history's, as in training); a frame with too little history raises
        :class:`~mimic_core.eval.probe.ProbeFrameError`."""
        hit = self._inputs.get(int(frame))
        if hit is None:
            cfg = self.runner.config
            hit = frame_inputs(
                self.log.path,
                int(frame),
                history=int(cfg.history),
                image_size=int(cfg.image_size),
                catalog_rows=self.scene.excerpt.catalog,
            )
            self._inputs[int(frame)] = hit
            while len(self._inputs) > INPUTS_KEPT:
                self._inputs.pop(next(iter(self._inputs)))
        return hit

    def run_goal(self, frame: int, goal_xy) -> GoalWhatIfResult:
        """The policy's final modes at camera frame ``frame`` with the goal at ``goal_xy`` (local frame, metres)
        instead of the sample's own: the frame's recorded history, the model's goal input ``(d, cos phi,
        sin phi)`` of that point from the current pose."""
        if self.runner is None:
            raise ProbeError(f"{self.log.path}: frame {int(frame)}: no policy to ask (serve with --checkpoint RUN_DIR)")
        inputs = self.frame_inputs(frame)
        gxy = np.asarray(goal_xy, np.float64).reshape(2)
        goal = inputs.goal_of_world(*(gxy + np.asarray(self.scene.origin)))
        t0 = time.perf_counter()
        trajs, scores = self.runner.final_modes(inputs.batch(goal))
        policy_s = time.perf_counter() - t0
        best = best_mode(scores)
        paths = self.scene.local(inputs.to_world(with_origin(trajs[:, :, :2])))
        return GoalWhatIfResult(
            t_ns=inputs.t_ns,
            frame=int(frame),
            goal_xy=gxy,
            goal=goal,
            modes=Modes(paths, scores, best, "goal what-if"),
            ego_modes=trajs,
            best_bearing_deg=mode_bearings(trajs[best])["endpoint_bearing_deg"],
            policy_s=policy_s,
        )

    # -- pieces ------------------------------------------------------------------------------------
    def _render(self, k: int, p, j: int):
        """Frame ``k`` from window pose ``j``'s offsets (an unshifted pose gives the original view)."""
        lat, lon, dyaw = float(p.lateral[j]), float(p.longitudinal[j]), float(p.yaw_offset[j])
        if abs(lat) < 1e-4 and abs(lon) < 1e-4 and abs(dyaw) < 1e-6:
            return self.synth.original(k)
        return self.synth.render_frame(k, lat, lon, dyaw)

    def _original(self, k: int) -> np.ndarray:
        from mimic_core.expansion.synth import resize_image

        return resize_image(self.log.frames.image(k), self.synth.cfg.size)

    @staticmethod
    def _panel(img: np.ndarray) -> np.ndarray:
        import cv2

        scale = PANEL_WIDTH / img.shape[1]
        size = (PANEL_WIDTH, max(1, int(round(img.shape[0] * scale))))
        return cv2.resize(img, size, interpolation=cv2.INTER_LINEAR if scale > 1 else cv2.INTER_AREA)

    def _goal(self, p) -> np.ndarray:
        """(d, cos phi, sin phi) of the goal in the shifted current ego frame: the catalog's goal of this
        sample, else the recorded pose at the window's end (where the robot was going)."""
        from mimic_core.expansion.perturb import in_frame

        c = p.current
        lab = self.scene.excerpt.labels_at(int(p.t_ns[c])).get("curated", {})
        gx, gy = lab.get("goal_x"), lab.get("goal_y")
        if gx is None or gy is None or not (math.isfinite(gx) and math.isfinite(gy)):
            gx, gy = p.recorded[-1, 0], p.recorded[-1, 1]
        g = in_frame(np.array([[gx, gy, 0.0]]), p.poses[c])[0]
        d = float(math.hypot(g[0], g[1]))
        if d < 1e-6:
            return np.array([0.0, 1.0, 0.0], np.float32)
        phi = math.atan2(g[1], g[0])
        return np.array([d, math.cos(phi), math.sin(phi)], np.float32)

    def _batch(self, p, idx: list[int], frames: np.ndarray, views) -> dict[str, np.ndarray]:
        """The model's inputs for the perturbed history, built as the dataset builds a corrective sample
        (:meth:`mimic_core.train.data.PolicyDataset.corrective_item`)."""
        import cv2

        from mimic_core.train.data import camera_vector

        cfg = self.runner.config
        S, Th = int(cfg.image_size), int(cfg.history)
        imgs = [cv2.resize(v.image, (S, S), interpolation=cv2.INTER_AREA) for v in views]
        while len(imgs) < Th:  # a window shorter than the model's history: the oldest frame repeats
            imgs.insert(0, imgs[0])
            idx = [idx[0]] + idx
            frames = np.concatenate([frames[:1], frames])
        t_fr = self.log.frames.t_ns[frames].astype(np.int64)
        st = self.log.trajectory.states_at(t_fr)
        v = np.where(np.isfinite(st["v"]), st["v"], 0.0)
        w = np.where(np.isfinite(st["w"]), st["w"], 0.0)
        dyaw = np.gradient(np.unwrap(p.yaw_offset), 1.0 / self.synth.cfg.curation.sample_hz)[idx]
        hist = p.history()[idx]
        ego = np.stack([v, w + dyaw, hist[:, 0], hist[:, 1]], -1).astype(np.float32)
        ego[-1, 2:] = 0.0
        return {
            "images": np.stack(imgs).transpose(0, 3, 1, 2).astype(np.uint8),
            "frame_dt": ((t_fr - t_fr[-1]) / 1e9).astype(np.float32),
            "ego": ego,
            "goal": self._goal(p),
            "camera": camera_vector(self.log.camera, self.log.mount),
        }


__all__ = [
    "DEFAULT_GOAL_AHEAD_M",
    "MAX_SYNTH_WIDTH",
    "GoalWhatIfResult",
    "PolicyRunner",
    "WhatIf",
    "WhatIfResult",
    "default_goal",
]
