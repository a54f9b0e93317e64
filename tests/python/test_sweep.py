"""The convergence sweep: grid, metrics, resume, workers, Ray, a killed worker."""

import json
import os
import signal

import mivs.sweep as sweep
import mivs.table as table
import mivs.tasks
import numpy as np
import pytest
from mivs.cli import main
from mivs.sweep import SweepConfig, grid_tasks, load_results, run_sweep, table_i

SMALL = SweepConfig(grid=2, rz=(0, 20), max_iter=15)


def _strip(results):
    """The records without their timings, which vary from run to run."""
    return sorted(json.dumps({k: v for k, v in r.items() if k != "timing"}, sort_keys=True) for r in results)


def test_grid_follows_the_paper_protocol():
    tasks = grid_tasks(SweepConfig(grid=3, rz=(0, 30)))
    assert len(tasks) == 2 * 27
    corners = [t for t in tasks if t["grid"] == [2.0, 2.0, 1.0] and t["rz0"] == 0.0]
    assert len(corners) == 1
    centre = [t for t in tasks if t["grid"] == [0.0, 0.0, 0.0] and t["rz0"] == 30.0][0]
    assert centre["start"] == [0.0, 0.0, -0.0, 0.0, 0.0, 30.0]
    # x = 2 m at the desired height: the camera turns by 60 degrees to look at the target
    side = [t for t in tasks if t["grid"] == [2.0, 0.0, 0.0] and t["rz0"] == 0.0][0]
    assert np.linalg.norm(side["start"][3:]) == pytest.approx(60.0, abs=0.1)


def test_grid_starts_are_look_at_start_to_the_bit():
    """grid_tasks builds its starts without look_at_start's checks and inverts the desired
    pose once; the starts must be those of the public function, bit for bit."""
    from mivs.protocol import _cross, desired_pose, look_at_start, view_centre

    cfg = SweepConfig(grid=3, rz=(0, 35), tilt=20.0)
    d = sweep.DESIRED_DISTANCE
    w_T_cd = desired_pose(d, 20.0)
    for t in grid_tasks(cfg):
        x, y, z = t["grid"]
        expected = look_at_start(d, (x, y, w_T_cd[2, 3] + z), t["rz0"], target=view_centre(w_T_cd), w_T_cd=w_T_cd)
        assert t["start"] == list(expected)
    rng = np.random.default_rng(0)
    for a, b in rng.normal(size=(200, 2, 3)) * np.array([[1.0], [1e-8]]):
        assert _cross(a, b).tobytes() == np.cross(a, b).tobytes()


@pytest.mark.parametrize("grid", ["5", float("nan"), 2.5, True])
def test_a_grid_size_that_is_not_a_whole_number_is_named(grid):
    with pytest.raises(ValueError, match="grid: expected 1 to 101 points per axis"):
        SweepConfig(grid=grid).validate()


@pytest.mark.parametrize(("setting", "message"), [
    (dict(rz=(10.5, 10.7)), None), (dict(rz=(0, -0.0)), "rz: expected distinct angles"),
    (dict(rz=(float("nan"),)), r"rz: expected one or more angles in \[-180, 180\]"), (dict(rz=(200,)), "rz: expected"),
    (dict(rz=()), "rz: expected one or more"), (dict(rz=30), "rz: expected"), (dict(rz=("a",)), "rz: expected"),
    (dict(rz="0,10"), "rz: expected"), (dict(size=160), r"size: expected \(width, height\)"),
    (dict(size=(4, 3)), "size: expected WxH with W, H >= 8"), (dict(max_iter=True), "max_iter: expected a positive"),
    (dict(max_iter=0), "max_iter"), (dict(sample=2.5), "sample: expected a positive integer"),
    (dict(stall_window=-1), r"stall_window: expected an integer >= 0"), (dict(stall_window="100"), "stall_window"),
    (dict(extent_z=1.2), r"extent_z: the grid's lowest cameras would be at -0.045 m, not above the plane"),
    (dict(extent_xy=-1.0), "extent_xy: expected a finite value > 0"), (dict(extent_z=float("inf")), "extent_z"),
    (dict(seed=-1, sample=3), "seed: expected an integer >= 0")])
