"""The command line: outputs of a run, and one line + exit code 2 for bad arguments."""

import json
import platform
import subprocess
import sys

import mivs
import pytest
from mivs._machine import cpu_description
from mivs.cli import main

RESULT_KEYS = {
    "converged", "reason", "iterations", "initial_error_t_m", "initial_error_r_deg", "final_error_t_m",
    "final_error_r_deg", "path_length_m", "geodesic_integral_m2", "ms_per_iteration_render",
    "ms_per_iteration_kernel",
}


def test_servo_planar_writes_its_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["servo", "--renderer", "planar", "--max-iter", "60", "--out", str(out), "--video"])
    assert rc == 0
    result = json.loads((out / "result.json").read_text())
    assert RESULT_KEYS <= set(result)
    assert result["converged"] and result["final_error_t_m"] < 1e-3
    for name in ("errors.png", "desired.png", "initial.png", "final.png", "error_initial.png",
                 "error_final.png", "video.mp4"):
        assert (out / name).stat().st_size > 0, name
    assert "converged" in capsys.readouterr().out


@pytest.mark.sim
def test_demo_runs_the_nominal_task_in_mujoco(tmp_path):
    pytest.importorskip("mujoco")
    rc = main(["demo", "--out", str(tmp_path), "--max-iter", "200"])
    assert rc == 0
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["converged"], result["reason"]
    assert result["config"]["renderer"] == "mujoco"


