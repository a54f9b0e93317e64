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

from .cli_options import (  # noqa: E402
    add_compare_arguments,
    add_navigate_arguments,
    add_sweep_arguments,
    add_task_arguments,
    task_options,
)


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


def _run(args, cfg) -> int:
    from .report import run_to

    out_dir = _out_dir(args.out)
    report, done = _progress()

    def start():  # once the law is built: a refused reference is the one line of the error
        sys.stderr.write(f"mivs: {cfg.method} servo, {cfg.renderer} renderer, scene {cfg.scene}, "
                         f"perturbation {cfg.perturb}\n")

    try:
        outcome = run_to(cfg, out_dir, video=args.video, progress=report, on_start=start)
    finally:
        done()
    s = outcome.summary
    print(f"{'converged' if s.converged else 'did not converge'} ({s.reason}) after {s.iterations} "
          f"iterations: error {s.initial_error_t_m:.3f} m / {s.initial_error_r_deg:.1f} deg -> "
          f"{s.final_error_t_m * 1e3:.3f} mm / {s.final_error_r_deg:.3f} deg; "
          f"{s.ms_per_iteration_render:.1f} ms render + {s.ms_per_iteration_kernel:.1f} ms kernel "
          f"per iteration; outputs in {out_dir}/")
    return 0


def _sweep(args) -> int:
    from .plots import plot_convergence_domain
    from .sweep import SweepConfig, format_table, grid_tasks, run_sweep, timing_summary

    try:
        rz = tuple(float(x) for x in args.rz.replace(",", " ").split())
    except ValueError:
        return _fail(f"rz: expected comma-separated angles in degrees, got {args.rz!r}")
    size = None
    if args.size is not None:
        try:
            size = tuple(int(v) for v in args.size.lower().split("x"))
        except ValueError:
            size = ()
        if len(size) != 2:
            return _fail(f"size: expected WxH with W, H >= 8, e.g. 320x240, got {args.size!r}")
    from .tasks import TaskConfig

    extra = {"background": args.background, **task_options(args, TaskConfig)}
    cfg = SweepConfig(grid=args.grid, rz=rz, method=args.method, renderer=args.renderer,
                      texture=args.texture, protocol=args.protocol, max_iter=args.max_iter, stall_window=args.stall,
                      size=size, sample=args.sample, seed=args.seed, tilt=args.tilt, scene=args.scene,
                      debias=args.debias, as_printed=args.as_printed, extra=extra)
    cfg.validate()
    if args.workers < 1:
        return _fail(f"workers: expected >= 1, got {args.workers}")
    out_dir = _out_dir(args.out)
    total = len(grid_tasks(cfg))
    tty, started = sys.stderr.isatty(), []

    def progress(done, n):
        if not started:  # run_sweep's first call: its checks passed (a refusal is one line), the tasks begin
            started.append(done)
            sys.stderr.write(f"mivs: sweep of {total} tasks ({args.method}, {args.protocol} protocol, "
                             f"{args.renderer}, {args.workers} workers, {args.backend}) into {out_dir}/\n")
            if not tty:
                return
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
        if tty and started:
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
                           method=args.method, renderer=args.renderer).validate()
    out_dir = _out_dir(args.out)
    n = len(path_positions(cfg))

    def start():  # once the first reference's law is built
        sys.stderr.write(f"mivs: learnt {n} reference images over {args.learn_texture}, replaying over "
                         f"{args.texture} with {args.method}\n")

    def progress(k, total, err):
        sys.stderr.write(f"  reference {k}/{total}: error at switch {err * 1e3:.1f} mm\n")

    summary = run_navigation(cfg, progress=progress, on_start=start)
    write_navigation(summary, out_dir)
    plot_navigation(summary, out_dir / "navigation.png")
    print(f"{'converged' if summary['converged'] else 'did not converge'}: {summary['completed_references']}/"
          f"{summary['references']} references, final error {summary['final_error_t_m'] * 1e3:.1f} mm / "
          f"{summary['final_error_r_deg']:.2f} deg, distance to the learned path mean "
          f"{summary['mean_path_distance_m'] * 1e3:.1f} mm, max {summary['max_path_distance_m'] * 1e3:.1f} mm; "
          f"outputs in {out_dir}/")
    return 0


