"""Sensor augmentation: relighting with separate foreground and background strengths.

The paper relights with Light-A-Video, a video diffusion relighting model;
**Light-A-Video needs its model weights and a GPU, neither of which is
available here**, so the default is :class:`ClassicRelighter`, a
deterministic image-space relighter that keeps to the same contract:

- the image is split into an illumination *base* (a blur of the image) and a
  *detail* layer (image / base); a named style changes the base only and the
  detail is multiplied back, so the source's high-frequency detail (edges,
  texture) is kept;
- the styled image is blended with the original per pixel with strength
  ``alpha_f`` on the foreground (people, riders, vehicles, obstacles, and
  anything nearer than ``near_m``) and ``alpha_b`` on the background
  (defaults 0.1 and 0.5, the paper's): near things keep their look while the
  scene's light changes. The foreground mask comes from semantics and/or
  depth and is feathered.

A learned relighter plugs in through the :class:`Relighter` protocol
(``relighter(rgb, fg, style, alpha_f, alpha_b) -> rgb``); :class:`LearnedRelighter` loads a
small convolutional model from a local directory (``config.json`` +
``model.safetensors``, no pickle, nothing downloaded) as the worked example
of that plug-in point; :func:`register_relighter` adds others by name.

Styles: ``night``, ``dusk``, ``overcast``, ``low_sun``, ``rain``, ``warm``
(3200 K), ``cool`` (8000 K), ``temp:KELVIN`` (any colour temperature) and
``none`` (no change).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import cv2
import numpy as np

from mimic_core.errors import ConfigError, check_shape
from mimic_core.expansion.errors import ExpansionError
from mimic_core.semantics import FOREGROUND_IDS

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class Style:
    """A lighting change of the base layer.

    gain: RGB multipliers; gamma: > 1 darkens mid-tones; contrast: scales the
    base around its mean; saturation: 0 grey .. 1 unchanged; lift: added
    (haze); gradient: (strength, angle deg) brightness ramp across the image
    (a low sun from one side).
    """

    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    gamma: float = 1.0
    contrast: float = 1.0
    saturation: float = 1.0
    lift: float = 0.0
    gradient: tuple[float, float] = (0.0, 0.0)


def temperature_gain(kelvin: float) -> tuple[float, float, float]:
    """RGB multipliers that move a 6500 K white to ``kelvin`` (Tanner Helland's blackbody fit), green = 1."""
    if not 1000 <= kelvin <= 40000:
        raise ConfigError(f"colour temperature must be in [1000, 40000] K, got {kelvin!r}")

    def rgb(k):
        t = k / 100.0
        r = 255.0 if t <= 66 else 329.698727446 * (t - 60) ** -0.1332047592
        g = 99.4708025861 * math.log(t) - 161.1195681661 if t <= 66 else 288.1221695283 * (t - 60) ** -0.0755148492
        b = 255.0 if t >= 66 else (0.0 if t <= 19 else 138.5177312231 * math.log(t - 10) - 305.0447927307)
        return np.clip([r, g, b], 1.0, 255.0)

    g = rgb(kelvin) / rgb(6500.0)
    g = g / g[1]
    return float(g[0]), float(g[1]), float(g[2])


STYLES: dict[str, Style] = {
    "none": Style(),
    "night": Style(gain=(0.22, 0.25, 0.38), gamma=1.35, contrast=1.1, saturation=0.55),
    "dusk": Style(gain=(0.95, 0.62, 0.45), gamma=1.15, saturation=0.9, gradient=(0.25, 180.0)),
    "overcast": Style(gain=(0.82, 0.84, 0.88), contrast=0.7, saturation=0.65, lift=0.03),
    "low_sun": Style(gain=(1.12, 0.98, 0.8), contrast=1.15, gradient=(0.45, 0.0)),
    "rain": Style(gain=(0.72, 0.78, 0.86), contrast=0.65, saturation=0.5, lift=0.06),
    "warm": Style(gain=temperature_gain(3200.0)),
    "cool": Style(gain=temperature_gain(8000.0)),
}


def get_style(name: str) -> Style:
    """A style by name (``temp:KELVIN`` for any colour temperature)."""
    if name.startswith("temp:"):
        try:
            k = float(name[5:])
        except ValueError:
            raise ConfigError(f"relight style {name!r}: expected temp:KELVIN, e.g. temp:4500") from None
        return Style(gain=temperature_gain(k))
    if name not in STYLES:
        raise ConfigError(f"relight style must be one of {sorted(STYLES)} or temp:KELVIN, got {name!r}")
    return STYLES[name]


def foreground_mask(
    shape: tuple[int, int],
    semantic: np.ndarray | None = None,
    depth: np.ndarray | None = None,
    near_m: float = 4.0,
    feather_px: float = 2.0,
) -> np.ndarray:
    """(H, W) float32 in [0, 1]: foreground classes and/or valid depth under ``near_m``, feathered."""
    fg = np.zeros(shape, bool)
    if semantic is not None:
        check_shape("semantic", semantic, shape)
        fg |= np.isin(semantic, FOREGROUND_IDS)
    if depth is not None:
        check_shape("depth", depth, shape)
        fg |= (depth > 0) & (depth < near_m)
    m = fg.astype(np.float32)
    if feather_px > 0 and m.any():
        m = cv2.GaussianBlur(m, (0, 0), feather_px)
    return m


class Relighter(Protocol):
    """``relighter(rgb (H, W, 3) uint8, fg (H, W) float32 in [0, 1], style name, alpha_f, alpha_b) -> (H, W, 3)
    uint8``: the styled image blended in with strength ``alpha_f`` on the foreground, ``alpha_b`` on the
    background (:func:`blend`), as :class:`Relighting` calls it."""

    def __call__(
        self, rgb: np.ndarray, fg: np.ndarray, style: str, alpha_f: float = 0.1, alpha_b: float = 0.5
    ) -> np.ndarray: ...


def _apply_style(base: np.ndarray, st: Style) -> np.ndarray:
    """base: (H, W, 3) float32 in [0, 1] (display-referred) -> styled base."""
    b = base * np.asarray(st.gain, np.float32)
    if st.gradient[0]:
        H, W = b.shape[:2]
        a = math.radians(st.gradient[1])
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
        ramp = (xx / max(W - 1, 1) - 0.5) * math.cos(a) + (yy / max(H - 1, 1) - 0.5) * math.sin(a)
        b = b * (1.0 + st.gradient[0] * ramp)[..., None]
    if st.contrast != 1.0:
        mean = b.mean(axis=(0, 1), keepdims=True)
        b = mean + (b - mean) * st.contrast
    if st.saturation != 1.0:
        grey = b @ np.array([0.299, 0.587, 0.114], np.float32)
        b = grey[..., None] + (b - grey[..., None]) * st.saturation
    b = np.clip(b, 0.0, None)
    if st.gamma != 1.0:
        b = b**st.gamma
    return b + st.lift


@dataclass
class ClassicRelighter:
    """Image-space relighting of the illumination base; detail kept (see the module docstring).

    base_sigma: blur (pixels, relative to a 256-pixel-wide image) that separates base from detail.
    """

    base_sigma: float = 6.0

    def styled(self, rgb: np.ndarray, style: str) -> np.ndarray:
        """The full-strength styled image, (H, W, 3) float32 in [0, 1]."""
        st = get_style(style)
        img = rgb.astype(np.float32) / 255.0
        sigma = self.base_sigma * rgb.shape[1] / 256.0
        base = cv2.GaussianBlur(img, (0, 0), sigma) + 1e-3
        detail = (img + 1e-3) / base
        return np.clip(_apply_style(base, st) * detail - 1e-3, 0.0, 1.0)

    def __call__(
        self, rgb: np.ndarray, fg: np.ndarray, style: str, alpha_f: float = 0.1, alpha_b: float = 0.5
    ) -> np.ndarray:
        if style == "none":
            return rgb
        return blend(rgb, self.styled(rgb, style), fg, alpha_f, alpha_b)


def blend(rgb: np.ndarray, styled: np.ndarray, fg: np.ndarray, alpha_f: float, alpha_b: float) -> np.ndarray:
    """Per-pixel mix: alpha = alpha_f on the foreground, alpha_b on the background."""
    a = (alpha_f * fg + alpha_b * (1.0 - fg))[..., None].astype(np.float32)
    out = rgb.astype(np.float32) / 255.0 * (1.0 - a) + styled * a
    return np.clip(out * 255.0 + 0.5, 0, 255).astype(np.uint8)


# -- the learned plug-in point ------------------------------------------------------------------


def _relight_net(cfg: dict) -> torch.nn.Module:
    import torch
    from torch import nn

    class RelightNet(nn.Module):
        """Tiny conv net: (rgb, fg, style one-hot) -> per-pixel log-gain (3 channels) on the image."""

        def __init__(self, styles: list[str], width: int = 16):
            super().__init__()
            self.styles = list(styles)
            c = 3 + 1 + len(self.styles)
            self.net = nn.Sequential(
                nn.Conv2d(c, width, 3, padding=1),
                nn.ReLU(),
                nn.Conv2d(width, width, 3, padding=2, dilation=2),
                nn.ReLU(),
                nn.Conv2d(width, 3, 3, padding=1),
            )

        def forward(self, rgb, fg, style_idx):
            B, _, H, W = rgb.shape
            one = torch.zeros(B, len(self.styles), H, W, dtype=rgb.dtype)
            one[torch.arange(B), style_idx] = 1.0
            return rgb * torch.exp(self.net(torch.cat([rgb, fg, one], 1)))

    return RelightNet(cfg["styles"], int(cfg.get("width", 16)))


class LearnedRelighter:
    """A relighting network from a local directory (``config.json`` with ``architecture: relight_net`` + safetensors).

    The network gives the full-strength styled image; the foreground and
    background strengths are applied by :func:`blend` as for the classic one.
    """

    def __init__(self, model: torch.nn.Module, styles: list[str]):
        self.model = model.eval()
        self.styles = list(styles)

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike[str]) -> LearnedRelighter:
        p = Path(path)
        cfg_path, w_path = p / "config.json", p / "model.safetensors"
        if not cfg_path.is_file() or not w_path.is_file():
            raise ExpansionError(f"{p}: a relighting model needs config.json and model.safetensors")
        try:
            cfg = json.loads(cfg_path.read_text())
        except (OSError, ValueError) as e:
            raise ExpansionError(f"{cfg_path}: unreadable config ({e})") from None
        arch = cfg.get("architecture")
        factory = _ARCHITECTURES.get(arch)
        if factory is None:
            raise ExpansionError(
                f"{cfg_path}: unknown relighting architecture {arch!r} (known: {sorted(_ARCHITECTURES)})"
            )
        try:
            from safetensors.torch import load_file
        except ImportError:
            raise ExpansionError("a learned relighter needs the 'safetensors' package") from None
        model = factory(cfg)
        try:
            model.load_state_dict(load_file(str(w_path)))
        except Exception as e:  # noqa: BLE001 - one line for any mismatch
            raise ExpansionError(
                f"{w_path}: weights do not fit {arch} ({type(e).__name__}: {str(e).splitlines()[0]})"
            ) from None
        return cls(model, cfg["styles"])

    def __call__(
        self, rgb: np.ndarray, fg: np.ndarray, style: str, alpha_f: float = 0.1, alpha_b: float = 0.5
    ) -> np.ndarray:
        import torch

        if style == "none":
            return rgb
        if style not in self.styles:
            raise ConfigError(f"learned relighter knows styles {self.styles}, got {style!r}")
        x = torch.from_numpy(rgb.astype(np.float32).transpose(2, 0, 1)[None] / 255.0)
        f = torch.from_numpy(fg.astype(np.float32)[None, None])
        with torch.no_grad():
            y = self.model(x, f, torch.tensor([self.styles.index(style)]))
        styled = y[0].clamp(0, 1).numpy().transpose(1, 2, 0)
        return blend(rgb, styled, fg, alpha_f, alpha_b)


