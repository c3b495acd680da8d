"""Picture of a closed-loop drive (matplotlib, Agg backend): the reference
against the driven path, and the tracking errors over the progress s.
Never imported by library code (the CLI draws it)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from esm.model import StateIndex  # noqa: E402
from planner.drive import DriveResult  # noqa: E402
from planner.plots import _road  # noqa: E402
from planner.road import Road  # noqa: E402


def plot_tracking(result: DriveResult, road: Road, path: Path) -> None:
    """Write ``path``: top, the road with the committed reference (at each
    driven time) and the driven path; below, the lateral, heading and
    side-slip errors over the driven progress s, with the saturated share
    and the error figures in the title. Nothing is drawn without a
    tracking report (perfect actuation)."""
    tk = result.tracking
    if tk is None:
        return
    S = StateIndex
    tr = result.trajectory
    fig = plt.figure(figsize=(9, 11))
    grid = fig.add_gridspec(4, 1, height_ratios=[3, 1, 1, 1])
    ax = fig.add_subplot(grid[0])
    _road(ax, road)
    ax.plot(tk.ref_states[:, S.X], tk.ref_states[:, S.Y], color="tab:blue", lw=1.2, label="reference")
    ax.plot(tr.x_m, tr.y_m, color="tab:orange", lw=1.0, ls="--", label="driven (true)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    t = f"{result.finish_time_s:.2f} s" if result.finish_time_s is not None else result.status
    ax.set_title(f"{road.name}: {t}; lateral error rms {tk.lateral_error_rms_m:.3f} m, max "
                 f"{tk.lateral_error_max_m:.3f} m; beta error rms {tk.beta_error_rms_rad:.3f} rad; "
                 f"saturated {100 * tk.saturation_share:.0f} %", fontsize=9)
    rows = (("lateral_m", "lateral error [m]"), ("heading_rad", "heading error [rad]"),
            ("beta_rad", "beta error [rad]"))
    axes = [fig.add_subplot(grid[i + 1]) for i in range(len(rows))]
    for a, (key, label) in zip(axes, rows):
        a.plot(tk.s_m, tk.errors[key], lw=0.9)
        a.axhline(0.0, color="0.5", lw=0.5)
        a.set_ylabel(label); a.grid(alpha=0.3)
    axes[-1].set_xlabel("s [m]")
    for a in axes[:-1]:
        a.sharex(axes[-1])
    if len(tk.s_m):
        axes[-1].set_xlim(float(np.min(tk.s_m)), float(np.max(tk.s_m)))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
