"""Mutual information between two images [DM11, Sec. III], and the prefilter.

The C++ kernel (``mivs._core``) computes MI; this module validates arguments and applies
the Gaussian prefilter with OpenCV. The servo laws (``mivs.mi``) share the prefilter and
the intensity map defined here.
"""

from __future__ import annotations

import cv2
import numpy as np

from . import _core
from ._validate import as_bins, as_choice, as_flag, as_image, as_mask, same_shape

__all__ = ["PREFILTER_SIGMA", "PREFILTER_SIZE", "mutual_information", "mutual_information_256", "prefilter",
           "prefilter_size"]

#: Side of the Gaussian prefilter kernel, pixels [DM11, Sec. III-B-2].
PREFILTER_SIZE = 5
#: Standard deviation of the prefilter, pixels (the paper gives the size only).
PREFILTER_SIGMA = 1.0
#: Percentiles of the reference's intensities that intensity_range="auto" maps to 0 and 255.
AUTO_RANGE_PERCENTILES = (1.0, 99.0)
#: The narrowest intensity span (grey levels) a range may have.
MIN_INTENSITY_SPAN = 1.0


def prefilter_size(sigma: float) -> int:
    """Side of the Gaussian kernel: the paper's 5 for sigma = 1, 2 ceil(3 sigma) + 1 otherwise."""
    return PREFILTER_SIZE if sigma == PREFILTER_SIGMA else 2 * int(np.ceil(3.0 * sigma)) + 1


def prefilter(image: np.ndarray, sigma: float = PREFILTER_SIGMA) -> np.ndarray:
    """Gaussian filter of a float64 image (5x5, sigma 1 px by default; replicated border).

    The result is clipped to [0, 255]: the kernel's weights sum to one only up to
    rounding, so a saturated image could otherwise come out at 255 + 3e-14.
    """
    return _prefilter_into(image, sigma, None)


def _prefilter_into(image: np.ndarray, sigma: float, out: np.ndarray | None) -> np.ndarray:
    """prefilter(image, sigma), written into `out` when it is a float64 array of the
    image's shape (a servo's buffer), else into a new array."""
    k = prefilter_size(sigma)
    dst = cv2.GaussianBlur(image, (k, k), dst=out, sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REPLICATE)
    return np.clip(dst, 0.0, 255.0, out=dst)


def _pyramid_variance(sigma: float, halvings: int) -> float:
    """The variance (px^2 of the full image) of the Gaussian of ``sigma`` px left after
    ``halvings`` of cv2.pyrDown: its 5-tap kernel has a variance of 1 px^2 at its own scale,
    so n halvings blur by (4^n - 1) / 3 px^2 of the full image."""
    return sigma * sigma - (4 ** halvings - 1) / 3.0


def pyramid_sigma(sigma: float, halvings: int) -> float:
    """The Gaussian (px of the reduced image) that, after ``halvings`` of cv2.pyrDown,
    blurs as a Gaussian of ``sigma`` px does on the full image."""
    variance = _pyramid_variance(sigma, halvings)
    if variance <= 0.0:
        raise ValueError(f"pyramid: {halvings} halvings blur more than a prefilter of sigma {sigma} px")
    return float(np.sqrt(variance)) / 2 ** halvings


def _pyramid_down(image: np.ndarray, halvings: int) -> np.ndarray:
    """``halvings`` of cv2.pyrDown (replicated border): pixel (r, c) of the result sits on
    pixel (2^n r, 2^n c) of the image."""
    for _ in range(halvings):
        image = cv2.pyrDown(image, borderType=cv2.BORDER_REPLICATE)
    return image


def mutual_information(image, reference, bins=8, prefilter=True, mask=None) -> float:
    """MI between two images with cubic B-spline Parzen windows [DM11, eqs. (10)-(13)].

    Parameters
    ----------
    image, reference : array_like, shape (H, W)
        Intensities in [0, 255] (any integer or float dtype).
    bins : int
        Number of histogram bins Nc in [4, 256] (paper: 8).
    prefilter : bool
        Apply the 5x5 Gaussian prefilter to both images first (Sec. III-B-2).
    mask : array_like of bool, shape (H, W), optional
        Pixels to use; all by default.

    Returns
    -------
    float
        MI in nats, computed over every (masked) pixel.

    Raises
    ------
    ValueError
        Wrong shapes, empty images, non-finite or out-of-range intensities, bad ``bins``.
    """
    img = as_image(image, "image")
    ref = as_image(reference, "reference")
    same_shape(img, ref.shape)
    n_bins = as_bins(bins)
    m = as_mask(mask, img.shape)
    if as_flag(prefilter, "prefilter"):
        img, ref = _prefilter(img), _prefilter(ref)
    kernel = _core.MIKernel(ref, m, px=1.0, py=1.0, u0=0.0, v0=0.0, depth=1.0, bins=n_bins, border=0)
    return kernel.value(img)


def mutual_information_256(image, reference) -> float:
    """The original hard-binned MI on 256 levels (Kronecker window) [DM11, Sec. III-A].

    Intensities are rounded to the nearest integer level; no prefilter.
    """
    img = as_image(image, "image")
    ref = as_image(reference, "reference")
    same_shape(img, ref.shape)
    return _core.mutual_information_256(img, ref)


_prefilter = prefilter  # the name `prefilter` is also a keyword argument above


def _intensity_map(intensity_range, reference: np.ndarray):
    """(lo, scale) of the map I -> clip((I - lo) scale, 0, 255), or None for the identity."""
    if intensity_range is None:
        return None
    if isinstance(intensity_range, str):
        as_choice(intensity_range, "intensity_range", ("auto",))
        lo, hi = (float(v) for v in np.percentile(reference, AUTO_RANGE_PERCENTILES))
        if hi - lo < MIN_INTENSITY_SPAN:
            raise ValueError(f"reference: too little texture, the {AUTO_RANGE_PERCENTILES[0]:g} % and "
                             f"{AUTO_RANGE_PERCENTILES[1]:g} % percentiles of its intensities are {hi - lo:.3g} "
                             f"grey levels apart (at least {MIN_INTENSITY_SPAN:g} needed)")
    else:
        try:
            lo, hi = (float(v) for v in intensity_range)
        except (TypeError, ValueError):
            raise ValueError(f"intensity_range: expected None, 'auto' or (lo, hi), got {intensity_range!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi) and hi - lo >= MIN_INTENSITY_SPAN):
            raise ValueError(f"intensity_range: expected finite lo < hi at least {MIN_INTENSITY_SPAN:g} apart, "
                             f"got {intensity_range!r}")
    return lo, 255.0 / (hi - lo)
