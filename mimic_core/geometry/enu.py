"""WGS84 geodetic <-> ECEF <-> local East-North-Up, exact (no flat-earth approximation).

Latitudes/longitudes in degrees, altitudes in metres above the WGS84
ellipsoid, ECEF and ENU in metres. All functions are vectorised numpy and
broadcast their inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import ConfigError, ShapeError

if TYPE_CHECKING:
    import numpy.typing as npt

WGS84_A = 6378137.0  # semi-major axis, m
WGS84_F = 1.0 / 298.257223563  # flattening
WGS84_B = WGS84_A * (1.0 - WGS84_F)
_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
_EP2 = _E2 / (1.0 - _E2)  # second eccentricity squared


def _f64(name: str, v: npt.ArrayLike) -> npt.NDArray[np.float64]:
    a = np.asarray(v)
    if a.dtype.kind not in "fiu":
        raise ShapeError(f"{name}: expected real numbers, got dtype {a.dtype}")
    return a.astype(np.float64, copy=False)


def geodetic_to_ecef(lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, alt_m: npt.ArrayLike = 0.0) -> np.ndarray:
    """(lat, lon, alt) broadcast to shape S -> ECEF (S..., 3) metres."""
    lat, lon = np.radians(_f64("lat_deg", lat_deg)), np.radians(_f64("lon_deg", lon_deg))
    alt = _f64("alt_m", alt_m)
    sl, cl = np.sin(lat), np.cos(lat)
    N = WGS84_A / np.sqrt(1.0 - _E2 * sl * sl)  # prime-vertical radius of curvature
    x = (N + alt) * cl * np.cos(lon)
    y = (N + alt) * cl * np.sin(lon)
    z = (N * (1.0 - _E2) + alt) * sl
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(xyz: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF (..., 3) metres -> (lat_deg, lon_deg, alt_m), each (...).

    Bowring's iteration on the parametric latitude; 4 steps converge far
    below 1 mm for any point from the Earth's centre region to orbit heights.
    """
    xyz = _f64("xyz", xyz)
    if xyz.ndim < 1 or xyz.shape[-1] != 3:
        raise ShapeError(f"xyz: expected shape (..., 3), got {xyz.shape}")
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    beta = np.arctan2(z, (1.0 - WGS84_F) * p)
    for _ in range(4):
        lat = np.arctan2(z + _EP2 * WGS84_B * np.sin(beta) ** 3, p - _E2 * WGS84_A * np.cos(beta) ** 3)
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(lat), np.cos(lat))
    sl, cl = np.sin(lat), np.cos(lat)
    N = WGS84_A / np.sqrt(1.0 - _E2 * sl * sl)
    # this form of the height stays accurate at the poles (no division by cos lat)
    alt = p * cl + z * sl - N * (1.0 - _E2 * sl * sl)
    return np.degrees(lat), np.degrees(lon), alt


@dataclass(frozen=True)
class LocalENU:
    """A local East-North-Up frame tangent to the WGS84 ellipsoid at an origin.

    lat0_deg in [-90, 90], lon0_deg finite, alt0_m metres.
    """

    lat0_deg: float
    lon0_deg: float
    alt0_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("lat0_deg", "lon0_deg", "alt0_m"):
            v = getattr(self, name)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ConfigError(f"LocalENU: {name} must be a number, got {v!r}") from None
            if not math.isfinite(fv):
                raise ConfigError(f"LocalENU: {name} must be finite, got {v!r}")
            object.__setattr__(self, name, fv)
        if not -90.0 <= self.lat0_deg <= 90.0:
            raise ConfigError(f"LocalENU: lat0_deg must be in [-90, 90], got {self.lat0_deg!r}")

    @property
    def R_enu_ecef(self) -> np.ndarray:
        """(3, 3) rotation taking ECEF vectors to (east, north, up)."""
        lat, lon = math.radians(self.lat0_deg), math.radians(self.lon0_deg)
        sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
        return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])

    @property
    def origin_ecef(self) -> np.ndarray:
        return geodetic_to_ecef(self.lat0_deg, self.lon0_deg, self.alt0_m)

    def to_enu(self, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, alt_m: npt.ArrayLike = 0.0) -> np.ndarray:
        """Geodetic (broadcast to shape S, e.g. (N,)) -> (S..., 3) east, north, up metres."""
        d = geodetic_to_ecef(lat_deg, lon_deg, alt_m) - self.origin_ecef
        return d @ self.R_enu_ecef.T

    def to_geodetic(
        self, e: npt.ArrayLike, n: npt.ArrayLike | None = None, u: npt.ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ENU metres -> (lat_deg, lon_deg, alt_m).

        Call as ``to_geodetic(e, n, u)`` (broadcast; ``u`` defaults to 0) or
        ``to_geodetic(enu)`` with an (..., 3) array.
        """
        if n is None:
            enu = _f64("enu", e)
            if u is not None or enu.ndim < 1 or enu.shape[-1] != 3:
                raise ShapeError(f"to_geodetic: expected (e, n, u) or an (..., 3) array, got shape {enu.shape}")
        else:
            enu = np.stack(np.broadcast_arrays(_f64("e", e), _f64("n", n), _f64("u", 0.0 if u is None else u)), -1)
        return ecef_to_geodetic(enu @ self.R_enu_ecef + self.origin_ecef)
