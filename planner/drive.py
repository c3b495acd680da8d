"""Receding-horizon driving: replan every T_rep, execute the plan meanwhile.

Each cycle starts at ``t_k`` while the car executes the plan it has. The
planner plans from the state predicted ``T_plan`` ahead on that plan (the
paper's planning-time compensation), and the new plan takes over at
``t_k + T_plan``. Actuation is perfect by default (the car follows the plan
exactly, as in the paper); a tracking controller can be plugged in through
the :class:`Executor` interface.

*Closed loop.* An executor that also has the methods of
:class:`ClosedLoopExecutor` (:class:`planner.tracking.TrackingExecutor`)
drives a true plant, which no longer follows the plan exactly. The drive
then tells it every committed reference, takes the progress ``s`` (laps,
finish, the footprint check's hint) from the driven states instead of the
reference's, and plans from the *measured* state predicted ``T_plan``
ahead (:meth:`ClosedLoopExecutor.predict`): the state the controller sees at
``t_k`` (the measurement, filtered when noisy), propagated with the nominal
model up to ``t_k + T_plan`` along the committed reference (by default with
the controller in the loop; open loop under the reference's inputs on
request, see :mod:`planner.tracking`), with the reference's inputs there as
the root's inputs. The search takes such an off-lattice root as it is. With
perfect actuation nothing of this runs (the drive is the paper's, bit for bit).

A cycle that finds no feasible plan keeps the
rest of the previous one; when nothing is left the drive stops with status
``no_plan`` (or ``off_road`` if the car left the road).

*Obstacles* (``road.obstacles``, :mod:`planner.road.obstacles`): the start
pose must keep clear of them (else a :class:`PlannerError` naming the
obstacle), and the exact check of every driven sample also measures the
footprint's distance to them: a contact ends the drive with status
``collision`` and the lap it happened in does not count. An obstacle that
leaves no gap the car fits through ends the drive ``no_plan`` with the
``reason`` ``"blocked at s = ... m"``.
"""
from __future__ import annotations

import contextlib
import dataclasses
import gc
import logging
import math
import time
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from esm.model import InputIndex, StateIndex
from esm.params import Vehicle
from planner.config import PlannerConfig
from planner.errors import PlannerError
from planner.road import Road
from planner.road.obstacles import first_contact, footprint_clearance
from planner.primitives import Family
from planner.search import Plan
from planner.state import State
from planner.plant import Plant
from planner.trajectory import Trajectory
from planner.tracking import TrackingReport, tracking_report

log = logging.getLogger(__name__)

STATUSES = ("finished", "no_plan", "off_road", "time_limit", "collision", "spin")

#: Closed loop: the true car counts as spun once its |side-slip| exceeds this
#: [rad] (it then moves sideways or backwards relative to its heading, which
#: no plan of the ESM asks for; the controller has lost it).
SPIN_BETA_RAD = 0.5 * math.pi
DRIFT_THRESHOLD_RAD = 0.4


class PlannerLike(Protocol):
    """What :func:`drive` needs of a planner (a :class:`planner.search.Planner`
    or a wrapper around one)."""

    road: Road
    config: PlannerConfig
    vehicle: Vehicle

    def plan(self, state: State, t0_s: float = 0.0, s_ref_m: float | None = None,
             keep_tree: bool = False, realtime: bool = True, deadline_s: float | None = None) -> Plan:
        """A plan from ``state``; ``deadline_s`` (passed only when given): the
        ``time.perf_counter()`` [s] at which a realtime search stops."""


