"""Streaming inference for a robot at 5 Hz: each step encodes only the new frame.

The frame encoder's output for a frame (its coarse embedding, before the
time-dependent FiLM) does not change as time moves on, so it is cached for the
last ``T_h`` frames; a step runs the backbone once, on the new frame (whose
fine tokens are used at once and then dropped), and the decoder once.

State passed per step: ``ego (5,) = [v m/s, w rad/s, x m, y m, yaw rad]`` with
the pose in any fixed odometry/world frame. The history rows the model needs,
``[v, w, x, y]`` with x, y in the *current* ego frame, and the frame time
offsets are rebuilt every step from the cached poses and times
(:func:`history_rows`).

Any policy with the MIMIC policy's pieces streams: ``frame_encoder(image)`` ->
(per-frame embedding, current-frame tokens or None), ``decode(...)`` and
``final_modes(output)`` (the regression baselines of
:mod:`mimic_core.model.regression` give one mode of score 1).

Start-up: until ``T_h`` frames have been seen, the oldest frame fills the
missing history slots (repeated with its own time and pose), as if the robot had
stood still before the stream began.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from ..errors import ShapeError
from .build import PolicyNet


@dataclass
class CachedFrame:
    t_ns: int
    coarse: torch.Tensor  # (D,) the frame encoder's coarse embedding
    ego: np.ndarray  # (5,) v, w, x, y, yaw in the odometry frame


def history_rows(times_ns: list[int], egos: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """History (oldest first, last = now) -> ``frame_dt (T_h,)`` s and ``ego (T_h, 4)`` rows
    ``[v, w, x, y]`` with x, y in the current ego frame (x forward, y left)."""
    now_t, now = times_ns[-1], egos[-1]
    c, s = math.cos(now[4]), math.sin(now[4])
    dt = np.array([(t - now_t) * 1e-9 for t in times_ns], np.float32)
    rows = np.zeros((len(egos), 4), np.float32)
    for i, e in enumerate(egos):
        dx, dy = e[2] - now[2], e[3] - now[3]
        rows[i] = (e[0], e[1], c * dx + s * dy, -s * dx + c * dy)
    return dt, rows


class FrameStream:
    """The last ``history`` frames' cached encodings and states, with start-up padding."""

    def __init__(self, history: int):
        self.history = history
        self.frames: deque[CachedFrame] = deque(maxlen=history)

    def reset(self) -> None:
        self.frames.clear()

    def push(self, frame: CachedFrame) -> None:
        if self.frames and frame.t_ns <= self.frames[-1].t_ns:
            raise ShapeError(f"streaming: t_ns={frame.t_ns} is not after the previous frame's {self.frames[-1].t_ns}")
        self.frames.append(frame)

    def window(self) -> list[CachedFrame]:
        frames = list(self.frames)
        return [frames[0]] * (self.history - len(frames)) + frames


def check_step_inputs(
    image: np.ndarray | torch.Tensor, ego: npt.ArrayLike, goal: npt.ArrayLike, camera: npt.ArrayLike, image_size: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if tuple(image.shape) != (3, image_size, image_size) or image.dtype not in (torch.uint8, np.uint8):
        raise ShapeError(
            f"streaming: image expected (3, {image_size}, {image_size}) uint8, got {tuple(image.shape)} {image.dtype}"
        )
    ego = np.asarray(ego, np.float64).reshape(-1)
    goal = np.asarray(goal, np.float32).reshape(-1)
    camera = np.asarray(camera, np.float32).reshape(-1)
    for name, arr, n in (("ego", ego, 5), ("goal", goal, 3), ("camera", camera, 16)):
        if arr.shape != (n,):
            raise ShapeError(f"streaming: {name} expected ({n},), got {arr.shape}")
    return ego, goal, camera


class StreamingPolicy:
    """``StreamingPolicy(policy)``; ``.reset()``; ``.step(image, t_ns, ego, goal, camera)`` ->
    final modes ``(trajs (M, T, 3), scores (M,), anchor idx (M,))`` as torch tensors.

    ``image``: (3, H, W) uint8 (already resized to the config's image size); ``ego`` (5,), see the
    module docstring; ``goal`` (3,) [d m, cos phi, sin phi]; ``camera`` (16,).
    """

    def __init__(self, policy: PolicyNet):
        self.policy = policy.eval()
        self.config = policy.config
        self.stream = FrameStream(self.config.history)
        self.frames_encoded = 0  # how many backbone runs the stream has made (one per step)
        #: False: every history frame shows the current image (its times and ego states stay): a probe of
        #: how much a policy reads from what it saw before (``mimic yield-probe --frozen-history``)
        self.history_images = True

    def reset(self) -> None:
        self.stream.reset()

    @torch.no_grad()
    def step(
        self,
        image: np.ndarray | torch.Tensor,
        t_ns: int,
        ego: npt.ArrayLike,
        goal: npt.ArrayLike,
        camera: npt.ArrayLike,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        ego, goal, camera = check_step_inputs(image, ego, goal, camera, self.config.image_size)
        device = next(self.policy.parameters()).device
        image = torch.as_tensor(image, device=device).unsqueeze(0)
        coarse, fine = self.policy.frame_encoder(image)
        self.frames_encoded += 1
        self.stream.push(CachedFrame(int(t_ns), coarse[0], ego))
        window = self.stream.window()
        frame_dt, rows = history_rows([f.t_ns for f in window], [f.ego for f in window])

        def t(x):
            return torch.as_tensor(x, dtype=torch.float32, device=device).unsqueeze(0)

        coarse = [f.coarse for f in window] if self.history_images else [window[-1].coarse] * len(window)
        out = self.policy.decode(
            torch.stack(coarse).unsqueeze(0),
            fine,
            t(frame_dt),
            t(rows),
            t(goal),
            t(camera),
            all_layers=False,
        )
        trajs, scores, idx = self.policy.final_modes(out)
        self.last_output = out  # the step's full output (MIMIC: the last decoder layer's, out.last)
        return trajs[0], scores[0], idx[0]
