"""Figures of the OCP and of the planner-versus-optimum report (matplotlib,
Agg backend). Never imported by library code; the command lines call it.

Every function returns PNG bytes. On a road with obstacles the track
figure draws them (:func:`planner.plots_road.draw_obstacles`) and the
signals figure shades their station ranges and adds a panel of the lateral
offset with their cross-sections.
"""
from __future__ import annotations

import io
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from planner.plots_road import draw_obstacles  # noqa: E402
from planner.road import RoadLike  # noqa: E402

PLANNER_STYLE = {"color": "tab:blue", "label": "planner"}
OCP_STYLE = {"color": "tab:red", "label": "OCP optimum", "linestyle": "--"}


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _edges(road: RoadLike, ds_m: float = 0.5):
    smp = road.sample(ds_m)
    left = road.to_cartesian(smp.s_m, smp.w_left_m)
    right = road.to_cartesian(smp.s_m, -smp.w_right_m)
    return smp, left, right


def track_figure(road: RoadLike, planner_traj: Any, ocp_traj: Any, s0_m: float = 0.0,
                 corners: Any = ()) -> bytes:
    """Both paths (CoG) on the road, with the road edges, the start (dot at
    arc length ``s0_m``) and the corner numbers (``ocp.corners.Corner``s, at
    the middle of each, outside the road)."""
    smp, left, right = _edges(road)
    fig, ax = plt.subplots(figsize=(8, 7))
    ax.plot(smp.x_m, smp.y_m, color="0.7", lw=0.8, ls=":")
    ax.plot(*left, color="k", lw=1.0)
    ax.plot(*right, color="k", lw=1.0)
    if planner_traj is not None and len(planner_traj):
        ax.plot(planner_traj.x_m, planner_traj.y_m, lw=1.5, **PLANNER_STYLE)
    ax.plot(ocp_traj.x_m, ocp_traj.y_m, lw=1.5, **OCP_STYLE)
    draw_obstacles(ax, _obstacles(road))
    x0, y0 = road.to_cartesian(_wrap(road, s0_m), 0.0)
    ax.plot([float(x0)], [float(y0)], "ko", ms=4)
    for c in corners:
        sm = _wrap(road, 0.5 * (c.s_start_m + c.s_end_m))
        side = -1.0 if c.direction == "left" else 1.0      # outside of the turn
        w = float(road.w_right(sm) if side < 0 else road.w_left(sm))
        xc, yc = road.to_cartesian(sm, side * (w + 4.0))
        ax.text(float(xc), float(yc), str(c.number), ha="center", va="center", fontsize=8,
                color="tab:green", fontweight="bold")
        ax.plot([float(xc)], [float(yc)], alpha=0.0)        # keep the label inside the axes
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best")
    ax.set_title(f"{road.name}: paths of the centre of gravity")
    return _png(fig)


def _wrap(road: RoadLike, s: float) -> float:
    return float(np.mod(s, road.length_m)) if road.closed else float(s)


def _obstacles(road: Any) -> tuple:
    return tuple(getattr(road, "obstacles", ()) or ())


def _obstacle_bands(road: Any, s0_m: float) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """For each obstacle, its stations in the lap window from ``s0_m`` and
    its lowest and highest lateral offset there (m)."""
    from planner.road.obstacle_constraints import obstacle_cross_sections

    out = []
    L = float(road.length_m)
    for o in _obstacles(road):
        s = np.linspace(o.s_lo_m, o.s_hi_m, max(3, int(np.ceil((o.s_hi_m - o.s_lo_m) / 0.05)) + 1))
        lo, hi = obstacle_cross_sections(o, road, s)
        has = np.isfinite(lo)
        if not np.any(has):
            continue
        shift = L * np.floor((float(s[0]) - s0_m) / L) if road.closed else 0.0
        out.append((s[has] - shift, lo[has], hi[has]))
    return out


def signals_figure(planner_traj: Any, ocp_traj: Any, planner_s_m: Any = None, corners: Any = (),
                   road: Any = None, s0_m: float = 0.0) -> bytes:
    """v, beta, r, delta and lambda against s for both; ``planner_s_m``: the
    planner's arc length in the lap window (default its ``s_m``); corners
    shaded and numbered. With a ``road`` that has obstacles, their station
    ranges (in the lap window from ``s0_m``) are shaded too, and a first
    panel shows the lateral offset d of both with the obstacles'
    cross-sections."""
    rows = [("v_mps", "v (m/s)"), ("beta_rad", "beta (rad)"), ("yaw_rate_radps", "r (rad/s)"),
            ("delta_rad", "delta (rad)"), ("lam", "lambda (-)")]
    bands = _obstacle_bands(road, s0_m) if road is not None else []
    if bands:
        rows = [("d_m", "d (m)")] + rows
    fig, axes = plt.subplots(len(rows), 1, figsize=(9, 11 + 2 * bool(bands)), sharex=True)
    if planner_traj is not None and planner_s_m is None:
        planner_s_m = planner_traj.s_m
    for ax, (attr, label) in zip(axes, rows):
        for c in corners:
            ax.axvspan(c.s_start_m, c.s_end_m, color="0.9", zorder=0)
        for k, (s, lo, hi) in enumerate(bands):
            if attr == "d_m":
                ax.fill_between(s, lo, hi, color="tab:orange", alpha=0.85, zorder=3,
                                label="obstacles" if k == 0 else None)
            else:
                ax.axvspan(float(s[0]), float(s[-1]), color="tab:orange", alpha=0.3, zorder=0)
        if planner_traj is not None and len(planner_traj):
            ax.plot(planner_s_m, getattr(planner_traj, attr), lw=1.0, **PLANNER_STYLE)
        drawstyle = "steps-post" if attr in ("delta_rad", "lam") else "default"
        ax.plot(ocp_traj.s_m, getattr(ocp_traj, attr), lw=1.2, drawstyle=drawstyle, **OCP_STYLE)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for c in corners:
        axes[0].annotate(str(c.number), (0.5 * (c.s_start_m + c.s_end_m), 1.0), xycoords=("data", "axes fraction"),
                         ha="center", va="bottom", fontsize=8, color="tab:green")
    axes[0].legend(loc="best")
    axes[-1].set_xlabel("s (m)" + ("; corners shaded" if len(corners) else "")
                        + ("; obstacles' stations in orange" if bands else ""))
    return _png(fig)


def mesh_study_figure(study: Any) -> bytes:
    """Minimum time against the number of mesh intervals."""
    n = np.asarray(study.n_intervals, dtype=float)
    t = np.asarray(study.min_time_s, dtype=float)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogx(n, t, "o-", color="tab:red")
    for ni, ti in zip(n, t):
        if np.isfinite(ti):
            ax.annotate(f"{ti:.4f} s", (ni, ti), textcoords="offset points", xytext=(4, 6), fontsize=8)
    ax.set_xlabel("mesh intervals N")
    ax.set_ylabel("minimum time (s)")
    ax.grid(alpha=0.3, which="both")
    ax.set_title("OCP mesh study")
    return _png(fig)


def report_figures(comp: Any) -> dict[str, bytes]:
    """The figures of :func:`ocp.compare.write_report`, by name."""
    ptraj = comp.drive.trajectory
    corners = comp.corners()
    return {"track": track_figure(comp.road, ptraj, comp.ocp.trajectory, comp.s0_m, corners),
            "signals": signals_figure(ptraj, comp.ocp.trajectory, comp.planner_lap_s(), corners, comp.road,
                                      comp.s0_m),
            "mesh_study": mesh_study_figure(comp.study)}
