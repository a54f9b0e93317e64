"""Figures of tasks, comparisons, sweeps and navigation (matplotlib, headless Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def cost_label(method: str) -> str:
    """What a method's cost is, for figures: its registry entry's label, else "cost"."""
    from . import laws

    return laws.get(method).cost_label if method in laws.names() else "cost"


def _switch_times(events, dt) -> list[float]:
    """When the law changed what its cost measures: a level of the mi law (``switch_iterations``)
    or the hand-over to MI (``switch_iteration``); the cost of velocity call k (from 1) is at (k - 1) dt."""
    events = events or {}
    calls = list(events.get("switch_iterations", []))
    if events.get("switch_iteration") is not None:
        calls.append(events["switch_iteration"])
    return [(k - 1) * dt for k in sorted(set(calls))]


def plot_history(h: dict, method: str, path, events=None) -> Path:
    """Fig. 5 style, from a task's history (result.json): translation error components,
    rotation error, velocities, and the law's cost (MI or SSD), with dotted lines where the
    law switched (``events``: result.json's), which is where its cost jumps."""
    plt = _pyplot()
    comp = np.array(h["error_components"])
    t = np.arange(len(comp)) * h["dt"]
    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5), constrained_layout=True)
    for k, name in enumerate("xyz"):
        ax[0, 0].plot(t, comp[:, k], label=f"t{name}")
    ax[0, 0].set(title="translation error (m)", xlabel="time (s)")
    ax[0, 0].legend()
    for k, name in enumerate("xyz"):
        ax[0, 1].plot(t, comp[:, 3 + k], label=f"r{name}")
    ax[0, 1].plot(t, h["error_r_deg"], "k--", label="|r|")
    ax[0, 1].set(title="rotation error (deg)", xlabel="time (s)")
    ax[0, 1].legend()
    if h["velocity"]:
        vel = np.array(h["velocity"])
        tv = t[: len(vel)]
        for k, name in enumerate(("vx", "vy", "vz")):
            ax[1, 0].plot(tv, vel[:, k], label=f"{name} (m/s)")
        for k, name in enumerate(("wx", "wy", "wz")):
            ax[1, 0].plot(tv, vel[:, 3 + k], "--", label=f"{name} (rad/s)")
        ax[1, 0].legend(fontsize=7, ncol=2)
    ax[1, 0].set(title="camera velocity", xlabel="time (s)")
    if h["cost"]:
        ax[1, 1].plot(t[: len(h["cost"])], h["cost"])
        switches = _switch_times(events, h["dt"])
        for i, ts in enumerate(switches):
            ax[1, 1].axvline(ts, color="0.55", ls=":", lw=1, label=None if i else "the law switched")
        if switches:
            ax[1, 1].legend(fontsize=8)
    ax[1, 1].set(title=cost_label(method), xlabel="time (s)")
    fig.suptitle(f"{method}: {'converged' if h['converged'] else 'not converged'} ({h['reason']}); "
                 f"final {h['error_t_m'][-1] * 1e3:.3g} mm, {h['error_r_deg'][-1]:.3g} deg")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def plot_comparison_summary(summary: dict, path) -> Path:
    """Fig. 11's tables as bars, from a ``mivs compare`` summary.json (green: converged)."""
    plt = _pyplot()
    methods = [m for m in summary if m != "config"]
    fig, ax = plt.subplots(1, 3, figsize=(13, 0.45 * len(methods) + 1.4), constrained_layout=True, sharey=True)
    for a, key, label in zip(ax, ("final_error_t_m", "path_length_m", "geodesic_integral_m2"),
                             ("final error (m)", "path length (m)", "geodesic integral (m^2)"), strict=True):
        vals = [summary[m][key] for m in methods]
        a.barh(methods, vals, color=["g" if summary[m]["converged"] else "r" for m in methods])
        a.set(title=label)
        a.invert_yaxis()
        if key == "final_error_t_m":
            a.set_xscale("log")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def plot_comparison(outcomes, path) -> Path:
    """Fig. 11 style: the 3-D camera trajectories with the straight line to the goal, the
    errors along the run, the initial |I - I*| and each method's final one (contrast x8,
    so that what is left of a converged run shows)."""
    plt = _pyplot()

    panels = [("start", outcomes[0].initial, outcomes[0].desired, None)]
    panels += [(o.config.method, o.final, o.desired, o) for o in outcomes]
    cols = 3
    rows = -(-len(panels) // cols)
    fig = plt.figure(figsize=(16, max(6.0, 2.3 * rows + 1.0)), constrained_layout=True)
    grid = fig.add_gridspec(rows * 2, 2 + cols, width_ratios=[1.7, 1.4] + [1.0] * cols)
    ax = fig.add_subplot(grid[:, 0], projection="3d")
    goal = outcomes[0].w_T_cd[:3, 3]
    start = outcomes[0].result.poses[0][:3, 3]
    ax.plot(*np.stack([start, goal]).T, "k--", label="straight line")
    for o in outcomes:
        c = np.array([p[:3, 3] for p in o.result.poses])
        ax.plot(c[:, 0], c[:, 1], c[:, 2], label=o.config.method)
    ax.scatter(*start, color="b", marker="o")
    ax.scatter(*goal, color="r", marker="*")
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title="camera trajectories")
    ax.legend(fontsize=7)
    et_ax = fig.add_subplot(grid[:rows, 1])
    er_ax = fig.add_subplot(grid[rows:, 1])
    for o in outcomes:
        et_ax.semilogy(np.maximum(o.result.errors_t, 1e-9), label=o.config.method)
        er_ax.semilogy(np.maximum(o.result.errors_r, 1e-9), label=o.config.method)
    et_ax.set(ylabel="translation error (m)", title="errors along the run")
    er_ax.set(xlabel="iteration", ylabel="rotation error (deg)")
    et_ax.legend(fontsize=7, ncol=2)
    shown, image_axes = None, []
    for k, (name, image, desired, o) in enumerate(panels):
        a = fig.add_subplot(grid[2 * (k // cols):2 * (k // cols) + 2, 2 + k % cols])
        image_axes.append(a)
        diff = np.abs(np.asarray(image, float) - np.asarray(desired, float))
        shown = a.imshow(np.clip(8.0 * diff, 0, 255), cmap="magma", vmin=0, vmax=255)
        if o is None:
            et, er = outcomes[0].result.errors_t[0], outcomes[0].result.errors_r[0]
            a.set_title(f"start: {et * 1e3:.3g} mm, {er:.3g} deg", fontsize=8)
        else:
            et, er = o.result.final_error
            a.set_title(f"{name} ({'converged' if o.result.converged else 'not converged'})\n"
                        f"{et * 1e3:.3g} mm, {er:.3g} deg", fontsize=8)
        a.axis("off")
    fig.colorbar(shown, ax=image_axes, label="8 |I - I*|", shrink=0.6)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return Path(path)


def plot_convergence_domain(results, path, rz0=None) -> Path:
    """Fig. 9 style: initial camera centres that converged (green) or not (red), in 3-D
    and in the slices x = 0, y = 0, z = 0 of the grid, for one rz0."""
    plt = _pyplot()
    from .table import STRICT, convergence_hull, meets, sweep_records

    results = sweep_records(results)
    if not results:
        raise ValueError("results: no sweep records to plot")
    rz0 = min(r["rz0"] for r in results) if rz0 is None else rz0
    rs = [r for r in results if r["rz0"] == rz0]
    if not rs:
        raise ValueError(f"rz0: no records at {rz0!r} deg (they have {sorted({r['rz0'] for r in results})})")
    if not all(np.shape(r.get("grid")) == (3,) for r in rs):
        raise ValueError("results: every record needs its 'grid' position (x, y, z), as a sweep writes it")
    pts = np.array([r["grid"] for r in rs], dtype=float)
    ok = np.array([meets(r, STRICT) for r in rs])
    fig = plt.figure(figsize=(14, 3.8), constrained_layout=True)
    fig.get_layout_engine().set(wspace=0.08)  # the 3-D panel's z label lies outside its box
    ax = fig.add_subplot(1, 4, 1, projection="3d")
    hull = convergence_hull(pts[ok])
    title = f"rz0 = {rz0:.0f} deg"
    if hull is not None:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        ax.add_collection3d(Poly3DCollection(hull.points[hull.simplices], facecolor="tab:blue", alpha=0.25,
                                             edgecolor="tab:blue", linewidth=0.3))
        title += f", hull {hull.volume:.2f} m^3"
    ax.scatter(*pts[ok].T, c="g", s=12, label="converged")
    ax.scatter(*pts[~ok].T, c="r", s=4, alpha=0.3, label="not converged")
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title=title)
    ax.legend(fontsize=7)
    for k, (axis, (a, b)) in enumerate(((0, (1, 2)), (1, (0, 2)), (2, (0, 1)))):
        sub = fig.add_subplot(1, 4, 2 + k)
        mid = np.abs(pts[:, axis] - np.median(np.unique(pts[:, axis]))) < 1e-9
        sub.scatter(pts[mid & ok][:, a], pts[mid & ok][:, b], c="g", s=25)
        sub.scatter(pts[mid & ~ok][:, a], pts[mid & ~ok][:, b], c="r", s=25)
        names = "xyz"
        sub.set(title=f"slice {names[axis]} = 0", xlabel=f"{names[a]} (m)", ylabel=f"{names[b]} (m)")
        sub.set_aspect("equal")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def plot_navigation(summary, path) -> Path:
    """Fig. 8 style: the learned and the replayed paths, and reference/current overlays."""
    plt = _pyplot()
    overlays = summary.get("_overlays", [])
    fig = plt.figure(figsize=(4.5 + 3.2 * len(overlays), 4), constrained_layout=True)
    grid = fig.add_gridspec(1, 1 + len(overlays))
    ax = fig.add_subplot(grid[0, 0])
    learned, traj = np.array(summary["learned"]), np.array(summary["trajectory"])
    ax.plot(traj[:, 0], traj[:, 1], "g-", lw=1, label="replayed (satellite)")
    ax.plot(learned[:, 0], learned[:, 1], "ro", ms=3, label="learned (map)")
    ax.set(xlabel="x (m)", ylabel="y (m)", title="camera paths")
    ax.set_aspect("equal")
    ax.legend(fontsize=7)
    for k, (idx, ref, cur) in enumerate(overlays):
        a = fig.add_subplot(grid[0, 1 + k])
        rgb = np.zeros((*ref.shape, 3))
        rgb[..., 0] = ref / 255.0  # reference (map) in red, current (satellite) in green
        rgb[..., 1] = cur / 255.0
        a.imshow(rgb)
        a.set_title(f"reference {idx}: red = map, green = current", fontsize=8)
        a.axis("off")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)
