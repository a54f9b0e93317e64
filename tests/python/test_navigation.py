"""Multimodal visual-path navigation: learned over the map, replayed over the satellite image."""

import json

import cv2
import mivs
import numpy as np
import pytest
from mivs.cli import main
from mivs.navigation import NavigationConfig, learn_path, path_positions, run_navigation


def test_paths_are_resampled_at_the_spacing(tmp_path):
    line = path_positions(NavigationConfig(path="line", size=0.5, spacing=0.05))
    assert len(line) == 11 and np.allclose(np.diff(line[:, 0]), 0.05)
    square = path_positions(NavigationConfig(path="square", size=0.4, spacing=0.05))
    assert np.allclose(square[0], square[-1])
    f = tmp_path / "path.txt"
    f.write_text("0 0\n0.1 0\n0.1 0.1\n")
    assert len(path_positions(NavigationConfig(path=str(f), spacing=0.05))) == 5
    f.write_text("not a path\n")
    with pytest.raises(ValueError, match="path"):
        path_positions(NavigationConfig(path=str(f)))
    with pytest.raises(ValueError, match="path"):
        path_positions(NavigationConfig(path="zigzag"))
    f.write_text("0 0\n3 0\n")  # leaves the 2.4 m wide map at x = 1.2 m
    with pytest.raises(ValueError, match=r"path: a reference image at \(1\.25, 0\.00\) m is beyond the map "
                                         r"\(\|x\| <= 1\.20"):
        learn_path(NavigationConfig(path=str(f)), mivs.CameraIntrinsics.from_fovy(60.0, 320, 240))


@pytest.mark.parametrize(("setting", "match"), [
    (dict(method="bogus"), "method: expected one of 'mi', 'ssd', 'mi-global'"),
    (dict(renderer="gl"), "renderer: expected one of 'planar', 'mujoco'"),
    (dict(learn_texture="nope"), "learn_texture: no such file: nope"),
    (dict(texture="/no/such.png"), "texture: no such file"),
    (dict(tol_t=-1.0), "tol_t: expected a finite value > 0"),
    (dict(tol_r=0.0), "tol_r: expected a finite value > 0"),
    (dict(patience=0), "patience: expected a positive integer, got 0"),
    (dict(max_iter_per_reference=0), "max_iter_per_reference: expected a positive integer"),
    (dict(max_iter_last=2.5), "max_iter_last: expected a positive integer"),
    (dict(rest_t=-1e-5), "rest_t: expected a finite value >= 0"),
    (dict(bins=2), "bins: expected an integer in"),
    (dict(spacing=0.0), "spacing: expected a finite value > 0"),
])
def test_a_bad_navigation_setting_is_named_before_anything_runs(setting, match):
    with pytest.raises(ValueError, match=match):
        run_navigation(NavigationConfig(**setting))


def test_mi_replays_the_map_path_over_the_satellite_image_and_ssd_does_not():
    mi = run_navigation(NavigationConfig(path="line", method="mi"))
    ssd = run_navigation(NavigationConfig(path="line", method="ssd"))
    assert mi["converged"] and mi["completed_references"] == mi["references"]
    assert mi["final_error_t_m"] < 0.05 and mi["mean_path_distance_m"] < 0.05
    assert not ssd["converged"]
    assert ssd["final_error_t_m"] > 10 * mi["final_error_t_m"]


def test_navigate_cli_writes_its_outputs(tmp_path, capsys):
    rc = main(["navigate", "--path", "line", "--out", str(tmp_path)])
    assert rc == 0
    result = json.loads((tmp_path / "result.json").read_text())
    assert {"converged", "per_reference", "mean_path_distance_m", "max_path_distance_m"} <= set(result)
    assert all({"error_at_switch_t_m", "error_at_switch_r_deg"} <= set(r) for r in result["per_reference"])
    assert (tmp_path / "navigation.png").stat().st_size > 0
    assert main(["navigate", "--path", "/no/such/path.txt", "--out", str(tmp_path)]) == 2
    capsys.readouterr()
    assert main(["navigate", "--learn-texture", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err  # one line, and no "learning ..." progress before it
    assert err.startswith("mivs: error: learn_texture: no such file: nope") and err.count("\n") == 1
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((64, 64), 128, np.uint8))
    assert main(["navigate", "--learn-texture", str(tmp_path / "blank.png"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err  # the first reference refused: one line, the header not printed
    assert err.startswith("mivs: error: reference: too little texture") and err.count("\n") == 1


@pytest.mark.sim
def test_navigation_on_the_mujoco_gantry():
    pytest.importorskip("mujoco")
    s = run_navigation(NavigationConfig(path="line", renderer="mujoco"))
    assert s["converged"] and s["mean_path_distance_m"] < 0.05


def test_mi_global_registers_the_first_reference_then_follows_the_path():
    out = run_navigation(NavigationConfig(path="line", size=0.2, method="mi-global"))
    assert out["converged"] and out["completed_references"] == out["references"] == 5
    assert out["max_path_distance_m"] < 0.05
