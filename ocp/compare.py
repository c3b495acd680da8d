"""Planner against the optimum on one scenario: the comparison behind
``python -m ocp.report``.

:func:`run_comparison` drives the planner (:func:`planner.drive.drive_scenario`)
and solves the OCP from the same start state on the same road, with the same
car and surface, plus a mesh study of the OCP. Both start at arc length
``s0_m`` on the centreline (a closed lap ends there again). The corners of the
lap (:func:`ocp.corners.find_corners`) give the per-corner table: entry, apex
and exit speed and the time in each corner for both, and the time the planner
loses there. :func:`write_report` writes ``report.md`` (with PNG figures
beside it), a self-contained ``report.html`` (figures embedded as base64),
``summary.json`` (``planner_time_s``, ``ocp_time_s``, ``ratio``, ``corners``,
``planner_family_time_share``, ..., and under ``refined`` the same figures of
a second drive with the refinement stage on) and the trajectories
(``planner_trajectory.csv``, ``refined_trajectory.csv``, ``ocp_trajectory.csv``). Figures are made by
:mod:`ocp.plots`, which this module does not import: the caller passes them
in as PNG bytes.
"""
from __future__ import annotations

import base64
import dataclasses
import html
import logging
import math
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from esm.common.atomic_write import write_bytes, write_json, write_text
from ocp import corners as corners_mod
from ocp.optimize import MeshStudy, mesh_study, scenario, solve
from ocp.result import OcpResult
from planner.drive import replanning_times_ms
from planner.road import RoadLike

log = logging.getLogger(__name__)

#: |beta| above which the car counts as drifting, rad (MODEL.md section 4).
DRIFT_THRESHOLD_RAD = 0.4


