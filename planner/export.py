"""Trajectories in the formats racing stacks read: TUM's race trajectory and
ForzaETH's waypoint JSON.

Pure functions on a :class:`planner.trajectory.Trajectory` (a planner drive
or an OCP optimum) and, for ForzaETH, the road it was driven on; the
``write_*`` functions write atomically (:mod:`esm.common.atomic_write`).

**TUM race trajectory** (``raceline_tum.csv``). Matched to
``helper_funcs_glob/src/export_traj_race.py`` of TUMFTM's
global_racetrajectory_optimization: two ``# `` comment lines (TUM writes a
UUID and the SHA-1 of its ggv file there; here they say where the line comes
from and name the heading convention), then the header line as numpy's
``savetxt(..., header=...)`` writes it, *with* its ``# `` prefix::

    # s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2

then one row per sample, formatted ``%.7f`` and joined by ``"; "``. Readers
that skip three lines, and ``numpy.loadtxt(path, delimiter=";")`` (which
skips ``#`` lines), both read it. The columns:

* ``s_m`` [m]: arc length of the driven (x, y) path from its first sample
  (the sum of the distances between successive samples), increasing;
* ``x_m``, ``y_m`` [m]: the centre of gravity;
* ``psi_rad`` [rad]: heading of the path's tangent, i.e. the course
  ``psi + beta`` (yaw plus side slip), not the body's yaw, which differs
  from it by up to a radian in a drift. Convention ``"north"`` (default,
  TUM's: trajectory_planning_helpers' ``calc_head_curv_num`` subtracts pi/2
  from ``atan2(dy, dx)`` and ``normalize_psi`` wraps into [-pi, pi)): 0
  pointing north (+y), counter-clockwise positive, so driving east (+x) is
  -pi/2. Convention ``"east"`` (f1tenth racelines, ForzaETH): 0 pointing
  east (+x), counter-clockwise positive. Both are wrapped into [-pi, pi).
* ``kappa_radpm`` [1/m]: curvature of the path, left turns positive, from
  the model's kinematics: the course rate ``yaw_rate + dbeta/dt`` over the
  speed (``dbeta/dt`` by central differences in time). The yaw rate is a
  state, so only the slowly varying side slip is differenced, which keeps
  the curvature accurate on the OCP's coarse mesh as well.
* ``vx_mps`` [m/s]: speed along the path (the model's ``v``);
* ``ax_mps2`` [m/s^2]: its time derivative (central differences in time).

Samples that repeat the previous one (no time or no distance between them)
are dropped, so ``s_m`` strictly increases.

**Side-car** (``raceline_states.csv``): what TUM's format has no column for,
on the same rows: ``s_m, t_s, beta_rad, yaw_rate_radps, delta_rad, lambda``,
a comma CSV with one header line, like the project's ``trajectory.csv``.

**ForzaETH waypoints** (``raceline_forzaeth.json``). Matched to ForzaETH's
race_stack: the per-waypoint keys and their order are the fields of
``f110_utils/libs/f110_msgs/msg/Wpnt.msg`` (``id, s_m, d_m, x_m, y_m,
d_right, d_left, psi_rad, kappa_radpm, vx_mps, ax_mps2``); the file is the
document ``planner/gb_optimizer/src/readwrite_global_waypoints.py`` writes
and reads (``stack_master/maps/<map>/global_waypoints.json``): a dict with
``map_info_str`` and ``est_lap_time`` (``{"data": ...}``), the waypoint
arrays ``centerline_waypoints``, ``global_traj_wpnts_iqp`` and
``global_traj_wpnts_sp`` (``{"header": {...}, "wpnts": [...]}``) and the
marker arrays (``{"markers": [...]}``, left empty here). As in ForzaETH's
global planner, the waypoints are the reference line of their own Frenet
frame: ``s_m`` is the arc length along them (the TUM ``s_m``) and ``d_m`` is
0; ``psi_rad`` is east-zero (ForzaETH's ``conv_psi`` turns TUM's north-zero
heading into it). ``d_right`` and ``d_left`` [m] are the room from the point
to the road's right and left edges, along the road's normal at the point's
road station (ForzaETH measures the distance to its boundary polylines;
the two agree on straights). Our line fills both ``global_traj_wpnts_iqp``
and ``global_traj_wpnts_sp``, so the stack runs whichever it is set to
follow; ``centerline_waypoints`` is the road's centreline.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from esm.common.atomic_write import write_text

EXPORT_FORMATS = ("tum", "forzaeth")
"""Values of ``--export``."""

HEADINGS = ("north", "east")
"""Heading conventions of the TUM export: 0 pointing north (TUM's) or east (f1tenth's)."""

TUM_COLUMNS = ("s_m", "x_m", "y_m", "psi_rad", "kappa_radpm", "vx_mps", "ax_mps2")
TUM_HEADER = "; ".join(TUM_COLUMNS)
"""Header of TUM's race trajectory (written after ``# ``, as TUM does)."""

