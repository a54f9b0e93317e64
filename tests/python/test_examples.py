"""The examples run as a user runs them (a few iterations each): their tables and outputs."""

import importlib.util
import json
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _example(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _table_rows(text):
    return [line for line in text.splitlines() if line.startswith("| ") and not line.startswith("| task")
            and not line.startswith("| texture")]


def test_mi_bias_prints_a_row_per_texture_and_bin_count(capsys):
    _example("mi_bias").main(["--iterations", "3", "--bins", "8", "16"])
    rows = _table_rows(capsys.readouterr().out)
    assert len(rows) == 3 * 2  # the shipped textures x the bin counts
    assert all("not converged" in r for r in rows)  # 3 iterations do not cover 5 cm


@pytest.mark.sim
def test_positioning_tasks_runs_each_task_and_writes_its_outputs(tmp_path, capsys):
    _example("positioning_tasks").main(["--methods", "mi", "--tasks", "nominal", "occlusion",
                                        "--max-iter", "2", "--out", str(tmp_path)])
    rows = _table_rows(capsys.readouterr().out)
    assert [r.split(" | ")[0] for r in rows] == ["| nominal", "| occlusion"]
    assert all("no: iteration limit" in r and "| 2 |" in r for r in rows)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert [s["task"] for s in summary] == ["nominal", "occlusion"] and summary[0]["iterations"] == 2
    assert (tmp_path / "nominal_mi" / "result.json").is_file()
