"""The task list of a sweep and the task itself.

A :class:`SweepTask` is one scenario: a track, a surface, a vehicle, a
planner config, a plant (:mod:`planner.plant`: the car the drive really
drives), an obstacle sidecar file (or none: the track's own obstacles
only) and a start point (arc length ``s0_m`` on the centreline, heading
along the road, speed ``v0_mps``, beta = r = 0). :func:`run_task` drives it
once with the receding-horizon planner (the same library calls as
:func:`planner.drive.drive_scenario`, so its row equals a single
``python -m planner drive`` of the scenario), optionally solves the OCP
from the same start, and returns one result row. It is pure: the row
depends on the task alone (apart from the wall-clock columns).

The OCP does not depend on the config or the plant (it does on the
obstacles): :func:`ocp_columns`
solves it for a task alone, and the runner solves it once per
:meth:`SweepTask.ocp_key` and gives its figures to every row of that start
(:func:`with_ocp`).

*The plant's truth in a sweep.* A plant whose ``vehicle:`` (``surface:``)
is the plant format's default, the shipped ``reference_car`` (``gravel``),
as in ``ideal`` and ``lagged``, drives the task's own nominal car (surface):
``ideal`` is then perfect actuation on every surface and car of the sweep,
``lagged`` lags the task's car. A plant that names another vehicle (surface)
drives that truth, whatever the task's nominal one (the mismatch plants of
``planner/plants`` change the reference car and gravel).

Every file a task names is an absolute path (or a shipped name), so a task
runs the same in a worker started anywhere.
"""
from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ocp.sweep.errors import SweepError

log = logging.getLogger(__name__)

#: The straight-start rule (issue "laps"): a start is moved forward to the
#: first place where abs(kappa) <= STRAIGHT_KAPPA_1PM [1/m] ...
STRAIGHT_KAPPA_1PM = 0.01
#: ... for the next STRAIGHT_LENGTH_M [m] of road.
STRAIGHT_LENGTH_M = 40.0
#: Station spacing [m] at which the straight-start rule samples the curvature.
STRAIGHT_STEP_M = 0.25

DEFAULT_CONFIG_NAME = "default"
#: The plant of a sweep without ``plants`` (perfect actuation), and the plant
#: of a stored row that has none (a ``results.csv`` from before plants).
DEFAULT_PLANT_NAME = "ideal"
#: The obstacle file of a sweep without ``obstacles`` (no sidecar file: the
#: track's own obstacles only), and that of a stored row that has none (a
#: ``results.csv`` from before obstacles).
NO_OBSTACLES_NAME = "none"


#: ``SweepTask.trajectories`` (``--trajectories``): which drives also write
#: their trajectory: none, those that did not finish, or all.
TRAJECTORY_CHOICES = ("none", "failed", "all")