STATES_COLUMNS = ("s_m", "t_s", "beta_rad", "yaw_rate_radps", "delta_rad", "lambda")
"""Columns of the side-car ``raceline_states.csv``."""

WAYPOINT_KEYS = ("id", "s_m", "d_m", "x_m", "y_m", "d_right", "d_left", "psi_rad", "kappa_radpm",
                 "vx_mps", "ax_mps2")
"""Keys of one ForzaETH waypoint, in the order of its ``Wpnt`` message."""

FILE_NAMES = {"tum": ("raceline_tum.csv", "raceline_states.csv"), "forzaeth": ("raceline_forzaeth.json",)}
"""Files each export format writes into the output folder."""

_HEADING_TEXT = {
    "north": "north (0 pointing north, +y; counter-clockwise positive; in [-pi, pi); TUM's convention)",
    "east": "east (0 pointing east, +x; counter-clockwise positive; in [-pi, pi); f1tenth's convention)",
}
_ROS_HEADER = {"seq": 0, "stamp": {"secs": 0, "nsecs": 0}, "frame_id": ""}


@dataclasses.dataclass(frozen=True)
class Raceline:
    """A trajectory as a race line (all arrays of shape (N,), N >= 2).

    Attributes:
        s_m: arc length of the driven path from its first sample [m], increasing.
        x_m, y_m: position of the centre of gravity [m].
        psi_rad: heading of the path's tangent (course, yaw + side slip) [rad]
            in the convention ``heading``, wrapped into [-pi, pi).
        kappa_radpm: curvature of the path [1/m], left turns positive.
        vx_mps: speed along the path [m/s].
        ax_mps2: its time derivative [m/s^2].
        heading: ``"north"`` or ``"east"`` (see :data:`HEADINGS`).
        t_s: time [s]; beta_rad: side slip [rad]; yaw_rate_radps [rad/s];
        delta_rad: steering [rad]; lam: rear slip [-] (the side-car's columns).
        road_s_m, road_d_m: the road's Frenet coordinates of each sample [m]
            (``s`` unwrapped over laps, ``d`` left positive).
    """

    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    psi_rad: np.ndarray
    kappa_radpm: np.ndarray
    vx_mps: np.ndarray
    ax_mps2: np.ndarray
    heading: str
    t_s: np.ndarray
    beta_rad: np.ndarray
    yaw_rate_radps: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray
    road_s_m: np.ndarray
    road_d_m: np.ndarray

    def __len__(self) -> int:
        return len(self.s_m)

    def tum_array(self) -> np.ndarray:
        """The TUM columns (:data:`TUM_COLUMNS`) as an (N, 7) array."""
        return np.column_stack([getattr(self, c) for c in TUM_COLUMNS])


def wrap_angle(a):
    """Angle(s) [rad] wrapped into [-pi, pi) (as TUM's ``normalize_psi``)."""
    return np.mod(np.asarray(a, dtype=float) + math.pi, 2.0 * math.pi) - math.pi


