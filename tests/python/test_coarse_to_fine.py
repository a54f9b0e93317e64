"""The coarse-to-fine MI law (an addition to the paper): it converges where eq. (21) does,
and from a start where eq. (21) does not."""

import pytest
from mivs.sweep import DESIRED_DISTANCE
from mivs.tasks import PAPER_TASKS, TaskConfig, run_task

ZOOM_OUT = (0.0, 0.0, -0.5, 0.0, 0.0, 0.0)  # 0.5 m higher than the desired pose


def _run(method, start, **kw):
    return run_task(TaskConfig(method=method, renderer="planar", start=start, max_iter=300, **kw)).summary


def test_coarse_to_fine_converges_on_the_nominal_task():
    s = _run("mi-c2f", PAPER_TASKS["nominal"])
    assert s["converged"] and s["final_error_t_m"] < 1e-3, s["reason"]
    assert len(s["events"]["switch_iterations"]) == 3  # through the four levels


def test_coarse_to_fine_converges_where_eq21_does_not():
    paper = _run("mi", ZOOM_OUT, distance=DESIRED_DISTANCE)
    ours = _run("mi-c2f", ZOOM_OUT, distance=DESIRED_DISTANCE)
    assert not paper["converged"]
    assert ours["converged"], ours["reason"]
    assert ours["final_error_t_m"] < 1e-3 and ours["final_error_r_deg"] < 0.1


def test_unknown_schedule_is_refused():
    import mivs

    cam = mivs.CameraIntrinsics.from_fovy(60, 32, 24)
    with pytest.raises(ValueError, match="sigmas"):
        mivs.CoarseToFineServo(None, cam, sigmas=())


def test_the_schedule_scales_with_the_image_width():
    from mivs.tasks import c2f_sigmas

    assert c2f_sigmas(320) == (8.0, 4.0, 2.0, 1.0)
    assert c2f_sigmas(160) == (4.0, 2.0, 1.0)
    assert c2f_sigmas(640) == (16.0, 8.0, 4.0, 1.0)
    assert c2f_sigmas(40) == (1.0,)  # only the paper's level is left
