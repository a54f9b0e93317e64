"""Photometric (SSD) visual servoing, the baseline of [CM11] [DM11, eq. (4)]."""

from __future__ import annotations

import numpy as np

from . import _core
from ._numbers import is_whole
from ._validate import (
    as_camera,
    as_choice,
    as_depth,
    as_flag,
    as_image,
    as_mask,
    as_nonnegative,
    as_positive,
    same_shape,
)
from .camera import CameraIntrinsics
from .information import prefilter as _prefilter

__all__ = ["PhotometricServo"]


class PhotometricServo:
    """Levenberg-Marquardt photometric servoing on the SSD between images.

    v = -gain (H + mu diag(H))^-1 L_I^T (I - I*), H = L_I^T L_I, with
    L_I = -nabla I L_x (constant depth). The 6x6 normal equations are solved;
    no N x 6 pseudo-inverse is formed. ``mu_final`` and ``border`` are the
    choices of ViSP's photometric servoing example (``mu`` 0.01 for 90
    iterations, then 1e-4; a 10-pixel border left out).

    Parameters
    ----------
    reference : array_like, shape (H, W)
        Desired image I* in [0, 255].
    camera : CameraIntrinsics
    depth : float
        Constant depth Z of the interaction matrix (m).
    gain : float
        lambda > 0.
    mu : float
        Levenberg-Marquardt damping >= 0.
    interaction : {"desired", "current"}
        Build L_I (and H) from the reference's gradients, once, or from the
        current image's at every call.
    prefilter : bool
        Apply the MI prefilter to both images (off in [CM11]); it smooths the
        image gradients as ViSP's 7-tap derivative filter does.
    mask : array_like of bool, optional
        Pixels to use.
    border : int
        Pixels this close to the image edge are left out (at least 1, for the
        central differences).
    mu_final, mu_switch : float or None, int
        After ``mu_switch`` calls of ``velocity`` the damping becomes
        ``mu_final`` (None: ``mu`` throughout).
    """

    INTERACTIONS = ("desired", "current")
    name = "ssd"

    def __init__(
        self,
        reference,
        camera: CameraIntrinsics,
        *,
        depth: float = 1.0,
        gain: float = 1.0,
        mu: float = 0.01,
        interaction: str = "desired",
        prefilter: bool = False,
        mask=None,
        border: int = 1,
        mu_final: float | None = None,
        mu_switch: int = 90,
    ) -> None:
        ref = as_image(reference, "reference")
        if min(ref.shape) < 3:
            raise ValueError(f"reference: needs at least 3x3 pixels, got shape {ref.shape}")
        self.camera = as_camera(camera)
        self.depth = as_depth(depth)
        self.gain = as_positive(gain, "gain")
        self.mu = as_nonnegative(mu, "mu")
        self.mu_final = None if mu_final is None else as_nonnegative(mu_final, "mu_final")
        if not is_whole(mu_switch) or mu_switch < 0:
            raise ValueError(f"mu_switch: expected an integer >= 0, got {mu_switch!r}")
        self.mu_switch = int(mu_switch)
        if not is_whole(border) or not 1 <= 2 * border < min(ref.shape):
            raise ValueError(f"border: expected an integer >= 1 that leaves pixels inside the {ref.shape[0]}x"
                             f"{ref.shape[1]} reference, got {border!r}")
        self.border = int(border)
        self.calls = 0
        self.interaction = as_choice(interaction, "interaction", self.INTERACTIONS)
        self.prefilter = as_flag(prefilter, "prefilter")
        self.reference = _prefilter(ref) if self.prefilter else ref
        c = self.camera
        self._kernel = _core.PhotometricKernel(
            self.reference, as_mask(mask, ref.shape), px=c.px, py=c.py, u0=c.u0, v0=c.v0,
            depth=self.depth, border=self.border,
        )
        _, _, h_star = self._kernel.terms(self.reference, with_normal=True)
        eig = np.linalg.eigvalsh(h_star)
        if not eig[0] > 1e-9 * eig[-1]:
            raise ValueError("reference: too little texture, L_I^T L_I at the desired image is singular")
        self._h_star = h_star

    def cost(self, image) -> float:
        """SSD: sum over the servo's pixels of (I - I*)^2."""
        return self._kernel.cost(self._prepare(image))

    def events(self) -> dict:
        return {}

    def velocity(self, image) -> np.ndarray:
        """Camera twist (6,) of the Levenberg-Marquardt law."""
        img = self._prepare(image)
        if self.interaction == "desired":
            _, rhs, _ = self._kernel.terms(img, with_normal=False)
            h = self._h_star
        else:
            _, rhs, h = self._kernel.terms(img, img, with_normal=True)
        self.calls += 1
        mu = self.mu if self.mu_final is None or self.calls <= self.mu_switch else self.mu_final
        a = h + mu * np.diag(np.diag(h))
        try:
            v = -self.gain * np.linalg.solve(a, rhs)
        except np.linalg.LinAlgError:
            v = np.full(6, np.nan)
        if not np.isfinite(v).all():
            raise np.linalg.LinAlgError("image: the photometric normal equations are singular at this image")
        return v

    def __repr__(self) -> str:
        return (f"PhotometricServo(shape={self.reference.shape}, depth={self.depth}, gain={self.gain}, mu={self.mu}, "
                f"mu_final={self.mu_final}, interaction={self.interaction!r}, prefilter={self.prefilter}, "
                f"border={self.border})")

    def _prepare(self, image) -> np.ndarray:
        # Unfiltered, the kernel checks the intensities of exactly this array (naming it
        # "image"), so the check is not made twice.
        img = as_image(image, "image", check=self.prefilter)
        same_shape(img, self.reference.shape)
        return _prefilter(img) if self.prefilter else img
