"""The control-law interface and the registry of methods (``mivs servo --method``).

Every law implements ``ControlLaw``: ``velocity(image) -> (6,)`` twist, ``cost(image)``
(MI, SSD, ...) and ``name``; optionally ``failure(image, v, cost) -> str | None`` (a reason
to end the task now, e.g. MI collapse) and ``events() -> dict`` (what result.json
records: a hand-over, a search's cost). A *method* is a registry entry: a name, a builder
that makes the law of a task, and what it needs. The CLI, ``TaskConfig``, sweeps,
comparisons and notebooks read this registry, so adding a method is one ``register``
call; ``load_plugins`` registers the methods of the modules named in ``MIVS_LAWS`` and of
the ``mivs.laws`` entry points, which is how ``mivs servo --method`` finds a law written
outside the package (README, "Adding a method").
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from ._validate import as_choice, as_count, as_flag, as_positive, missing_methods
from .baselines import SIMULATED_CONTRAST, SIMULATED_TILTS, HybridServo, SiftServo
from .coarse_to_fine import AdaptiveGainServo, CoarseToFineServo, coarse_to_fine_sigmas
from .global_mi import GlobalMIServo
from .information import PREFILTER_SIGMA
from .mi import MIServo
from .photometric import PhotometricServo

__all__ = ["ControlLaw", "Method", "build", "check_options", "get", "load_plugins", "mi_law", "names", "register",
           "single_level"]


@runtime_checkable
class ControlLaw(Protocol):
    """What ``servo_loop`` and ``run_task`` need of a law (``failure`` and ``events`` optional)."""

    name: str

    def velocity(self, image) -> np.ndarray: ...

    def cost(self, image) -> float: ...


@dataclass(frozen=True)
class Method:
    """One entry of the registry.

    ``build(task, reference, camera)`` returns the law of a task (``task`` a TaskConfig:
    ``task.depth`` is the constant depth of the laws, ``task.gain`` lambda, ...); with
    ``needs_depth_map`` it is also given ``depth_map=`` (H, W), the scene's depth at the
    desired pose. ``mi_options``: the law takes the MI options of ``task.law_options``
    (``--bins`` aside: ``--prefilter-sigma``, ``--hessian``). ``cost_label`` names the cost
    in figures.
    """

    name: str
    build: Callable
    help: str = ""
    cost_label: str = "cost"
    needs_depth_map: bool = False
    mi_options: bool = False


_REGISTRY: dict[str, Method] = {}


def register(name: str, build: Callable, *, help: str = "", cost_label: str = "cost",
             needs_depth_map: bool = False, mi_options: bool = False, replace: bool = False) -> Method:
    """Adds a method; raises ValueError for a bad or (without ``replace``) taken name."""
    if not isinstance(name, str) or not name or any(c.isspace() for c in name) or name.startswith("-"):
        raise ValueError(f"name: expected a method name without spaces, got {name!r}")
    if not callable(build):
        raise ValueError(f"build: expected a callable (task, reference, camera) -> law, got {build!r}")
    if name in _REGISTRY and not replace:
        raise ValueError(f"name: the method {name!r} is already registered (replace=True replaces it)")
    _REGISTRY[name] = Method(name, build, help, cost_label, bool(needs_depth_map), bool(mi_options))
    return _REGISTRY[name]


def names() -> tuple[str, ...]:
    """The registered methods, in the order they were registered."""
    return tuple(_REGISTRY)


def get(name: str) -> Method:
    return _REGISTRY[as_choice(name, "method", tuple(_REGISTRY))]


def check_options(method: Method, options: dict, single_level: bool = False) -> None:
    """Raises ValueError for MI options given to a method that takes none, unknown ones, or bad
    ones (``prefilter_sigma`` > 0, ``hessian`` one of MIServo.HESSIANS) before a law is built.
    ``single_level``: the MI law is one ``MIServo`` (``as_printed``, or across modalities)."""
    if not isinstance(options, dict):
        raise ValueError(f"law_options: expected a dict of MI options, got {options!r}")
    if options and not method.mi_options:
        raise ValueError(f"law_options: the {method.name} method takes no MI options, got {sorted(options)}")
    known = _law_option_names(MIServo if single_level else CoarseToFineServo)
    unknown = sorted(set(options) - set(known))
    if unknown:
        law = "MIServo (as printed, or across modalities)" if single_level else "CoarseToFineServo"
        raise ValueError(f"law_options: {unknown} are not options of the MI law, {law}; its options: "
                         f"{', '.join(known)}")
    if "prefilter_sigma" in options:
        as_positive(options["prefilter_sigma"], "prefilter_sigma")
    if "hessian" in options:
        as_choice(options["hessian"], "hessian", MIServo.HESSIANS)
    if "pyramid" in options:
        if not single_level:
            as_flag(options["pyramid"], "pyramid")
        elif isinstance(options["pyramid"], bool):
            raise ValueError("pyramid: the MI law as printed, or across modalities, is one MIServo level, "
                             "with no coarse levels to halve (MIServo's pyramid is a count of halvings)")
        else:
            as_count(options["pyramid"], "pyramid", low=0)


def single_level(task) -> bool:
    """Whether ``mi_law`` builds one ``MIServo`` for ``task`` (as printed, or across modalities)
    rather than a ``CoarseToFineServo``: the law whose options ``law_options`` are."""
    return bool(task.as_printed) or task.reference_texture is not None


def _law_option_names(law) -> tuple[str, ...]:
    """The keyword arguments of ``law`` that ``mi_law`` leaves to ``law_options``: not the image,
    the camera, nor what TaskConfig sets (depth, gain, bins, debias)."""
    taken = {"self", "reference", "camera", "depth", "gain", "bins", "debias"}
    names = [p for p in inspect.signature(law.__init__).parameters if p not in taken]
    return tuple(sorted({*names, "prefilter_sigma"}))  # CoarseToFineServo: the finest level's width


def build(task, reference, camera, depth_map=None):
    """The law of ``task`` (its ``method``) for the desired image ``reference``."""
    method = get(task.method)
    check_options(method, task.law_options, single_level=single_level(task))
    if method.needs_depth_map:
        law = method.build(task, reference, camera, depth_map=depth_map)
    else:
        law = method.build(task, reference, camera)
    missing = missing_methods(law)
    if missing:  # a registered method of the user's: named here, not an AttributeError in the loop
        raise ValueError(f"method: {task.method!r} built {law!r}, which has no {' and no '.join(missing)}")
    return law


def load_plugins(environ=None) -> list[str]:
    """Imports the modules (or ``.py`` files) listed in ``MIVS_LAWS`` (comma-separated) and the
    ``mivs.laws`` entry points of the installed packages, which register their methods; an
    entry point naming a function is called. Returns what was loaded; ValueError names a
    module that cannot be imported."""
    env = os.environ if environ is None else environ
    loaded = []
    for item in (s.strip() for s in env.get("MIVS_LAWS", "").split(",")):
        if not item:
            continue
        try:
            if item.endswith(".py"):
                path = Path(item)
                spec = importlib.util.spec_from_file_location(f"mivs_law_{path.stem}", path)
                if spec is None or not path.is_file():
                    raise FileNotFoundError(f"no such file: {path}")
                spec.loader.exec_module(importlib.util.module_from_spec(spec))
            else:
                importlib.import_module(item)
        except Exception as exc:  # noqa: BLE001 - any failure of a user's module is reported as bad input
            raise ValueError(f"MIVS_LAWS: cannot load {item} ({type(exc).__name__}: {exc})") from None
        loaded.append(item)
    for ep in metadata.entry_points(group="mivs.laws"):
        obj = ep.load()
        if callable(obj):
            obj()
        loaded.append(ep.name)
    return loaded


# -- the methods of mivs ------------------------------------------------------------------------

#: The options of the ``ssd`` law (``as_printed``: none, [CM11]): ViSP's 10-pixel border and its
#: damping 0.01 for 90 iterations then 1e-4, and the 5x5 prefilter in place of its 7-tap
#: derivative filter (both smooth the image gradients; measured in docs/results.md).
SSD_CHOICES = {"prefilter": True, "border": 10, "mu_final": 1e-4, "mu_switch": 90}
#: Histogram bins of the MI law when the reference comes from another texture (as navigation).
MULTIMODAL_BINS = 16


def mi_law(task, reference, camera, depth=None):
    """The MI law of the task's MI methods: ``CoarseToFineServo`` (eq. 21 with the choices
    of mivs), or with ``as_printed`` the paper's single-level ``MIServo``. Across modalities
    (``reference_texture``), one level at the paper's prefilter with MULTIMODAL_BINS bins,
    regulating L_MI itself, under the adaptive gain of ``mi-adapt`` (docs/math.md).
    ``task.law_options`` go to the MI law (``prefilter_sigma``: the finest level's width)."""
    depth = task.depth if depth is None else depth
    options = dict(task.law_options)
    if task.reference_texture is not None and not task.as_printed:
        return AdaptiveGainServo(MIServo(reference, camera, depth=depth, bins=MULTIMODAL_BINS, gain=task.gain,
                                         debias=bool(task.debias), **options))
    if task.as_printed:
        return MIServo(reference, camera, depth=depth, bins=task.bins, gain=task.gain, debias=bool(task.debias),
                       **options)
    finest = options.pop("prefilter_sigma", PREFILTER_SIGMA)
    options = {"sigmas": coarse_to_fine_sigmas(task.size[0], finest), **options}
    return CoarseToFineServo(reference, camera, depth=depth, gain=task.gain, bins=task.bins,
                             debias=True if task.debias is None else task.debias, **options)


def _adaptive(task, reference, camera):
    law = mi_law(task, reference, camera)
    return law if isinstance(law, AdaptiveGainServo) else AdaptiveGainServo(law)  # multimodal: adaptive already


def _ssd(task, reference, camera):
    return PhotometricServo(reference, camera, depth=task.depth, gain=task.gain, mu=task.mu,
                            **({} if task.as_printed else SSD_CHOICES))


def _hybrid(task, reference, camera, **simulated):
    return HybridServo(reference, camera, depth=task.depth, gain=task.gain, mi=mi_law(task, reference, camera),
                       **simulated)


def _global(task, reference, camera):
    return GlobalMIServo(reference, camera, depth=task.depth, gain=task.gain, bins=task.bins,
                         fine=mi_law(task, reference, camera), dt=task.dt, max_linear=task.safety.max_linear,
                         max_angular=task.safety.max_angular)


_MI = "MI (nats)"
register("mi", mi_law, cost_label=_MI, mi_options=True,
         help="eq. (21) of the paper, with the choices of mivs (--as-printed: as printed)")
register("ssd", _ssd, help="photometric visual servoing [CM11]")
register("sift", lambda task, reference, camera: SiftServo(reference, camera, depth=task.depth, gain=task.gain),
         help="SIFT points, IBVS")
register("hybrid", _hybrid, cost_label=_MI, mi_options=True, help="SIFT, then MI")
register("mi-depth", lambda task, reference, camera, depth_map: mi_law(task, reference, camera, depth_map),
         cost_label=_MI, needs_depth_map=True, mi_options=True,
         help="ours: mi with the per-pixel depth at the desired pose")
register("mi-adapt", _adaptive, cost_label=_MI, mi_options=True, help="ours: mi with an adaptive gain")
register("mi-hybrid", lambda task, reference, camera: _hybrid(task, reference, camera, fallback=True,
                                                                tilts=SIMULATED_TILTS, contrast=SIMULATED_CONTRAST),
         cost_label=_MI, mi_options=True, help="ours: SIFT with simulated oblique views, then MI")
register("mi-global", _global, cost_label=_MI, mi_options=True,
         help="ours: a global MI search over camera poses, then MI; no features")