def _derivative(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """dy/dt by central differences (second order, also at the ends when N >= 3)."""
    return np.gradient(y, t, edge_order=2 if len(t) >= 3 else 1)


def tum_raceline(traj, heading: str = "north") -> Raceline:
    """The race line of a trajectory (see the module docstring for each column).

    Args:
        traj: a :class:`planner.trajectory.Trajectory` (time increasing).
        heading: ``"north"`` (TUM's, default) or ``"east"``.

    Raises:
        ValueError: unknown ``heading``; fewer than two distinct samples;
            time not increasing; a speed that is not positive.
    """
    if heading not in HEADINGS:
        raise ValueError(f"heading must be one of {', '.join(HEADINGS)}; got {heading!r}")
    t = np.asarray(traj.t_s, dtype=float)
    x, y = np.asarray(traj.x_m, dtype=float), np.asarray(traj.y_m, dtype=float)
    if len(t) < 2:
        raise ValueError(f"a race line needs at least two samples; the trajectory has {len(t)}")
    dt, step = np.diff(t), np.hypot(np.diff(x), np.diff(y))
    if np.any(dt < 0):
        raise ValueError("the trajectory's time must not decrease")
    keep = np.concatenate([[True], (dt > 0) & (step > 0)])
    if keep.sum() < 2:
        raise ValueError("a race line needs at least two distinct samples")
    cols = {name: np.asarray(getattr(traj, name), dtype=float)[keep]
            for name in ("t_s", "x_m", "y_m", "psi_rad", "v_mps", "beta_rad", "yaw_rate_radps", "delta_rad",
                         "lam", "s_m", "d_m")}
    t, v = cols["t_s"], cols["v_mps"]
    if not np.all(v > 0):
        raise ValueError("the speed must be positive everywhere for a race line (its curvature is course "
                         "rate over speed)")
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(cols["x_m"]), np.diff(cols["y_m"])))])
    course = np.unwrap(cols["psi_rad"] + cols["beta_rad"])
    kappa = (cols["yaw_rate_radps"] + _derivative(cols["beta_rad"], t)) / v
    psi = wrap_angle(course - (0.5 * math.pi if heading == "north" else 0.0))
    return Raceline(s_m=s, x_m=cols["x_m"], y_m=cols["y_m"], psi_rad=psi, kappa_radpm=kappa, vx_mps=v,
                    ax_mps2=_derivative(v, t), heading=heading, t_s=t, beta_rad=cols["beta_rad"],
                    yaw_rate_radps=cols["yaw_rate_radps"], delta_rad=cols["delta_rad"], lam=cols["lam"],
                    road_s_m=cols["s_m"], road_d_m=cols["d_m"])


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def tum_csv_text(line: Raceline, description: str = "sbmp trajectory") -> str:
    """The text of ``raceline_tum.csv``: two ``# `` comment lines (``description``
    and the heading convention), the ``# ``-prefixed header, ``;`` rows."""
    lines = [f"# {_one_line(description)}; s_m: arc length of the driven path; psi_rad, kappa_radpm: heading "
             "and curvature of the path (course = yaw + side slip), left turns positive",
             f"# psi_rad heading convention: {_HEADING_TEXT[line.heading]}",
             f"# {TUM_HEADER}"]
    lines += ["; ".join(f"{v:.7f}" for v in row) for row in line.tum_array()]
    return "\n".join(lines) + "\n"


def write_tum_raceline(path: str | Path, line: Raceline, description: str = "sbmp trajectory") -> Path:
    """Write :func:`tum_csv_text` to ``path`` atomically; return the path."""
    write_text(path, tum_csv_text(line, description))
    return Path(path)


