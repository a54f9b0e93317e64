"""The small real textures shipped with the package (see data/ATTRIBUTION.md)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import cv2
import numpy as np

__all__ = ["MULTIMODAL", "TEXTURES", "load_image", "load_texture"]

#: Names of the shipped textures.
TEXTURES = ("camera", "coffee", "astronaut")
#: The shipped multimodal pair: a map and a satellite image of the same area, same grid.
MULTIMODAL = ("map_mediterranean", "satellite_mediterranean")


def load_image(path, name: str = "texture") -> np.ndarray:
    """A grey-level uint8 image from a file (colour images are converted); ``name`` is the
    argument the errors name.

    Raises
    ------
    ValueError
        If the file does not exist or is not an image OpenCV can read.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{name}: no such file: {p} (the shipped textures: {', '.join(TEXTURES + MULTIMODAL)})")
    img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError(f"{name}: not a readable image file: {p}")
    return img


def load_texture(name: str = "camera") -> np.ndarray:
    """One of the shipped textures by name (see ``TEXTURES``), as uint8 (H, W)."""
    if name not in TEXTURES + MULTIMODAL:
        raise ValueError(f"name: expected one of {', '.join(TEXTURES + MULTIMODAL)}, got {name!r}")
    with resources.as_file(resources.files("mivs") / "data" / f"{name}.png") as p:
        return load_image(p)