_ARCHITECTURES: dict[str, Callable[[dict], torch.nn.Module]] = {"relight_net": _relight_net}
_RELIGHTERS: dict[str, Callable[[], Relighter]] = {"classic": ClassicRelighter}


def register_relighter(name: str, factory: Callable[[], Relighter]) -> None:
    """Make ``make_relighter(name)`` build ``factory()`` (e.g. a wrapper around a video relighting model)."""
    _RELIGHTERS[name] = factory


def make_relighter(spec: str = "classic") -> Relighter:
    """``classic`` (default), a registered name, or ``model:PATH`` (a :class:`LearnedRelighter` directory)."""
    if spec.startswith("model:"):
        return LearnedRelighter.from_pretrained(spec[6:])
    f = _RELIGHTERS.get(spec)
    if f is None:
        raise ConfigError(f"relighter must be one of {sorted(_RELIGHTERS)} or model:PATH, got {spec!r}")
    return f()


@dataclass
class RelightConfig:
    """alpha_f, alpha_b: strengths on foreground / background; near_m: depth foreground threshold."""

    alpha_f: float = 0.1
    alpha_b: float = 0.5
    near_m: float = 4.0
    relighter: str = "classic"
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("alpha_f", "alpha_b"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"RelightConfig: {name} must be in [0, 1], got {v!r}")


