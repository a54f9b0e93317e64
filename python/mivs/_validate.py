"""Argument checks shared by the public functions: each error names its argument."""

from __future__ import annotations

import math
import numbers
import socket

import numpy as np

from . import _core
from ._numbers import is_whole
from .camera import CameraIntrinsics

MAX_INTENSITY = 255.0


class ArgumentTypeError(TypeError, ValueError):
    """An argument of the wrong kind (a boolean or complex image, a tuple for a camera): a
    TypeError, and a ValueError as every other bad argument, so `except ValueError` catches it."""


def as_image(array, name: str, check: bool = True) -> np.ndarray:
    """A C-contiguous float64 copy-or-view of a 2-D intensity image in [0, 255].

    Out-of-range intensities raise rather than being clipped: a value outside
    [0, 255] means the caller's image is not what the kernel's binning assumes.
    ``check=False`` leaves that check to a kernel that makes it on the same array.
    """
    arr = np.asarray(array)
    if arr.dtype == np.bool_ or not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise ArgumentTypeError(f"{name}: expected an integer or floating array, got dtype {arr.dtype}")
    if arr.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D (H, W) array, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name}: must not be empty, got shape {arr.shape}")
    out = np.ascontiguousarray(arr, dtype=np.float64)
    if check:
        _core.check_intensities(out, name)  # one pass: NaN, inf and the range [0, 255]
    return out


def as_mask(mask, shape: tuple[int, int], name: str = "mask") -> np.ndarray | None:
    """None, or a uint8 (0/1) array of the image shape."""
    if mask is None:
        return None
    arr = np.asarray(mask)
    if arr.shape != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {arr.shape}")
    if not (arr.dtype == np.bool_ or np.issubdtype(arr.dtype, np.number)):
        raise ArgumentTypeError(f"{name}: expected a boolean array, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or inf")
    return np.ascontiguousarray(arr != 0, dtype=np.uint8)


def same_shape(image: np.ndarray, shape: tuple, name: str = "image") -> None:
    """ValueError naming `name` unless the image has the reference's `shape`."""
    if image.shape != tuple(shape):
        raise ValueError(f"{name}: shape {image.shape} differs from the reference's {tuple(shape)}")


#: The limits the kernel enforces (cpp/include/mivs/histogram.hpp, types.hpp), read from it.
MIN_BINS, MAX_BINS = _core.MIN_BINS, _core.MAX_BINS
MIN_DEPTH, MAX_DEPTH = _core.MIN_DEPTH, _core.MAX_DEPTH


def as_bins(bins) -> int:
    if isinstance(bins, bool) or not isinstance(bins, numbers.Integral):
        raise ValueError(f"bins: expected an integer in [{MIN_BINS}, {MAX_BINS}], got {bins!r}")
    if not MIN_BINS <= int(bins) <= MAX_BINS:
        raise ValueError(f"bins: expected an integer in [{MIN_BINS}, {MAX_BINS}], got {bins}")
    return int(bins)


def as_count(value, name: str, low: int = 1) -> int:
    """An integer >= ``low`` (a number of iterations, calls, ...)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        what = "a positive integer" if low == 1 else f"an integer >= {low}"
        raise ValueError(f"{name}: expected {what}, got {value!r}")
    return int(value)


def as_flag(value, name: str) -> bool:
    """A bool (or numpy bool, or the integers 0 and 1); a string such as 'no' is refused, not read as True."""
    if isinstance(value, (bool, np.bool_)) or (isinstance(value, numbers.Integral) and value in (0, 1)):
        return bool(value)
    raise ValueError(f"{name}: expected True or False, got {value!r}")


def as_seed(seed, name: str = "seed") -> int:
    """A seed of numpy's default_rng: an integer >= 0."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"{name}: expected an integer >= 0, got {seed!r}")
    return int(seed)


def as_vector6(values, name: str, what: str) -> np.ndarray:
    """``values`` as 6 finite floats, or a ValueError naming ``name``."""
    try:
        out = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected 6 finite numbers {what}, got {values!r}") from None
    if out.size != 6 or not np.isfinite(out).all():
        raise ValueError(f"{name}: expected 6 finite numbers {what}, got {np.array2string(out.ravel())}")
    return out.reshape(6)