@dataclasses.dataclass
class Comparison:
    """Both drives of one scenario.

    Attributes:
        track: track name as given.
        road: the road.
        v0_mps: start speed, m/s.
        drive: the planner's ``DriveResult`` (or an object with its fields).
        ocp: the OCP solve on the report's mesh.
        study: mesh study of the OCP.
        s0_m: start arc length of both, m.
        refined: a second drive of the same scenario with the refinement
            stage on (``refine.enabled``), or None.
    """

    track: str
    road: RoadLike
    v0_mps: float
    drive: Any
    ocp: OcpResult
    study: MeshStudy
    s0_m: float = 0.0
    refined: Any = None

    def with_refinement(self) -> "Comparison | None":
        """The same comparison with the refined drive as the planner's (None without one)."""
        return None if self.refined is None else dataclasses.replace(self, drive=self.refined, refined=None)

    def corners(self) -> list[corners_mod.Corner]:
        """Corners of the lap from ``s0_m`` (:func:`ocp.corners.find_corners`)."""
        return corners_mod.find_corners(self.road, self.s0_m)

    def _lap_series(self, traj: Any):
        if traj is None or not len(traj):
            return None
        return traj.t_s, corners_mod.to_lap_window(self.road, traj.s_m, self.s0_m), traj.v_mps

    def planner_lap_s(self) -> np.ndarray | None:
        """The planner's progress in the lap window, m (None without a trajectory)."""
        ser = self._lap_series(self.drive.trajectory)
        return None if ser is None else ser[1]

    def corner_rows(self) -> list[dict[str, Any]]:
        """The per-corner table (:func:`ocp.corners.corner_table`)."""
        ocp = self._lap_series(self.ocp.trajectory) if self.ocp.success else None
        return corners_mod.corner_table(self.corners(), self._lap_series(self.drive.trajectory), ocp)

    @property
    def planner_time_s(self) -> float | None:
        """Planner's finish time, s (None if it did not finish)."""
        d = self.drive
        return float(d.finish_time_s) if d.completed and d.finish_time_s is not None else None

    @property
    def ocp_time_s(self) -> float | None:
        """Minimum time, s (None if Ipopt failed)."""
        return self.ocp.min_time_s if self.ocp.success else None

    @property
    def ratio(self) -> float | None:
        """Planner time over the optimum (>= 1 for a sound comparison)."""
        if self.planner_time_s is None or self.ocp_time_s is None:
            return None
        return self.planner_time_s / self.ocp_time_s

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures of both (units in the keys)."""
        d, o = self.drive, self.ocp
        pt = replanning_times_ms(d.plan_time_ms)
        rows = self.corner_rows()
        return {
            "track": str(self.road.name),
            "vehicle": o.problem["vehicle"]["name"],
            "surface": o.problem["surface"]["name"],
            "v0_mps": self.v0_mps,
            "s0_m": self.s0_m,
            "planner_time_s": self.planner_time_s,
            "ocp_time_s": self.ocp_time_s,
            "ratio": self.ratio,
            "planner_status": str(d.status),
            "planner_completed": bool(d.completed),
            "planner_on_road": bool(d.on_road),
            "planner_max_abs_beta_rad": float(d.max_abs_beta_rad),
            "planner_drift_time_share": float(d.drift_time_share),
            "planner_replans": int(d.replans),
            "planner_failed_plans": _int_or_none(getattr(d, "failed_plans", None)),
            "planner_unsafe_plans": _int_or_none(getattr(d, "unsafe_plans", None)),
            "planner_family_time_share": {str(k): float(v) for k, v in dict(getattr(d, "family_share", {})).items()},
            "planner_plan_time_median_ms": float(np.median(pt)) if pt.size else None,
            "planner_plan_time_max_ms": float(np.max(pt)) if pt.size else None,
            "ocp_status": o.status,
            "ocp_success": o.success,
            "ocp_N": len(o.mesh.s_m) - 1,
            "ocp_iterations": o.iterations,
            "ocp_solve_time_s": o.solve_time_s,
            "ocp_max_abs_beta_rad": o.max_abs_beta_rad,
            "ocp_drift_time_share": o.trajectory.drift_time_share(DRIFT_THRESHOLD_RAD),
            "obstacles": len(getattr(self.road, "obstacles", ()) or ()),
            "planner_obstacle_clearance_m": _clearance(d),
            "ocp_obstacle_clearance_m": _ocp_clearance(o),
            "ocp_obstacles": list(o.obstacles),
            "mesh_study": self.study.to_dict(),
            "corner_rule": {"radius_max_m": corners_mod.RADIUS_MAX_M, "smooth_m": corners_mod.SMOOTH_M,
                            "merge_gap_m": corners_mod.MERGE_GAP_M, "min_turn_rad": corners_mod.MIN_TURN_RAD},
            "corners": rows,
            **corners_mod.time_lost_split(rows, self.planner_time_s, self.ocp_time_s),
            **({"refined": self.with_refinement().refined_summary()} if self.refined is not None else {}),
        }

    def refined_summary(self) -> dict[str, Any]:
        """The planner's figures of this comparison (for the refined drive of
        another): lap, ratio, cycles, refinement counters, corners."""
        d = self.drive
        pt = replanning_times_ms(d.plan_time_ms)
        rows = self.corner_rows()
        return {"planner_time_s": self.planner_time_s, "ratio": self.ratio, "planner_status": str(d.status),
                "planner_on_road": bool(d.on_road), "planner_replans": int(d.replans),
                "refined_plans": int(getattr(d, "refined_plans", 0)),
                "refine_fallbacks": dict(getattr(d, "refine_fallbacks", {})),
                "planner_plan_time_median_ms": float(np.median(pt)) if pt.size else None,
                "planner_plan_time_max_ms": float(np.max(pt)) if pt.size else None,
                "planner_obstacle_clearance_m": _clearance(d),
                "corners": rows, **corners_mod.time_lost_split(rows, self.planner_time_s, self.ocp_time_s)}


def _int_or_none(x: Any) -> int | None:
    return None if x is None else int(x)


def _clearance(drive: Any) -> float | None:
    """The drive's smallest exact distance from an obstacle [m] (None without obstacles)."""
    c = getattr(drive, "obstacle_clearance_m", None)
    return float(c) if c is not None and math.isfinite(c) else None


def _ocp_clearance(res: OcpResult) -> float | None:
    """The OCP's smallest exact distance from an obstacle, at and between its nodes [m] (None without)."""
    if res.obstacle_clearance_m is None:
        return None
    return float(min(res.obstacle_clearance_m, res.obstacle_clearance_between_m))


