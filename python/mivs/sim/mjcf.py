"""The MJCF of the gantry scene: the surface (plane or drape), the lights and occluders of
each perturbation, and the 6-DOF gantry holding the camera (no MuJoCo import)."""

from __future__ import annotations

import cv2
import numpy as np

from .common import DRAPE_RELIEF, JOINT_RANGES, SPLIT_SHADOW

_HFIELD_SIZE = 96
_LAMP_HEIGHT = 1.4  # m above the plane


def _lamp_position(k: int, t: float) -> tuple[float, float]:
    """Where lamp k is at task time t (s): on an ellipse, half a turn apart, 0.5 rad/s."""
    phase = k * np.pi + 0.8 + 0.5 * t
    return 0.5 * np.cos(phase), 0.4 * np.sin(phase)


#: Boxes that the occlusion perturbation moves through the view.
_OCCLUDERS = 3


#: How far below z = 0 the background floor lies (m): out of the depth buffer's reach of the surface.
_FLOOR_GAP = 0.005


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