#: How far a pose's rotation may be from orthonormal, and its last row from (0, 0, 0, 1): wide
#: enough for a pose printed to six digits, narrow enough to refuse a scaled or sheared matrix.
POSE_TOLERANCE = 1e-4


def as_pose(t, name: str) -> np.ndarray:
    """``t`` as a finite rigid 4x4 float array, or a ValueError naming ``name``."""
    try:
        out = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a 4x4 pose, got {t!r}") from None
    if out.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 pose, got shape {out.shape}")
    # in Python floats: a pose is checked at every render, and numpy's per-call overhead was
    # three times this arithmetic
    (a, b, c, _), (d, e, f, _), (g, h, i, _), last = rows = out.tolist()
    if not all(math.isfinite(x) for row in rows for x in row):
        raise ValueError(f"{name}: expected a finite 4x4 pose, got non-finite values")
    gram = (a * a + d * d + g * g - 1.0, b * b + e * e + h * h - 1.0, c * c + f * f + i * i - 1.0,
            a * b + d * e + g * h, a * c + d * f + g * i, b * c + e * f + h * i)  # R^T R - I
    off = max(*(abs(x) for x in gram), abs(last[0]), abs(last[1]), abs(last[2]), abs(last[3] - 1.0))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if off > POSE_TOLERANCE or det < 0.0:
        raise ValueError(f"{name}: expected a rigid 4x4 pose (an orthonormal rotation with determinant +1, "
                         f"last row 0 0 0 1, to {POSE_TOLERANCE:g}), got one {off:.2g} off")
    return out


def as_image_size(size) -> tuple[int, int]:
    """``size`` as (width, height) in pixels, both integers >= 1."""
    try:
        w, h = size
        ok = all(is_whole(x) and x >= 1 for x in (w, h))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"size: expected (width, height) in pixels, integers >= 1, got {size!r}")
    return int(w), int(h)


def as_real(value, name: str, what: str = "a number") -> float:
    """``value`` as a float, or a ValueError naming ``name`` (a flag, a string or None is no number)."""
    if isinstance(value, (bool, np.bool_, str)):
        raise ValueError(f"{name}: expected {what}, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {what}, got {value!r}") from None


def as_positive(value, name: str) -> float:
    out = as_real(value, name, "a positive number")
    if not np.isfinite(out) or out <= 0.0:
        raise ValueError(f"{name}: expected a finite value > 0, got {value}")
    return out


def as_nonnegative(value, name: str) -> float:
    out = as_real(value, name, "a finite value >= 0")
    if not np.isfinite(out) or out < 0.0:
        raise ValueError(f"{name}: expected a finite value >= 0, got {value}")
    return out


def missing_methods(law) -> list[str]:
    """What a law lacks of ``velocity(image)`` and ``cost(image)``."""
    return [f"{f}(image)" for f in ("velocity", "cost") if not callable(getattr(law, f, None))]


def as_ray_address(address):
    """``address`` for ray.init: None, "auto" or "local" as they are, else HOST:PORT (or
    ray://HOST:PORT) where something answers within 5 s; ray.init retries an address where
    nothing answers for minutes."""
    if address in (None, "auto", "local"):
        return address
    host, _, port = str(address).removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host, int(port)), timeout=5.0).close()
    except (OSError, ValueError) as exc:  # ValueError: no port number
        raise ValueError(f"address: no Ray cluster answers at {address!r} ({exc})") from None
    return address


def as_depth(value) -> float:
    out = as_positive(value, "depth")
    if not MIN_DEPTH <= out <= MAX_DEPTH:
        raise ValueError(f"depth: expected a value in [{MIN_DEPTH:g}, {MAX_DEPTH:g}] m, got {value}")
    return out


def as_camera(camera) -> CameraIntrinsics:
    if not isinstance(camera, CameraIntrinsics):
        raise ArgumentTypeError(f"camera: expected a CameraIntrinsics, got {type(camera).__name__}")
    return camera


def as_choice(value, name: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name}: expected one of {', '.join(map(repr, choices))}, got {value!r}")
    return value
