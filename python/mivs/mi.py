"""Mutual information between images and the MI-based control law [DM11].

The C++ kernel (``mivs._core``) does the mathematics; this module validates
arguments, applies the Gaussian prefilter with OpenCV and solves the 6x6
systems of the control laws.
"""

from __future__ import annotations

import threading

import cv2
import numpy as np

from . import _core
from ._validate import (
    as_bins,
    as_camera,
    as_choice,
    as_depth,
    as_image,
    as_mask,
    as_positive,
    same_shape,
)
from .camera import CameraIntrinsics

__all__ = [
    "CoarseToFineServo",
    "PREFILTER_SIGMA",
    "PREFILTER_SIZE",
    "MIServo",
    "mutual_information",
    "mutual_information_256",
    "prefilter",
]

#: Side of the Gaussian prefilter kernel, pixels [DM11, Sec. III-B-2].
PREFILTER_SIZE = 5
#: Standard deviation of the prefilter, pixels (the paper gives the size only).
PREFILTER_SIGMA = 1.0
#: Relative size below which an eigenvalue of H* counts as zero.
HESSIAN_RANK_TOLERANCE = 1e-9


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
    same_shape(img, ref)
    n_bins = as_bins(bins)
    m = as_mask(mask, img.shape)
    if prefilter:
        img, ref = _prefilter(img), _prefilter(ref)
    kernel = _core.MIKernel(ref, m, px=1.0, py=1.0, u0=0.0, v0=0.0, depth=1.0, bins=n_bins, border=0)
    return kernel.value(img)


def mutual_information_256(image, reference) -> float:
    """The original hard-binned MI on 256 levels (Kronecker window) [DM11, Sec. III-A].

    Intensities are rounded to the nearest integer level; no prefilter.
    """
    img = as_image(image, "image")
    ref = as_image(reference, "reference")
    same_shape(img, ref)
    return _core.mutual_information_256(img, ref)


_prefilter = prefilter  # the name `prefilter` is also a keyword argument above


def _as_depth_map(depth, shape):
    """None for a scalar depth, else a checked float64 (H, W) depth map."""
    if np.ndim(depth) == 0:
        return None
    d = np.ascontiguousarray(depth, dtype=np.float64)
    if d.shape != tuple(shape):
        raise ValueError(f"depth: a depth map must have the reference's shape {tuple(shape)}, got {d.shape}")
    if not np.isfinite(d).all() or d.min() <= 0:
        raise ValueError("depth: a depth map must be finite and > 0 everywhere")
    return d


