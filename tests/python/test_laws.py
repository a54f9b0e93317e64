"""The control-law interface and the method registry: every law implements it, a law
written outside the package becomes a method of the CLI, and the registry refuses bad entries."""

import json
import os
import subprocess
import sys
from pathlib import Path

import mivs
import numpy as np
import pytest
from conftest import texture
from mivs import laws
from mivs.camera import CameraIntrinsics
from mivs.servo import Status, StopRule, servo_loop
from mivs.sim.planar import PlanarScene, fronto_parallel_pose
from mivs.tasks import TaskConfig

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "custom_law.py"


def _desired():
    cam = CameraIntrinsics.from_fovy(60.0, 160, 120)
    scene = PlanarScene(texture("coffee"), 2.4, cam, size=(160, 120))
    return scene, cam, scene.render(fronto_parallel_pose(1.0))


@pytest.mark.parametrize("method", laws.names())
def test_every_method_builds_a_law_of_the_interface(method):
    scene, cam, ref = _desired()
    task = TaskConfig(method=method, renderer="planar", size=(160, 120))
    depth_map = scene.depth(fronto_parallel_pose(1.0)) if laws.get(method).needs_depth_map else None
    law = laws.build(task, ref, cam, depth_map)
    assert isinstance(law, laws.ControlLaw) and isinstance(law.name, str) and law.name
    v = law.velocity(ref)
    assert v.shape == (6,) and np.isfinite(v).all()
    assert np.isfinite(law.cost(ref))
    assert isinstance(law.events(), dict)
    if hasattr(law, "failure"):  # the MI laws: no collapse at the desired image
        assert law.failure(ref, v, law.cost(ref)) is None


def test_options_after_the_camera_are_keyword_only():
    _, cam, ref = _desired()
    for cls in (mivs.MIServo, mivs.PhotometricServo, mivs.CoarseToFineServo, mivs.GlobalMIServo):
        with pytest.raises(TypeError):
            cls(ref, cam, 1.0)


def test_the_mi_collapse_rule_fires_on_an_unrelated_image():
    _, cam, ref = _desired()
    law = mivs.MIServo(ref, cam)
    flat = np.full_like(ref, 128.0)
    assert "MI collapse" in law.failure(flat, np.zeros(6), law.mutual_information(flat))


def test_the_registry_refuses_bad_entries():
    with pytest.raises(ValueError, match="already registered"):
        laws.register("mi", laws.mi_law)
    with pytest.raises(ValueError, match="name"):
        laws.register("two words", laws.mi_law)
    with pytest.raises(ValueError, match="build"):
        laws.register("mi-none", None)
    with pytest.raises(ValueError, match="method: expected one of"):
        laws.get("newton")
    _, cam, ref = _desired()
    with pytest.raises(ValueError, match="law_options"):  # an MI option given to the SSD law
        laws.build(TaskConfig(method="ssd", size=(160, 120), law_options={"hessian": "current"}), ref, cam)
    # an unknown option: named when the task is checked, not as a TypeError once the law is built
    with pytest.raises(ValueError, match=r"law_options: \['zz'\] are not options of the MI law, CoarseToFineServo"):
        TaskConfig(law_options={"zz": 1}).validate()
    with pytest.raises(ValueError, match=r"law_options: \['switch_ratio'\] are not options of the MI law, MIServo"):
        TaskConfig(as_printed=True, law_options={"switch_ratio": 0.5}).validate()
    with pytest.raises(ValueError, match=r"law_options: \['gain'\] are not options"):  # a TaskConfig field
        TaskConfig(law_options={"gain": 5.0}).validate()
    with pytest.raises(ValueError, match="law_options: expected a dict"):
        TaskConfig(law_options=[("hessian", "current")]).validate()
    TaskConfig(law_options={"switch_ratio": 0.5, "prefilter_sigma": 1.5}).validate()
    TaskConfig(as_printed=True, law_options={"prefilter": False, "prefilter_sigma": 1.5}).validate()


def test_a_servo_loop_reports_how_it_ended():
    scene, cam, ref = _desired()
    law = mivs.MIServo(ref, cam)
    w_T_cd = fronto_parallel_pose(1.0)
    start = w_T_cd @ mivs.expm_twist(np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0]))
    res = servo_loop(scene.render, law, start, w_T_cd, stop=StopRule(max_iter=2, tol_t=0, tol_r=0))
    assert res.status is Status.ITERATION_LIMIT and res.reason == "iteration limit"
    res = servo_loop(scene.render, law, start, w_T_cd, stop=StopRule(max_iter=2, tol_t=0, tol_r=0, max_error_t=1e-3))
    assert res.status is Status.DIVERGED


def _mivs(*args, env=None, tmp_path):
    return subprocess.run([sys.executable, "-m", "mivs.cli", *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, **(env or {})}, cwd=tmp_path)


def test_the_readme_example_law_is_a_method_of_mivs_servo(tmp_path):
    out = tmp_path / "lm"
    proc = _mivs("servo", "--method", "mi-lm", "--renderer", "planar", "--max-iter", "200", "--out", str(out),
                 env={"MIVS_LAWS": str(EXAMPLE)}, tmp_path=tmp_path)
    assert proc.returncode == 0, proc.stderr
    result = json.loads((out / "result.json").read_text())
    assert result["method"] == "mi-lm" and result["config"]["method"] == "mi-lm"
    assert result["converged"], result["reason"]
    assert len(result["history"]["cost"]) == result["iterations"]
    # without MIVS_LAWS the method does not exist: one line, exit code 2
    proc = _mivs("servo", "--method", "mi-lm", "--out", str(out), tmp_path=tmp_path)
    assert proc.returncode == 2 and "invalid choice: 'mi-lm'" in proc.stderr


def test_a_module_that_cannot_be_loaded_is_named(tmp_path):
    proc = _mivs("info", env={"MIVS_LAWS": "no_such_module_of_laws"}, tmp_path=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "mivs: error: MIVS_LAWS: cannot load no_such_module_of_laws (ModuleNotFoundError: "
        "No module named 'no_such_module_of_laws')"]


def test_the_readme_shows_the_example_law_as_it_is():
    import re

    blocks = re.findall(r"```python\n(.*?)```", (EXAMPLE.parents[1] / "README.md").read_text(encoding="utf-8"),
                        flags=re.S)
    assert EXAMPLE.read_text().split('"""', 2)[2].lstrip("\n") in blocks


def test_a_registered_method_that_builds_no_law_is_named(monkeypatch):
    class NoCost:  # velocity but no cost: an AttributeError in the loop before
        def velocity(self, image):
            return np.zeros(6)

    monkeypatch.setattr(laws, "_REGISTRY", dict(laws._REGISTRY))  # the registry as it was, after the test
    laws.register("no-cost", lambda task, ref, camera: NoCost())
    laws.register("no-law", lambda task, ref, camera: 42)
    _, cam, ref = _desired()
    with pytest.raises(ValueError, match=r"method: 'no-cost' built .*, which has no cost\(image\)"):
        laws.build(TaskConfig(method="no-cost", size=(160, 120)), ref, cam)
    with pytest.raises(ValueError, match=r"method: .no-law. built 42, which has no velocity\(image\) and no cost"):
        laws.build(TaskConfig(method="no-law", size=(160, 120)), ref, cam)
