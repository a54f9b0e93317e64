"""The ``mi`` method's law: eq. (21) through a ladder of prefilter widths, and the adaptive gain.

Both are additions to the paper built on ``MIServo`` levels (docs/math.md).
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np

from ._validate import as_count, as_flag, as_image, as_positive
from .camera import CameraIntrinsics
from .information import PREFILTER_SIGMA, _intensity_map, _pyramid_variance
from .mi import MIServo, collapse_reason

__all__ = ["AdaptiveGainServo", "COARSE_BINS", "COARSE_DAMPING", "COARSE_SIGMAS", "CoarseToFineServo",
           "PYRAMID_FLOOR", "coarse_to_fine_sigmas", "pyramid_halvings"]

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
#: With ``pyramid``, a coarse level halves its images while the Gaussian left to apply after the
#: halvings stays at least PYRAMID_FLOOR px of the reduced image wide, and the reduced image at
#: least PYRAMID_SIDE px a side.
PYRAMID_FLOOR = 1.5
PYRAMID_SIDE = 32


def pyramid_halvings(sigma: float, shape, floor: float = PYRAMID_FLOOR) -> int:
    """The halvings of a ``pyramid`` level of prefilter ``sigma`` (px) on images of ``shape``:
    the most that leave a Gaussian of at least ``floor`` px (``pyramid_sigma``) on an image of
    at least PYRAMID_SIDE px a side."""
    n = 0
    while (_pyramid_variance(sigma, n + 1) >= (floor * 2 ** (n + 1)) ** 2
           and min(shape) >= PYRAMID_SIDE * 2 ** (n + 1)):
        n += 1
    return n


def coarse_to_fine_sigmas(width: int, finest: float = PREFILTER_SIGMA) -> tuple[float, ...]:
    """The prefilter widths of CoarseToFineServo for an image ``width`` px wide:
    COARSE_SIGMAS scaled by width / 320, those not wider than ``finest`` dropped, then
    ``finest`` (the paper's 1 px by default)."""
    finest = as_positive(finest, "prefilter_sigma")
    coarse = [s * int(width) / 320.0 for s in COARSE_SIGMAS]
    return (*[s for s in coarse if s > finest], finest)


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
    - *Pyramid* (off by default, an option): the coarse levels halve their images
      with cv2.pyrDown (``pyramid_halvings``) before a narrower Gaussian, on 4^-n
      as many pixels: a fraction of the cost of a wide Gaussian at full size.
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
    hessian : {"desired", "current", "approx", "none"}
        The law of every level, as for MIServo.
    pyramid : bool
        Halve the coarse levels' images, down to a Gaussian of ``pyramid_floor`` px.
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

    name = "mi"

    def __init__(self, reference, camera: CameraIntrinsics, *, depth=1.0, gain: float = 1.0, sigmas=None,
                 switch_ratio: float = SWITCH_RATIO, damping: float = COARSE_DAMPING,
                 coarse_bins: int = COARSE_BINS, debias: bool = True, debias_coarse: bool = False,
                 intensity_range="auto", bins: int = 8, mask=None, peak_window=PEAK_WINDOW,
                 peak_floor: float = PEAK_FLOOR, settle_fraction=SETTLE_FRACTION,
                 settle_patience: int = SETTLE_PATIENCE, settle_ratio: float = SETTLE_RATIO,
                 hessian: str = "desired", pyramid: bool = False, pyramid_floor: float = PYRAMID_FLOOR) -> None:
        ref = as_image(reference, "reference")
        if sigmas is None:
            sigmas = coarse_to_fine_sigmas(ref.shape[1])
        if np.ndim(sigmas) != 1:
            raise ValueError(f"sigmas: expected a sequence of prefilter widths (px), got {sigmas!r}")
        sigmas = tuple(as_positive(s, "sigmas") for s in sigmas)
        if len(sigmas) == 0:
            raise ValueError("sigmas: expected at least one prefilter width")
        if any(a <= b for a, b in pairwise(sigmas)):
            raise ValueError(f"sigmas: expected prefilter widths widest first, each narrower, got {sigmas}")
        as_flag(debias, "debias")
        as_flag(debias_coarse, "debias_coarse")
        pyramid, floor = as_flag(pyramid, "pyramid"), as_positive(pyramid_floor, "pyramid_floor")
        halvings = [pyramid_halvings(s, ref.shape, floor) if pyramid else 0 for s in sigmas[:-1]]
        self.switch_ratio = _as_fraction(switch_ratio, "switch_ratio")
        self.peak_window = None if peak_window is None else as_count(peak_window, "peak_window")
        self.peak_floor = _as_fraction(peak_floor, "peak_floor")
        self.settle_fraction = None if settle_fraction is None else _as_fraction(settle_fraction, "settle_fraction")
        self.settle_patience = as_count(settle_patience, "settle_patience")
        self.settle_ratio = _as_fraction(settle_ratio, "settle_ratio")
        mapping = _intensity_map(intensity_range, ref)
        fixed_range = None if mapping is None else (mapping[0], mapping[0] + 255.0 / mapping[1])
        options = {"depth": depth, "gain": gain, "mask": mask, "intensity_range": fixed_range, "hessian": hessian}
        self.levels: list[MIServo] = []
        self.skipped_sigmas: list[float] = []
        for s, n in zip(sigmas[:-1], halvings, strict=True):
            try:
                self.levels.append(MIServo(ref, camera, prefilter_sigma=s, damping=damping, debias=debias_coarse,
                                           bins=coarse_bins, pyramid=n, **options))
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
            if len(past) == self.peak_window + 1 and all(b < a for a, b in pairwise(past)):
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

    def cost(self, image) -> float:
        return self.mutual_information(image)

    def failure(self, image, v, mi) -> str | None:
        """MI collapse at the last level. A coarse level is not checked: its own MI(I*, I*)
        can be a hundredth of the fine one's, and far from the goal its ratio drops below
        MI_COLLAPSE on views that it brings back."""
        return collapse_reason(mi, self.reference_mutual_information) if self.at_finest_level else None

    def events(self) -> dict:
        """The velocity calls at which the law moved finer, and the rule of each move."""
        if not self.switch_iterations:
            return {}
        return {"switch_iterations": list(self.switch_iterations), "switch_rules": list(self.switch_rules)}

    def __repr__(self) -> str:
        return (f"CoarseToFineServo(sigmas={self.sigmas}, level={self.level}, switch_ratio={self.switch_ratio}, "
                f"damping={self.levels[0].damping if len(self.levels) > 1 else 0.0})")


def _as_fraction(value, name: str) -> float:
    x = as_positive(value, name)
    if x > 1.0:
        raise ValueError(f"{name}: expected a value in (0, 1], got {value}")
    return x


class AdaptiveGainServo:
    """Eq. (21) with a gain that grows while MI increases (an addition to the paper).

    The direction is the paper's, -H*^-1 L_MI^T, from ``law`` (an ``MIServo``, a
    ``CoarseToFineServo``, or any ControlLaw whose cost is MI); the velocity is multiplied by a factor m that grows by
    ``up`` after each iteration that increased MI and falls by ``down`` (never
    below 1) after one that did not, up to ``max_factor``. Far from the optimum,
    where the Newton step with H* is a small fraction of the distance, the camera
    then travels; near it, where MI stops increasing, m returns to 1 and the law
    is the paper's. The rule reads the MI of the images only, never the true pose.
    """

    name = "mi-adapt"

    def __init__(self, law, *, up: float = 1.1, down: float = 0.5, max_factor: float = 20.0) -> None:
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
        mi = self.law.cost(image)  # MI, the value of this image's velocity call, reused
        if self._last_mi is not None:
            grew = mi > self._last_mi
            self.factor = min(self.factor * self.up, self.max_factor) if grew else max(self.factor * self.down, 1.0)
        self._last_mi = mi
        self.factors.append(self.factor)
        return self.factor * v

    def cost(self, image) -> float:
        return self.law.cost(image)

    def failure(self, image, v, mi) -> str | None:
        rule = getattr(self.law, "failure", None)
        return rule(image, v, mi) if rule is not None else None

    def events(self) -> dict:
        return {}
