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

import cv2  # noqa: E402 - after MUJOCO_GL is set
import numpy as np  # noqa: E402

from .._validate import as_choice, as_image, as_positive  # noqa: E402
from ..camera import CameraIntrinsics  # noqa: E402
from .common import DRAPE_RELIEF, NOISE_SIGMA, SPLIT_SHADOW  # noqa: E402
from .planar import background_level  # noqa: E402

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError("mivs.sim.mujoco_scene needs MuJoCo: pip install 'mivs[sim]'") from exc

__all__ = ["PERTURBATIONS", "SCENES", "GantryScene", "JointLimitError", "S_CV"]

#: Rotation between the MuJoCo and the computer-vision camera frames (pi about x).
S_CV = np.diag([1.0, -1.0, -1.0])
SCENES = ("plane", "drape")
PERTURBATIONS = ("none", "lights", "spotlight", "split", "occlusion", "noise")
JOINTS = ("x", "y", "z", "yaw", "pitch", "roll")
#: Joint ranges (m, rad): the workspace of the gantry.
JOINT_RANGES = {
    "x": (-3.0, 3.0),
    "y": (-3.0, 3.0),
    "z": (0.1, 3.5),
    "yaw": (-2 * np.pi, 2 * np.pi),
    "pitch": (-1.45, 1.45),
    "roll": (-1.45, 1.45),
}
_HFIELD_SIZE = 96
_LAMP_HEIGHT = 1.4  # m above the plane


def _lamp_position(k: int, t: float) -> tuple[float, float]:
    """Where lamp k is at task time t (s): on an ellipse, half a turn apart, 0.5 rad/s."""
    phase = k * np.pi + 0.8 + 0.5 * t
    return 0.5 * np.cos(phase), 0.4 * np.sin(phase)
_OCCLUDERS = 3


#: How far below z = 0 the background floor lies (m): out of the depth buffer's reach of the surface.
_FLOOR_GAP = 0.005


class JointLimitError(RuntimeError):
    """A commanded motion drove a gantry joint into its limit."""


def _png(texture: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(texture, cv2.COLOR_GRAY2BGR))
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError("could not encode the texture as PNG")
    return buf.tobytes()


def drape_heights(n: int = _HFIELD_SIZE) -> np.ndarray:
    """Normalised [0, 1] heights of the draped surface: smooth diagonal folds."""
    u = np.linspace(-1.0, 1.0, n)
    x, y = np.meshgrid(u, u)
    z = np.sin(2.6 * x + 0.8 * np.sin(1.7 * y)) + 0.5 * np.cos(1.9 * y - 0.4 * x)
    return (z - z.min()) / (z.max() - z.min())


