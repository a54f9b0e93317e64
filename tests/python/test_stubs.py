"""The committed type stubs name exactly what the extension exports."""

import ast
from pathlib import Path

import mivs
from mivs import _core

STUB = Path(mivs.__file__).with_name("_core.pyi")


def _stub_names():
    tree = ast.parse(STUB.read_text())
    return {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}


def test_stub_names_equal_the_module_names():
    public = {n for n in dir(_core) if not n.startswith("_")}
    assert _stub_names() == public


def test_package_exports_exist():
    for name in mivs.__all__:
        assert hasattr(mivs, name), name
