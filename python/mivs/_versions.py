"""The oldest OpenCV and MuJoCo that mivs runs with, checked where they are imported.

pip keeps to pyproject.toml's bounds, but a module can still come from elsewhere: OpenCV 4's
cv2 from opencv-python or opencv-contrib-python installed beside opencv-python-headless, a
MuJoCo that an environment pins. An older OpenCV would run and give other images (its remap
rounds positions to 1/32 pixel) and so other results; an older MuJoCo would fail far from the
cause. The bounds are read from the installed package's metadata, i.e. from pyproject.toml.
"""

from __future__ import annotations

import re
from importlib import metadata


def release(version: str) -> tuple[int, ...]:
    """The leading numbers of a version: '4.14.0' -> (4, 14, 0), '3.9.0rc1' -> (3, 9, 0)."""
    out = []
    for part in version.split("."):
        digits = re.match(r"\d+", part)
        if digits is None:
            break
        out.append(int(digits[0]))
        if digits[0] != part:
            break
    return tuple(out)


def minimum(distribution: str) -> tuple[int, ...]:
    """The lower bound that mivs's metadata gives ``distribution`` (e.g. 'mujoco>=3.9' -> (3, 9))."""
    for req in metadata.requires("mivs") or ():
        m = re.match(rf"{re.escape(distribution)}\s*>=\s*([0-9][0-9.]*)", req)
        if m:
            return release(m[1])
    raise LookupError(f"mivs's metadata gives {distribution} no lower bound")


def require(module, distribution: str, why: str) -> None:
    """ImportError naming both versions if ``module`` is older than mivs's bound for ``distribution``."""
    version = str(getattr(module, "__version__", ""))
    low = minimum(distribution)
    if release(version) < low:
        raise ImportError(f"mivs needs {module.__name__} {'.'.join(map(str, low))} or newer "
                          f"({distribution}), found {version or 'no version'} at "
                          f"{getattr(module, '__file__', '?')}: {why}")