def test_a_bad_grid_setting_is_named_and_every_task_has_its_own_id(setting, message):
    cfg = SweepConfig(grid=2, **setting)
    if message:
        with pytest.raises(ValueError, match=message):
            cfg.validate()
        with pytest.raises(ValueError, match=message):
            grid_tasks(cfg)  # not only through run_sweep, which validates first
        return
    ids = [t["id"] for t in grid_tasks(cfg)]
    assert len(set(ids)) == len(ids) == 16 and ids[0] == "rz10.5_0_0_0" and ids[8] == "rz10.7_0_0_0"


def test_the_wilson_interval_refuses_more_successes_than_trials():
    assert all(np.isnan(table.wilson(0, 0)))  # no trials
    with pytest.raises(ValueError, match="wilson: expected integers 0 <= k <= n, got k = 3, n = 2"):
        table.wilson(3, 2)
    with pytest.raises(ValueError, match="wilson: expected integers 0 <= k <= n, got k = 1.5, n = 5"):
        table.wilson(1.5, 5)


@pytest.mark.parametrize("results", [[{}], "abc", [{"rz0": "10"}], [None]])
def test_table_i_names_what_is_not_a_sweep_record(results):  # a KeyError or TypeError from deep inside
    with pytest.raises(ValueError, match="results: record 0 is not a sweep record"):
        table.table_i(results)
    assert table.table_i([]) == []


@pytest.mark.parametrize(("setting", "message"), [
    (dict(extra={"zz": 1}), r"extra: \['zz'\] are not TaskConfig fields"),
    (dict(extra={"method": "ssd"}), r"extra: \['method'\] are set by the sweep"),
    (dict(extra=[("gain", 5.0)]), "extra: expected a dict of TaskConfig fields"),
    (dict(extra={"gain": -1.0}), "gain: expected a finite value > 0"),
    (dict(extra={"law_options": {"zz": 1}}), r"law_options: \['zz'\] are not options of the MI law"),
    (dict(texture="/no/such/texture.png"), "texture: no such file")])
def test_a_sweep_checks_its_tasks_before_it_runs_any(tmp_path, setting, message):
    # each of these ran, and wrote a record per task with an error as its reason (or a TypeError)
    with pytest.raises(ValueError, match=message):
        run_sweep(SweepConfig(grid=1, rz=(0,), max_iter=2, **setting), tmp_path / "sweep")
    assert not (tmp_path / "sweep" / "results.jsonl").exists()


def test_a_sweep_into_a_file_is_refused(tmp_path):
    (tmp_path / "taken").write_text("")
    with pytest.raises(ValueError, match="out_dir: cannot make the folder .*taken: a file is in the way"):
        run_sweep(SweepConfig(grid=1, max_iter=1), tmp_path / "taken")


def test_table_metrics_on_hand_made_records():
    recs = [
        {"id": "a", "rz0": 0.0, "iterations": 5, "initial_error_t_m": 1.0, "final_error_t_m": 1e-4,
         "final_error_r_deg": 0.01, "path_length_m": 1.2, "geodesic_integral_m2": 0.1},
        {"id": "b", "rz0": 0.0, "iterations": 5, "initial_error_t_m": 1.0, "final_error_t_m": 5e-3,
         "final_error_r_deg": 0.5, "path_length_m": 3.0, "geodesic_integral_m2": 0.9},
        {"id": "c", "rz0": 0.0, "iterations": 0, "converged": False, "reason": "invalid start"},
        {"id": "d", "rz0": 0.0, "iterations": 5, "initial_error_t_m": 1.0, "final_error_t_m": 2.0,
         "final_error_r_deg": 50.0, "path_length_m": 5.0, "geodesic_integral_m2": 2.0},
    ]
    (row,) = table_i(recs)
    assert row["convergence_pct"] == 25.0  # only a is under 1 mm and 0.1 deg
    assert row["convergence_loose_pct"] == 50.0  # a and b under 1 cm and 1 deg
    assert row["convergence_tenth_pct"] == 50.0
    assert row["path_length_m"] == 1.2 and row["geodesic_integral_m2"] == 0.1
    assert row["paper_convergence_pct"] == 26.7


