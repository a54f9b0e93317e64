"""A MuJoCo scene: a 6-DOF gantry holding a camera over a textured surface.

The gantry has three prismatic joints (x, y, z) and three revolute joints
(yaw, pitch, roll) whose axes meet at the camera's optical centre. It is
velocity-controlled like a real one: the camera twist is mapped to joint
velocities through the gantry Jacobian, integrated, and clipped at the joint
limits. Images are rendered headless with MuJoCo's classic renderer on EGL
(Mesa's software rasterizer on machines without a GPU).

The MuJoCo camera looks along its -z axis with +y up; the computer-vision
camera frame used everywhere else is that frame rotated by pi about x
(``S_CV``).
"""

from __future__ import annotations

import os
import sys

_MUJOCO_IMPORTED_FIRST = "mujoco" in sys.modules and "MUJOCO_GL" not in os.environ
os.environ.setdefault("MUJOCO_GL", "egl")  # read once, when mujoco is imported

import numpy as np  # noqa: E402

from .._numbers import is_real  # noqa: E402
from .._validate import (  # noqa: E402
    as_choice,
    as_count,
    as_image,
    as_image_size,
    as_pose,
    as_positive,
    as_seed,
    as_vector6,
)
from .._versions import require  # noqa: E402
from ..camera import CameraIntrinsics  # noqa: E402
from .common import NOISE_SIGMA, PERTURBATIONS, SCENES  # noqa: E402
from .mjcf import _LAMP_HEIGHT, _lamp_position, _png, _scene_xml, drape_heights  # noqa: E402
from .planar import background_level  # noqa: E402

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError("mivs.sim.mujoco_scene needs MuJoCo: pip install 'mivs[sim]'") from exc
require(mujoco, "mujoco", "the scene is built with mujoco.MjVfs; pip install -U 'mivs[sim]'")

__all__ = ["PERTURBATIONS", "SCENES", "GantryScene", "JointLimitError", "S_CV"]

#: Rotation between the MuJoCo and the computer-vision camera frames (pi about x).
S_CV = np.diag([1.0, -1.0, -1.0])
#: The gantry's joints, base to camera: three slides, then yaw, pitch and roll.
JOINTS = ("x", "y", "z", "yaw", "pitch", "roll")


class JointLimitError(RuntimeError):
    """A commanded motion drove a gantry joint into its limit."""


