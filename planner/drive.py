"""Receding-horizon driving: replan every T_rep, execute the plan meanwhile.

Each cycle starts at ``t_k`` while the car executes the plan it has. The
planner plans from the state predicted ``T_plan`` ahead on that plan (the
paper's planning-time compensation), and the new plan takes over at
``t_k + T_plan``. Actuation is perfect by default (the car follows the plan
exactly, as in the paper); a tracking controller can be plugged in through
the :class:`Executor` interface. A cycle that finds no feasible plan keeps the
rest of the previous one; when nothing is left the drive stops with status
``no_plan`` (or ``off_road`` if the car left the road).
"""
from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path
from typing import Protocol

import numpy as np

from esm.model import InputIndex, StateIndex
from planner.config import PlannerConfig
from planner.errors import PlannerError
from planner.road import Road
from planner.search import Plan
from planner.state import State
from planner.trajectory import Trajectory

log = logging.getLogger(__name__)

STATUSES = ("finished", "no_plan", "off_road", "time_limit")
DRIFT_THRESHOLD_RAD = 0.4


class PlannerLike(Protocol):
    """What :func:`drive` needs of a planner (a :class:`planner.search.Planner`
    or a wrapper around one)."""

    road: Road
    config: PlannerConfig

    def plan(self, state: State, t0_s: float = 0.0, s_ref_m: float | None = None,
             keep_tree: bool = False) -> Plan: ...


