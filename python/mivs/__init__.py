"""mivs: mutual-information visual servoing (Dame & Marchand, IEEE T-RO 2011).

Conventions: camera frame x right, y down, z forward; twists
v = (vx, vy, vz, wx, wy, wz) in the camera frame; w_T_c <- w_T_c @ expm(v dt).
"""

import os as _os
from importlib import metadata as _metadata

# Headless rendering by default (MuJoCo reads MUJOCO_GL once, when it is imported);
# a backend the user chose is kept.
_os.environ.setdefault("MUJOCO_GL", "egl")

import cv2 as _cv2  # noqa: E402

from . import _core  # noqa: E402
from ._versions import require as _require  # noqa: E402
from .camera import CameraIntrinsics  # noqa: E402
from .coarse_to_fine import AdaptiveGainServo, CoarseToFineServo
from .geometry import expm_twist, pose_error, pose_from_offset
from .global_mi import GlobalMIServo, GlobalSearch
from .information import mutual_information, mutual_information_256, prefilter
from .mi import MIServo
from .photometric import PhotometricServo
from .servo import Status

_require(_cv2, "opencv-python-headless",
         "OpenCV 4's remap rounds positions to 1/32 pixel, so its images and results differ. If another "
         "OpenCV package (opencv-python, opencv-contrib-python) shares the environment, uninstall every "
         "opencv-* package, then pip install -U opencv-python-headless")

__version__ = _metadata.version("mivs")  # the one place it is written: pyproject.toml

__all__ = [
    "CameraIntrinsics",
    "AdaptiveGainServo",
    "CoarseToFineServo",
    "GlobalMIServo",
    "GlobalSearch",
    "MIServo",
    "PhotometricServo",
    "Status",
    "__version__",
    "_core",
    "expm_twist",
    "mutual_information",
    "mutual_information_256",
    "pose_error",
    "pose_from_offset",
    "prefilter",
]
