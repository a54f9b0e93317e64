"""Command line: ``mivs demo``, ``servo``, ``compare``, ``sweep``, ``navigate``, ``figures``, ``info``.

Bad arguments print one line on stderr and exit with code 2; a task that does
not converge is a normal outcome (exit 0, ``converged: false`` in result.json).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        sys.stderr.write(f"mivs: error: {message}\n")
        sys.exit(2)


def _fail(message: str) -> int:
    sys.stderr.write(f"mivs: error: {message}\n")
    return 2


def _out_dir(path) -> Path:
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = p / ".mivs-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"out: cannot write to {p} ({exc.strerror or exc})") from None
    return p


def _progress(stream=sys.stderr, every=50, label=""):
    tty = stream.isatty()
    name = f"{label}: " if label else ""

    def report(i, et, er):
        if tty:
            stream.write(f"\r  {name}iteration {i:5d}: error {et * 1e3:9.4f} mm {er:8.4f} deg")
            stream.flush()
        elif i % every == 0:
            stream.write(f"  {name}iteration {i:5d}: error {et * 1e3:9.4f} mm {er:8.4f} deg\n")

    def done():
        if tty:
            stream.write("\n")

    return report, done


def _add_task_arguments(p: argparse.ArgumentParser, *, demo: bool) -> None:
    from .tasks import METHODS, PERTURBATIONS, RENDERERS, SCENES

    if not demo:
        p.add_argument("--method", choices=METHODS, default="mi",
                       help="mi (eq. 21 of the paper, with the choices of mivs; --as-printed: as printed), ssd, "
                            "sift, hybrid; ours: mi-depth (per-pixel depth at the desired pose), mi-adapt "
                            "(adaptive gain), mi-hybrid (SIFT with simulated oblique views, then MI), mi-global "
                            "(a global MI search over camera poses, then MI; no features)")
        p.add_argument("--texture", default="coffee",
                       help="image file, or a shipped texture: camera, coffee, astronaut (default coffee)")
        p.add_argument("--reference-texture", default=None, metavar="TEXTURE",
                       help="render the desired image from this texture instead (a multimodal task, e.g. "
                            "--reference-texture map_mediterranean --texture satellite_mediterranean)")
        p.add_argument("--start", default=None,
                       help="initial pose from the desired one, camera frame: 'tx ty tz rx ry rz' (m, deg); "
                            "default: the paper's nominal task")
        p.add_argument("--scene", choices=SCENES, default="plane")
        p.add_argument("--tilt", type=float, default=0.0,
                       help="desired view turned about its x axis (deg): the plane seen obliquely")
        p.add_argument("--perturb", choices=PERTURBATIONS, default="none")
        p.add_argument("--gain", type=float, default=20.0, help="lambda (1/s), default 20")
        _add_law_arguments(p)
        p.add_argument("--seed", type=int, default=0)
    p.add_argument("--renderer", choices=RENDERERS, default="mujoco")
    p.add_argument("--max-iter", type=int, default=1500)
    p.add_argument("--out", default="mivs-demo" if demo else "mivs-out")
    p.add_argument("--video", action="store_true", help="write video.mp4 of the camera view and error image")


def _add_law_arguments(p: argparse.ArgumentParser) -> None:
    from .tasks import BACKGROUNDS

    p.add_argument("--as-printed", action="store_true",
                   help="the laws as printed: MI with one 5x5 prefilter, undamped H*, L_MI regulated to 0, "
                        "intensities on [0, 255]; SSD as [CM11] (see docs/math.md)")
    p.add_argument("--debias", action=argparse.BooleanOptionalAction, default=None,
                   help="regulate L_MI - L_MI(I*) at the finest level (default: on, off with --as-printed)")
    p.add_argument("--background", choices=BACKGROUNDS, default="mean",
                   help="what the camera sees beyond the texture (default: its mean grey)")


def _run(args, cfg) -> int:
    import cv2

    from .plots import plot_errors
    from .tasks import error_image, run_task, write_summary

    out_dir = _out_dir(args.out)
    writer = None
    if args.video:
        w, h = cfg.size
        writer = cv2.VideoWriter(str(out_dir / "video.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 25, (2 * w, h), False)

    def on_frame(img, ref):
        if writer is not None:
            writer.write(cv2.hconcat([img.astype("uint8"), error_image(img, ref)]))

    report, done = _progress()
    sys.stderr.write(f"mivs: {cfg.method} servo, {cfg.renderer} renderer, scene {cfg.scene}, "
                     f"perturbation {cfg.perturb}\n")
    try:
        outcome = run_task(cfg, progress=report, on_frame=on_frame)
    finally:
        done()
        if writer is not None:
            writer.release()
    write_summary(outcome, out_dir)
    cv2.imwrite(str(out_dir / "desired.png"), outcome.desired.astype("uint8"))
    cv2.imwrite(str(out_dir / "initial.png"), outcome.initial.astype("uint8"))
    cv2.imwrite(str(out_dir / "final.png"), outcome.final.astype("uint8"))
    cv2.imwrite(str(out_dir / "error_initial.png"), error_image(outcome.initial, outcome.desired))
    cv2.imwrite(str(out_dir / "error_final.png"), error_image(outcome.final, outcome.desired))
    plot_errors(outcome, out_dir / "errors.png")
    s = outcome.summary
    print(f"{'converged' if s['converged'] else 'did not converge'} ({s['reason']}) after {s['iterations']} "
          f"iterations: error {s['initial_error_t_m']:.3f} m / {s['initial_error_r_deg']:.1f} deg -> "
          f"{s['final_error_t_m'] * 1e3:.3f} mm / {s['final_error_r_deg']:.3f} deg; "
          f"{s['ms_per_iteration_render']:.1f} ms render + {s['ms_per_iteration_kernel']:.1f} ms kernel "
          f"per iteration; outputs in {out_dir}/")
    return 0


def _add_compare_arguments(p: argparse.ArgumentParser) -> None:
    from .tasks import RENDERERS

    p.add_argument("--perturb", choices=("none", "split"), default="none")
    p.add_argument("--texture", default="coffee")
    p.add_argument("--start", default=None, help="'tx ty tz rx ry rz' (m, deg); default: the nominal task")
    p.add_argument("--renderer", choices=RENDERERS, default="mujoco")
    p.add_argument("--max-iter", type=int, default=600)
    _add_law_arguments(p)
    p.add_argument("--out", default="mivs-compare")


def _add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    from .sweep import PROTOCOLS
    from .tasks import METHODS, RENDERERS

    p.add_argument("--grid", type=int, default=5, help="points per axis (the paper: 21)")
    p.add_argument("--rz", default="0,10,20,30,40,50", help="initial rotations about the optical axis (deg)")
    p.add_argument("--method", choices=METHODS, default="mi")
    p.add_argument("--renderer", choices=RENDERERS, default="planar")
    p.add_argument("--texture", default="coffee")
    p.add_argument("--protocol", choices=tuple(PROTOCOLS), default="paper",
                   help="paper: 320x240, up to 5000 iterations, no stall rule; fast: 160x120, 2000, stall 100")
    p.add_argument("--sample", type=int, default=None, metavar="N",
                   help="run N starts per rz0 drawn at random from the grid (the same for every method)")
    p.add_argument("--seed", type=int, default=0, help="seed of --sample")
    p.add_argument("--max-iter", type=int, default=None, help="default: the protocol's")
    p.add_argument("--stall", type=int, default=None, metavar="N",
                   help="stop a task whose error falls by < 1 %% in N iterations (0: never; default: the protocol's)")
    p.add_argument("--size", default=None, help="image size WxH (default: the protocol's)")
    p.add_argument("--tilt", type=float, default=0.0,
                   help="desired view turned about its x axis (deg); the starts look at what it sees")
    p.add_argument("--scene", choices=("plane", "drape"), default="plane", help="drape: MuJoCo renderer only")
    _add_law_arguments(p)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray instance)")
    p.add_argument("--out", default="mivs-sweep")


def _sweep(args) -> int:
    from .plots import plot_convergence_domain
    from .sweep import SweepConfig, format_table, grid_tasks, run_sweep, timing_summary

    try:
        rz = tuple(float(x) for x in args.rz.replace(",", " ").split())
    except ValueError:
        return _fail(f"rz: expected comma-separated angles in degrees, got {args.rz!r}")
    if not rz:
        return _fail("rz: expected at least one angle")
    if args.grid < 1 or args.grid > 101:
        return _fail(f"grid: expected 1 to 101 points per axis, got {args.grid}")
    if args.workers < 1:
        return _fail(f"workers: expected >= 1, got {args.workers}")
    if args.max_iter is not None and args.max_iter < 1:
        return _fail(f"max_iter: expected a positive integer, got {args.max_iter}")
    if args.stall is not None and args.stall < 0:
        return _fail(f"stall: expected >= 0 iterations, got {args.stall}")
    if args.sample is not None and args.sample < 1:
        return _fail(f"sample: expected a positive number of starts, got {args.sample}")
    size = None
    if args.size is not None:
        try:
            size = tuple(int(v) for v in args.size.lower().split("x"))
        except ValueError:
            size = ()
        if len(size) != 2 or min(size) < 8:
            return _fail(f"size: expected WxH with W, H >= 8, e.g. 320x240, got {args.size!r}")
    from .tasks import TaskConfig, check_task

    out_dir = _out_dir(args.out)
    cfg = SweepConfig(grid=args.grid, rz=rz, method=args.method, renderer=args.renderer,
                      texture=args.texture, protocol=args.protocol, max_iter=args.max_iter, stall_window=args.stall,
                      size=size, sample=args.sample, seed=args.seed, tilt=args.tilt, scene=args.scene,
                      debias=args.debias, as_printed=args.as_printed, extra={"background": args.background})
    check_task(TaskConfig(method=cfg.method, renderer=cfg.renderer, texture=cfg.texture,
                          max_iter=cfg.resolved("max_iter"), tilt=cfg.tilt, scene=cfg.scene,
                          size=tuple(cfg.resolved("size")), as_printed=cfg.as_printed))
    total = len(grid_tasks(cfg))
    sys.stderr.write(f"mivs: sweep of {total} tasks ({args.method}, {args.protocol} protocol, {args.renderer}, "
                     f"{args.workers} workers, {args.backend}) into {out_dir}/\n")
    tty = sys.stderr.isatty()

    def progress(done, n):
        if tty:
            width = 40
            fill = int(width * done / n)
            sys.stderr.write(f"\r  [{'#' * fill}{'.' * (width - fill)}] {done}/{n}")
            sys.stderr.flush()
        elif done % max(1, n // 10) == 0 or done == n:
            sys.stderr.write(f"  {done}/{n} tasks\n")

    try:
        res = run_sweep(cfg, out_dir, workers=args.workers, backend=args.backend, address=args.address,
                        progress=progress)
    finally:
        if tty:
            sys.stderr.write("\n")
    for line in res["bad_lines"]:
        sys.stderr.write(f"mivs: warning: results.jsonl {line} was corrupt; its task was run again\n")
    plot_convergence_domain(res["results"], out_dir / "fig9.png")
    print(format_table(res["table"]), end="")
    t = timing_summary(res["results"])
    if t["tasks"]:
        print(f"{t['tasks']} tasks timed: {t['s_per_task']:.2f} s per task on one worker, {t['iterations']:.0f} "
              f"iterations per task, {t['ms_per_iteration']:.2f} ms per iteration (render {t['render_ms']:.2f} ms, "
              f"law {t['law_ms']:.2f} ms, loop {t['other_ms']:.2f} ms)")
    print(f"outputs in {out_dir}/ (results.jsonl, table_i.md/.csv/.json, fig9.png)")
    return 0


def _navigate(args) -> int:
    from .navigation import NavigationConfig, path_positions, run_navigation, write_navigation
    from .plots import plot_navigation

    cfg = NavigationConfig(learn_texture=args.learn_texture, texture=args.texture, path=args.path,
                           method=args.method, renderer=args.renderer)
    out_dir = _out_dir(args.out)
    n = len(path_positions(cfg))
    sys.stderr.write(f"mivs: learning {n} reference images over {args.learn_texture}, replaying over "
                     f"{args.texture} with {args.method}\n")

    def progress(k, total, err):
        sys.stderr.write(f"  reference {k}/{total}: error at switch {err * 1e3:.1f} mm\n")

    summary = run_navigation(cfg, progress=progress)
    write_navigation(summary, out_dir)
    plot_navigation(summary, out_dir / "navigation.png")
    print(f"{'converged' if summary['converged'] else 'did not converge'}: {summary['completed_references']}/"
          f"{summary['references']} references, final error {summary['final_error_t_m'] * 1e3:.1f} mm / "
          f"{summary['final_error_r_deg']:.2f} deg, distance to the learned path mean "
          f"{summary['mean_path_distance_m'] * 1e3:.1f} mm, max {summary['max_path_distance_m'] * 1e3:.1f} mm; "
          f"outputs in {out_dir}/")
    return 0


def _figures_from(sources, out_dir) -> list:
    """Figures from earlier outputs: result.json (Fig. 5/6), summary.json (Fig. 11), results.jsonl (Fig. 9)."""
    import json as _json

    from .plots import plot_comparison_summary, plot_convergence_domain, plot_history
    from .sweep import load_results

    made = []
    for src in sources:
        d = Path(src)
        if not d.is_dir():
            raise ValueError(f"from: no such folder: {d}")
        tag = d.name or "run"
        found = False
        if (d / "result.json").is_file():
            data = _json.loads((d / "result.json").read_text())
            if "history" in data:
                made.append(plot_history(data["history"], data.get("method", "mi"), out_dir / f"fig5_{tag}.png"))
                found = True
        if (d / "summary.json").is_file():
            made.append(plot_comparison_summary(_json.loads((d / "summary.json").read_text()),
                                                out_dir / f"fig11_{tag}.png"))
            found = True
        if (d / "results.jsonl").is_file():
            good, _ = load_results(d / "results.jsonl")
            results = list(good.values())
            for rz in sorted({r["rz0"] for r in results}):
                made.append(plot_convergence_domain(results, out_dir / f"fig9_{tag}_rz{rz:.0f}.png", rz0=rz))
            found = True
        if not found:
            raise ValueError(f"from: {d} holds no result.json, summary.json or results.jsonl")
    return made


def _figures(args) -> int:
    from .figures import write_figures
    from .tasks import TaskConfig

    out_dir = _out_dir(args.out)
    made = _figures_from(args.sources, out_dir)
    domains = write_figures(out_dir, TaskConfig(texture=args.texture).texture_image())
    for p in made:
        print(f"summary figure: {p}")
    print(f"concave domain (Newton): t_x in [{domains['concave_domain_m'][0]:.3f}, "
          f"{domains['concave_domain_m'][1]:.3f}] m; gradient ascent: [{domains['gradient_ascent_domain_m'][0]:.3f}, "
          f"{domains['gradient_ascent_domain_m'][1]:.3f}] m; figures in {out_dir}/")
    return 0


def _compare(args) -> int:
    from .plots import plot_comparison
    from .tasks import METHODS, PAPER_TASKS, TaskConfig, check_task, comparison_table, run_comparison, write_comparison

    cfg = TaskConfig(texture=args.texture, perturb=args.perturb, renderer=args.renderer,
                     start=args.start if args.start is not None else PAPER_TASKS["nominal"], max_iter=args.max_iter,
                     as_printed=args.as_printed, debias=args.debias, background=args.background)
    check_task(cfg)
    out_dir = _out_dir(args.out)
    sys.stderr.write(f"mivs: comparing {', '.join(METHODS)} ({cfg.renderer}, perturbation {cfg.perturb})\n")
    outcomes = []
    for method in METHODS:  # one at a time, so that the progress line names the method running
        report, done = _progress(label=method)
        try:
            outcomes += run_comparison(cfg, methods=(method,), progress=report)
        finally:
            done()
    write_comparison(outcomes, out_dir)
    plot_comparison(outcomes, out_dir / "comparison.png")
    print(comparison_table(outcomes), end="")
    print(f"outputs in {out_dir}/")
    return 0


def main(argv=None) -> int:
    parser = _Parser(prog="mivs", description="Mutual-information visual servoing (Dame & Marchand, T-RO 2011).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    demo = sub.add_parser("demo", help="the paper's nominal positioning task with MI, in MuJoCo")
    _add_task_arguments(demo, demo=True)
    servo = sub.add_parser("servo", help="one positioning task")
    _add_task_arguments(servo, demo=False)
    compare = sub.add_parser("compare", help="every method from the same start (Fig. 11)")
    _add_compare_arguments(compare)
    sweep = sub.add_parser("sweep", help="the convergence study of Section VI-A (Table I, Fig. 9)")
    _add_sweep_arguments(sweep)
    from .navigation import NAVIGATION_METHODS

    nav = sub.add_parser("navigate", help="learn a path over a map, replay it over a satellite image (Fig. 8)")
    nav.add_argument("--learn-texture", default="map_mediterranean")
    nav.add_argument("--texture", default="satellite_mediterranean")
    nav.add_argument("--path", default="line", help="line, square, circle, or a file of 'x y' lines (m)")
    nav.add_argument("--method", choices=NAVIGATION_METHODS, default="mi")
    nav.add_argument("--renderer", choices=("planar", "mujoco"), default="planar")
    nav.add_argument("--out", default="mivs-navigate")
    figures = sub.add_parser("figures", help="the cost-function figures (Figs. 2, 4, Appendix)")
    figures.add_argument("--texture", default="coffee")
    figures.add_argument("--from", dest="sources", nargs="*", default=[],
                         help="output folders of earlier servo, compare or sweep runs to summarise (Figs. 5, 6, 9, 11)")
    figures.add_argument("--out", default="mivs-figures")
    sub.add_parser("info", help="version, kernel instruction-set path, rendering backend, threads")
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:  # the commands and what they do
        parser.print_help()
        return 0
    args = parser.parse_args(argv)
    commands = {"demo": _task, "servo": _task, "compare": _compare, "sweep": _sweep, "navigate": _navigate,
                "figures": _figures, "info": _info}
    try:
        return commands[args.command](args)
    except ImportError as exc:  # MuJoCo, matplotlib or Ray missing
        return _fail(f"{str(exc).splitlines()[0]}; install them with: pip install 'mivs[sim,cluster]'")
    except (ValueError, RuntimeError) as exc:  # bad input; a GL context that cannot be made
        return _fail(str(exc).splitlines()[0])


def _info(args) -> int:
    """``mivs info``: what this installation runs on."""
    import cv2

    import mivs
    from mivs import _core

    try:
        import mujoco

        mujoco_version = mujoco.__version__
    except ImportError:
        mujoco_version = "not installed (pip install 'mivs[sim]')"
    print(f"mivs {mivs.__version__}")
    forced = " (forced by MIVS_KERNEL_PATH)" if os.environ.get("MIVS_KERNEL_PATH") else ""
    print(f"kernel path: {_core.PATH}{forced}; this CPU runs {', '.join(_core.SUPPORTED)}; "
          f"built {', '.join(_core.BUILT)}")
    print(f"MuJoCo: {mujoco_version}, OpenGL backend MUJOCO_GL={os.environ.get('MUJOCO_GL', '')}")
    print(f"threads: kernel 1 per call (tasks run in parallel with --workers), OpenCV {cv2.getNumThreads()}, "
          f"CPUs {os.cpu_count()}")
    print(f"numpy {__import__('numpy').__version__}, OpenCV {cv2.__version__}, Python {sys.version.split()[0]}")
    return 0


def _task(args) -> int:
    """``mivs demo`` and ``mivs servo``: one positioning task."""
    from .tasks import PAPER_TASKS, TaskConfig, check_task

    if args.command == "demo":
        cfg = TaskConfig(renderer=args.renderer, max_iter=args.max_iter)
    else:
        cfg = TaskConfig(method=args.method, texture=args.texture, reference_texture=args.reference_texture,
                         start=args.start if args.start is not None else PAPER_TASKS["nominal"],
                         scene=args.scene, perturb=args.perturb, renderer=args.renderer,
                         max_iter=args.max_iter, gain=args.gain, debias=args.debias, seed=args.seed,
                         tilt=args.tilt, as_printed=args.as_printed, background=args.background)
    check_task(cfg)
    return _run(args, cfg)


if __name__ == "__main__":
    sys.exit(main())