def test_undefined_values_are_null_in_the_json_empty_in_the_csv_a_dash_in_the_markdown(tmp_path):
    """A row with no converged run, no paper figure (rz0 = 5) and no hull: NaN in the rows,
    which the files must not write as NaN (not JSON: jq, JavaScript and R refuse it)."""
    import csv

    recs = [{"id": "a", "rz0": 5.0, "iterations": 5, "initial_error_t_m": 1.0, "final_error_t_m": 2.0,
             "final_error_r_deg": 50.0, "path_length_m": 5.0, "geodesic_integral_m2": 2.0}]
    rows = table_i(recs)
    assert np.isnan(rows[0]["path_length_m"]) and np.isnan(rows[0]["paper_convergence_pct"])
    table.write_tables(rows, tmp_path)
    text = (tmp_path / "table_i.json").read_text()
    assert "NaN" not in text
    (row,) = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in table_i.json"))
    assert row["path_length_m"] is None and row["hull_volume_m3"] is None and row["paper_convergence_pct"] is None
    assert row["convergence_pct"] == 0.0 and row["tasks"] == 1  # the defined values as they were
    with (tmp_path / "table_i.csv").open() as f:
        (line,) = list(csv.DictReader(f))
    assert line["path_length_m"] == "" and line["convergence_pct"] == "0.0"
    md = (tmp_path / "table_i.md").read_text().splitlines()[2]
    assert "nan" not in md.lower() and md.startswith("| 5 | 1 | 0.0 (–) | 0.0-79.3 |"), md


@pytest.mark.parametrize("workers", [1, 2])
def test_a_reference_the_law_refuses_is_refused_once_before_the_tasks(workers, tmp_path):
    """The desired image is every task's: a sweep on a blank texture is a ValueError, not a
    table of tasks that each recorded the same error."""
    import cv2

    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((64, 64), 128, np.uint8))
    with pytest.raises(ValueError, match="reference: too little texture"):
        run_sweep(SweepConfig(grid=2, rz=(0,), texture=str(blank), max_iter=5), tmp_path / "out", workers=workers)
    assert not (tmp_path / "out" / "results.jsonl").exists()


def test_small_sweep_end_to_end_and_identical_for_1_and_2_workers(tmp_path):
    one = run_sweep(SMALL, tmp_path / "one", workers=1)
    two = run_sweep(SMALL, tmp_path / "two", workers=2)
    assert len(one["results"]) == 16
    assert _strip(one["results"]) == _strip(two["results"])
    for name in ("results.jsonl", "table_i.md", "table_i.csv", "table_i.json", "sweep.json"):
        assert (tmp_path / "one" / name).stat().st_size > 0
    assert [r["rz0_deg"] for r in one["table"]] == [0.0, 20.0]


