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
    "AdaptiveGainServo",
    "CoarseToFineServo",
    "PREFILTER_SIGMA",
    "PREFILTER_SIZE",
    "MIServo",
    "coarse_to_fine_sigmas",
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


def _intensity_map(intensity_range, reference: np.ndarray):
    """(lo, scale) of the map I -> clip((I - lo) scale, 0, 255), or None for the identity."""
    if intensity_range is None:
        return None
    if isinstance(intensity_range, str):
        as_choice(intensity_range, "intensity_range", ("auto",))
        lo, hi = (float(v) for v in np.percentile(reference, AUTO_RANGE_PERCENTILES))
        if hi - lo < MIN_INTENSITY_SPAN:
            raise ValueError(f"reference: too little texture, its {AUTO_RANGE_PERCENTILES[0]:g}th to "
                             f"{AUTO_RANGE_PERCENTILES[1]:g}th percentile intensities span {hi - lo:.3g} grey levels")
    else:
        try:
            lo, hi = (float(v) for v in intensity_range)
        except (TypeError, ValueError):
            raise ValueError(f"intensity_range: expected None, 'auto' or (lo, hi), got {intensity_range!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi) and hi - lo >= MIN_INTENSITY_SPAN):
            raise ValueError(f"intensity_range: expected finite lo < hi at least {MIN_INTENSITY_SPAN:g} apart, "
                             f"got {intensity_range!r}")
    return lo, 255.0 / (hi - lo)


def _as_damping(value) -> float:
    out = float(value)
    if not (np.isfinite(out) and out >= 0.0):
        raise ValueError(f"damping: expected a finite value >= 0, got {value}")
    return out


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
        the desired pose (0.3 to 1 mm at 320x240 on the shipped textures; docs/math.md).
        Subtracting the gradient at the desired image, computed once, makes the
        desired pose the fixed point of the law.
    prefilter_sigma : float
        Standard deviation (px) of the Gaussian prefilter: 1 (5x5, the paper) by
        default; the coarse levels of ``CoarseToFineServo`` use larger ones.
    damping : float
        mu >= 0: the law uses H* + mu diag(H*) in place of H* (0, the paper, by
        default). H* is nearly singular along the combinations of a translation
        and a rotation that move the image alike (t_x with r_y, t_y with r_x);
        far from the optimum its inverse turns the step towards them. The damping
        does not move the law's fixed point.
    intensity_range : None, "auto" or (lo, hi)
        Intensities mapped to [0, 255] before the prefilter and the binning of
        eq. (12), on both images alike: I -> clip((I - lo) 255 / (hi - lo), 0, 255).
        None (the paper) keeps [0, 255]; "auto" takes the reference's 1st and 99th
        percentiles, so that a low-contrast image fills the Nc bins instead of two
        or three of them.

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
        damping: float = 0.0,
        intensity_range=None,
    ) -> None:
        ref = as_image(reference, "reference")
        self.debias = bool(debias)
        self.damping = _as_damping(damping)
        self._map = _intensity_map(intensity_range, ref)
        self._mapped: np.ndarray | None = None  # the mapped image before the prefilter (a buffer)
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
        self._h_law = self._h_star + self.damping * np.diag(np.diag(self._h_star))  # the law's H*
        d_star = self._kernel.derivatives(self.reference, kind="none")
        self._g_star = d_star.gradient
        self._g_star.setflags(write=False)
        self._mi_star = d_star.value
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
    def reference_mutual_information(self) -> float:
        """MI(I*, I*) over the servo's pixels: what the MI of the current image is compared with."""
        return self._mi_star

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
            return -self.gain * np.linalg.solve(self._h_law, g)  # H* is negative definite
        h = d.hessian + self.damping * np.diag(np.diag(d.hessian))
        try:
            v = -self.gain * np.linalg.solve(h, g)
        except np.linalg.LinAlgError:
            v = np.full(6, np.nan)
        if not np.isfinite(v).all():
            raise np.linalg.LinAlgError(f"image: the {law} Hessian is singular at this image")
        return v

    # -- helpers --------------------------------------------------------------------

    def _filter(self, image: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The intensity-mapped, prefiltered image (into `out` where it fits); the image
        itself without map and prefilter."""
        if self._map is None:
            return _prefilter_into(image, self.prefilter_sigma, out) if self.prefilter else image
        if not self.prefilter:
            return self._apply_map(image, out)
        if self._mapped is None or self._mapped.shape != image.shape:
            self._mapped = np.empty_like(image)
        return _prefilter_into(self._apply_map(image, self._mapped), self.prefilter_sigma, out)

    def _apply_map(self, image: np.ndarray, out: np.ndarray | None) -> np.ndarray:
        """clip((I - lo) scale, 0, 255), into `out` when it is a float64 array of the image's shape."""
        lo, scale = self._map
        if out is None or out.shape != image.shape or out.dtype != np.float64:
            out = np.empty(image.shape)
        np.subtract(image, lo, out=out)
        np.multiply(out, scale, out=out)
        return np.clip(out, 0.0, 255.0, out=out)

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
        transformed = self.prefilter or self._map is not None
        self._prepared = self._filter(img, self._prepared if transformed else None)
        if raw is None or raw.shape != arr.shape or raw.dtype != arr.dtype:
            raw = self._raw = np.empty_like(arr, order="C")
        np.copyto(raw, arr)
        self._cached = True
        return self._prepared

    def __repr__(self) -> str:
        return (
            f"MIServo(shape={self.shape}, bins={self.bins}, depth={self.depth}, "
            f"prefilter={self.prefilter}, hessian={self.hessian_law!r}, gain={self.gain}, "
            f"debias={self.debias}, damping={self.damping})"
        )


#: Prefilter widths (px for a 320 px wide image) of the coarse levels of CoarseToFineServo,
#: widest first; they scale with the image width, the last level is the paper's 1 px.
COARSE_SIGMAS = (16.0, 8.0, 4.0, 2.0)
#: The damping mu of the coarse levels (H* + mu diag H*, see MIServo).
COARSE_DAMPING = 0.1
#: Histogram bins of the coarse levels (the last level keeps the paper's 8).
COARSE_BINS = 16
#: Move to the next finer level once its MI(I, I*) / MI(I*, I*) reaches this ...
SWITCH_RATIO = 0.7
#: ... or once that ratio, at least PEAK_FLOOR, has fallen at each of the last PEAK_WINDOW calls:
#: the active level is carrying the camera past the point the finer one liked best.
PEAK_WINDOW = 3
PEAK_FLOOR = 0.3
#: ... or once the active level has settled, its step below SETTLE_FRACTION of the largest it
#: took, for SETTLE_PATIENCE calls, while the finer ratio is at least SETTLE_RATIO of the active one.
SETTLE_FRACTION = 0.1
SETTLE_PATIENCE = 5
SETTLE_RATIO = 0.75


def coarse_to_fine_sigmas(width: int) -> tuple[float, ...]:
    """The prefilter widths of CoarseToFineServo for an image ``width`` px wide:
    COARSE_SIGMAS scaled by width / 320, those not wider than 1 px dropped, then 1 px."""
    coarse = [s * int(width) / 320.0 for s in COARSE_SIGMAS]
    return (*[s for s in coarse if s > PREFILTER_SIGMA], PREFILTER_SIGMA)


class CoarseToFineServo:
    """Eq. (21) through a ladder of prefilter widths: the ``mi`` method of mivs.

    Each level is an ``MIServo`` with its own prefilter width and its own H*,
    computed once at the desired image; the law is eq. (21) of the active level.
    The choices the paper leaves open, measured on the reach benchmark
    (docs/results.md):

    - *Prefilter width.* The 5x5 Gaussian of [DM11, Sec. III-B-2] makes the MI
      peak as narrow as the texture's grain: a few centimetres at 1 m for fine
      textures. The law starts on the widest level (``sigmas``, 16 px for a
      320 px wide image) and ends on the paper's 1 px. A coarse level whose H* is
      not negative definite (a texture with nothing at that scale), or whose
      prefilter leaves no pixel inside its border, is left out (``skipped_sigmas``).
    - *When to go finer*, from the images only, never from the pose: as soon as
      the next level's MI reaches ``switch_ratio`` of its value at the desired
      image, MI_k+1(I) >= switch_ratio MI_k+1(I*); or when that ratio (at least
      ``peak_floor``) has fallen at each of the last ``peak_window`` calls; or
      when the active level has settled (its step under ``settle_fraction`` of
      the largest it took, ``settle_patience`` calls in a row) and the next
      level's ratio is at least ``settle_ratio`` of the active one's. The last
      two rules matter when the images cannot reach the reference's MI at all
      (a shadow over half the scene halves every level's ratio at the goal),
      where the first never fires and a coarse level, biased towards the lit
      part, would carry the camera away.
    - *Conditioning of H*.* The coarse levels use H* + ``damping`` diag(H*):
      undamped, H*^-1 amplifies the nearly unobservable t_x / r_y and t_y / r_x
      combinations, and far from the optimum the step turns towards them. The
      last level is undamped.
    - *Histogram.* The coarse levels use ``coarse_bins`` bins (16): with 8, the
      coarse MI under a partial shadow is maximal away from the goal.
    - *The task at the last level* is e = L_MI(I) - L_MI(I*) (``debias``): the
      paper regulates L_MI to zero "since the gradient of MI is null at
      convergence", which does not hold for MI over a fixed window (see MIServo).
      The coarse levels regulate L_MI itself: their L_MI(I*) is large, and
      subtracting it far from the goal drives the camera along -H*^-1 L_MI(I*).

    The intensities are mapped with ``intensity_range`` ("auto": the reference's
    1st to 99th percentiles to [0, 255]) on every level alike.

    Parameters
    ----------
    reference, camera, depth, gain, bins, mask
        As for MIServo (``depth`` may be a depth map); ``bins`` is the last level's.
    sigmas : sequence of float, optional
        Prefilter widths, widest first; by default ``coarse_to_fine_sigmas(W)``.
    switch_ratio : float
        In (0, 1].
    damping : float
        mu of the coarse levels.
    coarse_bins : int
        Histogram bins of the coarse levels.
    debias : bool
        Regulate L_MI(I) - L_MI(I*) at the last level.
    debias_coarse : bool
        The same at the coarse levels (off: kept for the ablation of docs/results.md).
    intensity_range : None, "auto" or (lo, hi)
        As for MIServo, computed once from the reference for every level.
    peak_window, settle_fraction : int or None, float or None
        None turns the peak rule, or the settle rule, off.
    peak_floor, settle_patience, settle_ratio
        As above.

    Attributes
    ----------
    level : int
        Index of the active level in ``levels``.
    switch_iterations : list of int
        The velocity calls at which the law moved to a finer level.
    switch_rules : list of str
        Which rule moved it each time: "ratio", "peak" or "settled".
    """

    def __init__(self, reference, camera: CameraIntrinsics, depth=1.0, gain: float = 1.0, *, sigmas=None,
                 switch_ratio: float = SWITCH_RATIO, damping: float = COARSE_DAMPING,
                 coarse_bins: int = COARSE_BINS, debias: bool = True, debias_coarse: bool = False,
                 intensity_range="auto", bins: int = 8, mask=None, peak_window=PEAK_WINDOW,
                 peak_floor: float = PEAK_FLOOR, settle_fraction=SETTLE_FRACTION,
                 settle_patience: int = SETTLE_PATIENCE, settle_ratio: float = SETTLE_RATIO) -> None:
        ref = as_image(reference, "reference")
        if sigmas is None:
            sigmas = coarse_to_fine_sigmas(ref.shape[1])
        sigmas = tuple(as_positive(s, "sigmas") for s in sigmas)
        if len(sigmas) == 0:
            raise ValueError("sigmas: expected at least one prefilter width")
        self.switch_ratio = _as_fraction(switch_ratio, "switch_ratio")
        self.peak_window = None if peak_window is None else _as_count(peak_window, "peak_window")
        self.peak_floor = _as_fraction(peak_floor, "peak_floor")
        self.settle_fraction = None if settle_fraction is None else _as_fraction(settle_fraction, "settle_fraction")
        self.settle_patience = _as_count(settle_patience, "settle_patience")
        self.settle_ratio = _as_fraction(settle_ratio, "settle_ratio")
        mapping = _intensity_map(intensity_range, ref)
        fixed_range = None if mapping is None else (mapping[0], mapping[0] + 255.0 / mapping[1])
        options = {"depth": depth, "gain": gain, "mask": mask, "intensity_range": fixed_range}
        self.levels: list[MIServo] = []
        self.skipped_sigmas: list[float] = []
        for s in sigmas[:-1]:
            try:
                self.levels.append(MIServo(ref, camera, prefilter_sigma=s, damping=damping, debias=debias_coarse,
                                           bins=coarse_bins, **options))
            except ValueError as exc:  # nothing at that scale, or no pixel inside its wider border
                if "too little texture" not in str(exc) and "no pixel left" not in str(exc):
                    raise
                self.skipped_sigmas.append(s)
        self.levels.append(MIServo(ref, camera, prefilter_sigma=sigmas[-1], debias=debias, bins=bins, **options))
        self.sigmas = tuple(level.prefilter_sigma for level in self.levels)
        self.level = 0
        self.iteration = 0
        self.switch_iterations: list[int] = []
        self.switch_rules: list[str] = []
        self._enter_level()

    def velocity(self, image) -> np.ndarray:
        """The twist of eq. (21) at the active level, after moving to the finest level
        that one of the three rules allows."""
        self.iteration += 1
        while not self.at_finest_level:
            rule = self._finer_rule(image)
            if rule is None:
                break
            self._go_finer(rule)
        v = self.levels[self.level].velocity(image)
        if self.settle_fraction is not None and not self.at_finest_level:
            step = np.array([np.linalg.norm(v[:3]), np.linalg.norm(v[3:])])
            self._largest = np.maximum(self._largest, step)
            self._settled = self._settled + 1 if np.all(step <= self.settle_fraction * self._largest) else 0
            if self._settled >= self.settle_patience and (
                    self._ratio(self.level + 1, image) >= self.settle_ratio * self._ratio(self.level, image)):
                self._go_finer("settled")  # takes effect at the next call
        return v

    def _finer_rule(self, image):
        """"ratio" or "peak" when the next finer level should take over at this image, else None."""
        ratio = self._ratio(self.level + 1, image)
        self._finer_ratios.append(ratio)
        if ratio >= self.switch_ratio:
            return "ratio"
        if self.peak_window is not None and ratio >= self.peak_floor:
            past = self._finer_ratios[-self.peak_window - 1:]
            if len(past) == self.peak_window + 1 and all(b < a for a, b in zip(past, past[1:])):
                return "peak"
        return None

    def _go_finer(self, rule: str) -> None:
        self.level += 1
        self.switch_iterations.append(self.iteration)
        self.switch_rules.append(rule)
        self._enter_level()

    def _enter_level(self) -> None:
        self._finer_ratios: list[float] = []
        self._largest = np.zeros(2)
        self._settled = 0

    def _ratio(self, k: int, image) -> float:
        level = self.levels[k]
        return level.mutual_information(image) / level.reference_mutual_information

    def mutual_information(self, image) -> float:
        """MI(I, I*) at the active level."""
        return self.levels[self.level].mutual_information(image)

    @property
    def reference_mutual_information(self) -> float:
        """MI(I*, I*) at the active level."""
        return self.levels[self.level].reference_mutual_information

    @property
    def at_finest_level(self) -> bool:
        """Whether the active level is the last (the paper's prefilter)."""
        return self.level == len(self.levels) - 1

    def __repr__(self) -> str:
        return (f"CoarseToFineServo(sigmas={self.sigmas}, level={self.level}, switch_ratio={self.switch_ratio}, "
                f"damping={self.levels[0].damping if len(self.levels) > 1 else 0.0})")


def _as_fraction(value, name: str) -> float:
    x = as_positive(value, name)
    if x > 1.0:
        raise ValueError(f"{name}: expected a value in (0, 1], got {value}")
    return x


def _as_count(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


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

    @property
    def reference_mutual_information(self) -> float:
        return self.law.reference_mutual_information

    @property
    def at_finest_level(self) -> bool:
        return getattr(self.law, "at_finest_level", True)
