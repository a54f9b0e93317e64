"""The package's layout: no import circle, every module importable on its own, and no
source file longer than LIMIT lines unless the README's layout section says why."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import mivs
import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = Path(mivs.__file__).resolve().parent
LIMIT = 350


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(name: str, path: Path, modules: dict) -> set[str]:
    """The package's modules that ``name`` imports, at any depth of its code (lazy imports too)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names}
    return {m for m in found if m in modules and m != name}


def test_the_import_graph_has_no_circle():
    modules = _modules()
    graph = {name: _imports(name, path, modules) for name, path in modules.items()}
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(graph[m]):
            if n == "mivs":  # the package itself: its __init__ imports the public names
                continue
            if state.get(n) == "open":
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(n):] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert "mivs.tasks" in graph and "mivs.laws" in graph["mivs.tasks"]


def test_every_module_imports_in_a_fresh_interpreter():
    names = [m for m in _modules() if m != "mivs.__main__"]
    procs = {m: subprocess.Popen([sys.executable, "-c", f"import {m}"], stderr=subprocess.PIPE, text=True)
             for m in names}
    failed = {m: p.communicate(timeout=120)[1].strip().splitlines()[-1:] for m, p in procs.items()}
    assert not {m: e for m, e in failed.items() if procs[m].returncode != 0}


def _explained() -> set[str]:
    """Files the README's layout section names as longer than LIMIT lines, with the reason."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    layout = text.split("## Layout", 1)[1].split("\n## ", 1)[0]
    return set(re.findall(r"`([\w/.]+)` \(\d+ lines:", layout))


@pytest.mark.parametrize("root", ["python/mivs", "cpp"])
def test_no_source_file_is_longer_than_the_limit(root):
    long = {}
    for path in sorted((ROOT / root).rglob("*")):
        if path.suffix in (".py", ".cpp", ".hpp"):
            n = len(path.read_text().splitlines())
            if n > LIMIT:
                long[str(path.relative_to(ROOT))] = n
    assert set(long) <= _explained(), {k: v for k, v in long.items() if k not in _explained()}
