"""A tiny array-namespace shim so each camera model is written once.

``namespace(x)`` returns the functions a model needs (numpy's or torch's) and
``x`` converted for computing: numpy input becomes float64 (any float or int
dtype accepted), torch input stays a tensor of its own dtype and device so
gradients flow. torch is only imported if the caller already imported it.
"""

from __future__ import annotations

import sys
from types import SimpleNamespace

import numpy as np

from mimic_core.errors import ShapeError


def _is_torch(x) -> bool:
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


_NUMPY = SimpleNamespace(
    name="numpy",
    sqrt=np.sqrt,
    atan2=np.arctan2,
    sin=np.sin,
    cos=np.cos,
    abs=np.abs,
    where=np.where,
    minimum=np.minimum,
    maximum=np.maximum,
    stack=lambda seq, axis=-1: np.stack(seq, axis=axis),
)


def _torch_ns():
    import torch

    return SimpleNamespace(
        name="torch",
        sqrt=torch.sqrt,
        atan2=torch.atan2,
        sin=torch.sin,
        cos=torch.cos,
        abs=torch.abs,
        where=torch.where,
        # clamp with a python float keeps dtype/device and is differentiable
        minimum=lambda a, b: torch.clamp(a, max=b),
        maximum=lambda a, b: torch.clamp(a, min=b),
        stack=lambda seq, axis=-1: torch.stack(list(seq), dim=axis),
    )


def namespace(name: str, x, last_dim: int):
    """Return ``(xp, x)`` for an array of shape ``(..., last_dim)``.

    Raises :class:`ShapeError` if the last axis is not ``last_dim`` or the
    values are not real numbers (torch: not a floating dtype).
    """
    if _is_torch(x):
        if not x.dtype.is_floating_point:
            raise ShapeError(f"{name}: expected a floating-point tensor, got {x.dtype}")
        xp = _torch_ns()
    else:
        try:
            arr = np.asarray(x)
        except Exception as exc:  # ragged lists and the like
            raise ShapeError(f"{name}: cannot read as an array ({exc})") from None
        if arr.dtype.kind not in "fiub":
            raise ShapeError(f"{name}: expected real numbers, got dtype {arr.dtype}")
        x, xp = arr.astype(np.float64, copy=False), _NUMPY
    if x.ndim < 1 or x.shape[-1] != last_dim:
        raise ShapeError(f"{name}: expected shape (..., {last_dim}), got {tuple(x.shape)}")
    return xp, x