@dataclasses.dataclass(frozen=True)
class SweepTask:
    """One scenario of a sweep.

    Attributes:
        track: what :func:`planner.road.load_road` is given (absolute path or shipped name).
        track_name: the road's name (the ``track`` column).
        vehicle, surface: what :func:`esm.params.load_vehicle` / ``load_surface`` are given.
        vehicle_name, surface_name: their ``name`` fields (the columns).
        config: planner config file (absolute path; None = the shipped default).
        config_name: the file's stem (``default`` for the shipped default).
        plant: what :func:`planner.plant.load_plant` is given (absolute path or shipped name).
        plant_name: the plant's name, its file's stem (the ``plant`` column).
        obstacles: the obstacle sidecar file :func:`planner.road.load_road`
            is given (absolute path or shipped name; None: none).
        obstacles_name: its stem, or ``none`` (the ``obstacles`` column).
        trajectories: which drives write their trajectory (``none``,
            ``failed``: those that did not finish, ``all``); not part of the key.
        trajectory_dir: the folder they are written to (absolute path; the
            workers must see it).
        s0_nominal_m: start before the straight-start rule [m].
        s0_m: start used [m].
        v0_mps: start speed [m/s].
        surface_D: peak friction coefficient D of the surface [-].
        ocp: also solve the minimum-time OCP from the same start.
        n_intervals: OCP mesh (None: the accuracy rule of ocp.problem).
        ocp_settings: OCP settings YAML (absolute path; None = defaults).
        cache_dir: ESM cache folder (None: :func:`esm.manifold.default_cache_dir` of the worker).
        distance_m: road length the drive covers [m] (a lap, or to the finish
            line): the runner starts the longest tasks first.
    """

    track: str
    track_name: str
    vehicle: str
    vehicle_name: str
    surface: str
    surface_name: str
    config: str | None
    config_name: str
    s0_nominal_m: float
    s0_m: float
    v0_mps: float
    surface_D: float
    ocp: bool = False
    n_intervals: int | None = None
    ocp_settings: str | None = None
    cache_dir: str | None = None
    distance_m: float = 0.0
    plant: str = DEFAULT_PLANT_NAME
    plant_name: str = DEFAULT_PLANT_NAME
    obstacles: str | None = None
    obstacles_name: str = NO_OBSTACLES_NAME
    trajectories: str = "none"
    trajectory_dir: str | None = None

    def key(self) -> tuple:
        """What identifies the task in ``results.csv`` (see :func:`ocp.sweep.results.row_key`)."""
        return (self.track_name, self.vehicle_name, self.surface_name, self.config_name,
                _round(self.s0_nominal_m), _round(self.s0_m), _round(self.v0_mps), self.plant_name,
                self.obstacles_name)

    def ocp_key(self) -> tuple:
        """What the task's OCP depends on: track, vehicle, surface, the start
        used [m], v0 [m/s] and the obstacle file (not the config, not the
        plant; the mesh and the settings are the same for every task of a
        sweep). As :func:`ocp.sweep.results.ocp_row_key` of its row."""
        return (self.track_name, self.vehicle_name, self.surface_name, _round(self.s0_m), _round(self.v0_mps),
                self.obstacles_name)

    def trajectory_name(self) -> str:
        """The file name of the task's trajectory: its key's names and
        start, e.g. ``uturn__reference_car__gravel__default__lagged__none__s0_0.000m.csv``."""
        parts = (self.track_name, self.vehicle_name, self.surface_name, self.config_name, self.plant_name,
                 self.obstacles_name)
        return "__".join(parts) + f"__s0_{self.s0_m:.3f}m.csv"

    def label(self) -> str:
        """Short text for progress lines."""
        s0 = f"s0 {self.s0_m:.1f} m" + (f" (nominal {self.s0_nominal_m:.1f})" if self.s0_m != self.s0_nominal_m else "")
        plant = f" / plant {self.plant_name}" if self.plant_name != DEFAULT_PLANT_NAME else ""
        obst = f" / obstacles {self.obstacles_name}" if self.obstacles_name != NO_OBSTACLES_NAME else ""
        return (f"{self.track_name} / {self.surface_name} / {self.vehicle_name} / {self.config_name}{plant}{obst}, "
                f"{s0}")


def _round(x: float) -> float:
    """Key precision of arc lengths and speeds: 1 um, 1 um/s."""
    return round(float(x), 6)


def start_points(road: Any, n: int) -> list[float]:
    """Nominal starts [m]: ``k L / n`` for k = 0..n-1 on a closed road; only
    0 on an open road.

    Raises:
        SweepError: n < 1.
    """
    if n < 1:
        raise SweepError(f"the number of start points must be >= 1, got {n}")
    if not road.closed:
        return [0.0]
    return [k * float(road.length_m) / n for k in range(n)]