def test_resume_skips_finished_tasks_and_repairs_a_corrupt_file(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    tasks = grid_tasks(SMALL)
    kept = {"id": tasks[0]["id"], "rz0": tasks[0]["rz0"], "grid": tasks[0]["grid"], "start": tasks[0]["start"],
            "converged": False, "reason": "sentinel from an earlier run", "iterations": 0}
    (out / "results.jsonl").write_text(json.dumps(kept) + "\n" + '{"id": "rz0_0_0_1", "conv')  # cut mid-write
    res = run_sweep(SMALL, out, workers=1)
    assert res["bad_lines"] == ["line 2: JSONDecodeError"]
    by_id = {r["id"]: r for r in res["results"]}
    assert by_id[tasks[0]["id"]]["reason"] == "sentinel from an earlier run"  # not recomputed
    good, bad = load_results(out / "results.jsonl")
    assert not bad and len(good) == len(tasks)


def test_gzipped_records_load_as_the_plain_ones(tmp_path):
    """The records kept in benchmarks/results/ are gzipped; the benchmarks read them with load_results."""
    import gzip

    lines = json.dumps({"id": "a", "reason": "x"}) + "\n\n" + json.dumps({"id": "b"}) + "\n" + '{"id": "c", "co'
    (tmp_path / "r.jsonl").write_text(lines)
    (tmp_path / "r.jsonl.gz").write_bytes(gzip.compress(lines.encode()))
    plain = load_results(tmp_path / "r.jsonl")
    assert load_results(tmp_path / "r.jsonl.gz") == plain
    assert sorted(plain[0]) == ["a", "b"] and plain[1] == ["line 4: JSONDecodeError"]


def test_a_task_that_cannot_run_is_a_record_with_its_reason(monkeypatch):
    cfg = SweepConfig(grid=2, max_iter=5)
    task = grid_tasks(cfg)[0]
    # a start that looks away from the target sees nothing of the desired view
    away = {**task, "start": [0.0, 0.0, 0.0, 0.0, 170.0, 0.0]}
    record = sweep.run_one(cfg, away)
    assert not record["converged"] and record["iterations"] == 0
    assert record["reason"].startswith("invalid start: start: the desired view is not visible")

    def broken_scene(*args, **kwargs):
        raise ValueError("no scene")

    monkeypatch.setattr(mivs.tasks, "task_scene", broken_scene)
    record = sweep.run_one(cfg, task)
    assert record["reason"] == "error during the task: no scene" and record["iterations"] == 0


def test_a_killed_worker_loses_nothing(tmp_path, monkeypatch):
    """SIGKILL one worker in the middle: its task is run again, every other result is kept."""
    marker = tmp_path / "killed"
    original = sweep.run_one
    victim = grid_tasks(SMALL)[5]["id"]

    def run_one(cfg, task):
        if task["id"] == victim and not marker.exists():
            marker.write_text("")
            os.kill(os.getpid(), signal.SIGKILL)
        return original(cfg, task)

    monkeypatch.setattr(sweep, "run_one", run_one)
    res = run_sweep(SMALL, tmp_path / "sweep", workers=2)
    assert marker.exists()
    assert len(res["results"]) == 16
    assert all(r["reason"] != "worker died twice" for r in res["results"])
    monkeypatch.setattr(sweep, "run_one", original)
    clean = run_sweep(SMALL, tmp_path / "clean", workers=1)
    assert _strip(res["results"]) == _strip(clean["results"])


# Ray before 2.56 (the lower bound is 2.34) leaves a file of its own open when ray.init starts a
# local instance; Python reports it when the file is collected, outside any call of ours.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_ray_backend_gives_the_same_results(tmp_path):
    pytest.importorskip("ray")
    cfg = SweepConfig(grid=2, rz=(0,), max_iter=10)
    local = run_sweep(cfg, tmp_path / "local", workers=1)
    remote = run_sweep(cfg, tmp_path / "ray", backend="ray")
    assert _strip(local["results"]) == _strip(remote["results"])


def test_a_ray_cluster_that_cannot_be_reached_is_named(tmp_path, monkeypatch):
    import socket

    ray = pytest.importorskip("ray")
    cfg = SweepConfig(grid=1, rz=(0,), max_iter=1)
    with socket.socket() as closed:  # a port where nothing listens: ray.init would retry it for minutes
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]
    with pytest.raises(ValueError, match=f"address: no Ray cluster answers at '127.0.0.1:{port}'"):
        run_sweep(cfg, tmp_path, backend="ray", address=f"127.0.0.1:{port}")
    with pytest.raises(ValueError, match="address: no Ray cluster answers at 'head-node'"):  # no port
        run_sweep(cfg, tmp_path, backend="ray", address="head-node")

    def init(**kw):  # what ray.init raises where something answers that is no Ray cluster
        raise ConnectionError(f"Failed to connect to Ray cluster at {kw['address']}")

    monkeypatch.setattr(ray, "init", init)
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        address = f"127.0.0.1:{server.getsockname()[1]}"
        with pytest.raises(ValueError, match=f"address: Failed to connect to Ray cluster at {address}"):
            run_sweep(cfg, tmp_path, backend="ray", address=address)


