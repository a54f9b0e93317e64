"""SIFT IBVS, the hybrid law, and the comparison of Section VI-B."""

import json

import mivs
import numpy as np
import pytest
from mivs.baselines import MIN_MATCHES, HybridServo, SiftServo
from mivs.cli import main
from mivs.servo import TaskStopped
from mivs.tasks import METHODS, PAPER_TASKS, TaskConfig, run_comparison, run_task

EASY = (0.03, -0.02, 0.02, 2.0, -2.0, 3.0)


@pytest.mark.parametrize("method", ["mi", "ssd", "sift", "hybrid"])
def test_each_method_converges_on_an_easy_task(method):
    out = run_task(TaskConfig(method=method, renderer="planar", start=EASY, max_iter=300))
    s = out.summary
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
    out = run_task(TaskConfig(method="hybrid", renderer="planar", start=PAPER_TASKS["nominal"], max_iter=300))
    switch = out.summary["events"]["switch_iteration"]
    assert 1 < switch < out.summary["iterations"]
    law = HybridServo(out.desired, out.camera, gain=0.8)
    assert law.switch_iteration is None


@pytest.mark.sim
def test_under_split_lighting_mi_converges_and_ssd_does_not_reach_its_accuracy():
    pytest.importorskip("mujoco")
    cfg = TaskConfig(perturb="split", start=PAPER_TASKS["nominal"], max_iter=400)
    mi, ssd = run_comparison(cfg, methods=("mi", "ssd"))
    assert mi.summary["converged"], mi.summary["reason"]
    assert ssd.summary["final_error_t_m"] > 10 * mi.summary["final_error_t_m"]
    assert not ssd.summary["converged"]


def test_compare_writes_its_outputs(tmp_path, capsys):
    rc = main(["compare", "--renderer", "planar", "--max-iter", "40", "--start", " ".join(map(str, EASY)),
               "--out", str(tmp_path)])
    assert rc == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    for method in METHODS:  # the paper's four and ours
        assert {"converged", "reason", "iterations", "final_error_t_m", "final_error_r_deg", "path_length_m",
                "geodesic_integral_m2"} <= set(summary[method])
    assert (tmp_path / "summary.md").read_text().count("\n") == 2 + len(METHODS)
    assert (tmp_path / "comparison.png").stat().st_size > 0
    assert "| sift |" in capsys.readouterr().out