def straight_start(road: Any, s_nominal_m: float, *, kappa_max_1pm: float = STRAIGHT_KAPPA_1PM,
                   length_m: float = STRAIGHT_LENGTH_M, step_m: float = STRAIGHT_STEP_M) -> float:
    """The first station at or after ``s_nominal_m`` (on a closed road, going
    on round the lap) from which ``abs(kappa) <= kappa_max_1pm`` [1/m] for the
    next ``length_m`` [m]. Stations are ``s_nominal_m + j step_m``, so a start
    already on such a straight stays where it is.

    Returns:
        the start [m] in ``[0, L)`` of a closed road.

    Raises:
        SweepError: an open road (the rule is for laps), or no such straight on the lap.
    """
    if not road.closed:
        raise SweepError(f"'{road.name}' is an open road: the straight-start rule applies to closed laps")
    L = float(road.length_m)
    n_win = int(math.ceil(length_m / step_m))
    j = np.arange(int(math.ceil(L / step_m)) + n_win + 1)
    s = np.mod(s_nominal_m + j * step_m, L)
    bent = (np.abs(np.asarray(road.kappa(s), dtype=float)) > kappa_max_1pm).astype(int)
    # bent stations within the window [j, j + n_win] of each candidate j
    csum = np.concatenate([[0], np.cumsum(bent)])
    n_cand = len(j) - n_win
    in_window = csum[n_win + 1:n_win + 1 + n_cand] - csum[:n_cand]
    ok = np.flatnonzero((in_window == 0) & (j[:n_cand] * step_m < L))
    if not ok.size:
        raise SweepError(f"'{road.name}': no stretch of {length_m:g} m with abs(kappa) <= {kappa_max_1pm:g} 1/m "
                         "on the lap (drop --straight-starts)")
    s0 = float(s[ok[0]])
    return s0 if s0 < L else 0.0        # np.mod may round up to L itself


def _resolve(arg: str | Path) -> str:
    """An existing file as an absolute path (workers may run elsewhere), else the name as given."""
    p = Path(arg).expanduser()
    return str(p.resolve()) if p.is_file() else str(arg)


def _resolve_obstacles(arg: str | Path | None) -> tuple[str | None, str]:
    """(file or shipped name, or None; name) of an obstacle sidecar file of
    ``obstacles``: ``none`` (or None) is no file."""
    if arg is None or str(arg) == NO_OBSTACLES_NAME:
        return None, NO_OBSTACLES_NAME
    return _resolve(arg), Path(str(arg)).stem


def _resolve_config(arg: str | Path | None) -> tuple[str | None, str]:
    """(path or None, name) of a planner config: a file, or a name of ``planner/configs``."""
    from planner.config import CONFIG_DIR, shipped_or_file

    if arg is None or str(arg) == DEFAULT_CONFIG_NAME:
        return None, DEFAULT_CONFIG_NAME
    p = shipped_or_file(arg)
    if not p.is_file():
        raise SweepError(f"{arg}: planner config not found (a file, or a name in {CONFIG_DIR})")
    return str(p.resolve()), p.stem


def _unique(kind: str, names: Sequence[str]) -> None:
    seen = set()
    for n in names:
        if n in seen:
            raise SweepError(f"two {kind}s have the name '{n}': the rows could not tell them apart")
        seen.add(n)


