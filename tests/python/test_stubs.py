"""The committed type stubs name exactly what the extension exports."""

import ast
from pathlib import Path

import mivs
import pytest
from mivs import _core

STUB = Path(mivs.__file__).with_name("_core.pyi")


def _stub_names():
    tree = ast.parse(STUB.read_text())
    names = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    return names | {n.target.id for n in tree.body if isinstance(n, ast.AnnAssign)}


def test_stub_names_equal_the_module_names():
    public = {n for n in dir(_core) if not n.startswith("_")}
    assert _stub_names() == public


@pytest.mark.parametrize("path", _core.SUPPORTED)  # a module of another CPU is never imported
def test_every_compiled_path_exports_the_same_names(path):
    module = _core.load(path)
    assert {n for n in dir(module) if not n.startswith("_")} == {
        n for n in dir(_core.load("portable")) if not n.startswith("_")}
    assert module.kernel_path == path


def test_package_exports_exist():
    for name in mivs.__all__:
        assert hasattr(mivs, name), name
