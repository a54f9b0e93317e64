"""The tools over a sweep's records (benchmarks/full_grid.py, table_i_records.py,
sweep_recheck.py): new records become the next part, a task whose outcome changed is
refused, Table I and the re-check take the completed run-order prefix."""

import gzip
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from mivs.sweep import STRICT, SweepConfig, grid_tasks, meets, run_order

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import full_grid  # noqa: E402
import sweep_recheck  # noqa: E402
import table_i_records  # noqa: E402


def _record(task, converged=True):
    error = 1e-5 if converged else 0.3
    return {"id": task["id"], "rz0": task["rz0"], "grid": task["grid"], "start": task["start"],
            "converged": converged, "reason": "at rest within tolerance" if converged else "iteration limit",
            "iterations": 100, "final_error_t_m": error, "final_error_r_deg": error,
            "initial_error_t_m": 1.0, "initial_error_r_deg": 10.0, "path_length_m": 1.2,
            "geodesic_integral_m2": 0.1, "initial_visible_fraction": 1.0, "timing": {"task_s": 1.8}}


def _write(path, records, gz=False):
    text = "".join(json.dumps(r) + "\n" for r in records)
    path.write_bytes(gzip.compress(text.encode())) if gz else path.write_text(text)


ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"


def _readme_row(prefix: str, doc: str = "README.md") -> list[float]:
    """The six convergence rates (%) of the Table I row of ``doc`` that starts with ``prefix``."""
    lines = (ROOT / doc).read_text().splitlines()
    row = next(line for line in lines if line.startswith(prefix))
    return [float(cell.strip(" *%")) for cell in row.split("|")[2:-1]]


@pytest.fixture
def grid3():
    """The first 3 x 6 tasks of a 3^3 grid's run order (three at each rz0)."""
    return run_order(grid_tasks(SweepConfig(grid=3)), 0)[:18]


def test_new_records_become_the_next_part_and_a_changed_outcome_is_refused(tmp_path, grid3, monkeypatch, capsys):
    tables = []
    monkeypatch.setattr(full_grid, "table_i_main", tables.append)
    parts, out = tmp_path / "parts", tmp_path / "out"
    parts.mkdir()
    _write(parts / "part-01.jsonl.gz", [_record(t) for t in grid3[:6]], gz=True)

    full_grid.main(["--hours", "0", "--out", str(out), "--parts", str(parts)])  # OUT made from the parts
    assert sorted(full_grid.load_results(out / "results.jsonl")[0]) == sorted(t["id"] for t in grid3[:6])
    assert not (parts / "part-02.jsonl.gz").exists()  # nothing new: no part

    with (out / "results.jsonl").open("a") as f:  # what a sweep adds, and a line cut by its stop
        f.write("".join(json.dumps(_record(t, converged=False)) + "\n" for t in grid3[6:10]) + '{"id": "rz0_')
    full_grid.main(["--hours", "0", "--out", str(out), "--parts", str(parts)])
    new, bad = full_grid.load_results(parts / "part-02.jsonl.gz")
    assert sorted(new) == sorted(t["id"] for t in grid3[6:10]) and not bad
    info = json.loads((parts / "part-02.json").read_text())
    assert info["records"] == 4 and info["worker_hours"] == round(4 * 1.8 / 3600, 2)
    assert info["kernel_path"] == full_grid._core.PATH and info["command"].startswith("mivs sweep --grid 21")
    assert tables[-1] == [str(parts / "part-01.jsonl.gz"), str(parts / "part-02.jsonl.gz"), "--sample", "0"]
    assert "10 of 55566 tasks recorded" in capsys.readouterr().out

    changed = _record(grid3[0], converged=False)  # a task of part 01 that now fails
    with (out / "results.jsonl").open("a") as f:
        f.write("\n" + json.dumps(changed) + "\n")
    with pytest.raises(SystemExit, match="1 tasks .* have another outcome than in the parts"):
        full_grid.main(["--hours", "0", "--out", str(out), "--parts", str(parts)])
    assert not (parts / "part-03.jsonl.gz").exists()


