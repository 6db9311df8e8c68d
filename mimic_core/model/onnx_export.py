"""ONNX export: a per-frame encoder graph and a decoder graph that together run streaming inference.

``export_onnx(policy, out_dir)`` writes:

- ``frame_encoder.onnx``: ``image (N, 3, H, W) uint8`` -> ``coarse (N, D)``,
  ``fine (N, G*G, D)``: backbone, normalisation included, and the frame
  projections. A robot runs it once per new frame and keeps ``coarse`` for the
  last ``T_h`` frames.
- ``decoder.onnx``: ``coarse (B, T_h, D)``, ``fine (B, G*G, D)`` (current
  frame), ``frame_dt (B, T_h)``, ``ego (B, T_h, 4)``, ``goal (B, 3)``,
  ``camera (B, 16)`` -> ``modes_traj (B, M, T, 3)``, ``modes_score (B, M)``,
  ``modes_anchor (B, M)`` int64 (the final modes after NMS, as
  ``MimicPolicy.final_modes``), plus the last layer's ``scores_<h>`` (B, K),
  ``trajs_<h>`` (B, K, T_h, 3) for h in I, S, M, L and ``qf`` (B, qf_steps, 3).
- ``onnx_io.json``: the inputs and outputs of both graphs (names, shapes,
  dtypes), the model config and its hash.

:class:`OnnxStreamingPolicy` runs the pair with onnxruntime behind the same
``reset``/``step`` interface as :class:`~mimic_core.model.streaming.StreamingPolicy`.
Exported with the TorchScript-based exporter (``dynamo=False``): it needs no
extra package and handles every op used here.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from ..errors import MimicError
from ..io.atomic import atomic_write, atomic_write_text
from .config import HEAD_NAMES, ModelConfig
from .policy import MimicPolicy, final_modes
from .streaming import CachedFrame, FrameStream, check_step_inputs, history_rows

if TYPE_CHECKING:
    import numpy.typing as npt
    import onnxruntime as ort

FRAME_ENCODER_FILE = "frame_encoder.onnx"
DECODER_FILE = "decoder.onnx"
IO_FILE = "onnx_io.json"
OPSET = 17
DECODER_INPUTS = ("coarse", "fine", "frame_dt", "ego", "goal", "camera")
DECODER_OUTPUTS = (
    ("modes_traj", "modes_score", "modes_anchor")
    + tuple(f"scores_{h}" for h in HEAD_NAMES)
    + tuple(f"trajs_{h}" for h in HEAD_NAMES)
    + ("qf",)
)


class OnnxExportError(MimicError):
    """The ONNX graphs cannot be written or read; the message names the file."""


class FrameEncoderGraph(nn.Module):
    def __init__(self, policy: MimicPolicy):
        super().__init__()
        self.frame_encoder = policy.frame_encoder

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.frame_encoder(image)


class DecoderGraph(nn.Module):
    def __init__(self, policy: MimicPolicy):
        super().__init__()
        self.policy = policy

    def forward(
        self,
        coarse: torch.Tensor,
        fine: torch.Tensor,
        frame_dt: torch.Tensor,
        ego: torch.Tensor,
        goal: torch.Tensor,
        camera: torch.Tensor,
    ) -> tuple[torch.Tensor, ...]:
        p = self.policy
        last = p.decode(coarse, fine, frame_dt, ego, goal, camera, all_layers=False).last
        trajs, scores, idx = final_modes(
            last.scores["L"], last.trajs["L"], p.config.final_modes, p.config.nms_threshold_m
        )
        return (
            (trajs, scores, idx)
            + tuple(last.scores[h] for h in HEAD_NAMES)
            + tuple(last.trajs[h] for h in HEAD_NAMES)
            + (last.qf,)
        )


def example_inputs(config: ModelConfig, batch: int = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    th, d = config.history, config.hidden
    return {
        "image": torch.randint(
            0, 256, (batch, 3, config.image_size, config.image_size), dtype=torch.uint8, generator=g
        ),
        "coarse": torch.randn(batch, th, d, generator=g),
        "fine": torch.randn(batch, config.fine_tokens, d, generator=g),
        "frame_dt": -0.2 * torch.arange(th - 1, -1, -1, dtype=torch.float32).expand(batch, th).contiguous(),
        "ego": torch.randn(batch, th, 4, generator=g),
        "goal": torch.tensor([[5.0, 1.0, 0.0]]).expand(batch, 3).contiguous(),
        "camera": torch.rand(batch, 16, generator=g),
    }


def _export(
    module: nn.Module,
    args: tuple,
    path: Path,
    inputs: list[str],
    outputs: list[str],
    dynamic: dict[str, dict[int, str]],
) -> None:
    with atomic_write(path) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's deprecation and tracer notes
        torch.onnx.export(
            module,
            args,
            tmp,
            input_names=inputs,
            output_names=outputs,
            dynamic_axes=dynamic,
            opset_version=OPSET,
            dynamo=False,
            do_constant_folding=True,
        )


def _describe(path: Path) -> dict:
    import onnx

    model = onnx.load(str(path), load_external_data=False)

    def value(v):
        t = v.type.tensor_type
        dims = [d.dim_param or d.dim_value for d in t.shape.dim]
        return {"name": v.name, "shape": dims, "dtype": onnx.helper.tensor_dtype_to_np_dtype(t.elem_type).name}

    return {"inputs": [value(v) for v in model.graph.input], "outputs": [value(v) for v in model.graph.output]}


def export_onnx(policy: MimicPolicy, out_dir: str | Path) -> dict[str, Path]:
    """Write ``frame_encoder.onnx``, ``decoder.onnx`` and ``onnx_io.json`` into ``out_dir``."""
    out_dir = Path(out_dir)
    config = policy.config
    if config.architecture != "mimic":
        raise OnnxExportError(
            f"{out_dir}: ONNX export covers the MIMIC policy only, not the {config.architecture} baseline"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    was_training = policy.training
    policy.eval()
    ex = example_inputs(config)
    batch_axis = {0: "batch"}
    try:
        with torch.no_grad():
            _export(
                FrameEncoderGraph(policy),
                (ex["image"],),
                out_dir / FRAME_ENCODER_FILE,
                ["image"],
                ["coarse", "fine"],
                {"image": {0: "frames"}, "coarse": {0: "frames"}, "fine": {0: "frames"}},
            )
            _export(
                DecoderGraph(policy),
                tuple(ex[k] for k in DECODER_INPUTS),
                out_dir / DECODER_FILE,
                list(DECODER_INPUTS),
                list(DECODER_OUTPUTS),
                {name: batch_axis for name in DECODER_INPUTS + DECODER_OUTPUTS},
            )
    except MimicError:
        raise
    except Exception as e:
        raise OnnxExportError(
            f"{out_dir}: ONNX export of the {config.backbone} policy failed "
            f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})"
        ) from e
    finally:
        policy.train(was_training)
    io = {
        "format": "mimic-policy-onnx",
        "opset": OPSET,
        "config_hash": config.config_hash(),
        "model_config": config.to_dict(),
        "frame_encoder": {"file": FRAME_ENCODER_FILE, **_describe(out_dir / FRAME_ENCODER_FILE)},
        "decoder": {"file": DECODER_FILE, **_describe(out_dir / DECODER_FILE)},
    }
    atomic_write_text(out_dir / IO_FILE, json.dumps(io, indent=2))
    return {"frame_encoder": out_dir / FRAME_ENCODER_FILE, "decoder": out_dir / DECODER_FILE, "io": out_dir / IO_FILE}


def onnx_session(path: Path, threads: int = 1) -> ort.InferenceSession:
    import onnxruntime as ort

    if not path.is_file():
        raise OnnxExportError(f"{path}: no such ONNX file")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # noqa: BLE001 -- onnxruntime raises its own untyped errors for a bad model
        raise OnnxExportError(f"{path}: onnxruntime cannot load it ({str(e).splitlines()[0]})") from None


class OnnxStreamingPolicy:
    """The exported pair under onnxruntime, with :class:`StreamingPolicy`'s ``reset``/``step``;
    ``step`` returns numpy ``(trajs (M, T, 3), scores (M,), anchor idx (M,))``."""

    def __init__(self, out_dir: str | Path, threads: int = 1):
        out_dir = Path(out_dir)
        try:
            io = json.loads((out_dir / IO_FILE).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise OnnxExportError(f"{out_dir / IO_FILE}: cannot read the ONNX description ({e})") from None
        self.config = ModelConfig.from_dict(io["model_config"], where=str(out_dir / IO_FILE))
        self.frame_encoder = onnx_session(out_dir / FRAME_ENCODER_FILE, threads)
        self.decoder = onnx_session(out_dir / DECODER_FILE, threads)
        self.stream = FrameStream(self.config.history)

    def reset(self) -> None:
        self.stream.reset()

    def encode_frame(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        coarse, fine = self.frame_encoder.run(None, {"image": np.ascontiguousarray(image)[None]})
        return coarse[0], fine

    def decode(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return dict(zip(DECODER_OUTPUTS, self.decoder.run(None, inputs)))

    def step(
        self,
        image: np.ndarray | torch.Tensor,
        t_ns: int,
        ego: npt.ArrayLike,
        goal: npt.ArrayLike,
        camera: npt.ArrayLike,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        image = image.numpy() if isinstance(image, torch.Tensor) else np.asarray(image)
        ego, goal, camera = check_step_inputs(image, ego, goal, camera, self.config.image_size)
        coarse, fine = self.encode_frame(image)
        self.stream.push(CachedFrame(int(t_ns), coarse, ego))
        window = self.stream.window()
        frame_dt, rows = history_rows([f.t_ns for f in window], [f.ego for f in window])
        out = self.decode(
            {
                "coarse": np.stack([f.coarse for f in window])[None],
                "fine": fine,
                "frame_dt": frame_dt[None],
                "ego": rows[None],
                "goal": goal[None],
                "camera": camera[None],
            }
        )
        self.last_output = out
        return out["modes_traj"][0], out["modes_score"][0], out["modes_anchor"][0]
