"""The C++ kernel: the best of the compiled instruction-set paths this CPU supports.

The extension is built once per path (``_core_avx512``, ``_core_avx2``, ``_core_portable``;
see CMakeLists.txt); this module imports the best one the CPU and its OS can run and
re-exports its names. ``MIVS_KERNEL_PATH=avx512|avx2|portable`` forces a path (an error
if the CPU cannot run it or it was not built). ``PATH`` is the path in use, ``BUILT`` the
paths compiled into this installation, ``SUPPORTED`` those this CPU can run, best first.
"""

from __future__ import annotations as _annotations

import importlib as _importlib
import importlib.util as _util
import os as _os

from . import _core_portable

#: Every path, best first.
PATHS = ("avx512", "avx2", "portable")


BUILT = tuple(p for p in PATHS if _util.find_spec(f"mivs._core_{p}") is not None)
SUPPORTED = tuple(p for p in _core_portable.cpu_paths() if p in BUILT)


def load(path: str | None = None):
    """The compiled module of ``path`` (default: ``MIVS_KERNEL_PATH``, else the best supported)."""
    path = path if path is not None else _os.environ.get("MIVS_KERNEL_PATH") or None
    if path is None:
        path = SUPPORTED[0]
    if path not in PATHS:
        raise ValueError(f"MIVS_KERNEL_PATH: expected one of {', '.join(PATHS)}, got {path!r}")
    if path not in BUILT:
        raise ValueError(f"MIVS_KERNEL_PATH: the {path} path was not built here (built: {', '.join(BUILT)})")
    if path not in SUPPORTED:
        raise ValueError(f"MIVS_KERNEL_PATH: this CPU cannot run the {path} path (it runs: {', '.join(SUPPORTED)})")
    return _importlib.import_module(f"mivs._core_{path}")


_module = load()
PATH = _module.kernel_path
globals().update({name: getattr(_module, name) for name in dir(_module) if not name.startswith("__")})
