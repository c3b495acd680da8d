"""Pictures of roads (library code never imports this module).

:func:`plot_road` draws a track: the centreline coloured by curvature (with a
colour bar), both edges, the start line, the end line of an open road, a
direction-of-travel arrow, the obstacles and, for an open road, a dashed
glimpse of its straight extensions. :func:`draw_obstacles` draws obstacles
on any axes (every picture of a drive, and the OCP's report, use it).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from planner.road import Road


OBSTACLE_STYLE = dict(facecolor="tab:orange", edgecolor="black", alpha=0.85, lw=0.8)
"""Patch style of the obstacles in every picture."""


def draw_obstacles(ax, obstacles, label: str | None = "obstacles", zorder: float = 6, **style) -> None:
    """Draw ``obstacles`` (:mod:`planner.road.obstacles` shapes, e.g.
    ``road.obstacles``) on the matplotlib axes ``ax``, with their exact
    outline (a circle as a circle), filled; ``label`` goes on the first one
    (for a legend); ``style`` overrides :data:`OBSTACLE_STYLE`."""
    from matplotlib.patches import Circle as CirclePatch, Polygon as PolygonPatch

    kw = {**OBSTACLE_STYLE, **style}
    for k, o in enumerate(obstacles):
        lab = label if k == 0 else None
        if o.kind == "circle":
            patch = CirclePatch((o.x_m, o.y_m), o.radius_m, label=lab, zorder=zorder, **kw)
        elif o.kind == "rectangle":
            patch = PolygonPatch(o.corners(), closed=True, label=lab, zorder=zorder, **kw)
        else:
            patch = PolygonPatch(o.vertices(), closed=True, label=lab, zorder=zorder, **kw)
        ax.add_patch(patch)


def _cross_line(ax, road: Road, s: float, colour: str, label: str) -> None:
    x, y = road.to_cartesian(np.array([s, s]), np.array([-road.w_right(s), road.w_left(s)]))
    ax.plot(x, y, color=colour, lw=3, solid_capstyle="butt", label=label, zorder=4)


def plot_road(road: Road, ax=None, ds_m: float = 0.5, title: str | None = None):
    """Draw ``road`` on ``ax`` (a new figure if None); return the figure.

    Lengths in metres on equal axes; the colour bar shows curvature kappa
    [1/m], left turns positive."""
    if ax is None:
        fig = Figure(figsize=(9, 8), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    smp = road.sample(ds_m)
    s = smp.s_m
    for w, name in ((smp.w_left_m, "left edge"), (-smp.w_right_m, "right edge")):
        ex, ey = road.to_cartesian(s, w)
        ax.plot(ex, ey, color="0.15", lw=1.2, label="road edges" if name == "left edge" else None)
    if not road.closed:
        for a, b in ((-30.0, 0.0), (road.length_m, road.length_m + 30.0)):
            se = np.linspace(a, b, 31)
            for w in (road.w_left(se), -road.w_right(se)):
                ex, ey = road.to_cartesian(se, w)
                ax.plot(ex, ey, color="0.6", lw=1.0, ls="--")
            cx, cy = road.xy(se)
            ax.plot(cx, cy, color="0.6", lw=0.8, ls=":")
    pts = np.column_stack([smp.x_m, smp.y_m])
    segs = np.stack([pts[:-1], pts[1:]], axis=1)
    kmax = float(np.max(np.abs(smp.kappa_1pm))) or 1.0
    lc = LineCollection(segs, cmap="coolwarm", norm=Normalize(-kmax, kmax), linewidths=2.5, zorder=3)
    lc.set_array(0.5 * (smp.kappa_1pm[:-1] + smp.kappa_1pm[1:]))
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, shrink=0.8, label="centreline curvature kappa [1/m] (left turn > 0)")
    _cross_line(ax, road, 0.0, "tab:green", "start line" + (" / lap line" if road.closed else ""))
    if not road.closed:
        _cross_line(ax, road, road.finish_s_m, "tab:red", "end line")
    # Direction of travel: an arrow along the centreline a little after the start.
    s_arrow = min(0.04 * road.length_m + 5.0, 0.3 * road.length_m)
    x0, y0 = road.xy(s_arrow)
    th = float(road.theta(s_arrow))
    size = max(6.0, 0.03 * max(np.ptp(smp.x_m), np.ptp(smp.y_m)))
    ax.annotate("", xy=(x0 + size * np.cos(th), y0 + size * np.sin(th)), xytext=(x0, y0),
                arrowprops=dict(arrowstyle="-|>", color="black", lw=2, mutation_scale=20), zorder=5)
    ax.plot([], [], marker=r"$\rightarrow$", ls="", color="black", ms=12, label="direction of travel")
    draw_obstacles(ax, road.obstacles)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    w_lo, w_hi = road.width_range_m
    width = f"{w_lo:.1f} m" if abs(w_hi - w_lo) < 0.05 else f"{w_lo:.1f}-{w_hi:.1f} m"
    ax.set_title(title or f"{road.name}: {road.length_m:.1f} m, {'closed' if road.closed else 'open'}, "
                 f"min radius {road.min_radius_m:.1f} m, width {width}")
    ax.legend(loc="best", fontsize=8)
    return fig


def save_road_plot(road: Road, path: str | Path, dpi: int = 120, title_suffix: str | None = None) -> Path:
    """Write the picture of ``road`` to ``path`` (PNG, PDF, SVG by suffix);
    parent folders are created; ``title_suffix`` (e.g. "reference_car on
    snow") is added to the title. Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = plot_road(road)
    if title_suffix:
        ax = fig.axes[0]
        ax.set_title(f"{ax.get_title()}; {title_suffix}")
    fig.savefig(path, dpi=dpi)
    return path