class Executor(Protocol):
    """Turns a planned segment into what the car really does."""

    def execute(self, t_s: np.ndarray, states: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Given planned samples (times (n,), states (n, 6), inputs (n, 2)),
        return the driven states and inputs at the same times."""


class ClosedLoopExecutor(Executor, Protocol):
    """An executor that drives a plant of its own, in closed loop
    (:class:`planner.tracking.TrackingExecutor`). Besides :meth:`execute`:"""

    commands: np.ndarray
    """(n, 2) the commands issued at the samples of the last :meth:`execute`."""

    def commit(self, t_s: np.ndarray, states: np.ndarray, inputs: np.ndarray) -> None:
        """The committed reference from the current sample on (called at the
        start and whenever the drive commits a new plan)."""

    def realise(self, t_s: np.ndarray, states: np.ndarray, inputs: np.ndarray,
                nominal_ok: Callable[[np.ndarray], bool] | None = None, start: np.ndarray | None = None):
        """A plan (times (n,), states (n, 6), inputs (n, 2)) as the controller
        would drive it on the nominal car, from the plan's first state or
        from ``start`` (6,) (passed only when given): an object with its ``states`` (n,
        6) and applied ``inputs`` (n, 2), a reference the model reproduces,
        and ``stressed``, the states (n, 6) of the same drive on each of the
        stressed cars it also tries (:class:`planner.tracking.Realisation`),
        none when ``nominal_ok`` (given the nominal states) says False."""

    def measured_state(self) -> np.ndarray:
        """(6,) the state measured at the last sample driven."""

    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """(6,) the measured state propagated ``len(inputs)`` steps ahead with
        the nominal model along the committed reference, whose inputs
        ``inputs`` (n, 2) are over those steps."""

    def predict_stretch(self, n_ahead: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The nominal car under the controller along the committed
        reference from the measured state: its states (n + 1, 6) and
        applied inputs (n + 1, 2) from ``n_ahead`` steps ahead to ``n``
        steps after that."""

    def stats(self) -> dict:
        """``saturation_share``, ``control_step_ms_p50``, ``control_step_ms_p99``,
        ``riccati_ms_median``, ``riccati_ms_max`` (floats) and optionally
        ``friction`` (a grip estimate's summary, or None)."""


def is_closed_loop(executor: Executor) -> bool:
    """True if ``executor`` drives its own plant (:class:`ClosedLoopExecutor`)."""
    return all(callable(getattr(executor, name, None))
               for name in ("commit", "measured_state", "predict", "realise", "stats"))


class PerfectActuation:
    """The car follows the plan exactly (the paper's setting)."""

    def execute(self, t_s, states, inputs):
        return states, inputs


@dataclasses.dataclass(frozen=True)
class DriveResult:
    """Outcome of a receding-horizon drive.

    Attributes:
        status: ``finished``, ``no_plan``, ``off_road``, ``time_limit`` or
            ``collision`` (a driven footprint touched an obstacle), or in
            closed loop ``spin`` (the true car's |beta| exceeded
            :data:`SPIN_BETA_RAD`).
        completed: True if the end line was crossed.
        on_road: True if every driven sample has its footprint on the road (exact rule).
        finish_time_s: time of the first crossing of the end line [s] (None if not finished).
        trajectory: the driven trajectory at the integration step.
        plan_time_ms: (cycles,) wall time of each planning cycle [ms], the
            first plan's (made before the start) first; :attr:`first_plan_ms`
            and :attr:`cycle_time_ms` split them.
        replans: number of planning cycles (the first plan included).
        failed_plans: cycles that found no feasible plan.
        kept_plans: cycles whose new plan ended before the committed one, which was kept.
        unsafe_plans: cycles whose plan had no recovery at its end (fail-safe
            tail) and was not committed.
        family_share: share of the driven time on each primitive family
            (``esm``, ``straight``, ``bicycle``, ``transient``).
        refined_plans: cycles whose plan was refined (:mod:`planner.refine`).
        refine_fallbacks: cycles whose refinement ran but was not committed
            (the searched plan was), by reason
            (:data:`planner.refine.FALLBACK_REASONS`).
        max_abs_beta_rad: largest |beta| driven [rad].
        drift_time_share: share of time with |beta| > 0.4 rad.
        plans: per-cycle plans (only if asked for), each with the time it took over.
        lap_times_s: time of each completed lap [s] (closed roads).
        tracking: how the closed loop tracked its references
            (:class:`planner.tracking.TrackingReport`); None with perfect actuation.
        unrealised_plans: closed loop: cycles whose plan, as the controller
            would drive it on the nominal car (:meth:`ClosedLoopExecutor.realise`),
            left the road or went beyond the side-slip bound, so the
            committed one was kept (0 with perfect actuation).
        reference_plans: closed loop: cycles that found no plan from the
            measured car's predicted state and committed one searched from
            the committed reference's state at the switch instead
            (``closed_loop.reference_fallback``; not counted as failed).
        alternative_plans: closed loop: cycles whose plan failed its
            realisation and that committed an alternative from the same
            search instead (``closed_loop.alternatives``; not counted as
            unrealised).
        stress_waived_plans: closed loop: cycles that committed a plan
            whose realisation failed only on a stressed car
            (``closed_loop.stress_friction_share``), because the committed
            plan ended before the next switch (not counted as unrealised).
        prefix_plans: closed loop: cycles that committed only the first
            primitives of a plan whose realisation fails later on the
            nominal car, up to the last primitive boundary before the
            fault, because the committed plan ended before the next switch
            and that prefix lasts longer (``closed_loop.commit_prefix``; not
            counted as unrealised).
        recovered_plans: closed loop: cycles that found no plan from the
            measured car's predicted state and committed the controller's
            stretch back onto the committed reference followed by a plan
            searched from its end (``closed_loop.recovery_root``; not
            counted as failed).
        late_plans: cycles in which a search stopped on the wall-clock
            deadline (``timing.search_deadline_s``, ``costs.improve_time_max_s``;
            :attr:`planner.search.PlanStats.late`): 0 means the lap does not
            depend on the machine's speed.
        extended_plans: cycles that committed nothing while the committed
            reference ended before the next cycle's switch, and extended it
            by the fail-safe recovery from its end
            (``terminal.failsafe_extend``,
            :meth:`planner.search.Planner.recovery_plan`): without it the
            drive would have ended ``no_plan`` there.

        reason: why a ``no_plan`` drive stopped (``"no feasible plan from the
            start"``, or ``"blocked at s = 25.0 m"`` with the station of the
            last committed state); None for the other statuses.
        obstacle_free: True if no driven sample's footprint touches an
            obstacle (exact distances, :func:`planner.road.footprint_clearance`);
            True on a road without obstacles.
        obstacle_clearance_m: smallest distance [m] of a driven footprint to
            an obstacle (inf without obstacles).
        cycle_cpu_ms: (replans - 1,) CPU time [ms] of the drive's thread in
            each replanning cycle (:attr:`cycle_time_ms` is their wall time).
        search_time_ms: (replans,) the part of each ``plan_time_ms`` [ms]
            spent in the searches.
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
    unsafe_plans: int = 0
    family_share: dict = dataclasses.field(default_factory=dict)
    refined_plans: int = 0
    refine_fallbacks: dict = dataclasses.field(default_factory=dict)
    tracking: TrackingReport | None = None
    reason: str | None = None
    unrealised_plans: int = 0
    reference_plans: int = 0
    alternative_plans: int = 0
    stress_waived_plans: int = 0
    prefix_plans: int = 0
    recovered_plans: int = 0
    late_plans: int = 0
    extended_plans: int = 0
    obstacle_free: bool = True
    obstacle_clearance_m: float = math.inf
    cycle_cpu_ms: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    search_time_ms: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))

    def _at_slowest_cycle(self, values: np.ndarray) -> float | None:
        """``values`` (one per replanning cycle) at the slowest cycle by wall time."""
        wall = self.cycle_time_ms
        if not len(wall) or len(values) != len(wall):
            return None
        return float(values[int(np.argmax(wall))])

    @property
    def slowest_cycle_cpu_ms(self) -> float | None:
        """CPU time [ms] of the drive's thread in its slowest replanning
        cycle (by wall time, :attr:`cycle_time_ms`); None without a
        replanning cycle. Far below that cycle's wall time, the drive was
        waiting for a core (a loaded machine), not computing."""
        return self._at_slowest_cycle(self.cycle_cpu_ms)

    @property
    def slowest_cycle_search_ms(self) -> float | None:
        """Wall time [ms] of the searches in the slowest replanning cycle
        (the rest of :attr:`cycle_time_ms` there, in closed loop, went to
        the realisations and the LQR design); None without a cycle."""
        return self._at_slowest_cycle(replanning_times_ms(self.search_time_ms))

    @property
    def first_plan_ms(self) -> float | None:
        """Wall time [ms] of the plan made before the start, while the car
        waits (no deadline, no replanning period to keep); None without one."""
        return float(self.plan_time_ms[0]) if len(self.plan_time_ms) else None

    @property
    def cycle_time_ms(self) -> np.ndarray:
        """(replans - 1,) wall time [ms] of each replanning cycle, the
        cycles that must fit in T_rep (:func:`replanning_times_ms`)."""
        return replanning_times_ms(self.plan_time_ms)


def replanning_times_ms(plan_time_ms) -> np.ndarray:
    """The replanning cycles' wall times [ms] of a drive's ``plan_time_ms``:
    every entry but the first, the plan made before the start while the car
    waits (it has no deadline and no T_rep to keep; on a cold primitive
    cache it takes 1-2.5 s)."""
    return np.asarray(plan_time_ms, dtype=float)[1:]


@dataclasses.dataclass(frozen=True)
class DriveProgress:
    """Where a running drive is: passed to :func:`drive`'s ``progress``
    callback once per planning cycle, when the segment driven after it
    ends; the last call, as the drive stops, carries the ``status``.

    Attributes:
        cycle: the last planning cycle run [-] (0 = the first plan, before the start).
        s_driven_m: distance driven along the road since the start [m]
            (progress of the last driven sample, not the path length).
        s_total_m: distance the drive is to cover [m]: ``laps`` x the lap
            length on a closed road, the start to the end line on an open one.
        t_drive_s: driving time of the last driven sample [s] (simulated
            time, not wall time).
        status: None while the drive goes on; at the last call the status
            it stopped with (:data:`STATUSES`; the :class:`DriveResult`'s
            exact checks may still turn a finish into ``off_road`` or
            ``collision``).
    """

    cycle: int
    s_driven_m: float
    s_total_m: float
    t_drive_s: float
    status: str | None = None


@dataclasses.dataclass
class DrivenSamples:
    """What the car has driven so far, in chunks (joined by :meth:`arrays`).

    Attributes:
        t_s: chunks of times [s], (n,) each.
        states: chunks of states, (n, 6) each (:class:`esm.model.StateIndex`).
        inputs: chunks of inputs, (n, 2) each (:class:`esm.model.InputIndex`).
        s_m: chunks of unwrapped progress [m], (n,) each.
        ref_states: closed loop only: chunks of the reference states at the
            driven samples, (n, 6) each.
        commands: closed loop only: chunks of the commands issued at those samples, (n, 2) each.
    """

    t_s: list[np.ndarray]
    states: list[np.ndarray]
    inputs: list[np.ndarray]
    s_m: list[np.ndarray]
    ref_states: list[np.ndarray] = dataclasses.field(default_factory=list)
    commands: list[np.ndarray] = dataclasses.field(default_factory=list)

    @classmethod
    def at_start(cls, start: State, s_m: float) -> "DrivenSamples":
        """The start sample alone (time 0, progress ``s_m``)."""
        return cls([np.array([0.0])], [start.to_array()[None, :]], [start.inputs_array()[None, :]],
                   [np.array([s_m])])

    def append(self, t_s: np.ndarray, states: np.ndarray, inputs: np.ndarray, s_m: np.ndarray) -> None:
        """Add a chunk of driven samples."""
        self.t_s.append(t_s)
        self.states.append(states)
        self.inputs.append(inputs)
        self.s_m.append(s_m)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every sample: times, states, inputs, progress."""
        return (np.concatenate(self.t_s), np.concatenate(self.states), np.concatenate(self.inputs),
                np.concatenate(self.s_m))


@dataclasses.dataclass
class DriveCounters:
    """Bookkeeping of a drive's planning cycles and laps.

    Attributes:
        plan_time_ms: wall time of each planning cycle [ms].
        replans: planning cycles (the first plan included).
        failed: cycles without a feasible plan.
        unsafe: cycles whose plan failed the fail-safe tail and was not committed.
        kept: cycles whose new plan ended before the committed one (kept).
        plans: the plans, when they are kept.
        family_steps: integration steps driven on each primitive family.
        lap_end_times_s: time of each crossing of the start line [s].
        refined: cycles whose plan was refined.
        refine_fallbacks: refinements not committed, by reason.
        unrealised: closed loop: cycles whose plan's realisation left the
            road or went beyond the side-slip bound, and no alternative's
            passed (nothing committed).
        alternatives: closed loop: cycles that committed an alternative
            (:meth:`planner.search.Planner.alternative`) after their plan's
            realisation failed.
        stress_waived: closed loop: cycles that committed a plan whose
            realisation failed on a stressed car only, because the committed
            plan ended before the next switch.
        prefix: closed loop: cycles that committed the fault-free prefix
            of a plan whose realisation failed, because the committed plan
            ended before the next switch.
        reference: closed loop: cycles planned from the reference's
            state after the measured state gave no plan (a failed cycle only
            if that search fails too).
        recovered: closed loop: cycles that found no plan from the measured
            car's predicted state (nor from the reference's) and committed
            the controller's stretch back onto the committed reference
            followed by a plan searched from its end
            (``closed_loop.recovery_root``; not failed).
        late: cycles in which a search stopped on the wall-clock deadline.
        extended: cycles that extended the committed reference, about to
            run out, by the fail-safe recovery from its end
            (``terminal.failsafe_extend``).
        search_time_ms: the part of each ``plan_time_ms`` [ms] spent in the
            searches (the rest: in closed loop, the realisations and the LQR design).
        cycle_cpu_ms: the CPU time of this thread [ms] in each replanning
            cycle (``plan_time_ms[1:]``, the same cycles): well below the
            cycle's wall time, the drive was waiting for a core.
    """

    plan_time_ms: list[float] = dataclasses.field(default_factory=list)
    search_time_ms: list[float] = dataclasses.field(default_factory=list)
    cycle_cpu_ms: list[float] = dataclasses.field(default_factory=list)
    replans: int = 0
    failed: int = 0
    unsafe: int = 0
    kept: int = 0
    plans: list = dataclasses.field(default_factory=list)
    family_steps: dict = dataclasses.field(default_factory=dict)
    lap_end_times_s: list[float] = dataclasses.field(default_factory=list)
    refined: int = 0
    refine_fallbacks: dict = dataclasses.field(default_factory=dict)
    unrealised: int = 0
    reference: int = 0
    alternatives: int = 0
    stress_waived: int = 0
    prefix: int = 0
    recovered: int = 0
    late: int = 0
    extended: int = 0


@dataclasses.dataclass
class _Reference:
    """The committed reference: sample arrays, the current time at ``i_now``."""

    t_s: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    s_m: np.ndarray
    family: np.ndarray
    keys: np.ndarray
    i_now: int = 0

    @classmethod
    def of(cls, plan: Plan) -> "_Reference":
        return cls(plan.t_s, plan.states, plan.inputs, plan.s_m, _sample_families(plan), _sample_keys(plan))

    @property
    def last(self) -> int:
        """Index of the last sample."""
        return len(self.t_s) - 1

    def commit(self, plan: Plan, i_switch: int) -> None:
        """Keep the samples from now to ``i_switch`` (excluded), then ``plan``."""
        self._join(slice(self.i_now, i_switch), plan, slice(None))

    def extend(self, plan: Plan) -> None:
        """Keep the samples from now on, then those of ``plan`` after its
        first (``plan`` starts at the last sample)."""
        self._join(slice(self.i_now, None), plan, slice(1, None))

    def _join(self, keep: slice, plan: Plan, taken: slice) -> None:
        """The samples ``keep`` of this reference, then the samples ``taken``
        of ``plan``; now is the first of them."""
        self.t_s = np.concatenate([self.t_s[keep], plan.t_s[taken]])
        self.states = np.concatenate([self.states[keep], plan.states[taken]])
        self.inputs = np.concatenate([self.inputs[keep], plan.inputs[taken]])
        self.s_m = np.concatenate([self.s_m[keep], plan.s_m[taken]])
        self.family = np.concatenate([self.family[keep], _sample_families(plan)[taken]])
        self.keys = np.concatenate([self.keys[keep], _sample_keys(plan)[taken]])
        self.i_now = 0

    def start_at(self, i: int) -> State:
        """The state to plan from at sample ``i``: at a primitive boundary
        the start the plan's next primitive is computed from (its node key),
        elsewhere the sample itself."""
        st = State.from_arrays(self.states[i], self.inputs[i])
        k = self.keys[i]
        if np.all(np.isfinite(k)):
            st = dataclasses.replace(st, v_mps=float(k[0]), beta_rad=float(k[1]), r_radps=float(k[2]),
                                     delta_rad=float(k[3]), lam=float(k[4]))
        return st


def _sample_keys(plan: Plan) -> np.ndarray:
    """(N, 5) each sample's start key ``(v, beta, r, delta, lam)`` where a
    primitive starts (the root and every node), NaN elsewhere."""
    keys = np.full((len(plan.t_s), 5), np.nan)
    if plan.node_keys is not None and plan.depth:
        M = (len(plan.t_s) - 1) // plan.depth
        keys[::M] = plan.node_keys
    return keys


def _sample_families(plan: Plan) -> np.ndarray:
    """(N,) the primitive family that produced each sample of ``plan`` (the
    root sample counts with the first primitive)."""
    if plan.depth == 0:
        return np.full(len(plan.t_s), -1, dtype=np.int8)
    m = (len(plan.t_s) - 1) // plan.depth
    return np.concatenate([plan.families[:1], np.repeat(plan.families, m)]).astype(np.int8)


def start_state(road: Road, v0_mps: float, s_m: float = 0.0, d_m: float = 0.0) -> State:
    """State at (s, d) heading along the road, speed v0, beta = r = 0 and
    zero inputs."""
    x, y = road.to_cartesian(s_m, d_m)
    return State(float(x), float(y), float(road.theta(s_m)), float(v0_mps))


def drive(planner: PlannerLike, start: State, laps: int = 1, *, max_time_s: float | None = None,
          keep_plans: bool = False, executor: Executor | None = None,
          tree_cycles: tuple[int, ...] | None = (),
          progress: Callable[[DriveProgress], None] | None = None) -> DriveResult:
    """Drive from ``start`` until the end line (open road) or ``laps`` laps
    (closed road), replanning every ``timing.replan_period_s``.

    Each cycle executes the committed reference up to the next cycle
    (:func:`_advance`: the segment, the laps, the finish and the off-road
    check), then replans from the state ``timing.planning_time_s`` ahead and
    commits the new plan (:func:`_replan`).

    Args:
        planner: the planner (see :class:`PlannerLike`).
        start: the start state (time 0; the first plan is made before it).
        laps: laps of a closed road (ignored for an open road).
        max_time_s: stop with ``time_limit`` after this driving time [s]
            (default: generous, from the distance at 3 m/s plus 30 s).
        keep_plans: keep every cycle's plan in the result (for animations).
        executor: tracking of the plan (default: :class:`PerfectActuation`);
            a :class:`ClosedLoopExecutor` closes the loop (module docstring);
            the driven samples' footprint is then that of its ``plant.vehicle``
            (the true car) when it has one.
        tree_cycles: cycles whose explored tree is kept (with ``keep_plans``; None = all).
        progress: called with a :class:`DriveProgress` once per planning
            cycle, after the segment driven on its plan; the last call, as
            the drive stops, carries the ``status`` (the command lines draw a
            progress bar with it, :mod:`planner.progress`; the drive itself
            prints nothing).

    Raises:
        PlannerError: laps < 1 or a start off the road.
    """
    road, timing, vehicle = planner.road, planner.config.timing, planner.vehicle
    if laps < 1:
        raise PlannerError(f"laps must be >= 1, got {laps}")
    s0h, _ = road.to_frenet(start.x_m, start.y_m)
    if not bool(_footprint_on_road(road, vehicle, start.to_array()[None, :], np.atleast_1d(s0h))[0]):
        raise PlannerError("the start state's footprint is not on the road")
    if road.obstacles:
        _check_start_clear(road, vehicle, start)
    executor = executor or PerfectActuation()
    closed = is_closed_loop(executor)
    dt = timing.integration_step_s
    n_rep = int(round(timing.replan_period_s / dt))
    n_plan = int(round(timing.planning_time_s / dt))
    s_start = _start_progress(road, start)
    goal_s = s_start + road.length_m * laps if road.closed else road.finish_s_m
    if max_time_s is None:
        max_time_s = 30.0 + (goal_s - s_start) / 3.0
    counters = DriveCounters()
    driven = DrivenSamples.at_start(start, s_start)
    # The driven samples are the true car's: in closed loop, check the
    # plant's own footprint (its vehicle may differ from the planner's).
    true_car = getattr(getattr(executor, "plant", None), "vehicle", None) if closed else None
    true_car = true_car if isinstance(true_car, Vehicle) else vehicle

    def make_plan(state: State, t0: float, s_ref: float, cycle: int, fallback: State | None = None,
                  realtime: bool = True, recovery: Callable[[], "_Stretch | None"] | None = None) -> Plan:
        keep_tree = keep_plans and (tree_cycles is None or cycle in tree_cycles)
        return _make_plan(planner, counters, state, t0, s_ref, cycle, keep_tree, keep_plans, fallback, realtime,
                          recovery)

    # The first plan is made before the start, while the car waits: no deadline.
    p0 = make_plan(start, 0.0, s_start, 0, realtime=False)

    cl_cfg = planner.config.closed_loop
    resume = getattr(planner, "alternative", None)
    plan_recovery = getattr(planner, "recovery_plan", None)

    def make_alternative(fault_sample: int, deadline: float) -> Plan | None:
        q = resume(fault_sample, cl_cfg.alternative_expansions, deadline)
        if q is not None:
            counters.plan_time_ms[-1] += q.stats.wall_time_ms
        return q

    if not p0.feasible:
        _report(progress, 0, driven, s_start, goal_s, "no_plan")
        return _result(status="no_plan", finish_t=None, driven=driven, counters=counters, road=road,
                       vehicle=true_car, executor=executor if closed else None,
                       reason=f"no feasible plan from the start (s = {float(road.wrap_s(s_start)):.1f} m)")
    ref = _Reference.of(p0)
    if closed:
        executor.commit(ref.t_s, ref.states, ref.inputs)
        driven.ref_states.append(ref.states[:1])            # the start: its reference and first command
        driven.commands.append(np.asarray(executor.commands)[-1:])
    next_lap_s = s_start + road.length_m if road.closed else math.inf
    cycle = 0
    while True:
        i_end, next_lap_s, status, finish_t = _advance(executor, ref, n_rep, driven, counters, road, true_car,
                                                       next_lap_s, goal_s, closed)
        if status is not None:
            break
        t_now = float(ref.t_s[i_end])
        if i_end >= ref.last:
            status = "no_plan"          # nothing left to execute, nor to plan from
            break
        ref.i_now = i_end
        if t_now >= max_time_s:
            status = "time_limit"
            break
        _report(progress, cycle, driven, s_start, goal_s, None)
        cycle += 1
        n_timed, cpu0 = len(counters.plan_time_ms), time.thread_time()
        with _collector_paused(timing.collector_between_cycles):
            committed = _replan(make_plan, ref, counters, n_plan, cycle, n_rep + n_plan,
                                executor if closed else None,
                                road=road, vehicle=vehicle, beta_max_rad=cl_cfg.beta_max_rad,
                                reference_fallback=cl_cfg.reference_fallback,
                                fallback_from_measured=cl_cfg.fallback_realised_from == "measured",
                                alternative=(make_alternative
                                             if closed and cl_cfg.alternatives > 0 and resume is not None else None),
                                alternatives=cl_cfg.alternatives,
                                alternatives_time_max_s=cl_cfg.alternatives_time_max_s,
                                commit_prefix=cl_cfg.commit_prefix,
                                recovery_steps=timing.steps_per_primitive if closed and cl_cfg.recovery_root else 0)
            if not committed and plan_recovery is not None and ref.last - ref.i_now <= n_rep + n_plan:
                # Nothing replaces the committed reference before the next
                # switch (terminal.failsafe_extend): drive on into the
                # recovery from its end. Its time counts with the cycle's.
                t_ext = time.perf_counter()
                _extend_by_recovery(plan_recovery, ref, counters, cycle, executor if closed else None, road,
                                    vehicle, cl_cfg.beta_max_rad)
                if len(counters.plan_time_ms) > n_timed:
                    counters.plan_time_ms[-1] += 1e3 * (time.perf_counter() - t_ext)
        if len(counters.plan_time_ms) > n_timed:
            counters.cycle_cpu_ms.append(1e3 * (time.thread_time() - cpu0))
    _report(progress, cycle, driven, s_start, goal_s, status)
    reason = (f"blocked at s = {float(road.wrap_s(ref.s_m[ref.last])):.1f} m" if status == "no_plan" else None)
    return _result(status=status, finish_t=finish_t, driven=driven, counters=counters, road=road, vehicle=true_car,
                   executor=executor if closed else None, reason=reason)


@contextlib.contextmanager
def _collector_paused(pause: bool):
    """Pause Python's cyclic garbage collector for one replanning cycle
    (``timing.collector_between_cycles``), so that a full collection of the
    planner's heap, which takes tens to hundreds of ms, runs between cycles,
    while the car drives on its plan, and never inside a search. Reference
    counting still frees everything that is not in a reference cycle; what
    is, the collector takes after the cycle. The collector is a process-wide
    switch: it is turned back on only if it was on, and only by the cycle
    that turned it off."""
    if not pause or not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def _report(progress: Callable[[DriveProgress], None] | None, cycle: int, driven: DrivenSamples, s_start: float,
            goal_s: float, status: str | None) -> None:
    """Call ``progress`` (if given) with the drive's :class:`DriveProgress`:
    ``cycle`` the last planning cycle, the last driven sample of ``driven``,
    ``s_start`` and ``goal_s`` the progress [m] of the start and of the goal."""
    if progress is not None:
        progress(DriveProgress(cycle=cycle, s_driven_m=float(driven.s_m[-1][-1]) - s_start,
                               s_total_m=goal_s - s_start, t_drive_s=float(driven.t_s[-1][-1]), status=status))


def _start_progress(road: Road, start: State) -> float:
    """Progress [m] of the start: its station, on a closed road taken in
    [-L/2, L/2) so that a start just behind the line counts as lap 0."""
    s_start, _ = road.to_frenet(start.x_m, start.y_m)
    s_start = float(s_start)
    if road.closed and s_start > 0.5 * road.length_m:
        s_start -= road.length_m
    return s_start


def _make_plan(planner: PlannerLike, counters: DriveCounters, state: State, t0_s: float, s_ref_m: float,
               cycle: int, keep_tree: bool, keep_plans: bool, fallback: State | None = None,
               realtime: bool = True, recovery: Callable[[], "_Stretch | None"] | None = None) -> Plan:
    """One planning cycle, counted in ``counters``: a plan from ``state``,
    or, if none is found there and a ``fallback`` root is given, from that
    (the cycle's planning time is then both searches'). If there is still
    none and ``recovery`` is given, it is called for the stretch over which
    the controller brings the car back onto the committed reference (a
    :class:`_Stretch` from ``state``, or None when that stretch leaves the
    road), and the plan is that stretch followed by a plan searched from
    its end (:func:`_after_stretch`; ``counters.recovered``). ``realtime``:
    the searches keep the cycle's deadline (``timing.search_deadline_s``;
    False for the plan made before the start)."""
    t_cycle = time.perf_counter()
    p = planner.plan(state, t0_s=t0_s, s_ref_m=s_ref_m, keep_tree=keep_tree, realtime=realtime)
    wall_ms, late = p.stats.wall_time_ms, p.stats.late
    # A second search keeps the cycle's deadline, not one of its own.
    limit = planner.config.timing.search_deadline_s
    shared = {"deadline_s": t_cycle + limit} if realtime and limit > 0 else {}
    if not p.feasible and fallback is not None:
        q = planner.plan(fallback, t0_s=t0_s, s_ref_m=s_ref_m, keep_tree=keep_tree, realtime=realtime, **shared)
        wall_ms += q.stats.wall_time_ms
        late = late or q.stats.late
        if q.feasible:
            counters.reference += 1
            log.info("cycle %d (t = %.2f s): no plan from the measured state; planned from the reference's",
                     cycle, t0_s)
            p = q
    if not p.feasible and recovery is not None:
        t_rec = time.perf_counter()
        stretch = recovery()
        if stretch is not None:
            end = State.from_arrays(stretch.states[-1], stretch.inputs[-1])
            q = planner.plan(end, t0_s=float(stretch.t_s[-1]), s_ref_m=float(stretch.s_m[-1]), keep_tree=keep_tree,
                             realtime=realtime, **shared)
            late = late or q.stats.late
            if q.feasible:
                counters.recovered += 1
                log.info("cycle %d (t = %.2f s): no plan from the measured state; planned from where the "
                         "controller brings the car back onto the reference, %.2f s later", cycle, t0_s,
                         float(stretch.t_s[-1]) - t0_s)
                p = _after_stretch(stretch, q)
            else:
                log.info("cycle %d (t = %.2f s): no plan from the end of the controller's stretch back either",
                         cycle, t0_s)
        else:
            log.info("cycle %d (t = %.2f s): the controller's stretch back onto the reference leaves the road "
                     "or the side-slip bound", cycle, t0_s)
        wall_ms += 1e3 * (time.perf_counter() - t_rec)
    counters.replans += 1
    counters.plan_time_ms.append(wall_ms)
    counters.search_time_ms.append(wall_ms)
    if late:
        counters.late += 1
    if keep_plans:
        counters.plans.append(p)
    info = getattr(p, "refinement", None)
    if info is not None:
        if info.refined:
            counters.refined += 1
        else:
            counters.refine_fallbacks[info.status] = counters.refine_fallbacks.get(info.status, 0) + 1
    if not p.feasible:
        counters.failed += 1
        log.info("cycle %d (t = %.2f s): no feasible plan", cycle, t0_s)
    return p


def _execute_segment(executor: Executor, ref: _Reference, n_rep: int, road: Road, closed: bool):
    """Execute the committed reference from now up to ``n_rep`` samples
    ahead (or its end): the index reached and the driven times, states,
    inputs and progress of the samples after now, their families, and in
    closed loop (else None) the reference states and the commands there.
    In closed loop the progress is the driven states' own (projected on the
    road near the reference's)."""
    i_end = min(ref.i_now + n_rep, ref.last)
    seg = slice(ref.i_now + 1, i_end + 1)
    t = ref.t_s[seg]
    x, u = executor.execute(t, ref.states[seg], ref.inputs[seg])
    if not closed:
        return i_end, t, x, u, ref.s_m[seg], ref.family[seg], None, None
    s = _driven_progress(road, x, ref.s_m[seg])
    return i_end, t, x, u, s, ref.family[seg], ref.states[seg], np.asarray(executor.commands)


def _driven_progress(road: Road, states: np.ndarray, s_ref_m: np.ndarray) -> np.ndarray:
    """(n,) unwrapped progress [m] of driven ``states`` (n, 6): their
    stations, taken near the reference's progress ``s_ref_m`` (n,)."""
    return _driven_frenet(road, states, s_ref_m)[0]


def _driven_frenet(road: Road, states: np.ndarray, s_ref_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n,) unwrapped progress [m] and (n,) lateral offset [m] of driven
    ``states`` (n, 6), from one projection near the reference's progress
    ``s_ref_m`` (n,)."""
    S = StateIndex
    s, d = road.to_frenet(states[:, S.X], states[:, S.Y], s_hint=road.wrap_s(s_ref_m))
    return np.asarray(road.unwrap_progress(s, s_ref_m), dtype=float), np.asarray(d, dtype=float)


def _count_laps(road: Road, counters: DriveCounters, t: np.ndarray, s: np.ndarray, next_lap_s: float,
                goal_s: float) -> float:
    """Record the start-line crossings of a closed road within the samples
    ``(t, s)`` (before the goal); return the progress of the next crossing."""
    laps = counters.lap_end_times_s
    while road.closed and s[-1] >= next_lap_s and next_lap_s < goal_s + 1e-9:
        laps.append(_crossing_time(t, s, next_lap_s))
        log.info("lap %d: %.2f s", len(laps), laps[-1] - (laps[-2] if len(laps) > 1 else 0.0))
        next_lap_s += road.length_m
    return next_lap_s


def _footprint_on_road(road: Road, vehicle: Vehicle, states: np.ndarray, s_m: np.ndarray) -> np.ndarray:
    """(n,) True where the car's footprint at ``states`` (n, 6) is on the
    road (exact rule; ``s_m`` the unwrapped progress as the hint)."""
    S = StateIndex
    return road.footprint_on_road(states[:, S.X], states[:, S.Y], states[:, S.PSI], vehicle.length_m,
                                  vehicle.width_m, s_hint=road.wrap_s(s_m))


def _advance(executor: Executor, ref: _Reference, n_rep: int, driven: DrivenSamples, counters: DriveCounters,
             road: Road, vehicle: Vehicle, next_lap_s: float, goal_s: float, closed: bool = False):
    """Drive one replanning period: execute the segment, count the laps, cut
    at the finish line, check the footprint. Returns the index reached, the
    next lap line, the status (None to go on) and the finish time."""
    i_end, t, x, u, s, fam, x_ref, cmd = _execute_segment(executor, ref, n_rep, road, closed)
    if not len(t):
        return i_end, next_lap_s, None, None
    all_t = np.concatenate([[driven.t_s[-1][-1]], t])
    all_s = np.concatenate([[driven.s_m[-1][-1]], s])
    next_lap_s = _count_laps(road, counters, all_t, all_s, next_lap_s, goal_s)
    status = finish_t = None
    if all_s[-1] >= goal_s:
        finish_t = _crossing_time(all_t, all_s, goal_s)
        k = int(np.searchsorted(t, finish_t - 1e-12)) + 1
        t, x, u, s, fam = t[:k], x[:k], u[:k], s[:k], fam[:k]
        if closed:
            x_ref, cmd = x_ref[:k], cmd[:k]
        status = "finished"
    driven.append(t, x, u, s)
    if closed:
        driven.ref_states.append(x_ref)
        driven.commands.append(cmd)
    for f, n in zip(*np.unique(fam, return_counts=True)):
        if f >= 0:
            name = Family(int(f)).name.lower()
            counters.family_steps[name] = counters.family_steps.get(name, 0) + int(n)
    if closed and np.any(np.abs(x[:, StateIndex.BETA]) > SPIN_BETA_RAD):
        status, finish_t = "spin", None
    elif not np.all(_footprint_on_road(road, vehicle, x, s)):
        status, finish_t = "off_road", None
    elif road.obstacles:
        touch = _obstacle_contact(road, vehicle, x)
        if np.any(touch):
            _drop_laps_after(counters, float(t[int(np.argmax(touch))]))
            status, finish_t = "collision", None
    return i_end, next_lap_s, status, finish_t


def _obstacle_contact(road: Road, vehicle: Vehicle, states: np.ndarray) -> np.ndarray:
    """(n,) True where the car's footprint at ``states`` (n, 6) touches an
    obstacle of ``road`` (exact distances)."""
    S = StateIndex
    return footprint_clearance(road.obstacles, states[:, S.X], states[:, S.Y], states[:, S.PSI], vehicle.length_m,
                               vehicle.width_m, horizon_m=1.0) <= 0.0


def _drop_laps_after(counters: DriveCounters, t_s: float) -> None:
    """Forget the lap crossings at or after ``t_s`` [s]: a lap with a
    contact does not count."""
    counters.lap_end_times_s[:] = [tl for tl in counters.lap_end_times_s if tl < t_s]


def _check_start_clear(road: Road, vehicle: Vehicle, start: State) -> None:
    """Raise a :class:`PlannerError` naming the obstacle (file, number,
    fields) if the car's footprint at ``start`` touches one."""
    i = first_contact(road.obstacles, start.x_m, start.y_m, start.psi_rad, vehicle.length_m, vehicle.width_m)
    if i is None:
        return
    o = road.obstacles[i]
    fields = ", ".join(repr(f) for f in o.position_fields)
    raise PlannerError(f"{o.label}: field{'s' if len(o.position_fields) > 1 else ''} {fields}: the obstacle "
                       f"overlaps the car's footprint at the start pose (x = {start.x_m:.2f} m, y = "
                       f"{start.y_m:.2f} m, psi = {start.psi_rad:.2f} rad); move it, or start elsewhere")


def _replan(make_plan, ref: _Reference, counters: DriveCounters, n_plan: int, cycle: int,
            n_rep_next: int, closed_loop: ClosedLoopExecutor | None, *, road: Road, vehicle: Vehicle,
            beta_max_rad: float, reference_fallback: bool = False, fallback_from_measured: bool = False,
            alternative: Callable[[int, float], Plan | None] | None = None, alternatives: int = 0,
            alternatives_time_max_s: float = math.inf, commit_prefix: bool = False,
            recovery_steps: int = 0) -> bool:
    """Plan from the state ``n_plan`` samples ahead on the committed
    reference and commit the new plan from there, unless it fails, ends
    before the committed one, or fails the fail-safe tail while the committed
    one still lasts more than ``n_rep_next`` samples (past the next cycle's
    switch).

    In closed loop (``closed_loop`` given) the state ahead is the measured
    state propagated along the committed reference by the executor's
    :meth:`ClosedLoopExecutor.predict`, with the reference's inputs at the
    switch. A plan found from there is *realised* before it is committed
    (:meth:`ClosedLoopExecutor.realise`: the nominal car driven along it by
    the controller), and the realised states and applied inputs are what
    is committed, so that the controller tracks a reference the model
    reproduces; a realisation that leaves the road (exact rule, the
    ``vehicle``'s footprint on ``road``) or whose |beta| exceeds
    ``beta_max_rad`` [rad], on the nominal car or on any stressed one
    (``closed_loop.stress_friction_share``), is not committed (counted in
    ``counters.unrealised``). With ``reference_fallback``, a cycle that
    finds no plan from the predicted state searches again from the
    committed reference's own state at the switch (the controller is
    already steering the car back to that reference), and that plan goes
    through the same checks, its realisation from that state. If no plan is
    found, or it is not committed, the committed reference goes on, as with
    perfect actuation. With ``fallback_from_measured``, such a plan is
    realised from the predicted measured state instead (the controller
    bringing the car onto it), so that its checks and the committed states
    start where the car will be.

    With ``recovery_steps`` > 0 (``closed_loop.recovery_root``), a cycle
    that still finds no plan drives the nominal car under the controller
    along the committed reference from the measured state for that many
    steps past the switch (:meth:`planner.tracking.TrackingExecutor.predict_stretch`),
    and, if that stretch stays on the road within the side-slip bound,
    searches from its end; the plan committed is the stretch followed by
    that search's plan, and it goes through the same checks.

    With ``alternative`` (``alternative(fault_sample, deadline)``, a
    :meth:`planner.search.Planner.alternative`), a plan whose realisation
    fails is followed by up to ``alternatives`` others from the same
    search, each leaving the primitive where the last one failed, while the
    cycle (its searches and realisations) has taken less than
    ``alternatives_time_max_s`` [s]; the first whose realisation passes is
    committed (``counters.alternatives``).

    When the committed reference ends before the next cycle's switch
    (within ``n_rep_next`` samples) and no plan passes, a plan whose
    realisation fails only on a stressed car is committed whole
    (``counters.stress_waived``), and with ``commit_prefix`` one whose
    nominal realisation fails is committed up to the last primitive
    boundary before its first fault (the stressed cars waived there too),
    if that prefix ends after the committed reference (``counters.prefix``):
    a reference the nominal car drives on the road within the side-slip
    bound for longer beats running out of one, and the next cycle replaces
    it.

    In closed loop a cycle's planning time (``counters.plan_time_ms``) is
    its searches', its realisations' and the committed reference's LQR
    design (all must be done before the switch).

    Returns True if a plan was committed (else :func:`drive` may extend a
    reference about to run out, :func:`_extend_by_recovery`; a plan
    without a recovery at its end is still committed when it is the only
    one left: it carries the car 6.4 s on, a recovery 0.8-1.6 s, and the
    next cycle usually replaces it)."""
    i_pred = ref.i_now + n_plan
    if i_pred > ref.last:
        return False
    t_pred, s_pred = float(ref.t_s[i_pred]), float(ref.s_m[i_pred])
    real_start = None                                   # the realisation's start: the plan's own first state
    if closed_loop is None:
        p = make_plan(ref.start_at(i_pred), t_pred, s_pred, cycle)
    else:
        pred = State.from_arrays(closed_loop.predict(ref.inputs[ref.i_now:i_pred]), ref.inputs[i_pred])
        n_reference = counters.reference

        def recovery() -> _Stretch | None:
            return _recovery_stretch(closed_loop, ref, i_pred, n_plan, recovery_steps, road, vehicle, beta_max_rad)

        p = make_plan(pred, t_pred, s_pred, cycle, fallback=ref.start_at(i_pred) if reference_fallback else None,
                      recovery=recovery if recovery_steps > 0 else None)
        real_start = pred.to_array() if fallback_from_measured and counters.reference > n_reference else None
    # Never trade the committed plan for one that ends sooner: the old
    # plan's remainder is known to be drivable, a shorter new plan may
    # lead into a dead end sooner (the search can miss the old chain,
    # since its cells are laid out around each new root).
    if p.feasible and p.t_s[-1] + 1e-9 < ref.t_s[-1]:
        counters.kept += 1
        log.debug("cycle %d: new plan ends at %.2f s, before the committed one (%.2f s); kept the old",
                  cycle, p.t_s[-1], ref.t_s[-1])
    elif p.feasible and not p.tail_safe and ref.last - ref.i_now > n_rep_next:
        # Fail-safe tail: the plan's end has no recovery; keep the committed
        # plan while it lasts beyond the next cycle.
        counters.unsafe += 1
        log.info("cycle %d (t = %.2f s): plan without a recovery at its end; kept the committed one",
                 cycle, p.t_s[0])
    elif p.feasible:
        if closed_loop is not None:
            t_cycle = time.perf_counter() - 1e-3 * counters.plan_time_ms[-1]
            tries, waived = 0, False
            while True:
                t_real = time.perf_counter()
                s_plan = p.s_m

                def nominal_ok(x: np.ndarray) -> bool:
                    return _within_bounds(road, vehicle, x, s_plan, beta_max_rad)

                extra = {} if real_start is None else {"start": real_start}
                real = closed_loop.realise(p.t_s, p.states, p.inputs, nominal_ok=nominal_ok, **extra)
                p = dataclasses.replace(p, states=real.states, inputs=real.inputs)
                bad, why, nominal_bad = _realisation_faults(real, road, vehicle, p.s_m, beta_max_rad)
                nominal_fine = not np.any(nominal_bad)
                counters.plan_time_ms[-1] += 1e3 * (time.perf_counter() - t_real)
                if why is None:
                    break
                fault = int(np.argmax(bad))
                log.info("cycle %d (t = %.2f s): the plan%s, as the controller would drive it, %s at %.2f s",
                         cycle, p.t_s[0], f" (alternative {tries})" if tries else "", why, p.t_s[fault])
                deadline = t_cycle + alternatives_time_max_s
                q = (alternative(fault, deadline) if alternative is not None and tries < alternatives
                     and time.perf_counter() < deadline else None)
                tries += 1
                if q is None or not q.feasible or not q.tail_safe or q.t_s[-1] + 1e-9 < ref.t_s[-1]:
                    running_out = ref.last - ref.i_now <= n_rep_next
                    if running_out and nominal_fine:
                        # The committed plan ends before the next cycle could
                        # replace it; a plan the nominal car drives on the road
                        # within the side-slip bound (only a stressed car does
                        # not) is better than none.
                        counters.stress_waived += 1
                        waived = True
                        log.info("cycle %d: the committed plan ends before the next switch; committed the plan "
                                 "the nominal car drives within the bounds", cycle)
                        break
                    head = _fault_free_prefix(p, nominal_bad) if commit_prefix and running_out else None
                    if head is not None and head.t_s[-1] > ref.t_s[-1] + 1e-9:
                        counters.prefix += 1
                        waived = True
                        log.info("cycle %d: the committed plan ends before the next switch; committed the plan's "
                                 "first %d primitives, to %.2f s, before its realisation's fault", cycle,
                                 head.depth, head.t_s[-1])
                        p = head
                        break
                    counters.unrealised += 1
                    log.info("cycle %d: kept the committed one", cycle)
                    return False
                p = q
            if tries and not waived:
                counters.alternatives += 1
                log.info("cycle %d: committed alternative %d", cycle, tries)
        ref.commit(p, i_pred)
        if closed_loop is not None:
            t_design = time.perf_counter()
            closed_loop.commit(ref.t_s, ref.states, ref.inputs)
            counters.plan_time_ms[-1] += 1e3 * (time.perf_counter() - t_design)   # the gains are due at the switch too
        return True
    return False


def _extend_by_recovery(recovery_plan: Callable[..., Plan | None], ref: _Reference, counters: DriveCounters,
                        cycle: int, closed_loop: ClosedLoopExecutor | None, road: Road, vehicle: Vehicle,
                        beta_max_rad: float) -> bool:
    """Extend the committed reference, about to run out, by the fail-safe
    recovery from its last sample (``recovery_plan``, a
    :meth:`planner.search.Planner.recovery_plan`): primitives on the road
    and within the braking envelope to a calm state. In closed loop the
    recovery is realised first, from the reference's last state (the
    nominal car driven along it by the controller), and appended only if
    that stays on the road within the side-slip bound; the executor then
    designs the LQR of the extended reference. Returns True if the
    reference was extended (``counters.extended``)."""
    i = ref.last
    tail = recovery_plan(ref.start_at(i), t0_s=float(ref.t_s[i]), s_ref_m=float(ref.s_m[i]))
    if tail is None:
        log.info("cycle %d: the committed reference runs out and its end has no recovery", cycle)
        return False
    if closed_loop is not None:
        real = closed_loop.realise(tail.t_s, tail.states, tail.inputs, start=ref.states[i])
        if not _within_bounds(road, vehicle, real.states, tail.s_m, beta_max_rad):
            log.info("cycle %d: the committed reference runs out and the recovery from its end, as the "
                     "controller would drive it, leaves the road or the side-slip bound", cycle)
            return False
        tail = dataclasses.replace(tail, states=real.states, inputs=real.inputs)
    ref.extend(tail)
    if closed_loop is not None:
        closed_loop.commit(ref.t_s, ref.states, ref.inputs)
    counters.extended += 1
    log.info("cycle %d: the committed reference runs out; extended it by the recovery from its end (%d primitives, "
             "to %.2f s)", cycle, tail.depth, float(tail.t_s[-1]))
    return True


def _within_bounds(road: Road, vehicle: Vehicle, states: np.ndarray, s_m: np.ndarray, beta_max_rad: float) -> bool:
    """True if the nominal car's ``states`` (n, 6) keep |beta| within
    ``beta_max_rad`` [rad] and the footprint on the road (exact rule;
    ``s_m`` (n,) the unwrapped progress as the hint)."""
    return bool(np.all(np.abs(states[:, StateIndex.BETA]) <= beta_max_rad)
                and np.all(_footprint_on_road(road, vehicle, states, s_m)))


@dataclasses.dataclass(frozen=True)
class _Stretch:
    """Samples of the nominal car driven by the controller (closed loop):
    times (n,) [s], states (n, 6), applied inputs (n, 2), unwrapped
    progress (n,) and lateral offset (n,) [m]."""

    t_s: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    s_m: np.ndarray
    d_m: np.ndarray


def _recovery_stretch(closed_loop: "ClosedLoopExecutor", ref: _Reference, i_pred: int, n_plan: int, steps: int,
                      road: Road, vehicle: Vehicle, beta_max_rad: float) -> _Stretch | None:
    """The ``steps`` steps after the switch (``n_plan`` steps after now, at
    the committed reference's sample ``i_pred``) of the nominal car brought
    back onto the committed reference by the controller, from the measured
    state (:meth:`planner.tracking.TrackingExecutor.predict_stretch`); None
    when its footprint leaves the road (exact rule) or its |beta| exceeds
    ``beta_max_rad`` [rad]."""
    x, u = closed_loop.predict_stretch(n_plan, steps)
    dt = float(ref.t_s[1] - ref.t_s[0]) if ref.last >= 1 else 0.0
    t = float(ref.t_s[i_pred]) + dt * np.arange(steps + 1)
    s_near = ref.s_m[np.minimum(np.arange(i_pred, i_pred + steps + 1), ref.last)]
    s, d = _driven_frenet(road, x, s_near)
    if not _within_bounds(road, vehicle, x, s, beta_max_rad):
        return None
    return _Stretch(t, x, u, s, d)


def _after_stretch(stretch: _Stretch, plan: Plan) -> Plan:
    """``plan``, searched from the last sample of ``stretch``, with the
    stretch before it as one more leading segment (family
    :attr:`planner.primitives.Family.TRACKED`; its start key unknown).
    The stretch has as many steps as a primitive, so the plan's samples
    stay evenly split between its segments."""
    keys = plan.node_keys
    if keys is not None:
        keys = np.vstack([np.full((1, keys.shape[1]), np.nan), keys])
    return dataclasses.replace(
        plan, t_s=np.concatenate([stretch.t_s[:-1], plan.t_s]),
        states=np.concatenate([stretch.states[:-1], plan.states]),
        inputs=np.concatenate([stretch.inputs[:-1], plan.inputs]),
        s_m=np.concatenate([stretch.s_m[:-1], plan.s_m]), d_m=np.concatenate([stretch.d_m[:-1], plan.d_m]),
        node_states=np.vstack([stretch.states[:1], plan.node_states]),
        families=np.concatenate([[int(Family.TRACKED)], plan.families]).astype(plan.families.dtype),
        node_keys=keys)


def _fault_free_prefix(plan: Plan, nominal_bad: np.ndarray) -> Plan | None:
    """``plan`` cut at its last primitive boundary before the first sample
    where ``nominal_bad`` (N,) is True, as a plan without a fail-safe tail;
    None when the fault lies in the first primitive (or there is none)."""
    if plan.depth == 0 or not np.any(nominal_bad):
        return None
    m = (len(plan.t_s) - 1) // plan.depth
    j = int(np.argmax(nominal_bad))
    n = (j - 1) // m                                     # whole primitives before the fault's sample (-1 at the root)
    if n < 1:
        return None
    end = n * m + 1
    keys = plan.node_keys[:n + 1] if plan.node_keys is not None else None
    return dataclasses.replace(plan, t_s=plan.t_s[:end], states=plan.states[:end], inputs=plan.inputs[:end],
                               s_m=plan.s_m[:end], d_m=plan.d_m[:end], node_states=plan.node_states[:n + 1],
                               families=plan.families[:n], tail_safe=False, node_keys=keys)


def _realisation_faults(real, road: Road, vehicle: Vehicle, s_m: np.ndarray,
                        beta_max_rad: float) -> tuple[np.ndarray, str | None, np.ndarray]:
    """(N,) True at the samples of a realisation (``real``, as returned by
    :meth:`ClosedLoopExecutor.realise`) that are faults: |beta| above
    ``beta_max_rad`` on the nominal car or on any stressed car, or the
    nominal car's footprint off the road; why, for the log (None when
    there is no fault); and (N,) True where the nominal car alone has a
    fault."""
    beta = np.abs(real.states[:, StateIndex.BETA])
    stressed = np.zeros(len(beta), dtype=bool)
    for x in real.stressed:
        stressed |= np.abs(x[:, StateIndex.BETA]) > beta_max_rad
    off = ~np.asarray(_footprint_on_road(road, vehicle, real.states, s_m), dtype=bool)
    bad = (beta > beta_max_rad) | stressed | off
    why = None
    if np.any(beta > beta_max_rad):
        why = f"reaches |beta| {np.max(beta):.2f} rad"
    elif np.any(stressed):
        why = f"reaches |beta| > {beta_max_rad:.2f} rad on a stressed car (a little more or less grip or yaw inertia)"
    elif np.any(off):
        why = "leaves the road"
    return bad, why, (beta > beta_max_rad) | off


def _crossing_time(t: np.ndarray, s: np.ndarray, s_line: float) -> float:
    """Time of the first crossing of ``s_line`` by ``s(t)``, interpolated linearly."""
    k = int(np.argmax(s >= s_line))
    if k == 0:
        return float(t[0])
    s0, s1 = s[k - 1], s[k]
    w = (s_line - s0) / (s1 - s0) if s1 != s0 else 1.0
    return float(t[k - 1] + w * (t[k] - t[k - 1]))


def _result(*, status: str, finish_t: float | None, driven: DrivenSamples, counters: DriveCounters,
            road: Road, vehicle: Vehicle, executor: ClosedLoopExecutor | None = None,
            reason: str | None = None) -> DriveResult:
    """The :class:`DriveResult` of the driven samples: exact Frenet
    coordinates, the footprint check of every sample (a finish off the road
    becomes ``off_road``), lap times and the figures (and, in closed loop,
    the tracking report of ``executor``'s drive)."""
    S, U = StateIndex, InputIndex
    t, x, u, s_un = driven.arrays()
    s_ex, d_ex = road.to_frenet(x[:, S.X], x[:, S.Y], s_hint=road.wrap_s(s_un))
    s_ex = road.unwrap_progress(s_ex, s_un)
    traj = Trajectory(t, x[:, S.X], x[:, S.Y], x[:, S.PSI], x[:, S.V], x[:, S.BETA], x[:, S.R],
                      u[:, U.DELTA], u[:, U.LAM], s_ex, d_ex)
    on_road = bool(np.all(_footprint_on_road(road, vehicle, x, s_un)))
    if status == "finished" and not on_road:
        status = "off_road"
    clearance = math.inf
    if road.obstacles:
        gaps = footprint_clearance(road.obstacles, x[:, S.X], x[:, S.Y], x[:, S.PSI], vehicle.length_m,
                                   vehicle.width_m)
        clearance = float(np.min(gaps))
        if clearance <= 0.0:
            _drop_laps_after(counters, float(t[int(np.argmax(gaps <= 0.0))]))
            if status == "finished":
                status = "collision"
    laps = counters.lap_end_times_s
    tracking = None
    if executor is not None and driven.ref_states:
        x_ref, cmd = np.concatenate(driven.ref_states), np.concatenate(driven.commands)
        tracking = tracking_report(t, s_ex, x, x_ref, cmd, executor.stats())
        traj = dataclasses.replace(traj, delta_cmd_rad=cmd[:, U.DELTA], lam_cmd=cmd[:, U.LAM])
    return DriveResult(status=status, completed=status == "finished", on_road=on_road,
                       finish_time_s=finish_t if status == "finished" else None, trajectory=traj,
                       plan_time_ms=np.asarray(counters.plan_time_ms, dtype=float), replans=counters.replans,
                       cycle_cpu_ms=np.asarray(counters.cycle_cpu_ms, dtype=float),
                       search_time_ms=np.asarray(counters.search_time_ms, dtype=float),
                       failed_plans=counters.failed, max_abs_beta_rad=traj.max_abs_beta_rad(),
                       drift_time_share=traj.drift_time_share(DRIFT_THRESHOLD_RAD), plans=counters.plans,
                       lap_times_s=tuple(np.diff(np.concatenate([[0.0], laps])).tolist()) if laps else (),
                       kept_plans=counters.kept, unsafe_plans=counters.unsafe,
                       family_share=_shares(counters.family_steps), refined_plans=counters.refined,
                       refine_fallbacks=dict(sorted(counters.refine_fallbacks.items())), tracking=tracking,
                       unrealised_plans=counters.unrealised, reference_plans=counters.reference,
                       alternative_plans=counters.alternatives, stress_waived_plans=counters.stress_waived,
                       prefix_plans=counters.prefix, recovered_plans=counters.recovered, late_plans=counters.late,
                       extended_plans=counters.extended, reason=reason if status == "no_plan" else None,
                       obstacle_free=clearance > 0.0, obstacle_clearance_m=clearance)


def _shares(steps: dict) -> dict:
    """Share of the driven integration steps per primitive family."""
    total = sum(steps.values())
    return {k: steps[k] / total for k in sorted(steps)} if total else {}


def plant_limited_config(config: PlannerConfig, plant: Plant) -> PlannerConfig:
    """``config`` for plans that a controller tracks on ``plant``
    (``closed_loop`` section): the primitives' steering rate limit lowered
    to ``closed_loop.steer_rate_share`` of the plant's
    (:attr:`planner.plant.Plant.steer_rate_limit_radps`) where that is
    lower, so that no primitive asks the actuator for more than it can give
    and the controller keeps the rest for its corrections; and the
    transient children's |beta| bound lowered to
    ``closed_loop.transient_beta_max_rad`` where that is lower (measured:
    on Norisring and BrandsHatch the controller, even on the nominal car,
    lost plans drifting at up to 1.3 rad at 20 m/s and more); and, with
    ``closed_loop.straight_slip_ramp``, the straight family's speed made to
    follow its rear-slip ramp (measured on mixed_circuit: a straight child
    braking from full throttle planned the full deceleration from its first
    sample while the slip took 0.4 s to get there; realised, the car was
    0.9 m/s too fast into the next corner and spun); and, without
    ``closed_loop.esm_moves``, the ESM family reduced to the child that
    holds its start's equilibrium (measured on mixed_circuit: in the
    realisations, the position error grew by a median 0.28 m over an ESM
    move and 0.03 m over a transient; with the moves, 5 plans in a row
    left the road as realised and the drive ended ``no_plan``); and the
    transients allowed ``closed_loop.speed_margin_mps`` above the top speed
    (measured on BrandsHatch: the measured car at 30.02 m/s, just above the
    30 m/s top speed, had no child at all; 6 of 8 failed cycles); and,
    without ``closed_loop.improve_searches``, no improvement searches
    (measured under ``lagged``: before the line guidance, with them
    BrandsHatch left the road at s = 1240 m after 4 failed cycles; with
    it and ``closed_loop.reference_fallback``, Oschersleben from
    s0 = 1846 m left the road at s = 931 m; the first search alone
    finishes both)."""
    prim, cl = config.primitives, config.closed_loop
    if not cl.improve_searches and config.costs.improve_weights:
        log.info("plans for the plant %s: the first search only (closed_loop.improve_searches false)", plant.name)
        config = dataclasses.replace(config, costs=dataclasses.replace(config.costs, improve_weights=()))
    limit = cl.steer_rate_share * plant.steer_rate_limit_radps
    changes = {}
    if limit < prim.delta_rate_max_radps:
        changes["delta_rate_max_radps"] = float(limit)
    if cl.transient_beta_max_rad < prim.transient_beta_max_rad:
        changes["transient_beta_max_rad"] = cl.transient_beta_max_rad
    for key in ("transient_beta_peak_max_rad", "side_speed_max_mps"):
        # Bounds where 0 means off: the tracked value (if on) replaces an
        # off or looser one.
        tracked, own = getattr(cl, key), getattr(prim, key)
        if tracked > 0.0 and (own == 0.0 or tracked < own):
            changes[key] = tracked
    if cl.speed_margin_mps > prim.transient_speed_margin_mps:
        changes["transient_speed_margin_mps"] = cl.speed_margin_mps
    if cl.straight_slip_ramp and not prim.straight_slip_ramp:
        changes["straight_slip_ramp"] = True
    if not cl.esm_moves:
        for key in ("esm_r_offsets_radps", "esm_beta_offsets_rad", "esm_speed_offsets_mps"):
            if getattr(prim, key) != (0.0,):
                changes[key] = (0.0,)
    if not changes:
        return config
    log.info("plans for the plant %s: %s", plant.name, ", ".join(f"primitives.{k} = {v if isinstance(v, (bool, tuple)) else format(v, '.3g')}"
                                                           for k, v in changes.items()))
    return dataclasses.replace(config, primitives=dataclasses.replace(prim, **changes))


def planner_for_plant(manifold, road: Road, vehicle: Vehicle, surface, config: PlannerConfig, plant: Plant,
                      start: State, threads: int | None = None, cache_dir: str | Path | None = None):
    """The planner and the executor that drive ``plant`` from ``start``: for
    a plant perfect for ``vehicle`` on ``surface``, the planner of ``config``
    and None (perfect actuation); for any other, the planner of
    :func:`plant_limited_config`, told its plans are tracked, and a
    :class:`planner.tracking.TrackingExecutor` starting at ``start``. With
    ``closed_loop.friction_adaptation``, the executor estimates the road's
    peak friction and the planner is a
    :class:`planner.friction.FrictionAdaptingPlanner`, which plans on the
    surface of the estimate (its ESMs from ``cache_dir``, see
    :func:`esm.manifold.load_or_build`). Shared by :func:`drive_scenario`
    and the sweep, so both build the same drive. ``threads``: as
    :class:`planner.search.Planner`."""
    from planner.search import Planner
    from planner.tracking import TrackingExecutor

    tracked = not plant.is_perfect_for(vehicle, surface)
    if not tracked:
        return Planner(manifold, road, vehicle, surface, config, threads=threads, tracked=False), None
    config = plant_limited_config(config, plant)
    cl = config.closed_loop
    friction = None
    if cl.friction_adaptation:
        from planner.friction import FrictionEstimator

        friction = FrictionEstimator(vehicle, surface, config.timing.integration_step_s,
                                     plant.noise_sigma.as_array(), forgetting=cl.friction_forgetting)
    executor = TrackingExecutor(plant, vehicle, surface, config.timing.integration_step_s, start.to_array(),
                                start.inputs_array(), stress_friction_share=cl.stress_friction_share,
                                stress_inertia_share=cl.stress_inertia_share, friction=friction, compiled=True)
    if friction is None:
        return Planner(manifold, road, vehicle, surface, config, threads=threads, tracked=True), executor
    from esm.manifold import load_or_build
    from planner.friction import FrictionAdaptingPlanner

    def make(surf):
        m = manifold if surf is surface else load_or_build(vehicle, surf, cache_dir=cache_dir)
        return Planner(m, road, vehicle, surf, config, threads=threads, tracked=True)

    planner = FrictionAdaptingPlanner(make, executor, surface, cl.friction_scale_step,
                                      cl.friction_switch_threshold, cl.friction_std_max,
                                      switch_sigmas=cl.friction_switch_sigmas, plan_sigmas=cl.friction_plan_sigmas)
    return planner, executor


def drive_scenario(track: str, v0_mps: float, laps: int = 1, config_path: str | Path | None = None,
                   *, keep_plans: bool = False, tree_cycles: tuple[int, ...] | None = (),
                   cache_dir: str | Path | None = None, s0_m: float = 0.0,
                   vehicle: str | Path = "reference_car", surface: str | Path = "gravel",
                   plant: str | Path | Plant = "ideal", obstacles: str | Path | None = None,
                   progress: Callable[[DriveProgress], None] | None = None) -> DriveResult:
    """Drive a reference scenario: the reference car on gravel, the ESM, the
    road ``track`` (shipped name or file), the planner config (default: the
    shipped one); start at s = ``s0_m`` (default 0), d = 0, heading along the
    road, speed ``v0_mps``, beta = r = 0; a closed lap ends back at ``s0_m``. ``cache_dir``: folder of the ESM cache
    (default: :func:`esm.manifold.default_cache_dir`). ``vehicle``, ``surface``:
    shipped names or YAML files (default the reference car on gravel).
    ``plant``: the true car (:mod:`planner.plant`: a shipped name, a file or
    a :class:`planner.plant.Plant`; default ``ideal``). A plant that is
    perfect for the planner's car (:meth:`planner.plant.Plant.is_perfect_for`)
    is driven with :class:`PerfectActuation`, as without it; any other is
    tracked in closed loop by a :class:`planner.tracking.TrackingExecutor`.
    ``obstacles``: an obstacle sidecar file (or shipped name) added to the
    track's own obstacles (:func:`planner.road.load_road`). ``progress``:
    the drive's progress callback (:func:`drive`).

    Raises:
        esm.common.errors.EsmError: unknown track, bad config, bad arguments,
            a bad obstacle file, an obstacle over the start pose.
    """
    from esm.manifold import load_or_build
    from esm.params import load_surface, load_vehicle
    from planner.config import load_planner_config
    from planner.plant import load_plant
    from planner.road import load_road

    if not (isinstance(v0_mps, (int, float)) and math.isfinite(v0_mps)):
        raise PlannerError(f"v0 must be a finite speed in m/s, got {v0_mps!r}")
    vehicle, surface = load_vehicle(vehicle), load_surface(surface)
    plant = (plant if isinstance(plant, Plant) else load_plant(plant)).on_nominal(vehicle, surface)
    if not vehicle.v_min_mps <= v0_mps <= vehicle.v_max_mps:
        raise PlannerError(f"v0 = {v0_mps} m/s is outside the car's speed range "
                           f"[{vehicle.v_min_mps}, {vehicle.v_max_mps}] m/s")
    config = load_planner_config(config_path)
    road = load_road(track, obstacles=obstacles)
    s_last = road.length_m if road.closed else road.finish_s_m
    if not (isinstance(s0_m, (int, float)) and math.isfinite(s0_m) and 0.0 <= s0_m < s_last):
        raise PlannerError(f"s0 = {s0_m} m: the start must lie on the road, in [0, {s_last:.3f}) m")
    if road.obstacles:                      # (drive checks it too; here before the ESM is built)
        _check_start_clear(road, vehicle, start_state(road, v0_mps, s_m=float(s0_m)))
    manifold = load_or_build(vehicle, surface, cache_dir=cache_dir)
    start = start_state(road, v0_mps, s_m=float(s0_m))
    planner, executor = planner_for_plant(manifold, road, vehicle, surface, config, plant, start, cache_dir=cache_dir)
    return drive(planner, start, laps=laps, keep_plans=keep_plans, tree_cycles=tree_cycles, executor=executor,
                 progress=progress)