def test_a_diverging_task_is_a_result_not_an_error(tmp_path):
    rc = main(["servo", "--renderer", "planar", "--start", "0.35 0.3 0.2 -15 20 40", "--max-iter", "20",
               "--out", str(tmp_path)])
    assert rc == 0
    result = json.loads((tmp_path / "result.json").read_text())
    assert not result["converged"] and result["reason"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["servo", "--method", "newton"], "method"),
        (["servo", "--perturb", "rain"], "perturb"),
        (["servo", "--renderer", "raytracer"], "renderer"),
        (["servo", "--start", "1 2 3"], "start"),
        (["servo", "--start", "a b c d e f"], "start"),
        (["servo", "--texture", "/no/such/file.png", "--renderer", "planar"], "texture"),
        (["servo", "--reference-texture", "/no/map.png", "--renderer", "planar"], "reference_texture: no such file"),
        (["servo", "--texture", __file__, "--renderer", "planar"], "texture"),
        (["servo", "--texture", "kitten", "--renderer", "planar"], "camera, coffee, astronaut"),
        (["servo", "--start", "5 0 0 0 0 0", "--renderer", "planar"], "not visible"),
        (["servo", "--renderer", "planar", "--perturb", "lights"], "renderer"),
        (["servo", "--max-iter", "0", "--renderer", "planar"], "max_iter"),
        (["servo", "--gain", "-1", "--renderer", "planar"], "gain"),
        (["servo", "--out", "/proc/forbidden", "--renderer", "planar", "--max-iter", "1"], "out"),
        (["servo", "--tilt", "80", "--renderer", "planar"], "tilt"),
        (["servo", "--seed", "-2", "--renderer", "planar"], "seed: expected an integer >= 0"),
        (["sweep", "--tilt", "-70", "--grid", "1"], "tilt"),
        (["sweep", "--stall", "-1", "--grid", "1"], "stall"),
        (["sweep", "--size", "320by240", "--grid", "1"], "size"),
        (["sweep", "--size", "4x4", "--grid", "1"], "size"),
        (["sweep", "--size", "8x8", "--grid", "1"], "reference: too little texture"),  # once, not in every task
        (["servo", "--prefilter-sigma", "1e9", "--renderer", "planar"], "prefilter_sigma: no pixel left"),
        (["compare", "--prefilter-sigma", "1e9", "--renderer", "planar"], "prefilter_sigma: no pixel left"),
        (["servo", "--bins", "3", "--renderer", "planar"], "bins"),
        (["servo", "--prefilter-sigma", "-1", "--renderer", "planar"], "prefilter_sigma"),
        (["servo", "--method", "ssd", "--hessian", "current", "--renderer", "planar"], "law_options"),
        (["servo", "--hessian", "newton"], "invalid choice"),
        (["servo", "--method", "ssd", "--pyramid", "--renderer", "planar"], "law_options"),
        (["servo", "--as-printed", "--pyramid", "--renderer", "planar"], "no coarse levels to halve"),
        (["sweep", "--bins", "300", "--grid", "1"], "bins"),
        (["sweep", "--backend", "ray", "--address", "127.0.0.1:1", "--grid", "1"], "address: no Ray cluster answers"),
        (["fly"], "invalid choice"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_code_2(args, needle, tmp_path):
    if "--out" not in args:
        args = [*args, "--out", str(tmp_path)]
    proc = subprocess.run([sys.executable, "-m", "mivs.cli", *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]


def test_mivs_alone_lists_the_commands(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    for command in ("demo", "servo", "compare", "sweep", "navigate", "figures", "info"):
        assert command in out


def test_version_prints_the_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out == f"mivs {mivs.__version__}\n"


def test_info_names_the_version_and_the_kernel_path(capsys):
    import mivs
    from mivs import _core

    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert f"mivs {mivs.__version__}" in out
    assert f"kernel path: {_core.PATH}" in out
    assert "MUJOCO_GL=" in out and "threads:" in out
    assert f"CPU: {cpu_description()}\n" in out


# two processors of /proc/cpuinfo as a Zen 5 EPYC virtual machine gives them (fields shortened)
CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 26
model\t\t: 2
model name\t: AMD EPYC
flags\t\t: fpu avx2 avx512f

processor\t: 1
vendor_id\t: AuthenticAMD
cpu family\t: 25
model\t\t: 1
model name\t: AMD EPYC 7B13
"""


def test_the_cpu_is_named_with_its_family_and_model():
    # "AMD EPYC" alone is a Zen 3 without AVX-512 and a Zen 5 with it: the numbers tell them apart
    assert cpu_description(CPUINFO) == "AMD EPYC (family 26, model 2)"
    assert cpu_description("model name\t: Some ARM core\n") == "Some ARM core"
    assert cpu_description("") == (platform.processor() or platform.machine() or "unknown CPU")


def test_the_kernel_options_reach_the_law_and_the_result(tmp_path):
    out = tmp_path / "run"
    rc = main(["servo", "--renderer", "planar", "--max-iter", "3", "--bins", "16", "--hessian", "current",
               "--prefilter-sigma", "1.5", "--pyramid", "--out", str(out)])
    assert rc == 0
    config = json.loads((out / "result.json").read_text())["config"]
    assert config["bins"] == 16
    assert config["law_options"] == {"prefilter_sigma": 1.5, "hessian": "current", "pyramid": True}
    # the defaults leave the configuration as it was: no law options recorded
    rc = main(["servo", "--renderer", "planar", "--max-iter", "1", "--out", str(tmp_path / "plain")])
    assert json.loads((tmp_path / "plain" / "result.json").read_text())["config"]["law_options"] == {}


def test_run_to_writes_what_mivs_servo_writes(tmp_path):
    from mivs.report import run_to
    from mivs.tasks import PAPER_TASKS, TaskConfig, task_stop

    assert main(["servo", "--renderer", "planar", "--max-iter", "30", "--out", str(tmp_path / "cli")]) == 0
    run_to(TaskConfig(renderer="planar", start=PAPER_TASKS["nominal"], stop=task_stop(max_iter=30)),
           tmp_path / "lib")
    assert sorted(p.name for p in (tmp_path / "cli").iterdir()) == sorted(p.name for p in (tmp_path / "lib").iterdir())

    def untimed(d):
        r = json.loads((tmp_path / d / "result.json").read_text())
        return {k: v for k, v in r.items() if not k.startswith("ms_per_iteration")}

    assert untimed("cli") == untimed("lib")


def _close(a, b, path="result"):
    """a == b, floats to 1e-6 relative or 1e-9 absolute: the instruction-set paths round
    differently (FMA, sums in lanes), which moves values that are nearly zero at convergence
    (errors of 1e-10 m and deg, velocities) by about 1e-11; any change of the law moves the
    trajectory by orders of magnitude more, and every count and reason must be equal."""
    if isinstance(a, dict):
        assert set(a) == set(b), (path, set(a) ^ set(b))
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert b == pytest.approx(a, rel=1e-6, abs=1e-9), path
    else:
        assert a == b, path


@pytest.mark.parametrize("method", ["mi", "ssd"])
def test_mivs_servo_reproduces_the_golden_run(method, tmp_path):
    """result.json of `mivs servo --renderer planar --max-iter 60` as written on the AVX2 path
    since the planar renderer gives the same images whatever OpenCV's thread count (timings
    aside): a redesign changes no result."""
    from pathlib import Path

    golden = json.loads((Path(__file__).parents[1] / "data" / "golden" / f"servo_planar_{method}.json").read_text())
    assert main(["servo", "--method", method, "--renderer", "planar", "--max-iter", "60", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "result.json").read_text())
    _close(golden, {k: v for k, v in result.items() if not k.startswith("ms_per_iteration")})