def build_tasks(tracks: Sequence[str | Path], *, surfaces: Sequence[str | Path] = ("gravel",),
                vehicles: Sequence[str | Path] = ("reference_car",),
                configs: Sequence[str | Path | None] = (None,), starts: int = 1, v0_mps: float | None = None,
                straight_starts: bool = False, ocp: bool = False, n_intervals: int | None = None,
                ocp_settings: str | Path | None = None, cache_dir: str | Path | None = None,
                plants: Sequence[str | Path] = (DEFAULT_PLANT_NAME,),
                obstacles: Sequence[str | Path | None] = (NO_OBSTACLES_NAME,)) -> list[SweepTask]:
    """Check every input and list the tasks: for each track, surface, vehicle,
    config, plant, obstacle file and start point (in that nesting order) one
    :class:`SweepTask`.

    Args:
        tracks: shipped track names or track files.
        surfaces, vehicles: shipped names or YAML files.
        configs: planner config files or names in ``planner/configs`` (None: the default).
        plants: shipped plant names (``planner/plants``) or plant files
            (default ``ideal`` alone: perfect actuation).
        obstacles: obstacle sidecar files or shipped names
            (``tracks/obstacles``), or ``none`` (default ``none`` alone: the
            tracks' own obstacles only); each is loaded onto every track of
            the sweep, so each must fit every track.
        starts: start points per closed lap (``s0 = k L / starts``); an open road has only s0 = 0.
        v0_mps: start speed [m/s] (default 13 closed, 12 open, as ``planner drive``).
        straight_starts: move each start of a closed lap forward by :func:`straight_start`.
        ocp: also solve the OCP from each start.
        n_intervals: OCP mesh intervals (default: the accuracy rule of ocp.problem).
        ocp_settings: OCP settings YAML (see :func:`ocp.problem.load_settings`).
        cache_dir: ESM cache folder of the workers (default their own default).

    Raises:
        esm.common.errors.EsmError: an unknown or malformed track, surface,
            vehicle, config, plant, obstacle or settings file (the plant and
            obstacle loaders' messages name the file and the field), a plant dead time that is
            not a whole number of a config's integration steps, a speed
            outside a car's range, a name given twice, no straight on a lap
            (:class:`SweepError` and the loaders' errors).
    """
    from esm.params import load_surface, load_vehicle
    from ocp.problem import DEFAULT_V0_CLOSED_MPS, DEFAULT_V0_OPEN_MPS, load_settings
    from planner.config import load_planner_config
    from planner.plant import dead_time_steps, load_plant
    from planner.road import load_road

    if not tracks:
        raise SweepError("give at least one track")
    if n_intervals is not None and n_intervals < 4:
        raise SweepError(f"the OCP mesh needs at least 4 intervals, got {n_intervals}")
    roads = [(_resolve(t), load_road(_resolve(t))) for t in tracks]
    surfs = [(_resolve(s), load_surface(_resolve(s))) for s in surfaces]
    vehs = [(_resolve(v), load_vehicle(_resolve(v))) for v in vehicles]
    cfgs = [_resolve_config(c) for c in configs]
    steps_s = [load_planner_config(path).timing.integration_step_s for path, _ in cfgs]
    if not plants:
        raise SweepError("give at least one plant")
    plts = [(_resolve(p), load_plant(_resolve(p))) for p in plants]
    for _, plant in plts:
        for step_s in steps_s:
            dead_time_steps(plant, step_s)
    if not obstacles:
        raise SweepError("give at least one obstacle file (or none)")
    obsts = [_resolve_obstacles(o) for o in obstacles]
    for o_arg, _ in obsts:
        if o_arg is not None:
            for t_arg, _ in roads:
                load_road(t_arg, obstacles=o_arg)           # a bad file (for any track) is exit 2 now
    settings = str(Path(ocp_settings).expanduser().resolve()) if ocp_settings is not None else None
    if settings is not None:
        load_settings(settings)
    _unique("track", [r.name for _, r in roads])
    _unique("surface", [s.name for _, s in surfs])
    _unique("vehicle", [v.name for _, v in vehs])
    _unique("config", [n for _, n in cfgs])
    _unique("plant", [p.name for _, p in plts])
    _unique("obstacle file", [n for _, n in obsts])
    if v0_mps is not None and not (math.isfinite(v0_mps) and v0_mps > 0):
        raise SweepError(f"v0 must be a positive speed in m/s, got {v0_mps}")
    cache = str(Path(cache_dir).expanduser().resolve()) if cache_dir is not None else None
    tasks = []
    for t_arg, road in roads:
        v0 = v0_mps if v0_mps is not None else (DEFAULT_V0_CLOSED_MPS if road.closed else DEFAULT_V0_OPEN_MPS)
        for _, veh in vehs:
            if not veh.v_min_mps <= v0 <= veh.v_max_mps:
                raise SweepError(f"v0 = {v0} m/s is outside the speed range of '{veh.name}' "
                                 f"[{veh.v_min_mps}, {veh.v_max_mps}] m/s")
        pairs = [(s, straight_start(road, s) if straight_starts and road.closed else s)
                 for s in start_points(road, starts)]
        for s_arg, surf in surfs:
            for v_arg, veh in vehs:
                for c_path, c_name in cfgs:
                    for p_arg, plant in plts:
                        for o_arg, o_name in obsts:
                            for s_nom, s_used in pairs:
                                tasks.append(SweepTask(
                                    track=t_arg, track_name=str(road.name), vehicle=v_arg, vehicle_name=veh.name,
                                    surface=s_arg, surface_name=surf.name, config=c_path, config_name=c_name,
                                    s0_nominal_m=float(s_nom), s0_m=float(s_used), v0_mps=float(v0),
                                    surface_D=float(surf.D), ocp=bool(ocp), n_intervals=n_intervals,
                                    ocp_settings=settings, cache_dir=cache,
                                    distance_m=float(road.length_m if road.closed else road.finish_s_m),
                                    plant=p_arg, plant_name=plant.name, obstacles=o_arg, obstacles_name=o_name))
    return tasks