class Executor(Protocol):
    """Turns a planned segment into what the car really does."""

    def execute(self, t_s: np.ndarray, states: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Given planned samples (times (n,), states (n, 6), inputs (n, 2)),
        return the driven states and inputs at the same times."""


class PerfectActuation:
    """The car follows the plan exactly (the paper's setting)."""

    def execute(self, t_s, states, inputs):
        return states, inputs


@dataclasses.dataclass(frozen=True)
class DriveResult:
    """Outcome of a receding-horizon drive.

    Attributes:
        status: ``finished``, ``no_plan``, ``off_road`` or ``time_limit``.
        completed: True if the end line was crossed.
        on_road: True if every driven sample has its footprint on the road (exact rule).
        finish_time_s: time of the first crossing of the end line [s] (None if not finished).
        trajectory: the driven trajectory at the integration step.
        plan_time_ms: (cycles,) wall time of each planning cycle [ms].
        replans: number of planning cycles (the first plan included).
        failed_plans: cycles that found no feasible plan.
        kept_plans: cycles whose new plan ended before the committed one, which was kept.
        max_abs_beta_rad: largest |beta| driven [rad].
        drift_time_share: share of time with |beta| > 0.4 rad.
        plans: per-cycle plans (only if asked for), each with the time it took over.
        lap_times_s: time of each completed lap [s] (closed roads).
    """

    status: str
    completed: bool
    on_road: bool
    finish_time_s: float | None
    trajectory: Trajectory
    plan_time_ms: np.ndarray
    replans: int
    failed_plans: int
    max_abs_beta_rad: float
    drift_time_share: float
    plans: list = dataclasses.field(default_factory=list)
    lap_times_s: tuple = ()
    kept_plans: int = 0


def start_state(road: Road, v0_mps: float, s_m: float = 0.0, d_m: float = 0.0) -> State:
    """State at (s, d) heading along the road, speed v0, beta = r = 0 and
    zero inputs."""
    x, y = road.to_cartesian(s_m, d_m)
    return State(float(x), float(y), float(road.theta(s_m)), float(v0_mps))


def drive(planner: PlannerLike, start: State, laps: int = 1, *, max_time_s: float | None = None,
          keep_plans: bool = False, executor: Executor | None = None,
          tree_cycles: tuple[int, ...] | None = ()) -> DriveResult:
    """Drive from ``start`` until the end line (open road) or ``laps`` laps
    (closed road), replanning every ``replan_period_s``.

    Args:
        planner: the planner (see :class:`PlannerLike`).
        start: the start state (time 0; the first plan is made before it).
        laps: laps of a closed road (ignored for an open road).
        max_time_s: stop with ``time_limit`` after this driving time [s]
            (default: generous, from the distance at 3 m/s plus 30 s).
        keep_plans: keep every cycle's plan in the result (for animations).
        executor: tracking of the plan (default: :class:`PerfectActuation`).
        tree_cycles: cycles whose explored tree is kept (with ``keep_plans``; None = all).

    Raises:
        PlannerError: laps < 1 or a start off the road.
    """
    road, cfg = planner.road, planner.config
    if laps < 1:
        raise PlannerError(f"laps must be >= 1, got {laps}")
    executor = executor or PerfectActuation()
    S = StateIndex
    dt = cfg.timing.integration_step_s
    n_rep = int(round(cfg.timing.replan_period_s / dt))
    n_plan = int(round(cfg.timing.planning_time_s / dt))
    goal_s = road.length_m * laps if road.closed else road.finish_s_m
    if max_time_s is None:
        max_time_s = 30.0 + goal_s / 3.0
    veh = getattr(planner, "vehicle", None)
    if veh is not None:
        s0h, _ = road.to_frenet(start.x_m, start.y_m)
        if not bool(road.footprint_on_road(start.x_m, start.y_m, start.psi_rad, veh.length_m, veh.width_m,
                                           s_hint=s0h)):
            raise PlannerError("the start state's footprint is not on the road")
    s_start, _ = road.to_frenet(start.x_m, start.y_m)
    s_start = float(s_start)
    if road.closed and s_start > 0.5 * road.length_m:
        s_start -= road.length_m

    plan_ms: list[float] = []
    kept = 0
    plans: list = []
    failed = 0
    replans = 0

    def make_plan(state: State, t0: float, s_ref: float, cycle: int) -> Plan:
        nonlocal replans, failed
        p = planner.plan(state, t0_s=t0, s_ref_m=s_ref, keep_tree=keep_plans and (tree_cycles is None or cycle in tree_cycles))
        replans += 1
        plan_ms.append(p.stats.wall_time_ms)
        if keep_plans:
            plans.append(p)
        if not p.feasible:
            failed += 1
            log.info("cycle %d (t = %.2f s): no feasible plan", cycle, t0)
        return p

    # The committed reference: sample arrays from the current time on.
    p0 = make_plan(start, 0.0, s_start, 0)
    # Driven samples (lists of arrays, concatenated at the end).
    T, X, Uu, Sm = [np.array([0.0])], [start.to_array()[None, :]], [start.inputs_array()[None, :]], [np.array([s_start])]
    if not p0.feasible:
        return _result("no_plan", False, None, T, X, Uu, Sm, road, planner, plan_ms, replans, failed, plans, (), kept)
    c_t, c_x, c_u, c_s = p0.t_s, p0.states, p0.inputs, p0.s_m
    i_now = 0                     # index of the current time in the committed arrays
    t_now = 0.0
    status, finish_t = None, None
    laps_done: list[float] = []
    L = road.length_m
    next_lap_s = s_start + L if road.closed else math.inf
    cycle = 0
    veh_l = veh.length_m if veh is not None else None
    while True:
        # Execute up to the next cycle (or the end of the committed plan).
        i_end = min(i_now + n_rep, len(c_t) - 1)
        seg = slice(i_now + 1, i_end + 1)
        st = c_t[seg]
        sx, su = executor.execute(st, c_x[seg], c_u[seg])
        ss = c_s[seg]
        if len(st):
            prev_t, prev_s = T[-1][-1], Sm[-1][-1]
            all_s = np.concatenate([[prev_s], ss])
            all_t = np.concatenate([[prev_t], st])
            while road.closed and all_s[-1] >= next_lap_s and next_lap_s < goal_s + 1e-9:
                t_lap = _crossing_time(all_t, all_s, next_lap_s)
                laps_done.append(t_lap)
                log.info("lap %d: %.2f s", len(laps_done), t_lap - (laps_done[-2] if len(laps_done) > 1 else 0.0))
                next_lap_s += L
            if all_s[-1] >= goal_s:
                finish_t = _crossing_time(all_t, all_s, goal_s)
                k = int(np.searchsorted(st, finish_t - 1e-12)) + 1
                T.append(st[:k]); X.append(sx[:k]); Uu.append(su[:k]); Sm.append(ss[:k])
                status = "finished"
            else:
                T.append(st); X.append(sx); Uu.append(su); Sm.append(ss)
            if veh_l is not None:
                xs, ys, ps = X[-1][:, S.X], X[-1][:, S.Y], X[-1][:, S.PSI]
                on = road.footprint_on_road(xs, ys, ps, veh.length_m, veh.width_m, s_hint=road.wrap_s(Sm[-1]))
                if not np.all(on):
                    status = "off_road"
                    finish_t = None
        if status is not None:
            break
        t_now = float(c_t[i_end])
        if i_end >= len(c_t) - 1 and i_end < i_now + n_rep:
            status = "no_plan"          # nothing left to execute
            break
        i_now = i_end
        if t_now >= max_time_s:
            status = "time_limit"
            break
        cycle += 1
        i_pred = i_now + n_plan
        if i_pred <= len(c_t) - 1:
            pred = State.from_arrays(c_x[i_pred], c_u[i_pred])
            p = make_plan(pred, float(c_t[i_pred]), float(c_s[i_pred]), cycle)
            # Never trade the committed plan for one that ends sooner: the old
            # plan's remainder is known to be drivable, a shorter new plan may
            # lead into a dead end sooner (the search can miss the old chain,
            # since its cells are laid out around each new root).
            if p.feasible and p.t_s[-1] + 1e-9 < c_t[-1]:
                kept += 1
                log.debug("cycle %d: new plan ends at %.2f s, before the committed one (%.2f s); kept the old",
                          cycle, p.t_s[-1], c_t[-1])
            elif p.feasible:
                keep = slice(i_now, i_pred)
                c_t = np.concatenate([c_t[keep], p.t_s])
                c_x = np.concatenate([c_x[keep], p.states])
                c_u = np.concatenate([c_u[keep], p.inputs])
                c_s = np.concatenate([c_s[keep], p.s_m])
                i_now = 0
    return _result(status, status == "finished", finish_t, T, X, Uu, Sm, road, planner, plan_ms, replans,
                   failed, plans, tuple(laps_done), kept)


def _crossing_time(t: np.ndarray, s: np.ndarray, s_line: float) -> float:
    """Time of the first crossing of ``s_line`` by ``s(t)``, interpolated linearly."""
    k = int(np.argmax(s >= s_line))
    if k == 0:
        return float(t[0])
    s0, s1 = s[k - 1], s[k]
    w = (s_line - s0) / (s1 - s0) if s1 != s0 else 1.0
    return float(t[k - 1] + w * (t[k] - t[k - 1]))


def _result(status, completed, finish_t, T, X, Uu, Sm, road, planner, plan_ms, replans, failed, plans, laps,
            kept=0):
    S, U = StateIndex, InputIndex
    t = np.concatenate(T); x = np.concatenate(X); u = np.concatenate(Uu); s_un = np.concatenate(Sm)
    s_ex, d_ex = road.to_frenet(x[:, S.X], x[:, S.Y], s_hint=road.wrap_s(s_un))
    if road.closed:
        s_ex = s_un + (np.mod(s_ex - s_un + 0.5 * road.length_m, road.length_m) - 0.5 * road.length_m)
    traj = Trajectory(t, x[:, S.X], x[:, S.Y], x[:, S.PSI], x[:, S.V], x[:, S.BETA], x[:, S.R],
                      u[:, U.DELTA], u[:, U.LAM], s_ex, d_ex)
    veh = getattr(planner, "vehicle", None)
    on_road = True
    if veh is not None:
        on_road = bool(np.all(road.footprint_on_road(x[:, S.X], x[:, S.Y], x[:, S.PSI], veh.length_m,
                                                     veh.width_m, s_hint=road.wrap_s(s_un))))
    if status == "finished" and not on_road:
        status = "off_road"
    return DriveResult(status=status, completed=status == "finished", on_road=on_road,
                       finish_time_s=finish_t if status == "finished" else None, trajectory=traj,
                       plan_time_ms=np.asarray(plan_ms, dtype=float), replans=replans, failed_plans=failed,
                       max_abs_beta_rad=traj.max_abs_beta_rad(),
                       drift_time_share=traj.drift_time_share(DRIFT_THRESHOLD_RAD), plans=plans,
                       lap_times_s=tuple(np.diff(np.concatenate([[0.0], laps])).tolist()) if laps else (),
                       kept_plans=kept)


def drive_scenario(track: str, v0_mps: float, laps: int = 1, config_path: str | Path | None = None,
                   *, keep_plans: bool = False, tree_cycles: tuple[int, ...] | None = ()) -> DriveResult:
    """Drive a reference scenario: the reference car on gravel, the ESM, the
    road ``track`` (shipped name or file), the planner config (default: the
    shipped one); start at s = 0, d = 0, heading along the road, speed
    ``v0_mps``, beta = r = 0.

    Raises:
        esm.common.errors.EsmError: unknown track, bad config, bad arguments.
    """
    from esm.manifold import load_or_build
    from esm.params import load_surface, load_vehicle
    from planner.config import load_planner_config
    from planner.road import load_road
    from planner.search import Planner

    if not (isinstance(v0_mps, (int, float)) and math.isfinite(v0_mps)):
        raise PlannerError(f"v0 must be a finite speed in m/s, got {v0_mps!r}")
    vehicle, surface = load_vehicle("reference_car"), load_surface("gravel")
    if not vehicle.v_min_mps <= v0_mps <= vehicle.v_max_mps:
        raise PlannerError(f"v0 = {v0_mps} m/s is outside the car's speed range "
                           f"[{vehicle.v_min_mps}, {vehicle.v_max_mps}] m/s")
    config = load_planner_config(config_path)
    road = load_road(track)
    manifold = load_or_build(vehicle, surface)
    planner = Planner(manifold, road, vehicle, surface, config)
    return drive(planner, start_state(road, v0_mps), laps=laps, keep_plans=keep_plans, tree_cycles=tree_cycles)
