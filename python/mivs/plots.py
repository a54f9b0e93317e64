"""Figures of a finished task (matplotlib, headless Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_errors(outcome, path) -> Path:
    """Fig. 5 style: translation error components, rotation error, velocities, MI (or SSD)."""
    plt = _pyplot()
    res, cfg = outcome.result, outcome.config
    t = np.arange(len(res.poses)) * cfg.dt
    comp = res.error_components(outcome.w_T_cd)
    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5), constrained_layout=True)
    for k, name in enumerate("xyz"):
        ax[0, 0].plot(t, comp[:, k], label=f"t{name}")
    ax[0, 0].set(title="translation error (m)", xlabel="time (s)")
    ax[0, 0].legend()
    for k, name in enumerate("xyz"):
        ax[0, 1].plot(t, comp[:, 3 + k], label=f"r{name}")
    ax[0, 1].plot(t, res.errors_r, "k--", label="|r|")
    ax[0, 1].set(title="rotation error (deg)", xlabel="time (s)")
    ax[0, 1].legend()
    if res.velocities:
        vel = np.array(res.velocities)
        tv = t[: len(vel)]
        for k, name in enumerate(("vx", "vy", "vz")):
            ax[1, 0].plot(tv, vel[:, k], label=f"{name} (m/s)")
        for k, name in enumerate(("wx", "wy", "wz")):
            ax[1, 0].plot(tv, vel[:, 3 + k], "--", label=f"{name} (rad/s)")
        ax[1, 0].legend(fontsize=7, ncol=2)
    ax[1, 0].set(title="camera velocity", xlabel="time (s)")
    if res.costs:
        ax[1, 1].plot(t[: len(res.costs)], res.costs)
    ax[1, 1].set(title="MI (nats)" if cfg.method == "mi" else "cost", xlabel="time (s)")
    et, er = res.final_error
    fig.suptitle(f"{cfg.method}: {'converged' if res.converged else 'not converged'} ({res.reason}); "
                 f"final {et * 1e3:.3g} mm, {er:.3g} deg")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)
