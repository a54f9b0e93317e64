"""The adaptive-gain MI law (an addition to the paper): the direction of an MI law, a gain
that grows while MI increases; it converges where its law does, and, on eq. (21) as
printed, where that law only creeps."""

import mivs
import numpy as np
import pytest
from mivs.protocol import look_at_start
from mivs.sweep import DESIRED_DISTANCE
from mivs.tasks import PAPER_TASKS, TaskConfig, run_task, task_stop

# 1 m left and 1 m up of the desired pose, looking at the target: eq. (21) creeps
# (measured: 0.98 m from the goal after 3000 iterations)
DIAGONAL = look_at_start(DESIRED_DISTANCE, (-1.0, -1.0, DESIRED_DISTANCE), 0.0)


class ScriptedLaw:
    """A ControlLaw of unit velocities whose cost (MI) follows a script."""

    name = "scripted"

    def __init__(self, values):
        self.values = iter(values)
        self.mi = None

    def velocity(self, image):
        self.mi = next(self.values)
        return np.ones(6)

    def cost(self, image):
        return self.mi


def test_the_factor_grows_with_mi_and_falls_back():
    law = mivs.AdaptiveGainServo(ScriptedLaw([0.1, 0.2, 0.3, 0.4, 0.35, 0.36, 0.2]), up=2.0, down=0.5, max_factor=5.0)
    speeds = [law.velocity(None)[0] for _ in range(7)]
    assert speeds == [1.0, 2.0, 4.0, 5.0, 2.5, 5.0, 2.5]


@pytest.mark.parametrize(("kw", "match"), [({"up": 1.0}, "up"), ({"down": 1.5}, "down"),
                                           ({"max_factor": 0.5}, "max_factor"), ({"up": -1.0}, "up")])
def test_bad_schedules_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        mivs.AdaptiveGainServo(ScriptedLaw([]), **kw)


def _run(method, start, **kw):
    cfg = TaskConfig(method=method, renderer="planar", start=start,
                     stop=task_stop(max_iter=kw.pop("max_iter", 300), stall_window=300), diverge_margin=0.5, **kw)
    return run_task(cfg).summary.to_dict()


def test_adaptive_gain_converges_on_the_nominal_task():
    s = _run("mi-adapt", PAPER_TASKS["nominal"])
    paper = _run("mi", PAPER_TASKS["nominal"], as_printed=True)
    assert s["converged"] and paper["converged"], (s["reason"], paper["reason"])
    assert s["final_error_t_m"] < 1e-3 and s["final_error_r_deg"] < 0.1
    assert s["iterations"] <= paper["iterations"]


def test_adaptive_gain_converges_where_eq21_creeps():
    # the start sees past the texture's edge: the black beyond it, as when this case was found
    kw = {"distance": DESIRED_DISTANCE, "max_iter": 2000, "as_printed": True, "background": "black"}
    paper = _run("mi", DIAGONAL, **kw)
    ours = _run("mi-adapt", DIAGONAL, **kw)  # the same law, adapted
    assert not paper["converged"] and paper["final_error_t_m"] > 1.0
    assert ours["converged"], ours["reason"]
    assert ours["final_error_t_m"] < 1e-3 and ours["final_error_r_deg"] < 0.1
