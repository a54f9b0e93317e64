"""The images the kernel benchmarks time: 320x240 views of the camera texture, the
desired one and one a few cm and degrees away (shared by bench_kernel and bench_paths)."""

import mivs
from mivs.sim import PlanarScene, fronto_parallel_pose
from mivs.textures import load_texture


def kernel_images():
    """(camera, scene, w_T_cd, desired image, current image), raw (not prefiltered)."""
    camera = mivs.CameraIntrinsics.from_fovy(60.0, 320, 240)
    scene = PlanarScene(load_texture("camera"), 2.4, camera)
    w_T_cd = fronto_parallel_pose(1.0)
    ref = scene.render(w_T_cd)
    img = scene.render(mivs.pose_from_offset(w_T_cd, [0.03, -0.02, 0.02, 2.0, -1.0, 3.0]))
    return camera, scene, w_T_cd, ref, img
