"""The MI-based control law [DM11, Sec. IV]: one level of eq. (21).

The C++ kernel (``mivs._core``) does the mathematics; this module validates
arguments, applies the prefilter (``mivs.information``) and solves the 6x6 systems
of the law. ``mivs.coarse_to_fine`` builds the ``mi`` method's ladder of levels on it.
"""

from __future__ import annotations

import threading

import numpy as np

from . import _core, _validate
from ._validate import as_bins, as_camera, as_choice, as_count, as_depth, as_flag, as_image, as_mask, as_positive
from .camera import CameraIntrinsics
from .information import (  # noqa: F401 - the functions of MI, where they were first published
    PREFILTER_SIGMA,
    PREFILTER_SIZE,
    _intensity_map,
    _prefilter_into,
    _pyramid_down,
    mutual_information,
    mutual_information_256,
    prefilter,
    prefilter_size,
    pyramid_sigma,
)

__all__ = ["MI_COLLAPSE", "MIServo", "mutual_information", "mutual_information_256", "prefilter"]

#: Relative size below which an eigenvalue of H* counts as zero.
HESSIAN_RANK_TOLERANCE = 1e-9
#: The failure rule of the MI laws: MI below this fraction of MI(I*, I*) means the images no
#: longer share information (``MIServo.failure``).
MI_COLLAPSE = 0.01


def collapse_reason(mi: float, reference_mi: float) -> str | None:
    """The reason an MI law fails at an image of MI ``mi``, or None: MI below MI_COLLAPSE x MI(I*, I*)."""
    floor = MI_COLLAPSE * reference_mi
    return f"MI collapse (MI = {mi:.4f} < {floor:.4f})" if mi < floor else None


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
    pyramid : int
        n >= 0 (0, the paper, by default): halve the mapped images n times with
        cv2.pyrDown, then a Gaussian makes up the rest of ``prefilter_sigma``'s blur;
        MI is taken on those 4^-n as many pixels, the camera scaled to them (an addition).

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
    name = "mi-level"

    def __init__(
        self,
        reference,
        camera: CameraIntrinsics,
        *,
        depth: float = 1.0,
        bins: int = 8,
        prefilter: bool = True,
        hessian: str = "desired",
        gain: float = 1.0,
        mask=None,
        debias: bool = False,
        prefilter_sigma: float = PREFILTER_SIGMA,
        damping: float = 0.0,
        intensity_range=None,
        pyramid: int = 0,
    ) -> None:
        ref = as_image(reference, "reference")
        self.debias = as_flag(debias, "debias")
        self.damping = _validate.as_nonnegative(damping, "damping")
        self._map = _intensity_map(intensity_range, ref)
        self._mapped: np.ndarray | None = None  # the mapped image before the prefilter (a buffer)
        self.prefilter_sigma = as_positive(prefilter_sigma, "prefilter_sigma")
        self.camera = as_camera(camera)
        self.pyramid = as_count(pyramid, "pyramid", low=0)
        step = 2 ** self.pyramid
        self.depth_map = _as_depth_map(depth, ref.shape)
        self.depth = float(np.median(self.depth_map)) if self.depth_map is not None else as_depth(depth)
        self.bins = as_bins(bins)
        self.prefilter = as_flag(prefilter, "prefilter")
        self.hessian_law = as_choice(hessian, "hessian", self.HESSIANS)
        self.gain = as_positive(gain, "gain")
        self.shape = ref.shape
        if min(ref.shape) < 3 * step:
            raise ValueError(f"reference: needs at least {3 * step}x{3 * step} pixels, got shape {ref.shape}")
        if self.pyramid and not self.prefilter:
            raise ValueError("pyramid: the halvings are part of the prefilter, which is off")
        self._sigma = pyramid_sigma(self.prefilter_sigma, self.pyramid) if self.pyramid else self.prefilter_sigma
        mask_u8 = as_mask(mask, ref.shape)
        # Pixels whose prefiltered value depends on the replicated border do not move with the
        # scene: left out, with those lacking a central difference. With halvings, the plain
        # border in reduced px: the edge weighs under 0.2 % in a kept pixel (test_pyramid.py).
        self.border = 1 + -(-(prefilter_size(self.prefilter_sigma) // 2 if self.prefilter else 0) // step)
        if min(-(-n // step) for n in ref.shape) <= 2 * self.border:  # the kernel's pixels: [border, n - border)
            raise ValueError(f"prefilter_sigma: no pixel left to compute on inside its border of {self.border} px")
        self.reference = self._filter(ref)  # of shape ceil(shape / 2^n)
        c = self.camera
        self._kernel = _core.MIKernel(
            self.reference, None if mask_u8 is None else np.ascontiguousarray(mask_u8[::step, ::step]),
            px=c.px / step, py=c.py / step, u0=c.u0 / step, v0=c.v0 / step, depth=self.depth, bins=self.bins,
            border=self.border,
            depth_map=None if self.depth_map is None else np.ascontiguousarray(self.depth_map[::step, ::step]),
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

    # -- the ControlLaw interface (mivs.laws) -------------------------------------------

    def cost(self, image) -> float:
        """MI(I, I*): what the law maximises."""
        return self.mutual_information(image)

    def failure(self, image, v, mi) -> str | None:
        """The MI laws' failure rule: MI below MI_COLLAPSE x MI(I*, I*) (the images no longer share information)."""
        return collapse_reason(mi, self._mi_star)

    def events(self) -> dict:
        return {}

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
        if self._map is not None:
            if not self.prefilter:
                return self._apply_map(image, out)
            if self._mapped is None or self._mapped.shape != image.shape:
                self._mapped = np.empty_like(image)
            image = self._apply_map(image, self._mapped)
        if not self.prefilter:
            return image
        return _prefilter_into(_pyramid_down(image, self.pyramid), self._sigma, out)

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
        _validate.same_shape(img, self.shape)  # the raw image's: the pyramid reduces the reference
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
            f"debias={self.debias}, damping={self.damping}, pyramid={self.pyramid})"
        )