def test_sweep_cli(tmp_path, capsys):
    rc = main(["sweep", "--grid", "2", "--rz", "0", "--max-iter", "10", "--workers", "1", "--out", str(tmp_path)])
    assert rc == 0
    assert (tmp_path / "fig9.png").stat().st_size > 0
    assert "| 0 | 8 |" in capsys.readouterr().out
    assert main(["sweep", "--rz", "zero", "--out", str(tmp_path)]) == 2
    assert main(["sweep", "--grid", "0", "--out", str(tmp_path)]) == 2
    assert main(["sweep", "--rz", "0,0", "--out", str(tmp_path)]) == 2
    assert main(["sweep", "--sample", "3", "--seed", "-1", "--out", str(tmp_path)]) == 2


def test_convergence_hull_of_known_shapes():
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-0.5, 0.5)], dtype=float)
    hull = table.convergence_hull(np.vstack([cube, [[0.0, 0.0, 0.0]]]))  # an inner point changes nothing
    assert hull.volume == pytest.approx(4.0)
    assert table.convergence_hull(cube[:3]) is None  # too few points
    assert table.convergence_hull(cube[cube[:, 2] > 0]) is None  # all in one plane
    recs = [{"id": str(k), "rz0": 0.0, "grid": list(p), "iterations": 5, "initial_error_t_m": 1.0,
             "final_error_t_m": 1e-5, "final_error_r_deg": 1e-3, "path_length_m": 1.0, "geodesic_integral_m2": 0.1}
            for k, p in enumerate(cube)]
    (row,) = table_i(recs)
    assert row["hull_volume_m3"] == pytest.approx(4.0)
    assert row["hull_radius_m"] == pytest.approx((3.0 / np.pi) ** (1 / 3))  # the sphere of the same volume
    assert row["iterations"] == 5.0


def test_run_order_interleaves_rz0_and_a_stopped_sweep_is_an_unbiased_prefix():
    cfg = SweepConfig(grid=21, rz=(0.0, 10.0), sample=40, seed=3)
    tasks = grid_tasks(cfg)
    order = sweep.run_order(tasks, cfg.seed)
    assert sorted(t["id"] for t in order) == sorted(t["id"] for t in tasks)
    assert [t["rz0"] for t in order[:4]] == [0.0, 10.0, 0.0, 10.0]  # each rz0 advances in turn
    assert [t["id"] for t in order] != [t["id"] for t in tasks]  # not the grid's order
    # the order is a property of the whole task list, not of what is left to do
    assert [t["id"] for t in sweep.run_order(tasks, cfg.seed)] == [t["id"] for t in order]
    # a sweep stopped with the first 10 of the order done, plus one task out of order
    done = {t["id"]: {"id": t["id"], "rz0": t["rz0"]} for t in order[:10]}
    stray = order[30]
    done[stray["id"]] = {"id": stray["id"], "rz0": stray["rz0"]}
    prefix = sweep.completed_prefix(done, tasks, cfg.seed)
    assert {r["id"] for r in prefix} == {t["id"] for t in order[:10]}  # the stray one is left out