def test_table_i_is_taken_on_the_completed_prefix_of_the_parts(tmp_path, grid3, capsys):
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl.gz"
    _write(a, [_record(t) for t in grid3[:6]])  # the first task at each rz0: converged
    # the second at each rz0 failed; of the third, only rz0 0's done: rz0 0 has 3 in its prefix
    failed = [{**_record(t, converged=False), "iterations": 400, "timing": {"task_s": 5.4}} for t in grid3[6:13]]
    _write(b, failed + [_record(grid3[0])], gz=True)
    table_i_records.main([str(a), str(b), "--grid", "3", "--sample", "0"])
    table, endings, work = capsys.readouterr().out.split("\n\n")
    rows = [line.split(" | ") for line in table.splitlines()[2:]]
    assert [(r[0], r[1], r[2].split()[0]) for r in rows] == [
        ("| 0", "3", "33.3"), ("| 10", "2", "50.0"), ("| 20", "2", "50.0"), ("| 30", "2", "50.0"),
        ("| 40", "2", "50.0"), ("| 50", "2", "50.0")]
    # how they ended: converged, or the iteration limit ("still moving"); rz0 0: 1 of 3 converged
    assert endings.splitlines()[0].startswith("| rz0 | starts | converged % | still moving % |")
    assert endings.splitlines()[2] == "| 0 | 3 | 33.3 | 66.7 | 0.0 | 0.0 | 0.0 | 0.0 | 0.0 |"
    assert endings.splitlines()[3] == "| 10 | 2 | 50.0 | 50.0 | 0.0 | 0.0 | 0.0 | 0.0 | 0.0 |"
    # where the work went: 6 converged runs of 1.8 s and 100 iterations, 7 of 5.4 s and 400
    assert work.splitlines()[0] == "work by ending (13 timed runs, 0.01 worker-hours, 3400 iterations):"
    assert work.splitlines()[3:] == ["| converged | 46.2 | 0.00 | 22.2 | 17.6 | 100 |",
                                     "| still moving | 53.8 | 0.01 | 77.8 | 82.4 | 400 |"]

    other = tmp_path / "other.jsonl"  # another sweep of the grid: two of the same tasks, one ended otherwise
    _write(other, [_record(grid3[0], converged=False), _record(grid3[1]), _record(grid3[17])])
    table_i_records.main([str(a), str(b), "--grid", "3", "--sample", "0", "--against", str(other)])
    assert capsys.readouterr().out.splitlines()[-1] == (
        "against: 2 tasks in both; converged (strict) in both 1, here only 1, there only 0: the same outcome on "
        "1 (50.0 %), the same ending on 1 (50.0 %)")

    _write(b, [_record(grid3[0], converged=False)], gz=True)
    with pytest.raises(SystemExit, match="another outcome than in an earlier file"):
        table_i_records.main([str(a), str(b), "--grid", "3", "--sample", "0"])
    with pytest.raises(SystemExit, match="no task of the sweep's run order is done"):
        table_i_records.main([str(a), "--grid", "5", "--sample", "0"])


def test_the_recheck_reruns_the_first_tasks_of_the_run_order_and_names_each_changed_one(tmp_path, grid3,
                                                                                         monkeypatch, capsys):
    records = tmp_path / "r.jsonl"
    _write(records, [_record(t) for t in reversed(grid3)])  # the file's order is not the run order
    ran = []

    def run_one(cfg, task):  # today's code: one task now fails
        ran.append(task["id"])
        return _record(task, converged=task["id"] != grid3[7]["id"])

    monkeypatch.setattr(sweep_recheck, "run_one", run_one)
    monkeypatch.setattr(sweep_recheck, "ProcessPoolExecutor", ThreadPoolExecutor)
    sweep_recheck.main([str(records), "--first", "2", "--grid", "3", "--sample", "0", "--workers", "1"])
    assert ran == [t["id"] for rz in range(6) for t in (grid3[rz], grid3[6 + rz])]
    out = capsys.readouterr().out
    assert "strict outcome equal on 11, stop reason equal on 11" in out
    assert f"{grid3[7]['id']}: at rest within tolerance -> iteration limit" in out
    with pytest.raises(SystemExit, match="hold the first 3 tasks of the run order, not 4"):
        sweep_recheck.main([str(records), "--first", "4", "--grid", "3", "--sample", "0"])


def _assert_complete_with_readme_row(records: dict, cfg: SweepConfig, per_rz: int, prefix: str,
                                     doc: str = "README.md") -> None:
    """The records hold each task of cfg's sweep once, with the start grid_tasks makes today,
    per_rz at each rz0, and their strict convergence rates (as table_i_records prints them)
    are the README row that starts with ``prefix``."""
    tasks = {t["id"]: t for t in grid_tasks(cfg)}
    assert records.keys() == tasks.keys()
    assert all(r["start"] == tasks[tid]["start"] for tid, r in records.items())
    rates = []
    for rz in (0.0, 10.0, 20.0, 30.0, 40.0, 50.0):
        at = [r for r in records.values() if r["rz0"] == rz]
        assert len(at) == per_rz
        rates.append(float(f"{100.0 * sum(meets(r, STRICT) for r in at) / len(at):.1f}"))
    assert rates == _readme_row(prefix, doc)


def test_the_recorded_whole_grid_is_complete_and_gives_the_readme_row():
    """The committed parts hold every task of the 21-point grid once, with the starts that
    grid_tasks makes today, and their Table I is the README's whole-grid row."""
    parts = sorted((RESULTS / "sweep_mi_grid21_160x120").glob("part-*.jsonl.gz"))
    _assert_complete_with_readme_row(table_i_records.load_parts(parts), SweepConfig(grid=21), 9261,
                                     "| `mi`, the whole grid")


