"""Every requirement in pyproject.toml has a lower bound, the versions .ci/lowest.txt pins, and
.ci/run installs those and runs the test suite with them: no bound goes untested. The Pythons
the classifiers name are the ones .ci/run tests. An OpenCV or MuJoCo older than its bound that
is imported all the same is named at import."""

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from mivs._versions import release

ROOT = Path(__file__).resolve().parents[2]
# pinned in .ci/lowest.txt without being a dependency of ours (the file says why)
TRANSITIVE = {"pyparsing"}


def _name(s: str) -> str:
    return re.sub(r"[-_.]+", "-", s).lower()


def _meta() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _bounds() -> dict[str, str]:
    """name -> the version after >= of every requirement in pyproject.toml (mivs's own extras aside)."""
    meta = _meta()
    reqs = list(meta["build-system"]["requires"]) + list(meta["project"]["dependencies"])
    for extra in meta["project"]["optional-dependencies"].values():
        reqs += extra
    out = {}
    for req in reqs:
        m = re.fullmatch(r"([A-Za-z0-9_.-]+)(\[[^]]*\])?\s*(>=\s*([0-9.]+))?", req)
        assert m, f"pyproject.toml: requirement {req!r} is not of the form name[extras]>=version"
        if _name(m[1]) != "mivs":
            assert m[4], f"pyproject.toml: {req!r} has no lower bound, so no version of it is tested"
            out[_name(m[1])] = m[4]
    return out


def _pins() -> dict[str, str]:
    out = {}
    for line in (ROOT / ".ci" / "lowest.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep, f".ci/lowest.txt: {line!r} is not name==version"
            out[_name(name)] = version
    return out


def test_every_lower_bound_is_pinned_at_the_bound():
    bounds, pins = _bounds(), _pins()
    assert len(bounds) >= 19, bounds
    for name, bound in bounds.items():
        assert name in pins, f"{name}>={bound} is not in .ci/lowest.txt"
        b, p = release(bound), release(pins[name])
        # the first release at or above the bound: 5.0 -> 5.0.0.93, 3 -> 3.0.2
        assert p[: len(b)] == b, f"{name}: pinned {pins[name]}, the bound is {bound}"


def test_every_pin_is_a_bound_or_named_as_transitive():
    extra = set(_pins()) - set(_bounds())
    assert extra <= TRANSITIVE, f".ci/lowest.txt pins {sorted(extra - TRANSITIVE)}, which pyproject.toml does not bound"


def test_ci_runs_the_suite_with_the_lower_bounds():
    run = (ROOT / ".ci" / "run").read_text()
    step = r"PIP_CONSTRAINT=\.ci/lowest\.txt pip install \"(\.\[[^]]*\])\" && python -m pytest$"
    m = re.search(step, run, flags=re.M)
    assert m, ".ci/run: no step installs with PIP_CONSTRAINT=.ci/lowest.txt and runs python -m pytest"
    assert "test" in m[1] and "bench" in m[1], m[1]


def test_ci_tests_every_python_the_classifiers_name():
    meta = _meta()
    named = sorted(release(c.rpartition("::")[2].strip()) for c in meta["project"]["classifiers"]
                   if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c))
    floor = release(re.fullmatch(r">=\s*([0-9.]+)", meta["project"]["requires-python"])[1])
    assert named and named[0] == floor, (named, floor)
    # the floor is the machine's python3, which runs every other step; the newer ones get a loop
    loop = re.search(r"^for version in ([0-9. ]+); do\n(.*?)^done$", (ROOT / ".ci" / "run").read_text(),
                     flags=re.M | re.S)
    assert loop, ".ci/run: no loop over the newer Pythons"
    assert sorted(release(v) for v in loop[1].split()) == named[1:], (loop[1], named)
    assert re.search(r'^\s*pip install "\.\[test\]" && python -m pytest$', loop[2], flags=re.M), loop[2]


def _last_error_line(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "MUJOCO_GL": "egl"}, timeout=120)
    assert out.returncode != 0, (code, out.stdout)
    return out.stderr.strip().splitlines()[-1]


def test_an_opencv_older_than_the_bound_is_named_at_import():
    last = _last_error_line("import cv2; cv2.__version__ = '4.14.0'; import mivs")
    assert last.startswith("ImportError: mivs needs cv2 5.0 or newer (opencv-python-headless), found 4.14.0 at "), last
    assert "1/32 pixel" in last and "opencv-python-headless" in last.rpartition(":")[2], last


def test_a_mujoco_older_than_the_bound_is_named_at_import():
    pytest.importorskip("mujoco")
    last = _last_error_line("import mujoco; mujoco.__version__ = '3.8.0'; import mivs.sim.mujoco_scene")
    assert last.startswith("ImportError: mivs needs mujoco 3.9 or newer (mujoco), found 3.8.0 at "), last
    assert "MjVfs" in last, last


def test_the_bounds_checked_at_import_are_those_of_pyproject():
    from mivs import _versions

    bounds = _bounds()
    for name in ("opencv-python-headless", "mujoco"):
        assert _versions.minimum(name) == release(bounds[name]), name
    with pytest.raises(LookupError, match="no lower bound"):
        _versions.minimum("pyparsing")  # not a requirement of mivs


def test_a_release_is_the_leading_numbers_of_a_version():
    assert release("4.14.0") == (4, 14, 0)
    assert release("5.0.0.93") == (5, 0, 0, 93)
    assert release("3.9.0rc1") == (3, 9, 0)
    assert release("4.10.0-dev") == (4, 10, 0)
    assert release("") == ()
    assert release("4.14.0") < (5, 0) <= release("5.0.0.93")
