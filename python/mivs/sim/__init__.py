"""Scenes that render camera images.

``PlanarScene`` renders a textured plane by homography (OpenCV, fast);
``GantryScene`` is the MuJoCo gantry, imported on first use so that the rest of
the package works without MuJoCo.
"""

from .planar import PlanarScene, fronto_parallel_pose, visible_fraction

__all__ = ["GantryScene", "PlanarScene", "fronto_parallel_pose", "visible_fraction"]


def __getattr__(name):
    if name in ("GantryScene", "JointLimitError"):
        from . import mujoco_scene

        return getattr(mujoco_scene, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