@pytest.mark.parametrize("method", ["mi", "mi-global", "mi-hybrid", "ssd"])
def test_the_recorded_table_i_samples_are_complete_and_give_the_readme_rows(method):
    """The committed records of the 320x240 Table I sample (400 seeded starts per rz0) hold
    each of its tasks once, with the starts grid_tasks makes today, and give the README's row."""
    records = table_i_records.load_parts([RESULTS / f"sweep_{method}_grid21_sample400_seed0.jsonl.gz"])
    _assert_complete_with_readme_row(records, SweepConfig(grid=21, sample=400, seed=0), 400,
                                     f"| `{method}` (400 starts each)")


@pytest.mark.parametrize(("name", "sample", "prefix"), [
    ("mi_grid21_sample185_160x120", 185, "| `mi`, 185 starts each"),
    ("mi-pyramid_grid21_sample185_160x120", 185, "| `mi --pyramid`, 185 starts each"),
    ("mi_grid21_sample400", 400, "| `mi`, 400 starts each"),
    ("mi-pyramid_grid21_sample400", 400, "| `mi --pyramid`, 400 starts each")])
def test_the_recorded_samples_with_and_without_the_pyramid_give_the_rows_of_results_md(name, sample, prefix):
    records = table_i_records.load_parts([RESULTS / f"sweep_{name}_seed0.jsonl.gz"])
    _assert_complete_with_readme_row(records, SweepConfig(grid=21, sample=sample, seed=0), sample, prefix,
                                     "docs/results.md")


def test_the_cluster_simulation_hands_tasks_to_the_first_free_worker():
    """bench_ray's simulation behind the cluster sizes of docs/performance.md."""
    import bench_ray
    import numpy as np

    assert bench_ray.simulate(np.ones(4), 2, 0.0) == 2.0
    assert bench_ray.simulate(np.array([5.0, 1.0, 1.0, 1.0]), 2, 0.0) == 5.0  # the long task bounds it
    assert bench_ray.simulate(np.array([1.0, 1.0, 5.0]), 2, 0.0) == 6.0  # handed out in order
    assert bench_ray.simulate(np.ones(4), 2, 0.5) == 3.0  # the overhead per task
    durations = np.random.default_rng(0).exponential(2.0, 500)
    w = bench_ray.smallest_cluster(durations, 60.0, 0.0)
    assert bench_ray.simulate(durations, w, 0.0) <= 60.0 < bench_ray.simulate(durations, w - 1, 0.0)
    assert bench_ray.smallest_cluster(np.array([70.0]), 60.0, 0.0) is None  # a task longer than the budget


def test_the_reach_benchmark_compares_a_run_with_earlier_records_case_by_case(tmp_path):
    import reach

    def case(texture, start, mode="converged", iterations=50):
        ok = mode == "converged"
        return {"method": "mi", "texture": texture, "start": start, "strict": ok, "converged": ok, "mode": mode,
                "reason": "at rest within tolerance" if ok else "iteration limit", "iterations": iterations}

    earlier = [case("coffee", "x 0.1"), case("coffee", "x 0.2"), case("brick", "x 0.1")]
    _write(tmp_path / "r.jsonl.gz", earlier, gz=True)
    assert reach.read_records(tmp_path / "r.jsonl.gz") == earlier
    now = [case("coffee", "x 0.1"), case("coffee", "x 0.2", iterations=51),
           case("brick", "x 0.1", mode="still moving"), case("moon", "x 0.1")]
    lines = reach.compare_runs(now, earlier)
    assert lines[0] == "against: 3 cases in both; the same ending on 2, the same iteration count on 2"
    assert lines[1:] == ["  mi brick x 0.1: converged (at rest within tolerance) before, "
                         "still moving (iteration limit) now"]
    assert reach.compare_runs(now, []) == ["against: no case in both"]


def test_the_reach_benchmark_names_a_missing_against_file_before_any_case_runs(tmp_path):
    import reach

    with pytest.raises(SystemExit, match="--against: no such file: .*nothing.jsonl.gz"):
        reach.main(["--against", str(tmp_path / "nothing.jsonl.gz"), "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


def test_the_golden_run_tells_the_same_trajectory_from_another(tmp_path, capsys):
    import golden

    picked = golden.cases(1)
    assert len(picked) == 4 * 6 + 1 and picked[-1]["start"] is None  # mi, ssd, mi-hybrid, mi-global; MuJoCo
    case = {"name": "mi near the goal", "method": "mi", "start": [0.02, -0.01, 0.0, 0.0, 0.0, 2.0]}
    run = golden.digest(case)
    assert run["reason"] == "at rest within tolerance" and len(run["sha256"]) == 64
    path = tmp_path / "golden.json"
    path.write_text(json.dumps({"cases": [case], "runs": [run]}))
    assert golden.main(["--check", str(path), "--workers", "1"]) == 0  # the same run, bit for bit
    assert "1 identical, 0 differ" in capsys.readouterr().out
    path.write_text(json.dumps({"cases": [case], "runs": [{**run, "sha256": "0" * 64}]}))
    assert golden.main(["--check", str(path), "--workers", "1"]) == 1
    assert "0 identical, 1 differ" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="--check: no such file"):
        golden.main(["--check", str(tmp_path / "none.json")])