def _figures(args) -> int:
    from .figures import write_figures
    from .report import figures_from
    from .tasks import TaskConfig

    out_dir = _out_dir(args.out)
    made = figures_from(args.sources, out_dir)
    domains = write_figures(out_dir, TaskConfig(texture=args.texture).texture_image())
    for p in made:
        print(f"summary figure: {p}")
    print(f"concave domain (Newton): t_x in [{domains['concave_domain_m'][0]:.3f}, "
          f"{domains['concave_domain_m'][1]:.3f}] m; gradient ascent: [{domains['gradient_ascent_domain_m'][0]:.3f}, "
          f"{domains['gradient_ascent_domain_m'][1]:.3f}] m; figures in {out_dir}/")
    return 0


def _compare(args) -> int:
    from . import laws
    from .plots import plot_comparison
    from .report import comparison_table, write_comparison
    from .tasks import PAPER_TASKS, TaskConfig, check_reference, check_task, run_comparison, task_stop

    cfg = TaskConfig(texture=args.texture, perturb=args.perturb, renderer=args.renderer,
                     start=args.start if args.start is not None else PAPER_TASKS["nominal"],
                     stop=task_stop(max_iter=args.max_iter), as_printed=args.as_printed, debias=args.debias,
                     background=args.background, **task_options(args, TaskConfig))
    check_task(cfg)
    check_reference(cfg)  # the first law's refusal of the reference: one line, before the header
    out_dir = _out_dir(args.out)
    methods = laws.names()
    sys.stderr.write(f"mivs: comparing {', '.join(methods)} ({cfg.renderer}, perturbation {cfg.perturb})\n")
    outcomes = []
    for method in methods:  # one at a time, so that the progress line names the method running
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
    from . import __version__, laws

    try:
        laws.load_plugins()  # methods from MIVS_LAWS and the mivs.laws entry points, before --method's choices
    except ValueError as exc:
        return _fail(str(exc).splitlines()[0])
    parser = _Parser(prog="mivs", description="Mutual-information visual servoing (Dame & Marchand, T-RO 2011).")
    parser.add_argument("--version", action="version", version=f"mivs {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    demo = sub.add_parser("demo", help="the paper's nominal positioning task with MI, in MuJoCo")
    add_task_arguments(demo, demo=True)
    servo = sub.add_parser("servo", help="one positioning task")
    add_task_arguments(servo, demo=False)
    compare = sub.add_parser("compare", help="every method from the same start (Fig. 11)")
    add_compare_arguments(compare)
    sweep = sub.add_parser("sweep", help="the convergence study of Section VI-A (Table I, Fig. 9)")
    add_sweep_arguments(sweep)
    nav = sub.add_parser("navigate", help="learn a path over a map, replay it over a satellite image (Fig. 8)")
    add_navigate_arguments(nav)
    figures = sub.add_parser("figures", help="the cost-function figures (Figs. 2, 4, Appendix)")
    figures.add_argument("--texture", default="coffee")
    figures.add_argument("--from", dest="sources", nargs="*", default=[],
                         help="output folders of earlier servo, compare or sweep runs to summarise (Figs. 5, 6, 9, 11)")
    figures.add_argument("--out", default="mivs-figures")
    sub.add_parser("info", help="version, CPU, kernel instruction-set path, rendering backend, threads")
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
    from mivs._machine import cpu_description

    try:
        import mujoco

        mujoco_version = mujoco.__version__
    except ImportError:
        mujoco_version = "not installed (pip install 'mivs[sim]')"
    print(f"mivs {mivs.__version__}")
    print(f"CPU: {cpu_description()}")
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
    from .tasks import PAPER_TASKS, TaskConfig, check_task, task_stop

    if args.command == "demo":
        cfg = TaskConfig(renderer=args.renderer, stop=task_stop(max_iter=args.max_iter))
    else:
        cfg = TaskConfig(method=args.method, texture=args.texture, reference_texture=args.reference_texture,
                         start=args.start if args.start is not None else PAPER_TASKS["nominal"],
                         scene=args.scene, perturb=args.perturb, renderer=args.renderer,
                         stop=task_stop(max_iter=args.max_iter), gain=args.gain, debias=args.debias, seed=args.seed,
                         tilt=args.tilt, as_printed=args.as_printed, background=args.background,
                         **task_options(args, TaskConfig))
    check_task(cfg)
    return _run(args, cfg)


if __name__ == "__main__":
    sys.exit(main())
