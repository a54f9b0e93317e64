"""The notebooks are what tools/make_notebooks.py writes, and each executes headless, with small
settings, without an error."""

import importlib.util
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 4


def test_notebooks_are_what_the_generator_writes(tmp_path):
    """notebooks/ holds what tools/make_notebooks.py writes: the same cells, sources, ids and metadata
    (edit the generator, not the files)."""
    spec = importlib.util.spec_from_file_location("make_notebooks", ROOT / "tools" / "make_notebooks.py")
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    generator.main(tmp_path)
    written = sorted(tmp_path.glob("*.ipynb"))
    assert [p.name for p in written] == [p.name for p in NOTEBOOKS]
    for new, old in zip(written, NOTEBOOKS, strict=True):
        assert nbformat.read(new, as_version=4) == nbformat.read(old, as_version=4), (
            f"{old.name}: differs from what tools/make_notebooks.py writes")


@pytest.mark.sim
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    nb = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "outputs must be stripped"
    monkeypatch.setenv("MIVS_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError on the first failing cell
    last = [c for c in nb.cells if c.cell_type == "code"][-1]
    assert last.outputs, "the last cell shows nothing"
