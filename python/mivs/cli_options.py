"""The command line's options: their defaults and choices come from the library's
dataclasses (TaskConfig, SweepConfig, NavigationConfig) and the method registry."""

from __future__ import annotations

import argparse
import os
from dataclasses import MISSING, fields


def _default(cls, name: str):
    """The default of a dataclass field: the CLI's defaults are the library's."""
    f = next(f for f in fields(cls) if f.name == name)
    return f.default if f.default is not MISSING else f.default_factory()


def _method_help() -> str:
    from . import laws

    return "; ".join(f"{m}: {laws.get(m).help}" if laws.get(m).help else m for m in laws.names())


def add_task_arguments(p: argparse.ArgumentParser, *, demo: bool) -> None:
    from . import laws
    from .sim.common import PERTURBATIONS, SCENES
    from .tasks import RENDERERS, TASK_STOP, TaskConfig

    if not demo:
        p.add_argument("--method", choices=laws.names(), default=_default(TaskConfig, "method"),
                       help=_method_help())
        p.add_argument("--texture", default=_default(TaskConfig, "texture"),
                       help="image file, or a shipped texture: camera, coffee, astronaut (default coffee)")
        p.add_argument("--reference-texture", default=None, metavar="TEXTURE",
                       help="render the desired image from this texture instead (a multimodal task, e.g. "
                            "--reference-texture map_mediterranean --texture satellite_mediterranean)")
        p.add_argument("--start", default=None,
                       help="initial pose from the desired one, camera frame: 'tx ty tz rx ry rz' (m, deg); "
                            "default: the paper's nominal task")
        p.add_argument("--scene", choices=SCENES, default=_default(TaskConfig, "scene"))
        p.add_argument("--tilt", type=float, default=_default(TaskConfig, "tilt"),
                       help="desired view turned about its x axis (deg): the plane seen obliquely")
        p.add_argument("--perturb", choices=PERTURBATIONS, default=_default(TaskConfig, "perturb"))
        p.add_argument("--gain", type=float, default=_default(TaskConfig, "gain"),
                       help=f"lambda (1/s), default {_default(TaskConfig, 'gain'):g}")
        add_law_arguments(p)
        p.add_argument("--seed", type=int, default=_default(TaskConfig, "seed"))
    p.add_argument("--renderer", choices=RENDERERS, default=_default(TaskConfig, "renderer"))
    p.add_argument("--max-iter", type=int, default=TASK_STOP.max_iter)
    p.add_argument("--out", default="mivs-demo" if demo else "mivs-out")
    p.add_argument("--video", action="store_true", help="write video.mp4 of the camera view and error image")


def add_law_arguments(p: argparse.ArgumentParser) -> None:
    from .mi import MIServo
    from .sim.common import BACKGROUNDS
    from .tasks import TaskConfig

    p.add_argument("--as-printed", action="store_true",
                   help="the laws as printed: MI with one 5x5 prefilter, undamped H*, L_MI regulated to 0, "
                        "intensities on [0, 255]; SSD as [CM11] (see docs/math.md)")
    p.add_argument("--debias", action=argparse.BooleanOptionalAction, default=None,
                   help="regulate L_MI - L_MI(I*) at the finest level (default: on, off with --as-printed)")
    p.add_argument("--background", choices=BACKGROUNDS, default=_default(TaskConfig, "background"),
                   help="what the camera sees beyond the texture (default: its mean grey)")
    p.add_argument("--bins", type=int, default=_default(TaskConfig, "bins"),
                   help=f"histogram bins of MI (its finest level), default {_default(TaskConfig, 'bins')}")
    p.add_argument("--prefilter-sigma", type=float, default=None, metavar="PX",
                   help="Gaussian prefilter of MI's finest level (px), default the paper's 1 (5x5)")
    p.add_argument("--pyramid", action="store_true", default=None,
                   help="the mi law's coarse levels halve their images (cv2.pyrDown) before a narrower Gaussian: "
                        "cheaper coarse levels at 320x240, little gain at 160x120 (docs/results.md)")
    p.add_argument("--hessian", choices=MIServo.HESSIANS, default=None,
                   help="the MI law's Hessian: desired (eq. 21, default), current (eq. 15), approx (eq. 22), "
                        "none (gradient ascent)")


