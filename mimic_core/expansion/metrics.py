"""Image comparison over a mask: PSNR, SSIM, edge-structure similarity."""

from __future__ import annotations

import math

import cv2
import numpy as np


def _mask(a: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    return np.ones(a.shape[:2], bool) if mask is None else np.asarray(mask, bool)


def mse(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    m = _mask(a, mask)
    if not m.any():
        return float("nan")
    d = a.astype(np.float64) - b.astype(np.float64)
    return float(np.mean(d[m] ** 2))


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """dB over the masked pixels of two uint8 images (inf when identical)."""
    e = mse(a, b, mask)
    if math.isnan(e):
        return e
    return float("inf") if e == 0 else 10.0 * math.log10(255.0**2 / e)


def psnr_from_mse(e: float) -> float:
    return float("inf") if e == 0 else 10.0 * math.log10(255.0**2 / e)


def _gray(a: np.ndarray) -> np.ndarray:
    a = a.astype(np.float64)
    return a @ np.array([0.299, 0.587, 0.114]) if a.ndim == 3 else a


def ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean SSIM (Wang et al. 2004, Gaussian window sigma 1.5, on luminance) over the masked pixels."""
    x, y = _gray(a), _gray(b)
    C1, C2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2

    def blur(z):
        return cv2.GaussianBlur(z, (11, 11), 1.5)

    mx, my = blur(x), blur(y)
    sxx, syy, sxy = blur(x * x) - mx * mx, blur(y * y) - my * my, blur(x * y) - mx * my
    s = ((2 * mx * my + C1) * (2 * sxy + C2)) / ((mx * mx + my * my + C1) * (sxx + syy + C2))
    m = _mask(a, mask)
    return float(s[m].mean()) if m.any() else float("nan")


def edge_similarity(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Correlation of the Sobel gradient magnitudes of the two luminances (1 = same edge structure).

    Invariant to a global gain and offset, so a relit image with the same
    geometry scores near 1 while moved or lost edges lower it.
    """

    def grad(z):
        z = cv2.GaussianBlur(_gray(z), (3, 3), 0.8)
        return np.hypot(cv2.Sobel(z, cv2.CV_64F, 1, 0, ksize=3), cv2.Sobel(z, cv2.CV_64F, 0, 1, ksize=3))

    m = _mask(a, mask)
    ga, gb = grad(a)[m], grad(b)[m]
    if ga.size < 2 or ga.std() == 0 or gb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ga, gb)[0, 1])