class GantryScene:
    """The gantry, its camera and the textured surface, with optional perturbations.

    Parameters
    ----------
    texture : array_like, shape (Ht, Wt)
        Grey texture in [0, 255] laid on the surface (its top edge towards +y).
    width_m : float
        Metric width of the textured surface (its height follows the texture's aspect).
    fovy : float
        Vertical field of view of the camera, degrees.
    size : (width, height)
        Image size in pixels.
    scene : {"plane", "drape"}
        A plane at z = 0, or a draped height field with DRAPE_RELIEF m of relief.
    perturb : {"none", "lights", "spotlight", "split", "occlusion", "noise"}
        What changes between the reference image and the task (see ``start_task``).
    seed : int
        Seed of the image noise.
    background : "mean", "black" or float
        A floor of this grey level beyond the textured surface (the texture's
        mean by default, see ``PlanarScene``); "black": none.

    Notes
    -----
    ``perturb`` takes effect once ``start_task()`` is called: before it the
    scene renders as when the reference image was taken. Then ``advance(dt)``
    moves the lights and occluders with the task time.
    """

    def __init__(self, texture, width_m: float = 2.4, *, fovy: float = 60.0, size=(320, 240),
                 scene: str = "plane", perturb: str = "none", seed: int = 0, background="mean") -> None:
        tex = np.clip(np.round(as_image(texture, "texture")), 0, 255).astype(np.uint8)
        grey = background_level(background, tex)
        self.width_m = as_positive(width_m, "width_m")
        self.height_m = self.width_m * tex.shape[0] / tex.shape[1]
        self.scene = as_choice(scene, "scene", SCENES)
        self.perturb = as_choice(perturb, "perturb", PERTURBATIONS)
        seed = as_seed(seed)
        self.size = as_image_size(size)
        self.camera = CameraIntrinsics.from_fovy(fovy, *self.size)
        xml = _scene_xml(self.width_m, self.height_m, float(fovy), self.size, self.scene, self.perturb,
                         None if background == "black" else grey)
        with mujoco.MjVfs() as vfs:
            vfs["surface.png"] = _png(tex)
            self.model = mujoco.MjModel.from_xml_string(xml, vfs=vfs)
        if self.scene == "drape":
            self.model.hfield_data[:] = drape_heights().ravel()
        self.data = mujoco.MjData(self.model)
        m = self.model
        jids = [m.joint(n).id for n in JOINTS]
        self._qadr = np.array(m.jnt_qposadr[jids])
        self._vadr = np.array(m.jnt_dofadr[jids])
        self._lo, self._hi = np.array(m.jnt_range[jids]).T
        self._cam = m.camera("camera").id
        self._site = m.site("camera_site").id
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._rng = np.random.default_rng(seed)
        self._task_time = None
        try:
            self.renderer = mujoco.Renderer(m, height=self.size[1], width=self.size[0])
        except Exception as exc:  # noqa: BLE001 - GL failures come as many types
            hint = ("mujoco was imported before mivs with MUJOCO_GL unset, so it chose GLFW: set "
                    "MUJOCO_GL=egl before importing mujoco" if _MUJOCO_IMPORTED_FIRST else
                    "on Debian/Ubuntu install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0")
            raise RuntimeError(f"could not create an OpenGL context for MuJoCo "
                               f"(MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {hint}. ({exc})") from exc
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_HAZE"):
            self.renderer.scene.flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        self._rgb = np.empty((self.size[1], self.size[0], 3), np.uint8)
        self._kinematics()

    # -- state ------------------------------------------------------------------------

    def _kinematics(self) -> None:
        mujoco.mj_fwdKinematics(self.model, self.data)

    def pose(self) -> np.ndarray:
        """w_T_c of the (computer-vision) camera frame."""
        t = np.eye(4)
        t[:3, :3] = self.data.cam_xmat[self._cam].reshape(3, 3) @ S_CV
        t[:3, 3] = self.data.cam_xpos[self._cam]
        return t

    def joints(self) -> np.ndarray:
        return self.data.qpos[self._qadr].copy()

    def set_pose(self, w_T_c: np.ndarray) -> None:
        """Places the camera exactly (closed-form inverse kinematics).

        Raises
        ------
        JointLimitError
            If the pose lies outside the gantry's joint ranges.
        """
        w_T_c = as_pose(w_T_c, "w_T_c")
        r = w_T_c[:3, :3] @ S_CV  # MuJoCo camera axes; R = Rz(yaw) Ry(pitch) Rx(roll)
        p = w_T_c[:3, 3]
        pitch = np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0]))
        q = np.array([p[0], p[1], p[2], np.arctan2(r[1, 0], r[0, 0]), pitch, np.arctan2(r[2, 1], r[2, 2])])
        outside = (q < self._lo) | (q > self._hi)
        if outside.any():
            names = ", ".join(n for n, o in zip(JOINTS, outside, strict=True) if o)
            raise JointLimitError(f"pose outside the gantry's range (joints {names})")
        self.data.qpos[self._qadr] = q
        self._kinematics()

    def apply_twist(self, v, dt: float, substeps: int = 4, damping: float = 1e-9) -> None:
        """Holds the camera twist v (camera frame, m/s, rad/s) for dt seconds.

        Each substep maps the twist to world axes, solves J qdot = xi with the
        site Jacobian (damped least squares), integrates the joints and clips
        them at their limits.

        Raises
        ------
        JointLimitError
            When a joint reached its limit (the gantry stops there).
        """
        m, d = self.model, self.data
        v = as_vector6(v, "v", "(vx, vy, vz, wx, wy, wz)")
        h = as_positive(dt, "dt") / as_count(substeps, "substeps")
        if not (is_real(damping) and damping >= 0.0):
            raise ValueError(f"damping: expected a finite value >= 0, got {damping!r}")
        qvel = np.zeros(m.nv)
        for _ in range(substeps):
            r = d.cam_xmat[self._cam].reshape(3, 3) @ S_CV
            xi = np.concatenate([r @ v[:3], r @ v[3:]])
            mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self._site)
            jac = np.vstack([self._jacp, self._jacr])[:, self._vadr]
            qd = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(6), xi)
            qvel[:] = 0.0
            qvel[self._vadr] = qd
            mujoco.mj_integratePos(m, d.qpos, qvel, h)
            q = d.qpos[self._qadr]
            hit = (q < self._lo) | (q > self._hi)
            d.qpos[self._qadr] = np.clip(q, self._lo, self._hi)
            self._kinematics()
            if hit.any():
                names = ", ".join(n for n, o in zip(JOINTS, hit, strict=True) if o)
                raise JointLimitError(f"joint limit reached ({names})")

    # -- perturbations ----------------------------------------------------------------

    def start_task(self) -> None:
        """From now on the scene differs from the reference's: the perturbation is on."""
        self._task_time = 0.0
        self._place_perturbation()

    def advance(self, dt: float) -> None:
        """Moves the perturbation forward by dt seconds of task time."""
        if not (is_real(dt) and dt >= 0.0):
            raise ValueError(f"dt: expected a finite time >= 0 (s), got {dt!r}")
        if self._task_time is not None:
            self._task_time += dt
            self._place_perturbation()

    def _mocap(self, name, pos):
        k = self.model.body(name).mocapid[0]
        self.data.mocap_pos[k] = pos

    def _place_perturbation(self) -> None:
        t = self._task_time
        if self.perturb == "lights":
            for k in range(2):
                self._mocap(f"lamp{k}", (*_lamp_position(k, t), _LAMP_HEIGHT))
        elif self.perturb == "occlusion":
            # occluders slide in from outside the view and stop over parts of it
            for k, (start, stop, z) in enumerate((((-1.6, 0.25), (-0.32, 0.18), 0.45),
                                                  ((1.6, -0.3), (0.42, -0.22), 0.35),
                                                  ((0.2, 1.4), (0.12, 0.36), 0.25))):
                a = min(1.0, t / (1.0 + 0.5 * k))  # slides in during the first 1 to 2 s
                pos = (start[0] + a * (stop[0] - start[0]), start[1] + a * (stop[1] - start[1]), z)
                self._mocap(f"occluder{k}", pos)
        elif self.perturb == "split":
            self._mocap("shadow", (self.width_m / 4, 0.0, 0.002))
        self._kinematics()

    # -- images ----------------------------------------------------------------------

    def render(self, w_T_c: np.ndarray | None = None) -> np.ndarray:
        """Grey image (H, W) float64 in [0, 255] at the current pose (or at w_T_c)."""
        if w_T_c is not None:
            self.set_pose(w_T_c)
        self.renderer.update_scene(self.data, camera=self._cam)
        rgb = self.renderer.render(out=self._rgb)
        img = rgb[..., 0].astype(np.float64)  # white lights on a grey surface: R = G = B
        if self.perturb == "noise" and self._task_time is not None:
            img = np.clip(img + self._rng.normal(0.0, NOISE_SIGMA, img.shape), 0.0, 255.0)
        return img

    def depth(self, w_T_c: np.ndarray | None = None) -> np.ndarray:
        """Depth along the optical axis (H, W) in metres."""
        if w_T_c is not None:
            self.set_pose(w_T_c)
        self.renderer.enable_depth_rendering()
        try:
            self.renderer.update_scene(self.data, camera=self._cam)
            return self.renderer.render().astype(np.float64)
        finally:
            self.renderer.disable_depth_rendering()

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
