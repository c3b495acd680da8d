"""The reference scenarios (MODEL.md section 4) as :class:`~ocp.problem.OcpProblem` s.

:func:`scenario_problem` builds the problem on a road object,
:func:`scenario` on a track name or file. The default mesh size is the
mesh rule's (:func:`ocp.mesh.mesh_size`).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from esm.params import Surface, Vehicle, load_surface, load_vehicle
from ocp.errors import OcpError
from ocp.mesh import mesh_size
from ocp.problem import DEFAULT_V0_CLOSED_MPS, DEFAULT_V0_OPEN_MPS, OcpProblem, OcpSettings, StartState
from planner.road import RoadLike


def scenario_problem(road: RoadLike, *, v0_mps: float | None = None, n_intervals: int | None = None,
                     vehicle: str | Path | Vehicle = "reference_car",
                     surface: str | Path | Surface = "gravel",
                     settings: OcpSettings | None = None, s0_m: float = 0.0) -> OcpProblem:
    """The reference-scenario problem on ``road`` (MODEL.md section 4).

    Start at arc length ``s0_m`` (default 0) on the centreline, heading along
    the road, ``beta = r = 0``, speed ``v0_mps`` (default 12 m/s on an open
    road, 13 m/s on a closed one); the end is the finish line of an open road,
    or one full lap of a closed one (back at ``s0_m``). Without
    ``n_intervals``, the mesh rule's size.

    Raises:
        OcpError: ``s0_m`` not a finite arc length on the road (before the
            finish line of an open road; within one lap of a closed one).
    """
    closed = bool(road.closed)
    if v0_mps is None:
        v0_mps = DEFAULT_V0_CLOSED_MPS if closed else DEFAULT_V0_OPEN_MPS
    s_finish = float(road.length_m) if closed else float(road.finish_s_m)
    s0 = float(s0_m)
    if not (math.isfinite(s0) and 0.0 <= s0 < (road.length_m if closed else s_finish)):
        raise OcpError(f"s0 = {s0_m} m: the start must lie on the road, in [0, "
                       f"{road.length_m if closed else s_finish:.3f}) m")
    s_end = s0 + float(road.length_m) if closed else s_finish
    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    surf = surface if isinstance(surface, Surface) else load_surface(surface)
    settings = settings or OcpSettings()
    problem = OcpProblem(
        vehicle=veh, surface=surf, road=road,
        start=StartState(s_m=s0, v_mps=float(v0_mps)),
        s_end_m=s_end, n_intervals=int(n_intervals) if n_intervals is not None else 10,
        weights=settings.weights, options=settings.options, ipopt=settings.ipopt)
    if n_intervals is None:
        problem = problem.with_mesh(mesh_size(problem))
    return problem


def scenario(track: str, *, v0_mps: float | None = None, n_intervals: int | None = None,
             d0_m: float = 0.0, settings: OcpSettings | None = None, s0_m: float = 0.0,
             obstacles: str | Path | None = None) -> OcpProblem:
    """The reference-scenario problem on a track (shipped name or file),
    with the obstacles of a sidecar file ``obstacles`` (a path or a shipped
    name) added to the track's own (:func:`planner.road.load_road`).

    Start at ``s = s0_m`` (default 0), lateral offset ``d0_m`` (0: the centreline), heading
    along the road, ``beta = r = 0``, speed ``v0_mps`` (default 12 m/s open,
    13 m/s closed); end at the finish line, or after one lap of a closed track.

    Raises:
        planner.errors.RoadError: unknown or malformed track or obstacle file.
    """
    from planner.road import load_road

    problem = scenario_problem(load_road(track, obstacles=obstacles), v0_mps=v0_mps, n_intervals=n_intervals, settings=settings,
                               s0_m=s0_m)
    if d0_m:
        problem = dataclasses.replace(problem, start=dataclasses.replace(problem.start, n_m=float(d0_m)))
    return problem
