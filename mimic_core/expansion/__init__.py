"""Corrective behaviour expansion and sensor augmentation (docs/method.md).

- :mod:`.depth`: depth providers (log topic, flat-ground prior, monocular network from a local checkpoint).
- :mod:`.cloud`: coloured point clouds through the camera model; multi-frame fusion.
- :mod:`.perturb`: sin / raised-cosine lateral shifts of a (T_h + T) window, skip rules, recovery labels.
- :mod:`.warp`: forward warping with a z-buffer (numba), hole filling with a reported mask; torch reference.
- :mod:`.vignette`: the lens's radial darkening, estimated from a log's frames; undone / re-applied.
- :mod:`.synth`: history views of a perturbed window from one log.
- :mod:`.relight`: relighting with foreground / background strengths, named styles, learned plug-in point.
- :mod:`.dataset`: :func:`expand` (catalog, out, :class:`ExpandConfig`): samples (.npz) + parquet index, resumable.
- :mod:`.audit`: synthesised vs simulator-true views (PSNR, SSIM, holes; relit edge similarity).
- :mod:`.metrics`: PSNR, SSIM, edge-structure similarity over masks.
"""

from mimic_core.expansion.cloud import PointCloud, frame_cloud, fuse_neighbours
from mimic_core.expansion.dataset import ExpandConfig, expand
from mimic_core.expansion.depth import (
    AutoDepth,
    DepthMap,
    GroundPlaneDepth,
    LogDepth,
    MonocularDepth,
    make_provider,
)
from mimic_core.expansion.errors import DepthError, ExpansionError, WindowSkipped
from mimic_core.expansion.perturb import PerturbConfig, Perturbed, perturb_window, profile_values, skip_reason
from mimic_core.expansion.relight import (
    STYLES,
    ClassicRelighter,
    LearnedRelighter,
    RelightConfig,
    Relighting,
    make_relighter,
    register_relighter,
    relight,
)
from mimic_core.expansion.warp import View, forward_warp, warp_reference_torch

__all__ = [
    "AutoDepth",
    "ClassicRelighter",
    "DepthError",
    "DepthMap",
    "ExpandConfig",
    "ExpansionError",
    "GroundPlaneDepth",
    "LearnedRelighter",
    "LogDepth",
    "MonocularDepth",
    "PerturbConfig",
    "Perturbed",
    "PointCloud",
    "RelightConfig",
    "Relighting",
    "STYLES",
    "View",
    "WindowSkipped",
    "expand",
    "forward_warp",
    "frame_cloud",
    "fuse_neighbours",
    "make_provider",
    "make_relighter",
    "perturb_window",
    "profile_values",
    "register_relighter",
    "relight",
    "skip_reason",
    "warp_reference_torch",
]
