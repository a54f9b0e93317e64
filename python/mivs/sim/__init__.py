"""Scenes that render camera images: a fast planar homography renderer.

(The MuJoCo gantry scene is imported lazily from ``mivs.sim.mujoco_scene``.)
"""

from .planar import PlanarScene, fronto_parallel_pose

__all__ = ["PlanarScene", "fronto_parallel_pose"]
