"""SIFT IBVS, the hybrid law, and the comparison of Section VI-B."""

import json
from dataclasses import replace

import cv2
import mivs
import mivs.sim
import mivs.textures
import numpy as np
import pytest
from mivs import laws
from mivs.baselines import (
    MIN_MATCHES,
    SIMULATED_CONTRAST,
    SIMULATED_TILTS,
    HybridServo,
    SiftServo,
    simulated_views,
)
from mivs.cli import main
from mivs.servo import TaskStopped
from mivs.tasks import PAPER_TASKS, TaskConfig, run_comparison, run_task, task_stop

EASY = (0.03, -0.02, 0.02, 2.0, -2.0, 3.0)


@pytest.mark.parametrize("method", ["mi", "ssd", "sift", "hybrid"])
def test_each_method_converges_on_an_easy_task(method):
    out = run_task(TaskConfig(method=method, renderer="planar", start=EASY, stop=task_stop(max_iter=300)))
    s = out.summary.to_dict()
    assert s["converged"], s["reason"]
    assert s["final_error_t_m"] < 1e-3 and s["final_error_r_deg"] < 0.1


def test_sift_without_matches_stops_with_a_reason():
    cam = mivs.CameraIntrinsics.from_fovy(60, 320, 240)
    scene = mivs.sim.PlanarScene(mivs.textures.load_texture("coffee"), 2.4, cam)
    ref = scene.render(mivs.sim.fronto_parallel_pose(1.0))
    law = SiftServo(ref, cam)
    with pytest.raises(TaskStopped, match=f"too few SIFT matches \\(0 < {MIN_MATCHES}\\)"):
        law.velocity(np.zeros_like(ref))
    with pytest.raises(ValueError, match="reference: too little texture"):
        SiftServo(np.full((240, 320), 100.0), cam)


def test_sift_matches_are_reproducible():
    cam = mivs.CameraIntrinsics.from_fovy(60, 320, 240)
    scene = mivs.sim.PlanarScene(mivs.textures.load_texture("coffee"), 2.4, cam)
    w_T_cd = mivs.sim.fronto_parallel_pose(1.0)
    law = SiftServo(scene.render(w_T_cd), cam)
    img = scene.render(mivs.pose_from_offset(w_T_cd, EASY))
    assert np.array_equal(law.velocity(img), SiftServo(scene.render(w_T_cd), cam).velocity(img))


def test_hybrid_switches_to_mi_and_records_when():
    out = run_task(TaskConfig(method="hybrid", renderer="planar", start=PAPER_TASKS["nominal"],
                              stop=task_stop(max_iter=300)))
    switch = out.summary.to_dict()["events"]["switch_iteration"]
    assert 1 < switch < out.summary.to_dict()["iterations"]
    law = HybridServo(out.desired, out.camera, gain=0.8)
    assert law.switch_iteration is None


@pytest.mark.sim
def test_under_split_lighting_mi_converges_and_ssd_does_not_reach_its_accuracy():
    pytest.importorskip("mujoco")
    # the coarse levels are slowed by the shadow: the mi law needs about 450 iterations here,
    # eq. (21) as printed about 130 (docs/results.md)
    cfg = TaskConfig(perturb="split", start=PAPER_TASKS["nominal"], stop=task_stop(max_iter=600))
    mi, ssd = run_comparison(cfg, methods=("mi", "ssd"))
    assert mi.summary.to_dict()["converged"], mi.summary.to_dict()["reason"]
    assert ssd.summary.to_dict()["final_error_t_m"] > 10 * mi.summary.to_dict()["final_error_t_m"]
    assert not ssd.summary.to_dict()["converged"]


def test_compare_writes_its_outputs(tmp_path, capsys):
    rc = main(["compare", "--renderer", "planar", "--max-iter", "40", "--start", " ".join(map(str, EASY)),
               "--out", str(tmp_path)])
    assert rc == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    for method in laws.names():  # the paper's four and ours
        assert {"converged", "reason", "iterations", "final_error_t_m", "final_error_r_deg", "path_length_m",
                "geodesic_integral_m2"} <= set(summary[method])
    assert (tmp_path / "summary.md").read_text().count("\n") == 2 + len(laws.names())
    assert (tmp_path / "comparison.png").stat().st_size > 0
    assert "| sift |" in capsys.readouterr().out


# --- mi-hybrid (ours): ASIFT-style simulated reference views, MI when SIFT finds nothing ---

# 1.4 m right, 1.8 m down, 0.4 m closer than the desired pose, looking at the target (the
# sweep's task rz0_17_1_6): SIFT on the reference alone matches nothing, eq. (21) fails
OBLIQUE = (1.4, -1.8, -0.4)


