"""Pinhole camera intrinsics (see cpp/include/mivs/types.hpp for the conventions)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._numbers import is_real, is_whole

__all__ = ["CameraIntrinsics"]

#: Accepted ranges (as in cpp/include/mivs/types.hpp).
MIN_FOCAL, MAX_FOCAL, MAX_PRINCIPAL = 1e-6, 1e9, 1e9


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels.

    Parameters
    ----------
    px, py : float
        Focal length divided by the pixel width and height (> 0).
    u0, v0 : float
        Principal point: column and row, with (0, 0) the centre of the top-left pixel.

    Raises
    ------
    ValueError
        If a value is not finite, a focal length is outside [1e-6, 1e9] or the
        principal point is beyond 1e9 pixels.
    """

    px: float
    py: float
    u0: float
    v0: float

    def __post_init__(self) -> None:
        for name in ("px", "py", "u0", "v0"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name}: expected a real number, got {value!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"{name}: expected a finite value, got {value}")
            object.__setattr__(self, name, value)
        for name in ("px", "py"):
            if not MIN_FOCAL <= getattr(self, name) <= MAX_FOCAL:
                raise ValueError(f"{name}: focal length must be in [{MIN_FOCAL:g}, {MAX_FOCAL:g}] pixels, "
                                 f"got {getattr(self, name)}")
        for name in ("u0", "v0"):
            if abs(getattr(self, name)) > MAX_PRINCIPAL:
                raise ValueError(f"{name}: expected |{name}| <= {MAX_PRINCIPAL:g}, got {getattr(self, name)}")

    @classmethod
    def from_fovy(cls, fovy_deg: float, width: int, height: int) -> CameraIntrinsics:
        """Square pixels, vertical field of view ``fovy_deg``, principal point at the centre.

        This is MuJoCo's camera model: py = (height / 2) / tan(fovy / 2),
        u0 = (width - 1) / 2, v0 = (height - 1) / 2.
        """
        fovy = float(fovy_deg) if is_real(fovy_deg) else math.nan  # not True, '60' or None
        if not 0.0 < fovy < 180.0:
            raise ValueError(f"fovy_deg: expected a value in (0, 180), got {fovy_deg!r}")
        for name, n in (("width", width), ("height", height)):
            if not is_whole(n) or n < 1:
                raise ValueError(f"{name}: expected a whole number of pixels >= 1, got {n!r}")
        f = 0.5 * int(height) / math.tan(math.radians(fovy) / 2.0)
        return cls(f, f, (int(width) - 1) / 2.0, (int(height) - 1) / 2.0)

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the usual name of the calibration matrix
        """The 3x3 calibration matrix."""
        return np.array([[self.px, 0.0, self.u0], [0.0, self.py, self.v0], [0.0, 0.0, 1.0]])