class Relighting:
    """The one way callers relight: a :class:`RelightConfig` with its relighter, built once, applied to many images.

    ``Relighting(cfg)(rgb, style, semantic=..., depth=...)`` relights one
    (H, W, 3) uint8 image: the foreground (:func:`foreground_mask`: the
    semantic foreground classes and/or depth under ``cfg.near_m``) gets
    ``cfg.alpha_f``, the rest ``cfg.alpha_b``. ``relighter`` overrides the one
    ``cfg.relighter`` names (e.g. one already loaded).
    """

    def __init__(self, cfg: RelightConfig | None = None, relighter: Relighter | None = None):
        self.cfg = cfg or RelightConfig()
        self.relighter = relighter or make_relighter(self.cfg.relighter)

    def foreground(
        self, rgb: np.ndarray, semantic: np.ndarray | None = None, depth: np.ndarray | None = None
    ) -> np.ndarray:
        """(H, W) float32 in [0, 1]: the foreground mask of ``rgb`` (compute once to relight in several styles)."""
        return foreground_mask(rgb.shape[:2], semantic, depth, self.cfg.near_m)

    def __call__(
        self,
        rgb: np.ndarray,
        style: str,
        *,
        semantic: np.ndarray | None = None,
        depth: np.ndarray | None = None,
        fg: np.ndarray | None = None,
    ) -> np.ndarray:
        """``rgb`` relit with ``style`` (``none``: ``rgb`` itself); ``fg`` replaces the mask from semantic / depth."""
        if style == "none":
            return rgb
        if fg is None:
            fg = self.foreground(rgb, semantic, depth)
        return self.relighter(rgb, fg, style, self.cfg.alpha_f, self.cfg.alpha_b)

    def frames(self, images: np.ndarray, fg: np.ndarray | None, style: str) -> np.ndarray:
        """Frames (N, H, W, 3) uint8 relit with one ``style``; ``fg`` (N, H, W) uint8 masks (255 = foreground,
        e.g. a frame cache's) or None (all background)."""
        if style == "none":
            return images
        out = np.empty_like(images)
        zero = np.zeros(images.shape[1:3], np.float32)
        for k in range(len(images)):
            m = zero if fg is None else fg[k].astype(np.float32) / 255.0
            out[k] = self.relighter(images[k], m, style, self.cfg.alpha_f, self.cfg.alpha_b)
        return out

    def describe(self, style: str) -> dict:
        """What a relit image depends on besides its source (to key caches of relit data)."""
        rl = self.relighter
        # a learned relighter is named by its spec (its model's path); a repr would hold a memory address
        settings = asdict(rl) if is_dataclass(rl) and not isinstance(rl, type) else type(rl).__qualname__
        return {
            "style": style,
            "params": asdict(get_style(style)),
            "alpha_f": self.cfg.alpha_f,
            "alpha_b": self.cfg.alpha_b,
            "relighter": self.cfg.relighter,
            "relighter_settings": settings,
        }


def relight(
    rgb: np.ndarray,
    style: str,
    *,
    semantic: np.ndarray | None = None,
    depth: np.ndarray | None = None,
    cfg: RelightConfig | None = None,
    relighter: Relighter | None = None,
) -> np.ndarray:
    """Relight one image (H, W, 3) uint8 with ``style``; foreground from ``semantic`` and/or ``depth``.

    For many images build one :class:`Relighting` and call it (a learned relighter loads once).
    """
    if style == "none":
        return rgb
    return Relighting(cfg, relighter)(rgb, style, semantic=semantic, depth=depth)