def states_csv_text(line: Raceline) -> str:
    """The text of the side-car ``raceline_states.csv`` (:data:`STATES_COLUMNS`)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(STATES_COLUMNS)
    for row in zip(line.s_m, line.t_s, line.beta_rad, line.yaw_rate_radps, line.delta_rad, line.lam):
        w.writerow([f"{v:.9g}" for v in row])
    return buf.getvalue()


def write_states_sidecar(path: str | Path, line: Raceline) -> Path:
    """Write :func:`states_csv_text` to ``path`` atomically; return the path."""
    write_text(path, states_csv_text(line))
    return Path(path)


def _road_station(road, s):
    """Road stations [m] for width look-ups: modulo the lap on a closed road."""
    s = np.asarray(s, dtype=float)
    return np.mod(s, road.length_m) if road.closed else s


def forzaeth_waypoints(traj, road) -> list[dict]:
    """ForzaETH waypoints of a trajectory: one dict a sample, keys
    :data:`WAYPOINT_KEYS` (see the module docstring for their meaning).

    Args:
        traj: a :class:`planner.trajectory.Trajectory`.
        road: the road it was driven on (any :class:`planner.road.RoadLike`).
    """
    line = tum_raceline(traj, heading="east")
    s_road = _road_station(road, line.road_s_m)
    d_left = np.asarray(road.w_left(s_road), dtype=float) - line.road_d_m
    d_right = np.asarray(road.w_right(s_road), dtype=float) + line.road_d_m
    return [{"id": i, "s_m": float(line.s_m[i]), "d_m": 0.0, "x_m": float(line.x_m[i]), "y_m": float(line.y_m[i]),
             "d_right": float(d_right[i]), "d_left": float(d_left[i]), "psi_rad": float(line.psi_rad[i]),
             "kappa_radpm": float(line.kappa_radpm[i]), "vx_mps": float(line.vx_mps[i]),
             "ax_mps2": float(line.ax_mps2[i])} for i in range(len(line))]


def centreline_waypoints(road, ds_m: float = 0.25) -> list[dict]:
    """ForzaETH waypoints of the road's centreline at stations at most
    ``ds_m`` [m] apart (speed and acceleration 0: the centreline is no plan)."""
    smp = road.sample(ds_m)
    psi = wrap_angle(smp.theta_rad)
    return [{"id": i, "s_m": float(smp.s_m[i]), "d_m": 0.0, "x_m": float(smp.x_m[i]), "y_m": float(smp.y_m[i]),
             "d_right": float(smp.w_right_m[i]), "d_left": float(smp.w_left_m[i]), "psi_rad": float(psi[i]),
             "kappa_radpm": float(smp.kappa_1pm[i]), "vx_mps": 0.0, "ax_mps2": 0.0} for i in range(len(smp.s_m))]


def forzaeth_document(traj, road, description: str = "sbmp trajectory", centreline_ds_m: float = 0.25) -> dict:
    """The whole ``global_waypoints.json`` document of ForzaETH's stack for
    a trajectory on a road (see the module docstring)."""
    wpnts = forzaeth_waypoints(traj, road)
    lap_s = float(traj.t_s[-1] - traj.t_s[0])
    v_max = max(w["vx_mps"] for w in wpnts)
    info = f"{_one_line(description)}; estimated lap time: {lap_s:.4f}s; maximum speed: {v_max:.4f}m/s; "
    line = {"header": dict(_ROS_HEADER), "wpnts": wpnts}
    return {
        "map_info_str": {"data": info},
        "est_lap_time": {"data": lap_s},
        "centerline_markers": {"markers": []},
        "centerline_waypoints": {"header": dict(_ROS_HEADER), "wpnts": centreline_waypoints(road, centreline_ds_m)},
        "global_traj_markers_iqp": {"markers": []},
        "global_traj_wpnts_iqp": line,
        "global_traj_markers_sp": {"markers": []},
        "global_traj_wpnts_sp": line,
        "trackbounds_markers": {"markers": []},
    }


def write_forzaeth(path: str | Path, traj, road, description: str = "sbmp trajectory",
                   centreline_ds_m: float = 0.25) -> Path:
    """Write :func:`forzaeth_document` as compact JSON (as ForzaETH's
    ``json.dump`` does) to ``path`` atomically; return the path.

    Raises:
        ValueError: a number in the document is not finite.
    """
    doc = forzaeth_document(traj, road, description, centreline_ds_m)
    write_text(path, json.dumps(doc, allow_nan=False) + "\n")
    return Path(path)


def export_paths(out_dir: str | Path, formats: Iterable[str], suffix: str = "") -> list[Path]:
    """The files :func:`write_exports` writes for ``formats`` into ``out_dir``
    (``suffix`` goes before the extension, e.g. ``_planner``)."""
    out = Path(out_dir)
    names = [n for f in formats for n in FILE_NAMES[f]]
    return [out / (Path(n).stem + suffix + Path(n).suffix) for n in names]


def write_exports(out_dir: str | Path, traj, road, formats: Iterable[str], heading: str = "north",
                  description: str = "sbmp trajectory", suffix: str = "") -> list[Path]:
    """Write the exports ``formats`` (each of :data:`EXPORT_FORMATS`) of a
    trajectory into ``out_dir``: ``"tum"`` writes ``raceline_tum.csv`` (in
    the convention ``heading``) and ``raceline_states.csv``, ``"forzaeth"``
    writes ``raceline_forzaeth.json``; ``suffix`` goes before each
    extension. ``description`` is the first comment of the TUM file and the
    start of ForzaETH's ``map_info_str``. Returns the paths written.

    Raises:
        ValueError: an unknown format, or see :func:`tum_raceline`.
    """
    formats = tuple(formats)
    bad = [f for f in formats if f not in EXPORT_FORMATS]
    if bad:
        raise ValueError(f"unknown export format {bad[0]!r}; choose from {', '.join(EXPORT_FORMATS)}")
    written: list[Path] = []
    if "tum" in formats:
        line = tum_raceline(traj, heading)
        tum_path, states_path = export_paths(out_dir, ["tum"], suffix)
        written += [write_tum_raceline(tum_path, line, description), write_states_sidecar(states_path, line)]
    if "forzaeth" in formats:
        (json_path,) = export_paths(out_dir, ["forzaeth"], suffix)
        written.append(write_forzaeth(json_path, traj, road, description))
    return written


# ------------------------------------------------------------ command line

def _export_list(text: str) -> tuple[str, ...]:
    """argparse type of ``--export``: one format or a comma list of them."""
    values = tuple(v.strip() for v in text.split(",") if v.strip())
    for v in values or (text,):
        if v not in EXPORT_FORMATS:
            raise argparse.ArgumentTypeError(
                f"invalid choice: {v!r} (choose from {', '.join(repr(f) for f in EXPORT_FORMATS)})")
    return values


def add_export_arguments(parser: argparse.ArgumentParser, what: str = "the trajectory") -> None:
    """Add ``--export FORMAT[,FORMAT]`` (repeatable) and ``--tum-heading
    north|east`` to a command's parser; read them back with
    :func:`export_formats`. ``what`` names the trajectory exported, for the help."""
    parser.add_argument("--export", action="append", type=_export_list, default=[], metavar="tum|forzaeth",
                        help=f"also write {what} for racing stacks: 'tum' (raceline_tum.csv, TUM's "
                             "'s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2' race trajectory, and "
                             "raceline_states.csv with beta, yaw rate, steering, slip and time on the same s) "
                             "or 'forzaeth' (raceline_forzaeth.json, ForzaETH's global waypoints); repeat "
                             "it or give a comma list such as tum,forzaeth")
    parser.add_argument("--tum-heading", choices=HEADINGS, default="north",
                        help="psi_rad of the TUM export: 0 pointing 'north' (+y; TUM's convention, default) "
                             "or 'east' (+x; f1tenth's)")


def export_formats(values: Sequence[Sequence[str]]) -> tuple[str, ...]:
    """The formats of the parsed ``--export`` options, each once, in order."""
    seen: list[str] = []
    for group in values:
        seen += [f for f in group if f not in seen]
    return tuple(seen)
