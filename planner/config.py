"""Settings of the hybrid A* planner and its receding-horizon loop.

A :class:`PlannerConfig` is made of seven frozen sections (``timing``,
``grid``, ``primitives``, ``costs``, ``terminal``, ``road``, ``refine``), read from the
sections of the same names of a YAML file. Loading is strict, like every data
file of the project (:mod:`esm.common.strict_yaml`): unknown sections or
keys, wrong types and values out of range give a
:class:`esm.common.errors.ConfigError` naming the file, the section and the
field. The shipped default is ``planner/configs/default.yaml``, which
documents every key with its unit.

A file may name a ``base:`` (a shipped config name such as ``default``, or a
path relative to the file) and give only what differs from it, section by
section and key by key. The result is validated like a complete file; only a
file without a base must hold every key.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping

from esm.common.errors import ConfigError
from esm.common.strict_yaml import Field, check_mapping, check_value, field, load_layered, schema_of

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
DEFAULT_CONFIG_PATH = CONFIG_DIR / "default.yaml"
BASE_KEY = "base"
"""Top-level key of a variant file naming the file it overrides."""


def shipped_or_file(arg: str | Path) -> Path:
    """The planner config file ``arg`` names: the file itself, or, for a
    bare name that is no file (``no_deadline``), the shipped
    ``planner/configs/<name>.yaml`` when there is one (else ``arg`` as a
    path, for the loader's error)."""
    p = Path(arg).expanduser()
    if not p.is_file() and not p.suffix and (CONFIG_DIR / f"{arg}.yaml").is_file():
        return CONFIG_DIR / f"{arg}.yaml"
    return p


def _is_multiple(a: float, b: float) -> bool:
    """True if ``a`` is a whole multiple of ``b`` (to 1e-9 relative)."""
    q = a / b
    return abs(q - round(q)) < 1e-9 * max(1.0, q) and round(q) >= 1


#: List fields that may be empty (an empty list switches their feature off).
EMPTY_LIST_FIELDS = frozenset({"improve_weights"})


def _numbers(where: str, key: str, value: list, spec: Field) -> tuple[float, ...]:
    """A YAML list of numbers as a tuple of floats, each within the field's
    ``[low, high]``; at least one number, unless ``key`` is one of
    :data:`EMPTY_LIST_FIELDS`."""
    if len(value) == 0 and key not in EMPTY_LIST_FIELDS:
        raise ConfigError(f"{where}: field '{key}' must list at least one number")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{where}: field '{key}' must list numbers, got {v!r}")
        if not spec.low <= v <= spec.high:
            raise ConfigError(f"{where}: field '{key}' values must lie in [{spec.low}, {spec.high}], got {v}")
    return tuple(float(v) for v in value)


@dataclasses.dataclass(frozen=True)
class TimingConfig:
    """Time discretisation and the node budget of one search."""

    primitive_duration_s: float = field(float, "s", positive=True, high=5.0,
                                        doc="duration Ts of one motion primitive")
    horizon_primitives: int = field(int, "", positive=True, high=31,
                                    doc="k_hor: primitives in the planning horizon")
    integration_step_s: float = field(float, "s", positive=True, high=0.1,
                                      doc="step of the primitives' integration and of the output reference")
    check_step_s: float = field(float, "s", positive=True, high=1.0,
                                doc="sub-step at which the footprint is checked against the road during the search")
    replan_period_s: float = field(float, "s", positive=True, doc="T_rep: time between two replanning cycles")
    planning_time_s: float = field(float, "s", low=0.0,
                                   doc="T_plan: a cycle plans from the state predicted this far ahead")
    max_expansions: int = field(int, "", positive=True, doc="N_timeout: node budget (closed nodes) of one search")
    max_batches: int = field(int, "", low=0, high=100000,
                             doc="primitive batches (primitive-cache misses, the costliest part of a search) the "
                                 "first search of a cycle may compute before it stops like on its node budget "
                                 "(0 = no bound); deterministic")
    search_deadline_s: float = field(
        float, "s", low=0.0, high=10.0,
        doc="wall-clock deadline of a cycle's searches, from the start of the cycle (0 = none): the first "
            "search stops there with its best partial plan, and no improvement search runs past it; keeps every "
            "cycle within T_rep on a slow or loaded machine, but a lap on which it fires depends on the machine")
    collector_between_cycles: bool = field(
        bool, doc="pause Python's cyclic garbage collector during each replanning cycle of a drive, so that its "
                  "full collections (tens to hundreds of ms on the planner's heap) run between cycles, not inside "
                  "a search; the plans are the same either way, only the cycles' timing moves (false = the "
                  "collector runs whenever Python triggers it)")

    @property
    def steps_per_primitive(self) -> int:
        """Integration steps in one primitive."""
        return int(round(self.primitive_duration_s / self.integration_step_s))

    @property
    def horizon_s(self) -> float:
        """Planning horizon k_hor * Ts [s]."""
        return self.horizon_primitives * self.primitive_duration_s

    def validate(self, where: str) -> None:
        """Checks between the timing fields; raise :class:`ConfigError` naming ``where``."""
        dt = self.integration_step_s
        for key in ("primitive_duration_s", "check_step_s", "replan_period_s"):
            if not _is_multiple(getattr(self, key), dt):
                raise ConfigError(f"{where}: field 'timing.{key}' [s] must be a whole multiple of "
                                  f"'timing.integration_step_s' ({dt} s), got {getattr(self, key)}")
        if self.planning_time_s > 0 and not _is_multiple(self.planning_time_s, dt):
            raise ConfigError(f"{where}: field 'timing.planning_time_s' [s] must be a whole multiple of "
                              f"'timing.integration_step_s' ({dt} s), got {self.planning_time_s}")
        if not _is_multiple(self.primitive_duration_s, self.check_step_s):
            raise ConfigError(f"{where}: field 'timing.primitive_duration_s' must be a whole multiple of "
                              f"'timing.check_step_s'")
        if self.planning_time_s > self.replan_period_s:
            raise ConfigError(f"{where}: field 'timing.planning_time_s' ({self.planning_time_s} s) must be <= "
                              f"'timing.replan_period_s' ({self.replan_period_s} s)")
        if self.search_deadline_s >= self.replan_period_s:
            raise ConfigError(f"{where}: field 'timing.search_deadline_s' ({self.search_deadline_s} s) must be "
                              f"below 'timing.replan_period_s' ({self.replan_period_s} s): the plan is due at the "
                              f"next switch (0 = no deadline)")
        if self.replan_period_s > self.horizon_s:
            raise ConfigError(f"{where}: field 'timing.replan_period_s' must not exceed the horizon "
                              f"(timing.horizon_primitives x timing.primitive_duration_s)")


@dataclasses.dataclass(frozen=True)
class GridConfig:
    """Cell sizes of the hybrid A* grid (Frenet position, yaw, dynamic state)."""

    cell_s_m: float = field(float, "m", positive=True, doc="cell size along the road (Frenet s)")
    cell_d_m: float = field(float, "m", positive=True, doc="cell size across the road (Frenet d)")
    cell_psi_rad: float = field(float, "rad", positive=True, doc="cell size of the yaw angle")
    cell_v_mps: float = field(float, "m/s", positive=True, doc="cell size of the speed")
    cell_beta_rad: float = field(float, "rad", positive=True, doc="cell size of the side-slip angle")
    cell_r_radps: float = field(float, "rad/s", positive=True, doc="cell size of the yaw rate")


@dataclasses.dataclass(frozen=True)
class PrimitivesConfig:
    """The ESM, straight and bicycle families and the drivability check of every primitive."""

    esm_r_offsets_radps: tuple[float, ...] = field(
        list, "rad/s", low=0.0, high=2.0,
        doc="non-negative yaw-rate offsets of the target pattern (mirrored), denser near 0")
    esm_beta_offsets_rad: tuple[float, ...] = field(
        list, "rad", low=0.0, high=1.5,
        doc="non-negative side-slip offsets of the target pattern (mirrored), denser near 0")
    esm_speed_offsets_mps: tuple[float, ...] = field(
        list, "m/s", low=-10.0, high=10.0,
        doc="speed offsets added to the ESM speed of each target (0 = on the manifold)")
    lattice_beta_rad: float = field(float, "rad", positive=True, doc="lattice of the target side-slip angles")
    lattice_r_radps: float = field(float, "rad/s", positive=True, doc="lattice of the target yaw rates")
    lattice_v_mps: float = field(float, "m/s", positive=True, doc="lattice of the straight-driving target speeds")
    accel_limit_scale: float = field(float, "", positive=True, high=1.0,
                                     doc="share of the traction limit a primitive may use for speeding up")
    brake_limit_scale: float = field(float, "", positive=True, high=1.0,
                                     doc="share of the braking limit a primitive may use for slowing down")
    straight_reach_beta_rad: float = field(float, "rad", low=0.0,
                                           doc="straight-family targets are offered from starts with |beta| up to this")
    straight_reach_r_radps: float = field(float, "rad/s", low=0.0,
                                          doc="straight-family targets are offered from starts with |r| up to this")
    straight_speed_fractions: tuple[float, ...] = field(
        list, "", low=-1.0, high=1.0,
        doc="straight family (beta = r = 0): speed changes as fractions of the braking / traction limit")
    straight_slip_ramp: bool = field(
        bool, doc="the straight family's speed follows its rear slip as that ramps from the start's at "
                  "lam_rate_max_ps (the acceleration of the straight-line model along the ramp), instead of "
                  "changing at a constant rate from the primitive's start; a full reference for an actuator "
                  "that cannot jump (targets out of the ramp's reach are replaced by the reachable extreme)")
    bicycle_enabled: bool = field(bool, doc="also expand linear bicycle-model primitives near straight driving")
    bicycle_beta_lin_rad: float = field(float, "rad", positive=True, doc="beta_lin: |beta| bound of the linear region")
    bicycle_r_lin_radps: float = field(float, "rad/s", positive=True, doc="r_lin: |r| bound of the linear region")
    bicycle_n_delta: int = field(int, "", positive=True, high=25, doc="steering values of the bicycle expansion")
    bicycle_n_lam: int = field(int, "", positive=True, high=25, doc="rear-slip values of the bicycle expansion")
    bicycle_dt_s: float = field(float, "s", positive=True, doc="RK4 step of the bicycle model")
    feasibility_tol_mps2: float = field(float, "m/s^2", positive=True,
                                        doc="largest gap between the acceleration a primitive needs and the "
                                            "nearest one the model produces over the input grid")
    feasibility_n_delta: int = field(int, "", low=2, high=101,
                                     doc="steering values of the input grid of the drivability check")
    feasibility_n_lam: int = field(int, "", low=2, high=101,
                                   doc="rear-slip values of the input grid of the drivability check")
    feasibility_check_fractions: tuple[float, ...] = field(
        list, "", low=0.0, high=1.0, doc="fractions of the primitive (0..1) at which drivability is checked")
    transient_enabled: bool = field(bool, doc="also expand full-model transient primitives (ramp-and-hold "
                                              "inputs integrated on the model)")
    transient_n_delta: int = field(int, "", low=2, high=41,
                                   doc="steering targets of the transient family, evenly over the input box")
    transient_n_lam: int = field(int, "", low=2, high=41,
                                 doc="rear-slip targets of the transient family, evenly over the input box")
    transient_ramp_s: float = field(float, "s", positive=True,
                                    doc="time over which the transient inputs ramp from the start's to the target")
    delta_rate_max_radps: float = field(
        float, "rad/s", positive=True,
        doc="largest steering rate of every primitive and of a refined plan: a committed plan's steering "
            "never moves faster (a large value, e.g. 1000, lifts the limit)")
    lam_rate_max_ps: float = field(
        float, "1/s", positive=True,
        doc="largest rear-slip rate of every primitive and of a refined plan (a large value lifts the limit)")
    transient_beta_max_rad: float = field(float, "rad", positive=True, high=1.57,
                                          doc="transient children ending with a larger |side-slip| are dropped")
    transient_beta_peak_max_rad: float = field(
        float, "rad", low=0.0, high=1.57,
        doc="transient children whose |side-slip| exceeds this at any output sample are dropped (0 = no bound: "
            "only the end's, transient_beta_max_rad)")
    side_speed_max_mps: float = field(
        float, "m/s", low=0.0, high=100.0,
        doc="the search drops children (of every family) whose sideways speed v |sin(beta)| (the body-frame "
            "lateral velocity) exceeds this at any output sample, except at a tracked plan's root, where the "
            "measured car may be past it already: if none of its children is within it, none is held to it "
            "(0 = no bound)")
    transient_speed_margin_mps: float = field(
        float, "m/s", low=0.0, high=5.0,
        doc="transient children may go this far above the car's top speed v_max_mps (0: never above it); "
            "a tracked car can be a little faster than its plan, and from above v_max no child would stay below")
    transient_rk4_step_s: float = field(float, "s", positive=True,
                                        doc="RK4 step of the transient rollouts, a whole multiple of "
                                            "'timing.integration_step_s'; the output samples between RK4 "
                                            "nodes are cubic Hermite interpolated")


@dataclasses.dataclass(frozen=True)
class CostsConfig:
    """Heuristic, corner-speed envelope, prunes and the weights of the step costs."""

    heuristic_weight: float = field(float, "", low=1.0, high=10.0,
                                    doc="weight on the heuristic; 1 = plain A*, > 1 greedier")
    improve_weights: tuple[float, ...] = field(
        list, "", low=1.0, high=10.0, doc="heuristic weights of the improvement searches that follow a search which found a safe "
                       "horizon node, one after the other from the same root (empty = none); a search's plan "
                       "replaces the plan so far when its horizon node costs less")
    improve_max_batches: int = field(int, "", low=1, high=100000,
                                     doc="primitive batches (primitive-cache misses) one improvement search may "
                                         "compute; it stops without a result when it needs more")
    cycle_max_batches: int = field(int, "", low=0, high=100000,
                                   doc="primitive batches one planning cycle may compute over its first search and "
                                       "its improvement searches (0 = no shared bound): an improvement search may "
                                       "compute what is left of it, at most improve_max_batches, and is skipped "
                                       "when nothing is left; deterministic, like improve_max_batches")
    improve_time_max_s: float = field(float, "s", low=0.0, high=5.0,
                                      doc="wall-clock backstop (0 = off): an improvement search stops without a "
                                          "result once the cycle has planned for this long; keeps a cycle within "
                                          "T_rep on a slow or loaded machine, but makes the laps depend on it")
    augmentations_enabled: bool = field(bool, doc="false = plain search (no augmentation terms, heuristic "
                                                  "weight 1, top-speed bound)")
    heuristic_envelope: bool = field(bool, doc="bound progress by a corner-speed envelope from the ESM "
                                               "(else the paper's top-speed bound)")
    envelope_window_m: float = field(float, "m", positive=True,
                                     doc="window over which the road curvature is averaged for the envelope")
    envelope_width_share: float = field(float, "", low=0.0, high=3.0,
                                        doc="share of the usable road width added to the corner radius of the envelope")
    envelope_on_line: bool = field(bool, doc="the envelope also knows the road's smooth racing line: the corner "
                                             "radius is the larger of the line's and the centreline's plus the "
                                             "usable width, and the car advances along the centreline at the "
                                             "line's progress per metre driven")
    envelope_line_scope: str = field(str, choices=("all", "heuristic"),
                                     doc="with envelope_on_line: 'all' = the line's envelope everywhere (heuristic, "
                                         "overspeed term, prunes, terminal checks, fail-safe tail); 'heuristic' = "
                                         "in the heuristic's progress bound only, the centreline's for the rest")
    envelope_drift_braking: bool = field(bool, doc="the envelope brakes into curves at the car's quasi-steady "
                                                   "braking-drift limit (esm.limits.drift_braking, at the lateral "
                                                   "acceleration the curve asks for) where that exceeds the rear "
                                                   "axle's straight-line braking")
    envelope_beta_max_rad: float = field(float, "rad", positive=True,
                                         doc="the envelope's corner speeds come from equilibria with |beta| up to this")
    prune_lateral: bool = field(bool, doc="drop children that cannot null their speed towards the nearer road "
                                          "edge before reaching it")
    lateral_accel_share: float = field(float, "", positive=True, high=2.0,
                                       doc="share of the tyres' friction limit D g assumed by the lateral "
                                           "viability check (1 = the physical bound)")
    prune_obstacles: bool = field(bool, doc="drop children that can no longer reach either side of an obstacle "
                                            "ahead, braking and turning at the friction limit "
                                            "(planner.road.gates); a road without obstacles is unaffected")
    obstacle_reach_m: float = field(float, "m", positive=True,
                                    doc="how far ahead of a child the obstacle test looks")
    prune_overspeed: bool = field(bool, doc="drop children above the braking envelope; needs the envelope")
    w_overspeed_m_per_mps: float = field(float, "m/(m/s)", low=0.0,
                                         doc="cost-to-go per m/s a node is above the braking envelope at its "
                                             "station (0 = off; needs the envelope)")
    w_dv_m_per_mps2: float = field(float, "m/(m/s)^2", low=0.0,
                                   doc="cost per squared speed change of a primitive (0 = off)")
    w_dbeta_m_per_rad2: float = field(float, "m/rad^2", low=0.0, doc="cost per squared side-slip change (0 = off)")
    w_dr_m_per_radps2: float = field(float, "m/(rad/s)^2", low=0.0, doc="cost per squared yaw-rate change (0 = off)")
    w_edge_m: float = field(float, "m", low=0.0, doc="cost of touching the road edge, falling quadratically "
                                                     "to 0 at edge_band_m (0 = off)")
    edge_band_m: float = field(float, "m", positive=True,
                               doc="distance from the edge inside which the edge cost applies")
    w_siblings_m: float = field(float, "m", low=0.0, doc="cost of a node all of whose siblings are infeasible, "
                                                         "scaled by the infeasible share (0 = off)")
    w_line_m_per_m2: float = field(
        float, "m/m^2", low=0.0,
        doc="line guidance: cost per primitive per squared metre between the primitive's end and the road's "
            "smooth racing line (planner.road.racing_line.road_line: least squared second differences "
            "within the road) at its station (0 = off)")
    line_margin_m: float = field(float, "m", low=0.0,
                                 doc="the racing line of the line guidance keeps half the car's width plus "
                                     "this from each edge")
    terminal_extra_primitives: int = field(
        int, "", low=0, high=16,
        doc="terminal value of a horizon node: the progress it loses against v_max over this many more "
            "primitives, by the heuristic's bound from its station and speed, is added to its cost (and the "
            "heuristic looks that much further), so that of two horizon nodes at the same station the "
            "faster one is preferred (0 = off: the paper's progress over the horizon alone)")


@dataclasses.dataclass(frozen=True)
class TerminalConfig:
    """Terminal viability: how well a horizon node suits the road that follows."""

    w_term_beta_m_per_rad2: float = field(float, "m/rad^2", low=0.0,
                                          doc="terminal cost per squared side-slip the road ahead does not call "
                                              "for (0 = off)")
    w_term_r_m_per_radps2: float = field(float, "m/(rad/s)^2", low=0.0,
                                         doc="terminal cost per squared gap between r and v times the mean "
                                             "curvature ahead (0 = off)")
    w_term_course_m_per_rad2: float = field(float, "m/rad^2", low=0.0,
                                            doc="terminal cost per squared course error psi + beta - theta(s) "
                                                "(0 = off)")
    w_term_overspeed_m_per_mps2: float = field(float, "m/(m/s)^2", low=0.0,
                                               doc="terminal cost per squared m/s above terminal_envelope_share "
                                                   "times the braking envelope (0 = off; needs the envelope)")
    terminal_envelope_share: float = field(float, "", positive=True, high=1.0,
                                           doc="share of the braking envelope above which the terminal speed "
                                               "cost applies")
    terminal_lookahead_s: float = field(float, "s", low=0.0,
                                        doc="the terminal cost reads the mean curvature over [s, s + v T], T this")
    terminal_beta_free_rad: float = field(float, "rad", low=0.0,
                                          doc="side-slip drifting with the curve ahead that the terminal cost "
                                              "leaves free")
    terminal_kappa_straight_1pm: float = field(float, "1/m", low=0.0,
                                               doc="|mean curvature ahead| below this counts as straight")
    terminal_every_depth: bool = field(bool, doc="also add the terminal cost to the heuristic of the nodes "
                                                 "before the horizon")
    failsafe_enabled: bool = field(bool, doc="a plan is committed only if its last state has a recovery: a chain "
                                             "of primitives on the road and within the envelope to a calm state")
    failsafe_depth: int = field(int, "", low=1, high=4, doc="primitives of the recovery chain at most")
    failsafe_breadth: int = field(int, "", low=1, high=50, doc="calmest children followed at each level of the recovery")
    failsafe_beta_max_rad: float = field(float, "rad", positive=True,
                                         doc="a recovery ends with |side-slip| at most this (grip driving)")
    failsafe_partial_candidates: int = field(
        int, "", low=1, high=50,
        doc="a search that ends without a safe horizon node (node budget, batch bound or deadline) returns the "
            "deepest, then furthest node with a recovery among this many of its deepest nodes (1 = the deepest, "
            "furthest node alone, safe or not)")
    failsafe_extend: bool = field(
        bool, doc="a committed reference about to run out (it ends before the next cycle's switch, and this "
                  "cycle committed nothing) is extended by the recovery from its end, the chain of primitives "
                  "the fail-safe tail found there (Planner.recovery_plan), so that the drive goes on calming "
                  "down and replanning instead of ending no_plan (false = it ends there; the plain search never "
                  "extends)")
    goal_lookahead: bool = field(bool, doc="a horizon node is the goal only if one of its children is on the "
                                           "road and within the envelope; else it is a dead end")


@dataclasses.dataclass(frozen=True)
class RoadConfig:
    """The road as the search sees it."""

    road_margin_m: float = field(float, "m", low=0.0, high=2.0,
                                 doc="footprint corners must stay this far inside the edges during the search")
    raster_cell_m: float = field(float, "m", positive=True, high=2.0, doc="cell of the road raster used by the search")


@dataclasses.dataclass(frozen=True)
class ClosedLoopConfig:
    """How the planner plans when a controller tracks its plans on a plant
    other than perfect actuation (``planner drive --plant``); not used with
    perfect actuation, whose plans and numbers these keys never change."""

    extra_margin_m: float = field(float, "m", low=0.0, high=2.0,
                                  doc="extra clearance beyond road.road_margin_m that every primitive after a "
                                      "plan's first keeps, room for the tracking error; the first primitive, "
                                      "which starts at the measured state, keeps road.road_margin_m alone")
    root_margin_fallback: bool = field(bool, doc="when no child of the measured car keeps extra_margin_m over the "
                                                 "second half of its primitive, search from the children that keep "
                                                 "road.road_margin_m alone (false = the cycle fails)")
    root_local_sagitta: bool = field(bool, doc="when no child of the measured car passes the road check even "
                                               "with road.road_margin_m alone (root_margin_fallback), check them "
                                               "against the bends near the root (the local sagitta) instead of the "
                                               "road's tightest inside edge: on the road over the first half of "
                                               "the primitive, road.road_margin_m over the second (false = the "
                                               "cycle fails); used only with local_sagitta false")
    root_lateral_fallback: bool = field(bool, doc="when every child of the measured car that keeps the road fails "
                                                  "the lateral prune (costs.prune_lateral: heading for an edge faster "
                                                  "than it can turn away at constant speed), search from those "
                                                  "children without that prune; every deeper primitive keeps it "
                                                  "(false = the cycle fails)")
    local_sagitta: bool = field(bool, doc="tracked plans: the sagitta in a child's road clearance is taken against "
                                          "the tightest inside edge within a primitive's reach of its node (true, "
                                          "as for perfect actuation) or the whole road's tightest (false; measured "
                                          "safer on mismatched cars: the global value's few centimetres on the "
                                          "acceptance circuits are room for the tracking error)")
    steer_rate_share: float = field(float, "", positive=True, high=1.0,
                                    doc="the primitives' steering rate stays within this share of the plant's "
                                        "steering rate limit (and within primitives.delta_rate_max_radps), "
                                        "leaving the controller the rest for its corrections")
    transient_beta_max_rad: float = field(float, "rad", positive=True, high=1.57,
                                          doc="the transient children's end |side-slip| bound for tracked plans "
                                              "(replaces primitives.transient_beta_max_rad where lower): the "
                                              "controller loses the deepest, fastest drifts")
    transient_beta_peak_max_rad: float = field(
        float, "rad", low=0.0, high=1.57,
        doc="tracked plans: transient children whose |side-slip| exceeds this at any output sample are dropped "
            "(replaces primitives.transient_beta_peak_max_rad where that is 0 or higher; 0 = leave it): below "
            "beta_max_rad by the controller's overshoot, so that a plan's realisation keeps within beta_max_rad")
    side_speed_max_mps: float = field(
        float, "m/s", low=0.0, high=100.0,
        doc="tracked plans use primitives.side_speed_max_mps = this where that is 0 or higher (0 = leave it): "
            "a deep drift at high speed is the one a controller loses on a mismatched car")
    beta_max_rad: float = field(float, "rad", positive=True, high=1.57,
                                doc="a plan whose realisation (the nominal car driven along it by the controller) "
                                    "reaches a larger |side-slip| anywhere is not committed")
    straight_slip_ramp: bool = field(bool, doc="tracked plans use primitives.straight_slip_ramp = true (the "
                                               "straight family's speed follows its rear-slip ramp)")
    speed_margin_mps: float = field(
        float, "m/s", low=0.0, high=5.0,
        doc="tracked plans use primitives.transient_speed_margin_mps = this where larger: the measured car "
            "can be a little above the top speed, and a root there had no child at all")
    stress_friction_share: float = field(
        float, "", low=0.0, high=0.5,
        doc="a plan is committed only if, driven by the controller on the nominal car with the tyres' peak "
            "friction D this share lower and higher, it also keeps |side-slip| <= beta_max_rad (0 = off): "
            "a plan only the exact model can follow spins the real car")
    stress_inertia_share: float = field(
        float, "", low=0.0, high=0.5,
        doc="a plan is committed only if, driven by the controller on the nominal car with its yaw inertia this "
            "share lower and higher, it also keeps |side-slip| <= beta_max_rad (0 = off): a drift's exit timed to "
            "the model's exact yaw response spins a car that turns a little faster or slower")
    esm_moves: bool = field(bool, doc="false = tracked plans keep only the ESM family's child that holds the "
                                      "start's equilibrium (its offsets set to 0): a move between equilibria ramps "
                                      "the states linearly while the inputs ramp, which the model does not "
                                      "reproduce, so the controller must make up the difference")
    improve_searches: bool = field(bool, doc="tracked plans also run the improvement searches "
                                             "(costs.improve_weights); false = the first search only")
    reference_fallback: bool = field(bool, doc="when no plan is found from the measured car's predicted "
                                               "state, search again from the committed reference's state at "
                                               "the switch (the controller is already steering the car back to "
                                               "it) and commit that plan if it passes every check; false = keep "
                                               "the committed reference, a failed cycle")
    recovery_root: bool = field(bool, doc="when no plan is found from the measured car's predicted state "
                                          "(nor from the reference's), drive the nominal car under the "
                                          "controller along the committed reference from there for one "
                                          "primitive's time and, if it stays on the road within beta_max_rad, "
                                          "search from where it ends; the plan is that stretch and the searched "
                                          "plan (false = keep the committed reference, a failed cycle)")
    fallback_realised_from: str = field(str, choices=("measured", "reference"),
                                        doc="where the realisation of a plan from the reference fallback starts: "
                                            "'measured' = the measured car's predicted state, so that the checks "
                                            "say whether the controller brings the car onto the plan and the "
                                            "committed states start where the car will be; 'reference' = the "
                                            "plan's own first state, the committed reference's")
    commit_prefix: bool = field(bool, doc="when the committed reference ends before the next switch and the new "
                                          "plan's realisation fails on the nominal car, commit the plan up to the "
                                          "last primitive boundary before the fault if that lasts longer than the "
                                          "committed reference (false = keep the committed one until it runs out)")
    alternatives: int = field(int, "", low=0, high=16,
                              doc="when a plan's realisation fails (off the road, or beyond beta_max_rad), resume "
                                  "its search with the primitive where it failed blocked, and realise the next "
                                  "plan found, up to this many times per cycle (0 = keep the committed reference)")
    alternative_expansions: int = field(int, "", positive=True, high=100000,
                                        doc="nodes one resumed search may close beyond those closed before")
    alternatives_time_max_s: float = field(float, "s", positive=True, high=10.0,
                                           doc="no alternative is searched once the cycle (searches and "
                                               "realisations) has taken this long")
    friction_adaptation: bool = field(bool, doc="estimate the road's peak friction D from the measurements "
                                                "(planner.friction) and plan on the surface of the estimate")
    friction_scale_step: float = field(float, "", positive=True, high=0.5,
                                       doc="the surfaces planned on have D = nominal D times a multiple of this")
    friction_switch_threshold: float = field(float, "", positive=True, high=0.5,
                                             doc="plan on another surface only when the estimate of D / nominal D "
                                                 "is further than this from the one planned on")
    friction_std_max: float = field(float, "", positive=True, high=1.0,
                                    doc="... and the estimate's standard deviation is at most this")
    friction_switch_sigmas: float = field(float, "", low=0.0, high=10.0,
                                          doc="... and further than this many of its standard deviations (0 = "
                                              "no such rule): a noisy estimate near the threshold stays put")
    friction_plan_sigmas: float = field(float, "", low=0.0, high=5.0,
                                        doc="plan on the step nearest to the estimate less this many of its "
                                            "standard deviations (0 = nearest to the estimate)")
    friction_forgetting: float = field(float, "", positive=True, high=1.0,
                                       doc="factor on the older measurements' weight per 0.2 s window of the "
                                           "estimate (1 = never forget)")


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """Refinement of each searched plan into a locally optimal one (:mod:`planner.refine`)."""

    enabled: bool = field(bool, doc="refine every searched plan that reaches the horizon (false = the search alone)")
    interval_s: float = field(float, "s", positive=True, high=0.8,
                              doc="shooting interval of the horizon NLP (inputs linear in time between nodes); "
                                  "a whole multiple of timing.integration_step_s dividing the primitive")
    rk4_substeps: int = field(int, "", positive=True, high=10, doc="RK4 steps per shooting interval")
    max_wall_time_s: float = field(float, "s", positive=True, high=5.0,
                                   doc="wall-clock cap of one solve (Ipopt's max_wall_time); a capped solve "
                                       "falls back to the searched plan")
    max_iterations: int = field(int, "", positive=True, high=1000, doc="iteration cap of one solve")
    search_time_max_s: float = field(float, "s", low=0.0, high=5.0,
                                     doc="a cycle whose search took longer than this skips the refinement "
                                         "(reason 'late'), so that search, solve and checks fit in T_rep")
    road_margin_m: float = field(float, "m", low=0.0, high=2.0,
                                 doc="footprint corners stay this far inside the edges at the shooting nodes")
    w_rate_m: float = field(float, "m", low=0.0,
                            doc="cost per interval of the squared input rate, as a share of its limit "
                                "(smoothness; 0 = off)")
    beta_max_rad: float = field(float, "rad", positive=True, high=2.0, doc="|side-slip| bound of a refined plan")
    terminal_dv_mps: float = field(float, "m/s", low=0.0,
                                   doc="the end speed stays at most this above the searched plan's (which has "
                                       "a recovery)")
    terminal_dbeta_rad: float = field(float, "rad", low=0.0,
                                      doc="the end side-slip stays within this of the searched plan's")
    terminal_dr_radps: float = field(float, "rad/s", low=0.0,
                                     doc="the end yaw rate stays within this of the searched plan's")
    w_mean_progress: float = field(float, "", low=0.0,
                                   doc="weight of the mean progress over the nodes beside the progress at the "
                                       "end (0 = the end alone)")
    terminal_ds_m: float = field(float, "m", low=0.0,
                                 doc="the end's progress stays at most this beyond the searched plan's")
    terminal_dn_m: float = field(float, "m", low=0.0,
                                 doc="the end's lateral offset stays within this of the searched plan's")
    terminal_dxi_rad: float = field(float, "rad", low=0.0,
                                    doc="the end's heading relative to the road stays within this of the "
                                        "searched plan's")
    terminal_ddelta_rad: float = field(float, "rad", low=0.0,
                                       doc="the end's steering stays within this of the searched plan's")
    terminal_dlam: float = field(float, "", low=0.0, doc="the end's rear slip stays within this of the searched plan's")
    warm_start_previous: bool = field(bool, doc="when the root lies on the last refined plan, warm-start from "
                                                "that solution (nodes and multipliers, shifted), else from the "
                                                "searched plan alone")
    min_gain_m: float = field(float, "m", low=0.0,
                              doc="a refined plan is committed only if it ends at least this much further "
                                  "along the road than the searched one")


def _section(cls: type, doc: str) -> Any:
    """Dataclass field of :class:`PlannerConfig` holding one section."""
    return dataclasses.field(metadata={"section": cls, "doc": doc})


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Every tuning value of the planner, in sections (units in the names; SI)."""

    timing: TimingConfig = _section(TimingConfig, "time discretisation and node budget")
    grid: GridConfig = _section(GridConfig, "cells of the hybrid A* grid")
    primitives: PrimitivesConfig = _section(PrimitivesConfig, "motion primitive families and drivability")
    costs: CostsConfig = _section(CostsConfig, "heuristic, envelope, prunes and step-cost weights")
    terminal: TerminalConfig = _section(TerminalConfig, "terminal-viability terms and goal look-ahead")
    road: RoadConfig = _section(RoadConfig, "road margin and raster")
    closed_loop: ClosedLoopConfig = _section(ClosedLoopConfig, "planning for a tracked plant (closed loop)")
    refine: RefineConfig = _section(RefineConfig, "refinement of the searched plan (horizon NLP)")

    @staticmethod
    def sections() -> dict[str, type]:
        """Section name -> its dataclass, in file order."""
        return {f.name: f.metadata["section"] for f in dataclasses.fields(PlannerConfig)}

    def validate(self, where: str) -> None:
        """Cross-field checks; raise :class:`ConfigError` naming ``where`` and ``section.field``."""
        self.timing.validate(where)
        dt, h = self.timing.integration_step_s, self.primitives.bicycle_dt_s
        if not _is_multiple(h, dt):
            raise ConfigError(f"{where}: field 'primitives.bicycle_dt_s' [s] must be a whole multiple of "
                              f"'timing.integration_step_s' ({dt} s), got {h}")
        if not _is_multiple(self.timing.primitive_duration_s, h):
            raise ConfigError(f"{where}: field 'timing.primitive_duration_s' must be a whole multiple of "
                              f"'primitives.bicycle_dt_s'")
        ramp, rk = self.primitives.transient_ramp_s, self.primitives.transient_rk4_step_s
        if not (_is_multiple(rk, dt) and _is_multiple(ramp, rk) and _is_multiple(self.timing.primitive_duration_s, rk)):
            raise ConfigError(f"{where}: field 'primitives.transient_rk4_step_s' [s] must be a whole multiple of "
                              f"'timing.integration_step_s' ({dt} s) and divide 'primitives.transient_ramp_s' "
                              f"({ramp} s) and 'timing.primitive_duration_s', got {rk}")
        h = self.refine.interval_s
        if not (_is_multiple(h, dt) and _is_multiple(self.timing.primitive_duration_s, h)):
            raise ConfigError(f"{where}: field 'refine.interval_s' [s] must be a whole multiple of "
                              f"'timing.integration_step_s' ({dt} s) and divide 'timing.primitive_duration_s' "
                              f"({self.timing.primitive_duration_s} s), got {h}")
        if not _is_multiple(ramp, dt) or ramp > self.timing.primitive_duration_s + 1e-12:
            raise ConfigError(f"{where}: field 'primitives.transient_ramp_s' [s] must be a whole multiple of "
                              f"'timing.integration_step_s' ({dt} s) and at most 'timing.primitive_duration_s', "
                              f"got {ramp}")

    def replace(self, **changes: Mapping[str, Any]) -> "PlannerConfig":
        """A copy with some fields changed, by section: e.g.
        ``cfg.replace(costs={"augmentations_enabled": False})``; the timing
        checks of :meth:`validate` apply to the result."""
        sections = self.sections()
        unknown = sorted(set(changes) - set(sections))
        if unknown:
            raise ConfigError(f"PlannerConfig.replace: unknown section(s) {', '.join(unknown)}; "
                              f"allowed: {', '.join(sections)}")
        new = dataclasses.replace(self, **{name: dataclasses.replace(getattr(self, name), **dict(values))
                                           for name, values in changes.items()})
        new.validate("PlannerConfig.replace")
        return new

    def overridden(self, where: str, changes: Mapping[str, Mapping[str, Any]]) -> "PlannerConfig":
        """A copy with ``changes`` (``{section: {field: value}}``, values as
        YAML gives them) checked by the rules of a variant file: unknown
        sections and fields, wrong types and out-of-range values are errors
        naming ``where``, the section and the field; lists become tuples.

        Raises:
            ConfigError: as for a variant file.
        """
        sections = self.sections()
        unknown = sorted(map(str, set(changes) - set(sections)))
        if unknown:
            raise ConfigError(f"{where}: unknown section(s) {', '.join(unknown)}; allowed: {', '.join(sections)}")
        checked = {name: _check_section(f"{where} [{name}]", values, schema_of(sections[name]), complete=False)
                   for name, values in changes.items()}
        new = dataclasses.replace(self, **{name: dataclasses.replace(getattr(self, name), **values)
                                           for name, values in checked.items()})
        new.validate(where)
        return new

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested plain dict ``{section: {field: value}}`` (lists for the
        tuple fields), e.g. for summary.json."""
        return {name: {k: (list(v) if isinstance(v, tuple) else v)
                       for k, v in dataclasses.asdict(getattr(self, name)).items()}
                for name in self.sections()}


def _check_section(where: str, data: Any, schema: dict[str, Field], complete: bool) -> dict[str, Any]:
    """Check the keys of one section of one file: unknown keys and bad values
    are errors, and with ``complete`` so are missing keys. List fields become
    tuples of floats."""
    if data is None and not complete:
        data = {}
    if complete:
        values = check_mapping(where, data, schema)
    else:
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: expected a mapping of key: value, got {data!r}")
        unknown = sorted(set(data) - set(schema))
        if unknown:
            raise ConfigError(f"{where}: unknown field(s) {', '.join(map(str, unknown))}; "
                              f"allowed fields: {', '.join(schema)}")
        values = {k: check_value(where, k, v, schema[k]) for k, v in data.items()}
    return {k: (_numbers(where, k, v, schema[k]) if schema[k].kind is list else v) for k, v in values.items()}


def _check_file(path: Path, data: dict[str, Any], complete: bool) -> dict[str, dict[str, Any]]:
    """Checked sections ``{section: {field: value}}`` of one file of a base
    chain (``data`` without its ``base:``; ``complete``: the file has no base,
    so it must give every section and key)."""
    sections = PlannerConfig.sections()
    unknown = sorted(map(str, set(data) - set(sections)))
    if unknown:
        raise ConfigError(f"{path}: unknown section(s) {', '.join(unknown)}; allowed: "
                          f"{BASE_KEY}, {', '.join(sections)}")
    if complete:
        missing = [name for name in sections if name not in data]
        if missing:
            raise ConfigError(f"{path}: missing section(s) {', '.join(missing)} (a file without "
                              f"'{BASE_KEY}:' must give every section)")
    return {name: _check_section(f"{path} [{name}]", data[name], schema_of(cls), complete=complete)
            for name, cls in sections.items() if name in data}


def _load_sections(path: Path) -> dict[str, dict[str, Any]]:
    """Checked values ``{section: {field: value}}`` of ``path`` over those of
    its base chain (:func:`esm.common.strict_yaml.load_layered`: a shipped
    config name or a path relative to the file)."""
    return load_layered(path, shipped_dir=CONFIG_DIR, kind="planner config", check=_check_file, base_key=BASE_KEY)


def load_planner_config(path: str | Path | None = None) -> PlannerConfig:
    """Load a :class:`PlannerConfig` from YAML (default: the shipped default),
    following its ``base:`` chain.

    Raises:
        ConfigError: unknown section or key, missing key (in a file without
            a base), bad value, inconsistent timing, or a base that is
            missing or forms a cycle; the message names the file, the
            section and the field.
    """
    path = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    values = _load_sections(path)
    cfg = PlannerConfig(**{name: cls(**values[name]) for name, cls in PlannerConfig.sections().items()})
    cfg.validate(str(path))
    return cfg
