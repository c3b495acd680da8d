"""Pictures of a drive (matplotlib, Agg backend). Never imported by library code."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from esm.model import StateIndex  # noqa: E402
from planner.drive import DRIFT_THRESHOLD_RAD, DriveResult  # noqa: E402
from planner.plots_road import draw_obstacles  # noqa: E402
from planner.road import Road  # noqa: E402


def _road(ax, road: Road, s_lo: float | None = None, s_hi: float | None = None) -> None:
    smp = road.sample(0.5)
    s = smp.s_m
    if road.closed is False:
        s = np.linspace(-20.0, road.length_m + 20.0, 800)
    xl, yl = road.to_cartesian(s, road.w_left(s))
    xr, yr = road.to_cartesian(s, -road.w_right(s))
    xc, yc = road.xy(s)
    ax.plot(xl, yl, "k-", lw=0.8)
    ax.plot(xr, yr, "k-", lw=0.8)
    ax.plot(xc, yc, color="0.6", lw=0.5, ls="--")
    if not road.closed:
        for sl in (0.0, road.finish_s_m):
            x, y = road.to_cartesian([sl, sl], [road.w_left(sl), -road.w_right(sl)])
            ax.plot(x, y, "k-", lw=1.5)
    draw_obstacles(ax, road.obstacles, label=None)


def _car(ax, x, y, psi, length, width, **kw) -> None:
    a = 0.5 * length * np.array([1, 1, -1, -1, 1])
    b = 0.5 * width * np.array([1, -1, -1, 1, 1])
    c, s = np.cos(psi), np.sin(psi)
    ax.plot(x + a * c - b * s, y + a * s + b * c, **kw)


def plot_trajectory(result: DriveResult, road: Road, path: Path, car=(4.5, 2.0)) -> None:
    """Driven path on the track, coloured by |beta|, with car outlines where it drifts."""
    tr = result.trajectory
    fig, ax = plt.subplots(figsize=(8, 7))
    _road(ax, road)
    pts = np.column_stack([tr.x_m, tr.y_m])
    segs = np.stack([pts[:-1], pts[1:]], axis=1)
    lc = LineCollection(segs, cmap="viridis", linewidths=2.0)
    lc.set_array(np.abs(tr.beta_rad[:-1]))
    lc.set_clim(0.0, max(0.8, float(np.max(np.abs(tr.beta_rad)))))
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, label="|beta| [rad]")
    every = max(1, int(round(0.4 / max(np.median(np.diff(tr.t_s)), 1e-3)))) if len(tr) > 1 else 1
    for i in range(0, len(tr), every):
        if abs(tr.beta_rad[i]) > DRIFT_THRESHOLD_RAD:
            _car(ax, tr.x_m[i], tr.y_m[i], tr.psi_rad[i], *car, color="tab:red", lw=0.7)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]")
    t = f"{result.finish_time_s:.2f} s" if result.finish_time_s is not None else result.status
    ax.set_title(f"{road.name}: {t}, max |beta| {result.max_abs_beta_rad:.2f} rad, "
                 f"drift share {100 * result.drift_time_share:.0f} %")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_states(result: DriveResult, path: Path) -> None:
    """Reference dynamical states over time: v, beta, r, delta, lam."""
    tr = result.trajectory
    fig, axes = plt.subplots(5, 1, figsize=(8, 9), sharex=True)
    for ax, y, lab in zip(axes, (tr.v_mps, tr.beta_rad, tr.yaw_rate_radps, tr.delta_rad, tr.lam),
                          ("v [m/s]", "beta [rad]", "r [rad/s]", "delta [rad]", "lambda [-]")):
        ax.plot(tr.t_s, y, lw=1.0)
        ax.set_ylabel(lab); ax.grid(alpha=0.3)
    for th in (DRIFT_THRESHOLD_RAD, -DRIFT_THRESHOLD_RAD):
        axes[1].axhline(th, color="tab:red", lw=0.6, ls="--")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_tree(result: DriveResult, road: Road, path: Path, car=(4.5, 2.0)) -> int | None:
    """One cycle's exploration: explored branches, closed nodes, chosen path
    and car frames along it. Returns the cycle index drawn (None if no tree)."""
    cands = [(i, p) for i, p in enumerate(result.plans) if p.tree is not None and p.feasible]
    if not cands:
        return None
    i, plan = max(cands, key=lambda ip: (abs(ip[1].states[0, StateIndex.R]), -ip[0]))
    tree = plan.tree
    fig, ax = plt.subplots(figsize=(8, 7))
    _road(ax, road)
    if len(tree.edge_x_m):
        ax.add_collection(LineCollection(np.stack([tree.edge_x_m, tree.edge_y_m], axis=-1),
                                         colors="tab:red", linewidths=0.4, alpha=0.5))
    ax.plot(tree.closed_x_m, tree.closed_y_m, "o", color="tab:green", ms=2.5, label="closed nodes")
    X, Y, P = plan.state(StateIndex.X), plan.state(StateIndex.Y), plan.state(StateIndex.PSI)
    ax.plot(X, Y, color="tab:blue", lw=1.8, label="chosen path")
    for k in range(0, len(X), max(1, (len(X) - 1) // (2 * max(plan.depth, 1)))):
        _car(ax, X[k], Y[k], P[k], *car, color="deepskyblue", lw=0.8)
    pad = 15.0
    allx = np.concatenate([tree.edge_x_m.ravel(), X]); ally = np.concatenate([tree.edge_y_m.ravel(), Y])
    ax.set_xlim(allx.min() - pad, allx.max() + pad); ax.set_ylim(ally.min() - pad, ally.max() + pad)
    ax.set_aspect("equal"); ax.legend(loc="best", fontsize=8)
    ax.set_title(f"cycle {i} at t = {plan.t_s[0]:.1f} s: {plan.stats.nodes_expanded} expanded, "
                 f"{plan.stats.primitives_evaluated} primitives")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return i


def animate(result: DriveResult, road: Road, path: Path, max_frames: int = 150, car=(4.5, 2.0)) -> None:
    """GIF of the drive with each cycle's planned horizon (Pillow, small).

    The road and the axes are drawn once; each frame then draws only what
    moves (the driven path, the planned horizon, the car and the title) over
    that background, so a frame costs a few milliseconds instead of a redraw
    of the whole figure."""
    from PIL import Image

    tr = result.trajectory
    plans = [p for p in result.plans if p.feasible]
    n = len(tr)
    frames = np.unique(np.linspace(0, n - 1, min(max_frames, n)).astype(int))
    fig, ax = plt.subplots(figsize=(6, 5), dpi=60)
    _road(ax, road)
    ax.set_aspect("equal")
    line, = ax.plot([], [], color="tab:orange", lw=1.5, animated=True)
    horizon, = ax.plot([], [], color="tab:blue", lw=1.0, ls="--", animated=True)
    body, = ax.plot([], [], color="tab:red", lw=1.0, animated=True)
    title = ax.set_title(" ")
    title.set_animated(True)
    starts = np.array([p.t_s[0] for p in plans]) if plans else np.zeros(0)
    a = 0.5 * car[0] * np.array([1, 1, -1, -1, 1]); b = 0.5 * car[1] * np.array([1, -1, -1, 1, 1])
    canvas = fig.canvas
    canvas.draw()                                  # the background: road, axes, ticks
    background = canvas.copy_from_bbox(fig.bbox)
    size = canvas.get_width_height()
    images = []
    for i in frames:
        line.set_data(tr.x_m[: i + 1], tr.y_m[: i + 1])
        c, s = np.cos(tr.psi_rad[i]), np.sin(tr.psi_rad[i])
        body.set_data(tr.x_m[i] + a * c - b * s, tr.y_m[i] + a * s + b * c)
        if len(starts):
            j = int(np.searchsorted(starts, tr.t_s[i], side="right")) - 1
            if j >= 0:
                horizon.set_data(plans[j].state(StateIndex.X), plans[j].state(StateIndex.Y))
        title.set_text(f"t = {tr.t_s[i]:.1f} s, v = {tr.v_mps[i]:.1f} m/s, beta = {tr.beta_rad[i]:+.2f} rad")
        canvas.restore_region(background)
        for artist in (line, horizon, body, title):
            fig.draw_artist(artist)
        images.append(Image.frombuffer("RGBA", size, bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1))
    plt.close(fig)
    images[0].save(str(path), save_all=True, append_images=images[1:], duration=100, loop=0)


def save_all(result: DriveResult, road: Road, out: Path, car=(4.5, 2.0)) -> list[Path]:
    """Write every picture of a drive into ``out``; return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "trajectory.png", out / "states.png", out / "tree.png", out / "drive.gif"]
    plot_trajectory(result, road, paths[0], car)
    plot_states(result, paths[1])
    if plot_tree(result, road, paths[2], car) is None:
        paths.remove(paths[2])
    animate(result, road, paths[-1], car=car)
    return paths