def _scene_xml(width_m, height_m, fovy, size, scene, perturb, background=None):
    hx, hy = width_m / 2, height_m / 2
    w, h = size
    ambient = {"none": 1.0, "noise": 1.0, "occlusion": 1.0, "split": 1.0, "lights": 0.4, "spotlight": 0.35}[perturb]
    if scene == "drape":
        ambient = min(ambient, 0.75)
    specular = 'specular="1" shininess="0.15"' if perturb == "spotlight" else 'specular="0" shininess="0"'
    if scene == "plane":
        # Lighting is per vertex: a fine grid where lamps light the plane, one cell otherwise
        # (llvmpipe's time grows with the triangle count).
        grid = 0.01 if perturb in ("lights", "spotlight") else max(hx, hy)
        surface = f'<geom name="surface" type="plane" size="{hx} {hy} {grid}" material="surface_mat"/>'
        hfield = ""
    else:
        surface = '<geom name="surface" type="hfield" hfield="drape" material="surface_mat"/>'
        hfield = (f'<hfield name="drape" nrow="{_HFIELD_SIZE}" ncol="{_HFIELD_SIZE}" '
                  f'size="{hx} {hy} {DRAPE_RELIEF} 0.01"/>')
    floor_material = ""
    if background is not None:  # a floor of that grey level under the surface, to the horizon
        g = background / 255.0
        floor_material = f'<material name="floor_mat" rgba="{g} {g} {g} 1" {specular}/>'
        surface += (f'<geom name="background" type="plane" size="0 0 {max(hx, hy)}" pos="0 0 {-_FLOOR_GAP}" '
                    f'material="floor_mat"/>')
    lights = ""
    if scene == "drape":
        lights += ('<light name="sky" type="directional" dir="0.3 0.2 -1" diffuse="0.25 0.25 0.25" '
                   'specular="0 0 0" castshadow="false"/>')
    if perturb == "lights":  # lamps on mocap bodies, moved by _place_perturbation
        for k in range(2):
            x0, y0 = _lamp_position(k, 0.0)
            lights += (f'<body name="lamp{k}" mocap="true" pos="{x0} {y0} {_LAMP_HEIGHT}">'
                       f'<light name="moving{k}" type="spot" dir="0 0 -1" cutoff="40" exponent="2" '
                       f'diffuse="0.6 0.6 0.6" specular="0 0 0" castshadow="false"/></body>')
    camera_light = ""
    if perturb == "spotlight":
        camera_light = ('<light name="camera_light" type="spot" pos="0 0 0" dir="0 0 -1" cutoff="45" exponent="3" '
                        'diffuse="0.25 0.25 0.25" specular="1 1 1" castshadow="false"/>')
    occluders = ""
    if perturb == "occlusion":
        for k in range(_OCCLUDERS):
            shade = (0.15, 0.85, 0.4)[k]
            occluders += (f'<body name="occluder{k}" mocap="true" pos="0 0 -5"><geom type="box" '
                          f'size="0.09 0.06 0.01" rgba="{shade} {shade} {shade} 1"/></body>')
    shadow = ""
    if perturb == "split":  # a dark translucent sheet just above the right half of the plane
        shadow = (f'<body name="shadow" mocap="true" pos="{hx / 2 + 0.0} 0 -5"><geom type="box" '
                  f'size="{hx / 2} {hy} 0.0005" rgba="0 0 0 {1 - SPLIT_SHADOW}"/></body>')
    link = '<inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>'
    ranges = {k: f'{lo} {hi}' for k, (lo, hi) in JOINT_RANGES.items()}
    return f"""
<mujoco model="mivs_gantry">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0"/>
  <statistic extent="1" center="0 0 0"/>
  <visual>
    <global offwidth="{w}" offheight="{h}"/>
    <quality offsamples="0"/>
    <map znear="0.02" zfar="20"/>
    <headlight active="1" ambient="{ambient} {ambient} {ambient}" diffuse="0 0 0" specular="0 0 0"/>
  </visual>
  <default><geom contype="0" conaffinity="0"/></default>
  <asset>
    <texture name="surface_tex" type="2d" file="surface.png" colorspace="linear"/>
    <material name="surface_mat" texture="surface_tex" texrepeat="1 1" texuniform="false" {specular}/>
    {floor_material}
    {hfield}
  </asset>
  <worldbody>
    {lights}
    {surface}
    {occluders}
    {shadow}
    <body name="carriage_x">
      <joint name="x" type="slide" axis="1 0 0" range="{ranges['x']}"/>{link}
      <body name="carriage_y">
        <joint name="y" type="slide" axis="0 1 0" range="{ranges['y']}"/>{link}
        <body name="carriage_z">
          <joint name="z" type="slide" axis="0 0 1" range="{ranges['z']}"/>{link}
          <body name="yaw_link">
            <joint name="yaw" type="hinge" axis="0 0 1" range="{ranges['yaw']}"/>{link}
            <body name="pitch_link">
              <joint name="pitch" type="hinge" axis="0 1 0" range="{ranges['pitch']}"/>{link}
              <body name="roll_link">
                <joint name="roll" type="hinge" axis="1 0 0" range="{ranges['roll']}"/>{link}
                <camera name="camera" fovy="{fovy}"/>
                <site name="camera_site"/>
                {camera_light}
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"""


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
        self.size = (int(size[0]), int(size[1]))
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
        r = np.asarray(w_T_c)[:3, :3] @ S_CV  # MuJoCo camera axes; R = Rz(yaw) Ry(pitch) Rx(roll)
        p = np.asarray(w_T_c)[:3, 3]
        pitch = np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0]))
        q = np.array([p[0], p[1], p[2], np.arctan2(r[1, 0], r[0, 0]), pitch, np.arctan2(r[2, 1], r[2, 2])])
        outside = (q < self._lo) | (q > self._hi)
        if outside.any():
            names = ", ".join(n for n, o in zip(JOINTS, outside) if o)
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
        v = np.asarray(v, dtype=float).reshape(6)
        qvel = np.zeros(m.nv)
        h = dt / substeps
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
                names = ", ".join(n for n, o in zip(JOINTS, hit) if o)
                raise JointLimitError(f"joint limit reached ({names})")

    # -- perturbations ----------------------------------------------------------------

    def start_task(self) -> None:
        """From now on the scene differs from the reference's: the perturbation is on."""
        self._task_time = 0.0
        self._place_perturbation()

    def advance(self, dt: float) -> None:
        """Moves the perturbation forward by dt seconds of task time."""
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
