"""Scene constants shared by the planar and the MuJoCo renderers (no MuJoCo import)."""

import math

#: Standard deviation of the "noise" perturbation (grey levels).
NOISE_SIGMA = 8.0
#: Relief of the "drape" surface (m): more than the paper's 30 cm at about 1 m.
DRAPE_RELIEF = 0.35
#: Transmission of the shadow over the right half in the "split" perturbation.
SPLIT_SHADOW = 0.45
#: The surfaces the camera looks at, and the perturbations of a task (MuJoCo shows them all).
SCENES = ("plane", "drape")
PERTURBATIONS = ("none", "lights", "spotlight", "split", "occlusion", "noise")
#: Perturbations the planar renderer can show (its scene is the plane).
PLANAR_PERTURBATIONS = ("none", "split", "noise")
#: What the camera sees beyond the texture: its mean grey level, or black.
BACKGROUNDS = ("mean", "black")
#: Joint ranges of the gantry (m, rad); its x, y, z ranges are the tasks' workspace.
JOINT_RANGES = {
    "x": (-3.0, 3.0),
    "y": (-3.0, 3.0),
    "z": (0.1, 3.5),
    "yaw": (-2 * math.pi, 2 * math.pi),
    "pitch": (-1.45, 1.45),
    "roll": (-1.45, 1.45),
}
#: Where the camera centre may go (m), ((xmin, xmax), (ymin, ymax), (zmin, zmax)): the gantry's reach.
WORKSPACE = tuple(JOINT_RANGES[k] for k in ("x", "y", "z"))