def law_options(args) -> dict:
    """The MI law options given on the command line (none: the law's defaults)."""
    options = {"prefilter_sigma": args.prefilter_sigma, "hessian": args.hessian, "pyramid": args.pyramid}
    return {k: v for k, v in options.items() if v is not None}


def add_compare_arguments(p: argparse.ArgumentParser) -> None:
    from .tasks import RENDERERS, TaskConfig

    p.add_argument("--perturb", choices=("none", "split"), default="none")
    p.add_argument("--texture", default=_default(TaskConfig, "texture"))
    p.add_argument("--start", default=None, help="'tx ty tz rx ry rz' (m, deg); default: the nominal task")
    p.add_argument("--renderer", choices=RENDERERS, default=_default(TaskConfig, "renderer"))
    p.add_argument("--max-iter", type=int, default=600)
    add_law_arguments(p)
    p.add_argument("--out", default="mivs-compare")


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    from . import laws
    from .sim.common import SCENES
    from .sweep import PROTOCOLS, SweepConfig
    from .tasks import RENDERERS

    rz = ",".join(f"{v:g}" for v in _default(SweepConfig, "rz"))
    p.add_argument("--grid", type=int, default=_default(SweepConfig, "grid"), help="points per axis (the paper: 21)")
    p.add_argument("--rz", default=rz, help="initial rotations about the optical axis (deg)")
    p.add_argument("--method", choices=laws.names(), default=_default(SweepConfig, "method"))
    p.add_argument("--renderer", choices=RENDERERS, default=_default(SweepConfig, "renderer"))
    p.add_argument("--texture", default=_default(SweepConfig, "texture"))
    p.add_argument("--protocol", choices=tuple(PROTOCOLS), default=_default(SweepConfig, "protocol"),
                   help="paper: 320x240, up to 5000 iterations, no stall rule; fast: 160x120, 2000, stall 100")
    p.add_argument("--sample", type=int, default=None, metavar="N",
                   help="run N starts per rz0 drawn at random from the grid (the same for every method)")
    p.add_argument("--seed", type=int, default=_default(SweepConfig, "seed"), help="seed of --sample")
    p.add_argument("--max-iter", type=int, default=None, help="default: the protocol's")
    p.add_argument("--stall", type=int, default=None, metavar="N",
                   help="stop a task whose error falls by < 1 %% in N iterations (0: never; default: the protocol's)")
    p.add_argument("--size", default=None, help="image size WxH (default: the protocol's)")
    p.add_argument("--tilt", type=float, default=_default(SweepConfig, "tilt"),
                   help="desired view turned about its x axis (deg); the starts look at what it sees")
    p.add_argument("--scene", choices=SCENES, default=_default(SweepConfig, "scene"),
                   help="drape: MuJoCo renderer only")
    add_law_arguments(p)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray instance)")
    p.add_argument("--out", default="mivs-sweep")


def task_options(args, cls) -> dict:
    """TaskConfig fields the law options of the command line set, where they differ from the defaults."""
    options = {}
    if args.bins != _default(cls, "bins"):
        options["bins"] = args.bins
    if law_options(args):
        options["law_options"] = law_options(args)
    return options


def add_navigate_arguments(p: argparse.ArgumentParser) -> None:
    from .navigation import NAVIGATION_METHODS, NavigationConfig

    p.add_argument("--learn-texture", default=_default(NavigationConfig, "learn_texture"))
    p.add_argument("--texture", default=_default(NavigationConfig, "texture"))
    p.add_argument("--path", default=_default(NavigationConfig, "path"),
                   help="line, square, circle, or a file of 'x y' lines (m, from the map's centre; on the map)")
    p.add_argument("--method", choices=NAVIGATION_METHODS, default=_default(NavigationConfig, "method"))
    p.add_argument("--renderer", choices=("planar", "mujoco"), default=_default(NavigationConfig, "renderer"))
    p.add_argument("--out", default="mivs-navigate")