def run_comparison(track: str, v0_mps: float | None = None, n_intervals: int | None = None, *,
                   drive_fn: Callable[..., Any] | None = None, planner_config: str | Path | None = None,
                   settings: Any = None, study_factors: tuple[int, ...] = (1, 2, 4),
                   s0_m: float = 0.0, vehicle: str = "reference_car", surface: str = "gravel",
                   refine_config: str | Path | None = None, guess: str | None = None,
                   max_wall_time_s: float | None = None, obstacles: str | Path | None = None) -> Comparison:
    """Drive the planner and solve the OCP on the scenario ``track``, both
    from arc length ``s0_m`` (on the centreline, heading along the road,
    beta = r = 0).

    Args:
        track: shipped track name or track file.
        v0_mps: start speed, m/s (default 12 open, 13 closed).
        n_intervals: OCP mesh (default: the accuracy rule of ocp.problem); the mesh
            study solves ``N/4, N/2, N`` (factors of ``N // 4``) and reuses
            this solve as its finest.
        drive_fn: ``drive_scenario``-like callable
            ``(track, v0_mps, laps=1, config_path=None, s0_m=0.0) -> DriveResult``
            (default :func:`planner.drive.drive_scenario`).
        planner_config: planner settings file (default: the shipped one).
        settings: :class:`ocp.problem.OcpSettings` for the OCP.
        s0_m: start arc length, m (default 0); a closed lap ends there again.
        vehicle, surface: shipped names or YAML files, for the planner and the OCP.
        refine_config: if given, a planner settings file with the refinement
            on (e.g. ``planner/configs/refine.yaml``): the scenario is driven a
            second time with it (:attr:`Comparison.refined`).
        guess: the OCP's first guess: 'centreline' or 'profile' (see
            :mod:`ocp.guess`), 'planner' (the first drive's lap, if it
            finished), or ``None`` (the settings' ``options.guess``).
        max_wall_time_s: wall-clock limit of each Ipopt run, s (default: the settings').
        obstacles: an obstacle sidecar file (or a shipped name) added to the
            track's own obstacles, for both the planner and the OCP.

    Raises:
        esm.common.errors.EsmError: bad track, bad start, bad settings.
    """
    from ocp.cli import with_car_and_surface, with_solve_flags

    problem = with_car_and_surface(scenario(track, v0_mps=v0_mps, n_intervals=n_intervals, settings=settings,
                                            s0_m=s0_m, obstacles=obstacles), vehicle, surface)
    top = max(study_factors[-1], 1)
    if n_intervals is None and problem.n_intervals % top:
        problem = problem.with_mesh(top * -(-problem.n_intervals // top))   # reuse the solve in the study
    v0 = problem.start.v_mps
    if drive_fn is None:
        from planner.drive import drive_scenario as drive_fn
    log.info("driving the planner on '%s' from s0 = %.1f m, v0 = %.1f m/s", problem.road.name, s0_m, v0)
    car = {} if (vehicle, surface) == ("reference_car", "gravel") else {"vehicle": vehicle, "surface": surface}
    if obstacles is not None:
        car["obstacles"] = obstacles
    drive = drive_fn(track, v0, laps=1, config_path=planner_config, s0_m=s0_m, **car)
    log.info("planner: %s, finish time %s s", drive.status,
             "–" if drive.finish_time_s is None else f"{drive.finish_time_s:.2f}")
    refined = None
    if refine_config is not None:
        log.info("driving again with the refinement (%s)", refine_config)
        refined = drive_fn(track, v0, laps=1, config_path=refine_config, s0_m=s0_m, **car)
    problem = with_solve_flags(problem, guess, max_wall_time_s)
    warm = drive.trajectory if guess == "planner" and drive.status == "finished" else None
    if guess == "planner" and warm is None:
        log.warning("guess 'planner': the planner ended '%s'; the OCP starts from the %s guess",
                    drive.status, problem.options.guess)
    res = solve(problem, warm_start=warm)
    base = max(4, problem.n_intervals // max(study_factors[-1], 1))
    study_problem = problem.with_mesh(base)
    known = {problem.n_intervals: res} if base * study_factors[-1] == problem.n_intervals else {}
    study = mesh_study(study_problem, study_factors, known=known)
    return Comparison(track=track, road=problem.road, v0_mps=v0, drive=drive, ocp=res, study=study,
                      s0_m=float(problem.start.s_m), refined=refined)


def _fmt(x: Any, spec: str = ".3f") -> str:
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    return format(x, spec)


def table_rows(comp: Comparison) -> list[tuple[str, str, str]]:
    """The comparison table: (figure, planner, OCP) as text."""
    s = comp.summary()
    ocp_time = _fmt(s["ocp_time_s"]) if comp.ocp.success else f"no optimum ({comp.ocp.status})"
    plan_time = _fmt(s["planner_time_s"]) if s["planner_time_s"] is not None else f"did not finish ({s['planner_status']})"
    return [
        ("finish time (s)", plan_time, ocp_time),
        ("ratio planner / optimum", _fmt(s["ratio"], ".4f"), "1"),
        ("status", s["planner_status"], s["ocp_status"]),
        ("stayed on the road", "yes" if s["planner_on_road"] else "no", "yes (constraint)"),
        ("max abs(beta) (rad)", _fmt(s["planner_max_abs_beta_rad"]), _fmt(s["ocp_max_abs_beta_rad"])),
        (f"time share drifting (abs(beta) > {DRIFT_THRESHOLD_RAD} rad)",
         _fmt(s["planner_drift_time_share"]), _fmt(s["ocp_drift_time_share"])),
        ("planning time per cycle, median / max (ms)",
         f"{_fmt(s['planner_plan_time_median_ms'], '.1f')} / {_fmt(s['planner_plan_time_max_ms'], '.1f')}", "–"),
        ("replanning cycles", str(s["planner_replans"]), "–"),
        ("failed / unsafe cycles", f"{_fmt(s['planner_failed_plans'], 'd')} / {_fmt(s['planner_unsafe_plans'], 'd')}",
         "–"),
        ("share of driven time per primitive family", family_text(s["planner_family_time_share"]), "–"),
        ("OCP solve time (s)", "–", f"{s['ocp_solve_time_s']:.2f} ({s['ocp_iterations']} iterations, N = {s['ocp_N']})"),
    ] + ([("smallest distance from an obstacle (m; OCP: at and between its nodes, and the sides it passed them on)",
           _fmt(s["planner_obstacle_clearance_m"]),
           _fmt(s["ocp_obstacle_clearance_m"]) + (" (" + ", ".join(f"{o['obstacle']} {o['side']}"
                                                                  for o in s["ocp_obstacles"]) + ")"
                                                  if s["ocp_obstacles"] else ""))]
         if s["obstacles"] else [])


def family_text(share: dict[str, float]) -> str:
    """``"transient 81 %, esm 15 %, ..."`` (largest first; "–" if empty)."""
    if not share:
        return "–"
    return ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(share.items(), key=lambda kv: (-kv[1], kv[0])))


#: Columns of the per-corner table: (header, key of a corner row, format).
CORNER_COLUMNS = (
    ("corner", "corner", "d"), ("turn", "direction", ""), ("s (m)", None, ""),
    ("min R (m)", "min_radius_m", ".1f"), ("turning (deg)", "turning_deg", ".0f"),
    ("entry v planner / OCP (m/s)", ("planner_entry_v_mps", "ocp_entry_v_mps"), ".1f"),
    ("apex v planner / OCP (m/s)", ("planner_apex_v_mps", "ocp_apex_v_mps"), ".1f"),
    ("exit v planner / OCP (m/s)", ("planner_exit_v_mps", "ocp_exit_v_mps"), ".1f"),
    ("time planner / OCP (s)", ("planner_time_s", "ocp_time_s"), ".2f"),
    ("time lost (s)", "time_lost_s", "+.2f"), ("gap at exit (s)", "gap_at_exit_s", "+.2f"),
)


def corner_text_rows(rows: Sequence[dict[str, Any]]) -> list[list[str]]:
    """The per-corner table as text (columns :data:`CORNER_COLUMNS`)."""
    out = []
    for r in rows:
        cells = []
        for _, key, spec in CORNER_COLUMNS:
            if key is None:
                cells.append(f"{r['s_start_m']:.1f}–{r['s_end_m']:.1f}")
            elif isinstance(key, tuple):
                cells.append(" / ".join(_fmt(r[k], spec) for k in key))
            else:
                cells.append(_fmt(r[key], spec) if spec else str(r[key]))
        out.append(cells)
    return out


def study_rows(study: MeshStudy) -> list[tuple[str, str, str, str]]:
    """Mesh-study table: (N, minimum time, Ipopt status, solve time) as text."""
    return [(str(n), _fmt(t if np.isfinite(t) else None, ".4f"), st, f"{ts:.2f}")
            for n, t, st, ts in zip(study.n_intervals, study.min_time_s, study.status, study.solve_time_s)]


def _corner_intro(s: dict[str, Any]) -> str:
    rule = s["corner_rule"]
    return (f"Corners: where the curvature, averaged over {rule['smooth_m']:g} m, is tighter than "
            f"R = {rule['radius_max_m']:g} m with one sign, runs of one sign less than {rule['merge_gap_m']:g} m "
            f"apart merged, turning at least {math.degrees(rule['min_turn_rad']):.0f} deg; entry and exit where "
            "the centreline's curvature crosses that radius. Apex: the lowest speed between them. "
            "Time lost: the planner's time in the corner minus the OCP's; gap at exit: the planner's time at "
            "the exit minus the OCP's.")


def _refined_intro(rs: dict[str, Any]) -> str:
    fb = ", ".join(f"{k} {v}" for k, v in rs["refine_fallbacks"].items()) or "none"
    return (f"The same scenario driven again with the refinement stage on (planner/refine.py): "
            f"{rs['refined_plans']} of {rs['planner_replans']} cycles refined; refinements not committed, "
            f"by reason: {fb}. The pictures further down show the drive with the search alone; 'refined' in the "
            f"family share is the time driven on refined plans.")


def _lost_text(s: dict[str, Any]) -> str:
    if s["time_lost_total_s"] is None or s["time_lost_corners_s"] is None:
        return ""
    return (f"Time lost against the optimum: {s['time_lost_total_s']:.2f} s in total, "
            f"{s['time_lost_corners_s']:.2f} s in the corners, {s['time_lost_elsewhere_s']:.2f} s elsewhere.")


def write_report(comp: Comparison, out_dir: str | Path, figures: dict[str, bytes] | None = None,
                 note: str = "") -> dict[str, Path]:
    """Write ``report.md`` (+ ``<figure>.png``), ``report.html``,
    ``summary.json`` and the trajectories ``planner_trajectory.csv`` and
    ``ocp_trajectory.csv`` (the latter only for a successful solve).

    Args:
        figures: PNG images by name (e.g. from :func:`ocp.plots.report_figures`).
        note: free text added under the title (e.g. a caveat).
    """
    out = Path(out_dir)
    figures = figures or {}
    s = comp.summary()
    name = s["track"]
    rows = table_rows(comp)
    srows = study_rows(comp.study)
    crows = corner_text_rows(s["corners"])
    cheads = [h for h, _, _ in CORNER_COLUMNS]
    car = f"{comp.ocp.problem['vehicle']['name']} on {comp.ocp.problem['surface']['name']}"
    start = (f"Start: s = {comp.s0_m:g} m, d = 0, heading along the road, v0 = {comp.v0_mps:g} m/s, beta = r = 0; "
             f"{car}; footprint rule on all four corners.")
    titles = {"track": "Both trajectories on the track", "signals": "States and inputs against s",
              "mesh_study": "Mesh study of the OCP"}
    md = [f"# Planner against the minimum-time optimum: `{name}`", ""]
    md += [start, ""]
    if note:
        md += [note, ""]
    md += ["| figure | planner | OCP |", "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows] + [""]
    md += ["## Corners", "", _corner_intro(s), ""]
    if crows:
        md += ["| " + " | ".join(cheads) + " |", "|" + "---|" * len(cheads)]
        md += ["| " + " | ".join(r) + " |" for r in crows] + [""]
    else:
        md += ["No corner on this road.", ""]
    if _lost_text(s):
        md += [_lost_text(s), ""]
    ref = comp.with_refinement()
    if ref is not None:
        rs = s["refined"]
        md += ["## With refinement", "", _refined_intro(rs), ""]
        md += ["| figure | planner, refined | OCP |", "|---|---|---|"]
        md += [f"| {a} | {b} | {c} |" for a, b, c in table_rows(ref)] + [""]
        rrows = corner_text_rows(rs["corners"])
        if rrows:
            md += ["| " + " | ".join(cheads) + " |", "|" + "---|" * len(cheads)]
            md += ["| " + " | ".join(r) + " |" for r in rrows] + [""]
        if _lost_text(rs):
            md += [_lost_text(rs), ""]
    md += ["## Mesh study", "", "| N | minimum time (s) | Ipopt status | solve time (s) |", "|---|---|---|---|"]
    md += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in srows] + [""]
    for key, png in figures.items():
        md += [f"## {titles.get(key, key)}", "", f"![{key}]({key}.png)", ""]

    esc = html.escape
    h = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>",
         f"<title>Planner vs optimum: {esc(name)}</title>",
         "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
         "table{border-collapse:collapse}td,th{border:1px solid #999;padding:4px 8px}"
         "img{max-width:100%}</style></head><body>",
         f"<h1>Planner against the minimum-time optimum: <code>{esc(name)}</code></h1>",
         f"<p>{esc(start)}</p>"]
    if note:
        h.append(f"<p>{esc(note)}</p>")
    h.append("<table><tr><th>figure</th><th>planner</th><th>OCP</th></tr>")
    h += [f"<tr><td>{esc(a)}</td><td>{esc(b)}</td><td>{esc(c)}</td></tr>" for a, b, c in rows]
    h += ["</table><h2>Corners</h2>", f"<p>{esc(_corner_intro(s))}</p>"]
    if crows:
        h.append("<table><tr>" + "".join(f"<th>{esc(c)}</th>" for c in cheads) + "</tr>")
        h += ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in crows]
        h.append("</table>")
    else:
        h.append("<p>No corner on this road.</p>")
    if _lost_text(s):
        h.append(f"<p>{esc(_lost_text(s))}</p>")
    if ref is not None:
        h += ["<h2>With refinement</h2>", f"<p>{esc(_refined_intro(rs))}</p>",
              "<table><tr><th>figure</th><th>planner, refined</th><th>OCP</th></tr>"]
        h += [f"<tr><td>{esc(a)}</td><td>{esc(b)}</td><td>{esc(c)}</td></tr>" for a, b, c in table_rows(ref)]
        h.append("</table>")
        if rrows:
            h.append("<table><tr>" + "".join(f"<th>{esc(c)}</th>" for c in cheads) + "</tr>")
            h += ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rrows]
            h.append("</table>")
        if _lost_text(rs):
            h.append(f"<p>{esc(_lost_text(rs))}</p>")
    h.append("<h2>Mesh study</h2><table><tr><th>N</th><th>minimum time (s)</th>"
             "<th>Ipopt status</th><th>solve time (s)</th></tr>")
    h += [f"<tr><td>{a}</td><td>{b}</td><td>{esc(c)}</td><td>{d}</td></tr>" for a, b, c, d in srows]
    h.append("</table>")
    for key, png in figures.items():
        b64 = base64.b64encode(png).decode("ascii")
        h += [f"<h2>{esc(titles.get(key, key))}</h2>", f"<img alt='{esc(key)}' src='data:image/png;base64,{b64}'>"]
    h.append("</body></html>")

    paths = {}
    for key, png in figures.items():
        paths[key] = out / f"{key}.png"
        write_bytes(paths[key], png)
    paths["report_md"] = out / "report.md"
    write_text(paths["report_md"], "\n".join(md))
    paths["report_html"] = out / "report.html"
    write_text(paths["report_html"], "\n".join(h) + "\n")
    paths["summary"] = out / "summary.json"
    write_json(paths["summary"], s)
    if comp.drive.trajectory is not None and len(comp.drive.trajectory):
        paths["planner_trajectory"] = out / "planner_trajectory.csv"
        comp.drive.trajectory.to_csv(paths["planner_trajectory"])
    if ref is not None and ref.drive.trajectory is not None and len(ref.drive.trajectory):
        paths["refined_trajectory"] = out / "refined_trajectory.csv"
        ref.drive.trajectory.to_csv(paths["refined_trajectory"])
    if comp.ocp.success:
        paths["ocp_trajectory"] = out / "ocp_trajectory.csv"
        comp.ocp.trajectory.to_csv(paths["ocp_trajectory"])
    return paths
