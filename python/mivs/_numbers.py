"""Number tests shared by the argument checks (below camera.py and _validate.py, which both use them)."""

from __future__ import annotations

import math
import numbers


def is_real(value) -> bool:
    """A finite real number (90 or 90.5; not True, NaN, inf or '90')."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def is_whole(value) -> bool:
    """A real number without a fractional part (90 or 90.0; not True, NaN, inf or '90')."""
    return is_real(value) and float(value).is_integer()
