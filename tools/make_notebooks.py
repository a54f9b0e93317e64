"""Writes notebooks/*.ipynb (narrative only, no outputs): python tools/make_notebooks.py

The notebooks import mivs and define no library code. With MIVS_NOTEBOOK_QUICK=1
(as in tests/python/test_notebooks.py) they run with small settings.
"""

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook


def header(*imports: str) -> str:
    """The first code cell: the inline backend, os and pyplot, then ``imports`` (the other
    modules the notebook's cells use, each a line of the import block), then QUICK."""
    quick = 'QUICK = os.environ.get("MIVS_NOTEBOOK_QUICK") == "1"  # small settings for the test suite'
    return "\n".join(["%matplotlib inline", "import os", "", "import matplotlib.pyplot as plt", *imports, "", quick])


NOTEBOOKS = {
    "01_quickstart.ipynb": [
        new_markdown_cell("# mivs quick start\n\nRender a camera view of a textured plane, measure the mutual "
                          "information (MI) with a reference image, and run one MI visual-servoing task on the "
                          "MuJoCo gantry [Dame & Marchand, T-RO 2011]."),
        new_code_cell(header("import mivs", "import numpy as np")),
        new_markdown_cell("## A reference image and a displaced view\nThe planar renderer uses the same camera "
                          "model as MuJoCo: fovy 60 degrees, 320x240, the plane 1 m below the desired pose."),
        new_code_cell("""from mivs.sim import PlanarScene, fronto_parallel_pose
from mivs.textures import load_texture

camera = mivs.CameraIntrinsics.from_fovy(60.0, 320, 240)
scene = PlanarScene(load_texture("coffee"), 2.4, camera)
w_T_cd = fronto_parallel_pose(1.0)
reference = scene.render(w_T_cd)
current = scene.render(mivs.pose_from_offset(w_T_cd, [0.05, -0.03, 0.02, 2, -3, 5]))
fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
ax[0].imshow(reference, cmap="gray")
ax[0].set_title("reference I*")
ax[1].imshow(current, cmap="gray")
ax[1].set_title("current I")
print("MI(I*, I*) =", mivs.mutual_information(reference, reference))
print("MI(I, I*)  =", mivs.mutual_information(current, reference))"""),
        new_markdown_cell("## The control law of eq. (21)\n`MIServo` computes H*, the full Hessian at the desired "
                          "image, once; each velocity needs MI's gradient only."),
        new_code_cell("""servo = mivs.MIServo(reference, camera, depth=1.0)
print("H* eigenvalues:", np.linalg.eigvalsh(servo.hessian_at_desired).round(1))
print("velocity (m/s, rad/s):", servo.velocity(current).round(4))"""),
        new_markdown_cell("## One positioning task on the MuJoCo gantry\nThe paper's nominal task; `run_to` runs "
                          "it as `mivs servo` does and writes the same outputs (result.json, images, errors.png)."),
        new_code_cell("""from mivs.report import run_to
from mivs.tasks import PAPER_TASKS, TaskConfig, task_stop

outcome = run_to(TaskConfig(method="mi", start=PAPER_TASKS["nominal"], stop=task_stop(max_iter=80 if QUICK else 600)),
                 "quickstart-run")
s = outcome.summary
print(s.converged, s.reason, s.iterations, s.final_error_t_m, s.final_error_r_deg)
plt.figure(figsize=(10, 6.5))
plt.imshow(plt.imread("quickstart-run/errors.png"))
plt.axis("off");"""),
    ],
    "02_robustness.ipynb": [
        new_markdown_cell("# Robustness: lighting, specularities, occlusions, noise, a non-planar scene\n\n"
                          "The positioning tasks of Section V-A in MuJoCo, and the cost functions of Fig. 2."),
        new_code_cell(header("import numpy as np")),
        new_code_cell("""from mivs.tasks import PAPER_TASKS, TaskConfig, run_task, task_stop

tasks = [("nominal", "plane", "none"), ("lights", "plane", "lights"), ("spotlight", "plane", "spotlight"),
         ("occlusion", "plane", "occlusion"), ("drape", "drape", "none")]
if QUICK:
    tasks = tasks[:2]
rows = []
for name, scene, perturb in tasks:
    stop = task_stop(max_iter=60 if QUICK else 1500)
    s = run_task(TaskConfig(start=PAPER_TASKS[name], scene=scene, perturb=perturb, stop=stop)).summary
    rows.append((name, s.converged, round(s.initial_error_t_m, 3), round(s.final_error_t_m * 1e3, 3),
                 round(s.final_error_r_deg, 3), s.iterations))
for name, converged, start_m, final_mm, final_deg, iterations in rows:
    print(f"{name:<10s} converged={converged} start {start_m:.3f} m -> {final_mm:.3f} mm, {final_deg:.3f} deg "
          f"in {iterations} iterations")"""),
        new_markdown_cell("## Fig. 2: MI and SSD along a translation"),
        new_code_cell("""from mivs.figures import CONDITIONS, cost_profiles

prof = cost_profiles(t=np.linspace(-0.1, 0.1, 11 if QUICK else 41))
fig, ax = plt.subplots(1, 4, figsize=(15, 3))
for a, c in zip(ax, CONDITIONS, strict=True):
    for k in ("MI_64", "MI_8", "MI_final"):
        a.plot(prof[c]["t"], prof[c][k], label=k)
    a.set_title(c)
    a.set_xlabel("t_x (m)")
ax[0].legend();"""),
    ],
    "03_comparison.ipynb": [
        new_markdown_cell("# MI, SSD, SIFT and hybrid servoing (Section VI-B, Fig. 11)\n\nThe same start, "
                          "with the plane's right half in shadow (`perturb=\"split\"`)."),
        new_code_cell(header()),
        new_code_cell("""from mivs.plots import plot_comparison
from mivs.report import comparison_table
from mivs.tasks import PAPER_TASKS, TaskConfig, run_comparison, task_stop

cfg = TaskConfig(perturb="split", start=PAPER_TASKS["nominal"], stop=task_stop(max_iter=40 if QUICK else 600))
outcomes = run_comparison(cfg)
print(comparison_table(outcomes))
plot_comparison(outcomes, "comparison.png")
plt.figure(figsize=(14, 5))
plt.imshow(plt.imread("comparison.png"))
plt.axis("off");"""),
    ],
    "04_convergence_sweep.ipynb": [
        new_markdown_cell("# Convergence domain (Section VI-A, Table I, Fig. 9)\n\nA small grid here; "
                          "`mivs sweep --grid 21` runs the paper's."),
        new_code_cell(header()),
        new_code_cell("""from mivs.plots import plot_convergence_domain
from mivs.sweep import SweepConfig, format_table, run_sweep

cfg = SweepConfig(grid=2 if QUICK else 3, rz=(0,) if QUICK else (0, 20), max_iter=20 if QUICK else 400)
res = run_sweep(cfg, "sweep-notebook", workers=1 if QUICK else 2)
print(format_table(res["table"]))
plot_convergence_domain(res["results"], "fig9.png")
plt.figure(figsize=(14, 4))
plt.imshow(plt.imread("fig9.png"))
plt.axis("off");"""),
    ],
    "05_multimodal_navigation.ipynb": [
        new_markdown_cell("# Multimodal navigation (Section V-B, Fig. 8)\n\nReference images learned over a "
                          "map, replayed over a satellite image of the same area (NASA Blue Marble)."),
        new_code_cell(header()),
        new_code_cell("""from mivs.textures import load_texture

fig, ax = plt.subplots(1, 2, figsize=(10, 4))
ax[0].imshow(load_texture("map_mediterranean"), cmap="gray")
ax[0].set_title("map (learning)")
ax[1].imshow(load_texture("satellite_mediterranean"), cmap="gray")
ax[1].set_title("satellite (navigation)");"""),
        new_code_cell("""from mivs.navigation import NavigationConfig, run_navigation
from mivs.plots import plot_navigation

cfg = NavigationConfig(path="line", size=0.1 if QUICK else 0.5, max_iter_per_reference=40 if QUICK else 150)
summary = run_navigation(cfg)
print({k: summary[k] for k in ("converged", "final_error_t_m", "mean_path_distance_m", "max_path_distance_m")})
plot_navigation(summary, "navigation.png")
plt.figure(figsize=(14, 4))
plt.imshow(plt.imread("navigation.png"))
plt.axis("off");"""),
    ],
}


NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"


def main(out: Path = NOTEBOOK_DIR) -> None:
    """Writes the notebooks into ``out`` (the repository's notebooks/ by default)."""
    out.mkdir(exist_ok=True)
    for name, cells in NOTEBOOKS.items():
        for i, cell in enumerate(cells):
            cell.id = f"cell-{i:02d}"  # fixed ids (nbformat draws random ones): the same cells, the same file
        nb = new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3",
                                                                "language": "python"}})
        nbformat.write(nb, out / name)


if __name__ == "__main__":
    main()
