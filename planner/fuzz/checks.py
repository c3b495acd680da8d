"""One fuzz case: a random track driven once and judged.

:func:`drive_case` never raises for a fault of the planner, the loaders or
the drive: an exception becomes ``status = "exception"`` with its text and
traceback in the :class:`DriveOutcome`.
"""
from __future__ import annotations

import dataclasses
import math
import tempfile
import time
import traceback
from typing import Any

import numpy as np

from planner.road.random_tracks import TrackCase

#: Largest error of the Frenet round trip accepted on a random road [m].
ROUND_TRIP_TOL_M = 1e-6


@dataclasses.dataclass(frozen=True)
class DriveOutcome:
    """How a drive on one random track went.

    Attributes:
        name, kind: the case (``closed``, ``open``, ``csv``).
        closed: the road is a lap.
        length_m: lap length or distance to the end line [m] (nan if it did not load).
        s0_m: start station [m].
        status: the drive's status, or ``exception``.
        reason: the drive's reason for a ``no_plan`` (None otherwise).
        exception: ``Type: message`` of an exception (None if none), and
            ``traceback`` its text.
        round_trip_error_m: largest Frenet round-trip error on the road [m].
        unnoticed_off_road: some driven sample's footprint is off the road
            (exact rule) and the drive did not say ``off_road``.
        false_off_road: the drive said ``off_road`` with every sample's
            footprint on the road.
        lap_progress_m: progress driven [m] (closed roads).
        lap_end_error_m: distance along the road from the last sample to s0
            [m] (closed roads that finished; nan otherwise).
        finish_time_s: lap or run time [s] (None if not finished).
        wall_s: wall time of the case [s].
    """

    name: str
    kind: str
    closed: bool = False
    length_m: float = math.nan
    s0_m: float = 0.0
    status: str = "exception"
    reason: str | None = None
    exception: str | None = None
    traceback: str | None = None
    round_trip_error_m: float = math.nan
    unnoticed_off_road: bool = False
    false_off_road: bool = False
    lap_progress_m: float = math.nan
    lap_end_error_m: float = math.nan
    finish_time_s: float | None = None
    wall_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _round_trip_error(road, count: int = 2000, seed: int = 0) -> float:
    """Largest |(s, d) -> (x, y) -> (s, d)| error [m] at random points on the road."""
    rng = np.random.default_rng(seed)
    lo, hi = (0.0, road.length_m) if road.closed else (0.0, road.length_m)
    s = rng.uniform(lo, hi, count)
    d = rng.uniform(-road.w_right(s), road.w_left(s))
    x, y = road.to_cartesian(s, d)
    s2, d2 = road.to_frenet(x, y, s_hint=road.wrap_s(s))
    return float(max(np.max(np.abs(road.unwrap_progress(s2, s) - s)), np.max(np.abs(d2 - d))))


def drive_case(case: TrackCase, manifold: Any, vehicle: Any, surface: Any, config: Any,
               v0_mps: float | None = None) -> DriveOutcome:
    """Load ``case`` through its file, check the round trip, drive one lap
    (closed, from ``case.s0_share`` of the lap) or to the end (open) with a
    planner on ``manifold``, and judge every driven sample with the exact
    footprint rule. ``v0_mps``: start speed (default 13 m/s closed, 12 open).
    Never raises (see the module docstring)."""
    from planner.drive import drive, start_state
    from planner.road import load_road
    from planner.search import Planner

    t0 = time.perf_counter()
    base = {"name": case.name, "kind": case.kind}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            road = load_road(case.write(tmp))
        base |= {"closed": road.closed, "length_m": float(road.length_m)}
        base["round_trip_error_m"] = _round_trip_error(road)
        s0 = float(case.s0_share * road.length_m) if road.closed else 0.0
        base["s0_m"] = s0
        v0 = v0_mps if v0_mps is not None else (13.0 if road.closed else 12.0)
        planner = Planner(manifold, road, vehicle, surface, config)
        res = drive(planner, start_state(road, v0, s_m=s0))
        tr = res.trajectory
        on = road.footprint_on_road(tr.x_m, tr.y_m, tr.psi_rad, vehicle.length_m, vehicle.width_m,
                                    s_hint=road.wrap_s(tr.s_m))
    except Exception as exc:  # noqa: BLE001 - the fuzz run records every fault
        return DriveOutcome(**base, status="exception", exception=f"{type(exc).__name__}: {exc}",
                            traceback=traceback.format_exc(), wall_s=time.perf_counter() - t0)
    all_on = bool(np.all(on))
    progress = float(tr.s_m[-1] - tr.s_m[0])
    end_error = math.nan
    if road.closed and res.status == "finished":
        gap = float(np.mod(road.wrap_s(tr.s_m[-1]) - s0 + 0.5 * road.length_m, road.length_m) - 0.5 * road.length_m)
        end_error = abs(gap)
    return DriveOutcome(**base, status=res.status, reason=res.reason,
                        unnoticed_off_road=(not all_on) and res.status != "off_road",
                        false_off_road=all_on and res.status == "off_road",
                        lap_progress_m=progress, lap_end_error_m=end_error, finish_time_s=res.finish_time_s,
                        wall_s=time.perf_counter() - t0)


_PROCESS: dict[str, Any] = {}


def run_one(case: TrackCase, vehicle: str = "reference_car", surface: str = "gravel") -> DriveOutcome:
    """:func:`drive_case` with the reference car (or ``vehicle``) on gravel
    (or ``surface``), the ESM from its disk cache and the default planner
    config, loaded once per process (a Dask worker keeps them for its later
    cases)."""
    key = (vehicle, surface)
    if _PROCESS.get("key") != key:
        from esm.manifold import load_or_build
        from esm.params import load_surface, load_vehicle
        from planner.config import load_planner_config

        veh, sur = load_vehicle(vehicle), load_surface(surface)
        _PROCESS.update(key=key, vehicle=veh, surface=sur, manifold=load_or_build(veh, sur),
                        config=load_planner_config())
    p = _PROCESS
    return drive_case(case, p["manifold"], p["vehicle"], p["surface"], p["config"])