def _oblique_case():
    from mivs.protocol import desired_pose, look_at_start
    from mivs.sweep import DESIRED_DISTANCE

    cam = mivs.CameraIntrinsics.from_fovy(60, 320, 240)
    scene = mivs.sim.PlanarScene(mivs.textures.load_texture("coffee"), 2.4, cam)
    w_T_cd = desired_pose(DESIRED_DISTANCE, 0.0, "plane")
    start = look_at_start(DESIRED_DISTANCE, (OBLIQUE[0], OBLIQUE[1], w_T_cd[2, 3] + OBLIQUE[2]), 0.0)
    return cam, scene, w_T_cd, mivs.pose_from_offset(w_T_cd, start)


def test_simulated_views_match_an_oblique_view_where_the_reference_alone_does_not():
    cam, scene, w_T_cd, w_T_c = _oblique_case()
    ref, img = scene.render(w_T_cd), scene.render(w_T_c)
    plain = SiftServo(ref, cam, contrast=SIMULATED_CONTRAST)
    assert len(plain.matches(img)[0]) < MIN_MATCHES
    law = SiftServo(ref, cam, tilts=SIMULATED_TILTS, contrast=SIMULATED_CONTRAST)
    cur, des = law.matches(img)
    assert len(cur) >= MIN_MATCHES
    # the true correspondence, through the plane: current pixel -> texture -> desired pixel
    truth = np.linalg.inv(scene.homography(w_T_cd)) @ scene.homography(w_T_c)
    p = np.c_[cur, np.ones(len(cur))] @ truth.T
    err = np.linalg.norm(p[:, :2] / p[:, 2:] - des, axis=1)
    assert np.median(err) < 2.0 and err.max() < 2 * 3.0  # RANSAC keeps points within 3 px of its fit


def test_simulated_views_are_the_reference_when_there_are_no_tilts():
    cam, scene, w_T_cd, _ = _oblique_case()
    ref = scene.render(w_T_cd)
    sift = cv2.SIFT_create()
    (pts, des), = simulated_views(ref, sift)
    kp, des0 = sift.detectAndCompute(ref.astype(np.uint8), None)
    assert np.array_equal(pts, np.array([k.pt for k in kp])) and np.array_equal(des, des0)
    views = simulated_views(ref, sift, (2.0,))
    assert len(views) == 1 + 5  # turns of 0, 36, ..., 144 deg
    for pts, _ in views[1:]:  # mapped back into the reference's pixels
        assert pts.min() > -1.0 and (pts.max(axis=0) < [320.0, 240.0]).all()


@pytest.mark.parametrize("tilts", [(1.0,), (0.5,), (float("nan"),)])
def test_bad_tilts_are_refused(tilts):
    cam, scene, w_T_cd, _ = _oblique_case()
    with pytest.raises(ValueError, match="tilts"):
        SiftServo(scene.render(w_T_cd), cam, tilts=tilts)


def test_hybrid_stops_without_matches_and_mi_hybrid_goes_on_with_mi():
    cam, scene, w_T_cd, _ = _oblique_case()
    ref = scene.render(w_T_cd)
    blank = np.full_like(ref, 128.0)
    with pytest.raises(TaskStopped, match="too few SIFT matches"):
        HybridServo(ref, cam).velocity(blank)
    law = HybridServo(ref, cam, fallback=True)
    v = law.velocity(blank)
    assert np.array_equal(v, law.mi.velocity(blank))
    assert law.switch_iteration == 1 and "too few SIFT matches" in law.switch_reason


def _oblique_sweep_task(method):
    """The OBLIQUE start as the 21-point sweep runs it (paper size, its stop rules)."""
    from mivs.sweep import SweepConfig, grid_tasks, run_one

    cfg = SweepConfig(grid=21, rz=(0,), method=method, max_iter=2000, stall_window=300)
    task = next(t for t in grid_tasks(cfg) if t["id"] == "rz0_17_1_6")
    assert np.allclose(task["grid"], OBLIQUE)
    return run_one(cfg, task)


def test_mi_hybrid_converges_where_mi_and_the_papers_hybrid_fail():
    mi, hybrid, ours = (_oblique_sweep_task(m) for m in ("mi", "hybrid", "mi-hybrid"))
    assert not mi["converged"] and mi["final_error_t_m"] > 0.5, mi["reason"]
    assert not hybrid["converged"] and "too few SIFT matches" in hybrid["reason"]
    assert ours["converged"], ours["reason"]
    assert ours["final_error_t_m"] < 1e-3 and ours["final_error_r_deg"] < 0.1
    assert "SIFT error" in ours["events"]["switch_reason"]


def test_mi_hybrid_converges_where_mi_does():
    cfg = TaskConfig(renderer="planar", start=PAPER_TASKS["nominal"], stop=task_stop(max_iter=300))
    mi, ours = (run_task(replace(cfg, method=m)).summary.to_dict() for m in ("mi", "mi-hybrid"))
    assert mi["converged"] and ours["converged"], (mi["reason"], ours["reason"])
    # the same final stage: eq. (21) ends at the same MI optimum
    assert abs(ours["final_error_t_m"] - mi["final_error_t_m"]) < 1e-4