def plant_for_task(plant: Any, vehicle: Any, surface: Any) -> Any:
    """The plant a task drives: :meth:`planner.plant.Plant.on_nominal` of the
    task's nominal ``vehicle`` and ``surface``."""
    return plant.on_nominal(vehicle, surface)


@functools.lru_cache(maxsize=None)
def _manifold(vehicle: Any, surface: Any, cache_dir: str | None) -> Any:
    """The ESM of (vehicle, surface), once per worker process (memoised here
    and cached on disk by :func:`esm.manifold.load_or_build`)."""
    from esm.manifold import load_or_build

    return load_or_build(vehicle, surface, cache_dir=cache_dir)


def _fmt_exc(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def task_row_base(task: SweepTask) -> dict[str, Any]:
    """The identity columns of a task's row (the rest empty)."""
    return {"track": task.track_name, "vehicle": task.vehicle_name, "surface": task.surface_name,
            "config": task.config_name, "s0_m": task.s0_m, "v0_mps": task.v0_mps,
            "s0_nominal_m": task.s0_nominal_m, "surface_D": task.surface_D, "plant": task.plant_name,
            "obstacles": task.obstacles_name}


def error_row(task: SweepTask, message: str, wall_s: float | None = None) -> dict[str, Any]:
    """The row of a task that raised: status ``error`` and the message."""
    return task_row_base(task) | {"status": "error", "completed": False, "error": message, "wall_s": wall_s}


def run_task(task: SweepTask) -> dict[str, Any]:
    """Drive one scenario (and with ``task.ocp`` solve its OCP); return its row.

    The drive is :func:`planner.drive.drive` of a :class:`planner.search.Planner`
    built exactly as :func:`planner.drive.drive_scenario` builds it, from
    :func:`planner.drive.start_state` at ``task.s0_m``, one lap of a closed
    road, with the task's plant (:func:`plant_for_task`): perfect actuation
    when the plant is perfect for the nominal car, else (as ``drive_scenario``)
    the closed loop of :func:`planner.drive.planner_for_plant`, the same
    function ``drive_scenario`` uses. Any exception becomes a row with ``status`` ``error`` and the
    message (an OCP that raises keeps the drive's figures, with
    ``ocp_status`` ``error``); this function itself does not raise. (The
    runner drives with ``ocp`` off and adds the OCP solved once per start,
    :func:`with_ocp`.)

    Returns:
        a dict keyed by the columns of :mod:`ocp.sweep.results`.
    """
    t0 = time.perf_counter()
    try:
        row, objects = _drive_row(task)
    except Exception as exc:       # a fault of one task must not stop the sweep
        log.info("task %s raised: %s", task.label(), exc)
        return error_row(task, _fmt_exc(exc), time.perf_counter() - t0)
    row["drive_wall_s"] = time.perf_counter() - t0
    if task.ocp:
        row = with_ocp(row, _ocp_columns(task, *objects))
    row["wall_s"] = time.perf_counter() - t0
    return row


def _drive_row(task: SweepTask) -> tuple[dict[str, Any], tuple]:
    """The drive's columns, and the (road, vehicle, surface) it used."""
    from esm.params import load_surface, load_vehicle
    from planner.config import load_planner_config
    from planner.drive import drive, planner_for_plant, start_state
    from planner.plant import load_plant
    from planner.road import load_road

    vehicle, surface = load_vehicle(task.vehicle), load_surface(task.surface)
    config = load_planner_config(task.config)
    road = load_road(task.track, obstacles=task.obstacles)
    plant = plant_for_task(load_plant(task.plant), vehicle, surface)
    manifold = _manifold(vehicle, surface, task.cache_dir)
    start = start_state(road, task.v0_mps, s_m=task.s0_m)
    planner, executor = planner_for_plant(manifold, road, vehicle, surface, config, plant, start,
                                          threads=1)          # one planner per worker process, one core each
    res = drive(planner, start, laps=1, executor=executor)
    if task.trajectory_dir is not None and (task.trajectories == "all"
                                            or (task.trajectories == "failed" and not res.completed)):
        folder = Path(task.trajectory_dir)
        folder.mkdir(parents=True, exist_ok=True)
        res.trajectory.to_csv(folder / task.trajectory_name())
    pt = res.cycle_time_ms                   # the replanning cycles; the plan before the start apart
    stats = (float(np.median(pt)), float(np.percentile(pt, 95)), float(np.max(pt))) if pt.size else (None,) * 3
    return task_row_base(task) | {
        "status": res.status, "completed": bool(res.completed),
        "finish_time_s": float(res.finish_time_s) if res.finish_time_s is not None else None,
        "max_abs_beta_rad": float(res.max_abs_beta_rad), "drift_time_share": float(res.drift_time_share),
        "plan_time_median_ms": stats[0], "plan_time_p95_ms": stats[1], "plan_time_max_ms": stats[2],
        "failed_plans": int(res.failed_plans), "unsafe_plans": int(res.unsafe_plans),
        "late_plans": int(res.late_plans), "first_plan_ms": res.first_plan_ms,
        "extended_plans": int(res.extended_plans),
        "plan_time_max_cpu_ms": res.slowest_cycle_cpu_ms, "plan_time_max_search_ms": res.slowest_cycle_search_ms,
        "replans": int(res.replans), "on_road": bool(res.on_road), "refined_plans": int(res.refined_plans),
        "refine_fallbacks": ";".join(f"{k}:{v}" for k, v in res.refine_fallbacks.items()),
        "reason": res.reason, "end_s_m": end_station(road, vehicle, res),
        "error": None} | _tracking_columns(res), (road, vehicle, surface)


#: The tracking figures of a closed-loop drive copied into its row
#: (:meth:`planner.tracking.TrackingReport.summary`); empty with perfect actuation.
TRACKING_COLUMNS = ("lateral_error_rms_m", "lateral_error_max_m", "heading_error_rms_rad", "beta_error_rms_rad",
                    "saturation_share")


def _tracking_columns(res: Any) -> dict[str, Any]:
    """The :data:`TRACKING_COLUMNS`, ``unrealised_plans``, ``reference_plans``,
    ``alternative_plans``, ``stress_waived_plans``, ``prefix_plans`` and ``recovered_plans`` of a drive, and
    with a friction estimate ``D_scale_estimate`` and ``D_scale_planned``
    (none with perfect actuation: the cells stay empty)."""
    if res.tracking is None:
        return {}
    summary = res.tracking.summary()
    out = {k: float(summary[k]) for k in TRACKING_COLUMNS} | {"unrealised_plans": int(res.unrealised_plans),
                                                               "reference_plans": int(res.reference_plans),
                                                               "alternative_plans": int(res.alternative_plans),
                                                               "stress_waived_plans": int(res.stress_waived_plans),
                                                               "prefix_plans": int(res.prefix_plans),
                                                               "recovered_plans": int(res.recovered_plans)}
    friction = res.tracking.friction
    if friction is not None:
        out |= {"D_scale_estimate": float(friction["D_scale_estimate"]),
                "D_scale_planned": float(friction["D_scale_model"])}
    return out


def end_station(road: Any, vehicle: Any, res: Any) -> float | None:
    """Where on the road [m] (the station, in ``[0, L)`` on a closed lap) a
    drive that did not finish ended: the first driven sample whose
    footprint is off the road for ``off_road``, else the last driven
    sample. None for a finished drive."""
    if res.completed:
        return None
    tr = res.trajectory
    k = len(tr.s_m) - 1
    if res.status == "off_road":
        on = np.asarray(road.footprint_on_road(tr.x_m, tr.y_m, tr.psi_rad, vehicle.length_m, vehicle.width_m,
                                               s_hint=road.wrap_s(tr.s_m)), dtype=bool)
        if not np.all(on):
            k = int(np.argmin(on))
    return float(road.wrap_s(tr.s_m[k]))


def ocp_columns(task: SweepTask) -> dict[str, Any]:
    """The OCP figures of a task's start and obstacle file (the task's config
    and plant do not matter): ``ocp_time_s``, ``ocp_status``, ``ocp_iterations``,
    ``ocp_wall_s`` [s], or ``ocp_status`` ``error`` and the message in
    ``error`` if it raised. Does not raise."""
    from esm.params import load_surface, load_vehicle
    from planner.road import load_road

    t0 = time.perf_counter()
    try:
        objects = (load_road(task.track, obstacles=task.obstacles), load_vehicle(task.vehicle),
                   load_surface(task.surface))
    except Exception as exc:
        return {"ocp_status": "error", "error": "ocp: " + _fmt_exc(exc), "ocp_wall_s": time.perf_counter() - t0}
    return _ocp_columns(task, *objects)


def with_ocp(row: dict[str, Any], ocp: dict[str, Any]) -> dict[str, Any]:
    """A drive's row with the OCP figures of its start (from
    :func:`ocp_columns`) and the ratio of the lap time to the OCP's. A
    drive that raised (status ``error``) keeps its row as it is. The
    OCP's ``error`` goes into the row's ``error`` unless the row has one."""
    if row.get("status") == "error":
        return row
    out = dict(row) | {k: v for k, v in ocp.items() if k != "error"}
    if ocp.get("error") and not out.get("error"):
        out["error"] = ocp["error"]
    ocp_time, fin = ocp.get("ocp_time_s"), row.get("finish_time_s")
    out["ratio"] = fin / ocp_time if fin is not None and ocp_time else None
    return out


def _ocp_columns(task: SweepTask, road: Any, vehicle: Any, surface: Any) -> dict[str, Any]:
    """OCP figures of the task's scenario (see :func:`ocp_columns`), from loaded objects."""
    from ocp.optimize import solve
    from ocp.problem import load_settings
    from ocp.scenario import scenario_problem

    t0 = time.perf_counter()
    try:
        settings = load_settings(task.ocp_settings) if task.ocp_settings is not None else None
        problem = scenario_problem(road, v0_mps=task.v0_mps, n_intervals=task.n_intervals,
                                   vehicle=vehicle, surface=surface, settings=settings,
                                   s0_m=task.s0_m)
        res = solve(problem, manifold=_manifold(vehicle, surface, task.cache_dir))
    except Exception as exc:
        log.info("OCP of task %s raised: %s", task.label(), exc)
        return {"ocp_status": "error", "error": "ocp: " + _fmt_exc(exc), "ocp_wall_s": time.perf_counter() - t0}
    ocp_time = float(res.min_time_s) if res.success else None
    return {"ocp_time_s": ocp_time, "ocp_status": res.status, "ocp_iterations": int(res.iterations),
            "ocp_wall_s": time.perf_counter() - t0}