class MIServo:
    """MI-based visual servoing towards a reference image [DM11, Sec. IV].

    Parameters
    ----------
    reference : array_like, shape (H, W)
        The desired image I*, intensities in [0, 255].
    camera : CameraIntrinsics
        Intrinsics of the camera that took it.
    depth : float or array_like (H, W)
        The constant scene depth Z used in every interaction matrix (m), as in the
        paper; or a depth map of the scene seen at the desired pose (depth-aware MI,
        an addition: per-pixel Z in L_x, the second-order motion of a
        fronto-parallel plane at each pixel's depth).
    bins : int
        Histogram bins Nc (paper: 8).
    prefilter : bool
        5x5 Gaussian prefilter on both images (paper: on).
    hessian : {"desired", "current", "approx", "none"}
        Control law: "desired" is eq. (21), v = -gain H*^-1 L_MI^T with H* the full
        Hessian at I = I*, computed once (the paper's method); "current" is eq. (15)
        with the full Hessian of the current image; "approx" uses the current
        eq. (22) Hessian (kept to show that it fails, Appendix); "none" is plain
        gradient ascent, v = gain L_MI^T / ||H*||_2.
    gain : float
        lambda > 0 of the control law (1/s).
    mask : array_like of bool, shape (H, W), optional
        Pixels to use, fixed for the reference.
    debias : bool
        Regulate L_MI(I) - L_MI(I*) to zero instead of L_MI(I) (an addition to
        the paper, off by default). With Nc = 8 Parzen bins the MI computed over
        a fixed pixel window is not stationary at I = I*: scene content entering
        and leaving the window at the image border moves its maximum away from
        the desired pose (about 0.1 to 1 mm at 1 m here, see the README).
        Subtracting the gradient at the desired image, computed once, makes the
        desired pose the fixed point of the law.
    prefilter_sigma : float
        Standard deviation (px) of the Gaussian prefilter: 1 (5x5, the paper) by
        default; the coarse levels of ``CoarseToFineServo`` use larger ones.

    Raises
    ------
    ValueError
        Bad arguments, or a reference with too little texture for H* to be
        negative definite (e.g. a constant image or a single stripe).

    Notes
    -----
    Derivatives are taken with respect to the camera twist v = (v, w) in the
    camera frame, with the pose update w_T_c <- w_T_c expm(v dt); pixels within
    one pixel of the edge are left out (central differences).
    """

    HESSIANS = ("desired", "current", "approx", "none")

    def __init__(
        self,
        reference,
        camera: CameraIntrinsics,
        depth: float = 1.0,
        bins: int = 8,
        prefilter: bool = True,
        hessian: str = "desired",
        gain: float = 1.0,
        *,
        mask=None,
        debias: bool = False,
        prefilter_sigma: float = PREFILTER_SIGMA,
    ) -> None:
        ref = as_image(reference, "reference")
        self.debias = bool(debias)
        self.prefilter_sigma = as_positive(prefilter_sigma, "prefilter_sigma")
        self.camera = as_camera(camera)
        self.depth_map = _as_depth_map(depth, ref.shape)
        self.depth = float(np.median(self.depth_map)) if self.depth_map is not None else as_depth(depth)
        self.bins = as_bins(bins)
        self.prefilter = bool(prefilter)
        self.hessian_law = as_choice(hessian, "hessian", self.HESSIANS)
        self.gain = as_positive(gain, "gain")
        self.shape = ref.shape
        if min(ref.shape) < 3:
            raise ValueError(f"reference: needs at least 3x3 pixels, got shape {ref.shape}")
        mask_u8 = as_mask(mask, ref.shape)
        # Pixels whose prefiltered value depends on the replicated border do not
        # move with the scene; they are left out with those lacking a central difference.
        self.border = 1 + (prefilter_size(self.prefilter_sigma) // 2 if self.prefilter else 0)
        self.reference = self._filter(ref)
        c = self.camera
        self._kernel = _core.MIKernel(
            self.reference, mask_u8, px=c.px, py=c.py, u0=c.u0, v0=c.v0, depth=self.depth,
            bins=self.bins, border=self.border, depth_map=self.depth_map,
        )
        h_star = self._kernel.derivatives(self.reference, kind="full").hessian
        self._h_star = 0.5 * (h_star + h_star.T)
        eig = np.linalg.eigvalsh(self._h_star)
        if not (np.isfinite(eig).all() and eig[-1] < -HESSIAN_RANK_TOLERANCE * abs(eig[0])):
            raise ValueError(
                "reference: too little texture, the Hessian H* at the desired image is not "
                f"negative definite (eigenvalues {np.array2string(eig, precision=3)})"
            )
        self._h_star.setflags(write=False)
        self._g_star = self._kernel.derivatives(self.reference, kind="none").gradient
        self._g_star.setflags(write=False)
        # The last image (a copy of its values), its prepared version and its MI (or
        # None): see _prepare. The buffers are reused from call to call, so the calls
        # that use them hold the lock (calls on one servo from several threads run one
        # at a time; the kernel itself releases the GIL).
        self._lock = threading.Lock()
        self._raw: np.ndarray | None = None
        self._prepared: np.ndarray | None = None
        self._value: float | None = None
        self._cached = False

    # -- measurements ---------------------------------------------------------------

    def mutual_information(self, image) -> float:
        """MI(I, I*) over the servo's pixels."""
        with self._lock:
            img = self._prepare(image)
            if self._value is None:
                self._value = self._kernel.value(img)
            return self._value

    def gradient(self, image) -> np.ndarray:
        """L_MI^T = dMI/dv, shape (6,) [DM11, eq. (16)]."""
        with self._lock:
            return self._kernel.derivatives(self._prepare(image), kind="none").gradient

    def hessian(self, image, kind: str = "full") -> np.ndarray:
        """d2MI/dv2, shape (6, 6): "full" (exact, eqs. 17-20) or "approx" (eq. 22)."""
        as_choice(kind, "kind", ("full", "approx"))
        with self._lock:
            return self._kernel.derivatives(self._prepare(image), kind=kind).hessian

    @property
    def hessian_at_desired(self) -> np.ndarray:
        """H*, the full Hessian at I = I*, computed once (read-only)."""
        return self._h_star

    @property
    def gradient_at_desired(self) -> np.ndarray:
        """L_MI^T at I = I* (read-only): not zero, see ``debias``."""
        return self._g_star

    @property
    def pixel_count(self) -> int:
        return self._kernel.pixel_count

    # -- control law ----------------------------------------------------------------

    def velocity(self, image) -> np.ndarray:
        """Camera twist (vx, vy, vz, wx, wy, wz) from the current image, shape (6,).

        Raises
        ------
        numpy.linalg.LinAlgError
            (a ValueError) With ``hessian="current"`` or ``"approx"``, when that
            Hessian is singular at this image (e.g. a textureless image).
        """
        law = self.hessian_law
        kind = {"current": "full", "approx": "approx"}.get(law, "none")
        with self._lock:
            img = self._prepare(image, reuse=False)  # a new image each call in a servo loop
            d = self._kernel.derivatives(img, kind=kind)
            self._value = d.value
        g = d.gradient - self._g_star if self.debias else d.gradient
        if law == "none":
            return self.gain * g / np.linalg.norm(self._h_star, 2)
        if law == "desired":
            return -self.gain * np.linalg.solve(self._h_star, g)  # H* is negative definite
        try:
            v = -self.gain * np.linalg.solve(d.hessian, g)
        except np.linalg.LinAlgError:
            v = np.full(6, np.nan)
        if not np.isfinite(v).all():
            raise np.linalg.LinAlgError(f"image: the {law} Hessian is singular at this image")
        return v

    # -- helpers --------------------------------------------------------------------

    def _filter(self, image: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The prefiltered image (into `out` where it fits), or the image itself without prefilter."""
        return _prefilter_into(image, self.prefilter_sigma, out) if self.prefilter else image

    def _prepare(self, image, reuse: bool = True) -> np.ndarray:
        """The checked, prefiltered image (the caller holds self._lock). A servo loop
        asks for the velocity and then the MI of the same image: the last image
        (compared by value, so an array changed in place is not mistaken for it), its
        prefiltered version and its MI are kept for that, in buffers reused from call
        to call (fresh 600 KB arrays at every call cost a page fault per 4 KiB: about
        0.3 ms of a 0.8 ms velocity call at 320x240)."""
        arr = np.asarray(image)
        raw = self._raw
        if reuse and self._cached and arr.shape == raw.shape and arr.dtype == raw.dtype \
                and np.array_equal(arr, raw):
            return self._prepared
        img = as_image(image, "image")
        same_shape(img, self.reference)
        self._cached = False  # until both buffers hold this image
        self._value = None
        self._prepared = self._filter(img, self._prepared if self.prefilter else None)
        if raw is None or raw.shape != arr.shape or raw.dtype != arr.dtype:
            raw = self._raw = np.empty_like(arr, order="C")
        np.copyto(raw, arr)
        self._cached = True
        return self._prepared

    def __repr__(self) -> str:
        return (
            f"MIServo(shape={self.shape}, bins={self.bins}, depth={self.depth}, "
            f"prefilter={self.prefilter}, hessian={self.hessian_law!r}, gain={self.gain}, "
            f"debias={self.debias})"
        )


class CoarseToFineServo:
    """MI servoing through a schedule of prefilter widths (an addition to the paper).

    Each level is an ``MIServo`` (eq. 21, its own H*) on images blurred by one of
    ``sigmas`` (px), widest first. The law moves to the next level when the camera
    is at rest at the current one: the motion per iteration ``|v| dt`` stays below
    ``rest`` (m, rad, on the twist norm) for ``patience`` iterations. The switch
    uses the velocity only, never the true pose; the last level is the paper's.
    ``switch_iterations`` records when each switch happened.
    """

    def __init__(self, reference, camera: CameraIntrinsics, depth: float = 1.0, gain: float = 1.0,
                 sigmas=(8.0, 4.0, 2.0, 1.0), dt: float = 1.0, rest: float = 2e-5, patience: int = 3,
                 max_level_iterations: int = 150, **options) -> None:
        if len(sigmas) == 0:
            raise ValueError("sigmas: expected at least one level")
        self.levels = [MIServo(reference, camera, depth=depth, gain=gain, prefilter_sigma=s, **options)
                       for s in sigmas]
        self.sigmas = tuple(float(s) for s in sigmas)
        self.dt = as_positive(dt, "dt")
        self.rest = as_positive(rest, "rest")
        self.patience = int(patience)
        self.max_level_iterations = int(max_level_iterations)
        self.level = 0
        self._still = 0
        self._iterations_here = 0
        self.iteration = 0
        self.switch_iterations: list[int] = []

    def velocity(self, image) -> np.ndarray:
        self.iteration += 1
        self._iterations_here += 1
        v = self.levels[self.level].velocity(image)
        last = self.level == len(self.levels) - 1
        if not last:
            self._still = self._still + 1 if np.linalg.norm(v) * self.dt < self.rest else 0
            if self._still >= self.patience or self._iterations_here >= self.max_level_iterations:
                self.level += 1
                self._still = 0
                self._iterations_here = 0
                self.switch_iterations.append(self.iteration)
                v = self.levels[self.level].velocity(image)
        return v

    def mutual_information(self, image) -> float:
        return self.levels[-1].mutual_information(image)


class AdaptiveGainServo:
    """Eq. (21) with a gain that grows while MI increases (an addition to the paper).

    The direction is the paper's, -H*^-1 L_MI^T, from ``law`` (an ``MIServo`` or a
    ``CoarseToFineServo``); the velocity is multiplied by a factor m that grows by
    ``up`` after each iteration that increased MI and falls by ``down`` (never
    below 1) after one that did not, up to ``max_factor``. Far from the optimum,
    where the Newton step with H* is a small fraction of the distance, the camera
    then travels; near it, where MI stops increasing, m returns to 1 and the law
    is the paper's. The rule reads the MI of the images only, never the true pose.
    """

    def __init__(self, law, up: float = 1.1, down: float = 0.5, max_factor: float = 20.0) -> None:
        self.law = law
        self.up = as_positive(up, "up")
        self.down = as_positive(down, "down")
        if self.up <= 1.0 or self.down >= 1.0:
            raise ValueError(f"up, down: expected up > 1 > down, got {up}, {down}")
        self.max_factor = as_positive(max_factor, "max_factor")
        if self.max_factor < 1.0:
            raise ValueError(f"max_factor: expected >= 1, got {max_factor}")
        self.factor = 1.0
        self.factors: list[float] = []
        self._last_mi = None

    def velocity(self, image) -> np.ndarray:
        v = self.law.velocity(image)
        mi = self.law.mutual_information(image)  # the value of this image's velocity call, reused
        if self._last_mi is not None:
            grew = mi > self._last_mi
            self.factor = min(self.factor * self.up, self.max_factor) if grew else max(self.factor * self.down, 1.0)
        self._last_mi = mi
        self.factors.append(self.factor)
        return self.factor * v

    def mutual_information(self, image) -> float:
        return self.law.mutual_information(image)
