"""Settings of the hybrid A* planner and its receding-horizon loop.

Loaded strictly (unknown or missing keys, wrong types, values out of range
give a :class:`esm.common.errors.ConfigError` naming the file and the field) from a
YAML file; the shipped default is ``planner/configs/default.yaml``, which
documents every key with its unit.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from esm.common.strict_yaml import field, load_dataclass
from esm.common.errors import ConfigError

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
DEFAULT_CONFIG_PATH = CONFIG_DIR / "default.yaml"


def _is_multiple(a: float, b: float) -> bool:
    """True if ``a`` is a whole multiple of ``b`` (to 1e-9 relative)."""
    q = a / b
    return abs(q - round(q)) < 1e-9 * max(1.0, q) and round(q) >= 1


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Every tuning value of the planner (units in the names; SI)."""

    # --- time discretisation ------------------------------------------------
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
                                   doc="T_plan: planning-time compensation; a cycle plans from the state predicted this far ahead")
    max_expansions: int = field(int, "", positive=True, doc="N_timeout: node budget (closed nodes) of one search")

    # --- search grid (hybrid A* cells) --------------------------------------
    cell_s_m: float = field(float, "m", positive=True, doc="cell size along the road (Frenet s)")
    cell_d_m: float = field(float, "m", positive=True, doc="cell size across the road (Frenet d)")
    cell_psi_rad: float = field(float, "rad", positive=True, doc="cell size of the yaw angle")
    cell_v_mps: float = field(float, "m/s", positive=True, doc="cell size of the speed")
    cell_beta_rad: float = field(float, "rad", positive=True, doc="cell size of the side-slip angle")
    cell_r_radps: float = field(float, "rad/s", positive=True, doc="cell size of the yaw rate")

    # --- ESM primitives -------------------------------------------------------
    esm_r_offsets_radps: list = field(list, "rad/s",
                                      doc="non-negative yaw-rate offsets of the target pattern (mirrored), denser near 0")
    esm_beta_offsets_rad: list = field(list, "rad",
                                       doc="non-negative side-slip offsets of the target pattern (mirrored), denser near 0")
    esm_speed_offsets_mps: list = field(list, "m/s",
                                        doc="speed offsets added to the ESM speed of each target (0 = on the manifold)")
    lattice_beta_rad: float = field(float, "rad", positive=True, doc="lattice of the target side-slip angles")
    lattice_r_radps: float = field(float, "rad/s", positive=True, doc="lattice of the target yaw rates")
    lattice_v_mps: float = field(float, "m/s", positive=True, doc="lattice of the straight-driving target speeds")
    accel_limit_scale: float = field(float, "", positive=True, high=1.0,
                                     doc="share of the traction limit a primitive may use for speeding up")
    brake_limit_scale: float = field(float, "", positive=True, high=1.0,
                                     doc="share of the braking limit a primitive may use for slowing down")
    straight_speed_fractions: list = field(list, "",
                                           doc="straight family (beta = r = 0): speed changes as fractions of the limits, in [-1, 1]")

    # --- bicycle-model primitives --------------------------------------------
    bicycle_enabled: bool = field(bool, doc="also expand linear bicycle-model primitives near straight driving")
    bicycle_beta_lin_rad: float = field(float, "rad", positive=True, doc="beta_lin: |beta| bound of the linear region")
    bicycle_r_lin_radps: float = field(float, "rad/s", positive=True, doc="r_lin: |r| bound of the linear region")
    bicycle_n_delta: int = field(int, "", positive=True, high=25, doc="steering values of the bicycle expansion")
    bicycle_n_lam: int = field(int, "", positive=True, high=25, doc="rear-slip values of the bicycle expansion")
    bicycle_dt_s: float = field(float, "s", positive=True, doc="RK4 step of the bicycle model")

    # --- cost and heuristic -----------------------------------------------------
    heuristic_weight: float = field(float, "", low=1.0, high=10.0,
                                    doc="weight on the (admissible) heuristic; 1 = plain A*, > 1 greedier")
    augmentations_enabled: bool = field(bool, doc="false = plain search (no augmentation terms, heuristic weight 1, top-speed bound)")
    heuristic_envelope: bool = field(bool, doc="bound progress by a corner-speed envelope from the ESM (else the paper's top-speed bound)")
    envelope_window_m: float = field(float, "m", positive=True, doc="window over which the road curvature is averaged for the envelope")
    envelope_width_share: float = field(float, "", low=0.0, high=3.0, doc="share of the usable road width added to the corner radius of the envelope")
    feasibility_tol_mps2: float = field(float, "m/s^2", positive=True, doc="largest gap between the acceleration a primitive needs and the nearest one the model produces over the input grid")
    feasibility_n_delta: int = field(int, "", low=2, high=101, doc="steering values of the input grid of the drivability check")
    feasibility_n_lam: int = field(int, "", low=2, high=101, doc="rear-slip values of the input grid of the drivability check")
    feasibility_check_fractions: tuple = field(list, "", doc="fractions of the primitive (0..1) at which drivability is checked")
    straight_reach_beta_rad: float = field(float, "rad", low=0.0, doc="straight-family targets are offered from starts with |beta| up to this")
    straight_reach_r_radps: float = field(float, "rad/s", low=0.0, doc="straight-family targets are offered from starts with |r| up to this")
    prune_lateral: bool = field(bool, doc="drop children that cannot null their speed towards the nearer road edge before reaching it")
    lateral_accel_share: float = field(float, "", positive=True, high=2.0, doc="share of the ESM's largest steady lateral acceleration assumed by the lateral viability check")
    prune_overspeed: bool = field(bool, doc="drop children above the braking envelope (they cannot slow down for the next corner); needs the envelope")
    envelope_beta_max_rad: float = field(float, "rad", positive=True, doc="the envelope's corner speeds come from equilibria with |beta| up to this")
    w_overspeed_m_per_mps: float = field(float, "m/(m/s)", low=0.0, doc="cost-to-go per m/s a node is above the braking envelope at its station: speed it cannot shed before the next corner (0 = off; needs the envelope)")
    w_dv_m_per_mps2: float = field(float, "m/(m/s)^2", low=0.0, doc="cost per squared speed change of a primitive (0 = off)")
    w_dbeta_m_per_rad2: float = field(float, "m/rad^2", low=0.0, doc="cost per squared side-slip change (0 = off)")
    w_dr_m_per_radps2: float = field(float, "m/(rad/s)^2", low=0.0, doc="cost per squared yaw-rate change (0 = off)")
    w_edge_m: float = field(float, "m", low=0.0, doc="cost of touching the road edge, falling quadratically to 0 at edge_band_m (0 = off)")
    edge_band_m: float = field(float, "m", positive=True, doc="distance from the edge inside which the edge cost applies")
    w_siblings_m: float = field(float, "m", low=0.0, doc="cost of a node all of whose siblings are infeasible, scaled by the infeasible share (0 = off)")
    w_term_beta_m_per_rad2: float = field(float, "m/rad^2", low=0.0, doc="terminal cost at the horizon per squared side-slip the road ahead does not call for: all of |beta| if it drifts against the curve ahead (or the road ahead is straight), the part beyond terminal_beta_free_rad if it drifts with it (0 = off)")
    w_term_r_m_per_radps2: float = field(float, "m/(rad/s)^2", low=0.0, doc="terminal cost at the horizon per squared gap between the yaw rate and v times the mean curvature ahead (0 = off)")
    w_term_course_m_per_rad2: float = field(float, "m/rad^2", low=0.0, doc="terminal cost at the horizon per squared course error psi + beta - theta(s) against the road (0 = off)")
    w_term_overspeed_m_per_mps2: float = field(float, "m/(m/s)^2", low=0.0, doc="terminal cost at the horizon per squared m/s above terminal_envelope_share times the braking envelope (0 = off; needs the envelope)")
    terminal_envelope_share: float = field(float, "", positive=True, high=1.0, doc="share of the braking envelope above which the terminal speed cost applies")
    terminal_lookahead_s: float = field(float, "s", low=0.0, doc="the terminal cost reads the road's mean curvature over [s, s + v T] with T this")
    terminal_beta_free_rad: float = field(float, "rad", low=0.0, doc="side-slip drifting with the curve ahead that the terminal cost leaves free")
    terminal_kappa_straight_1pm: float = field(float, "1/m", low=0.0, doc="|mean curvature ahead| below this counts as straight for the terminal cost")
    terminal_every_depth: bool = field(bool, doc="also add the terminal cost to the heuristic of the nodes before the horizon")
    goal_lookahead: bool = field(bool, doc="accept a horizon node as the goal only if at least one of its children is on the road and within the envelope; else treat it as a dead end and search on")

    # --- road ------------------------------------------------------------------
    road_margin_m: float = field(float, "m", low=0.0, high=2.0,
                                 doc="footprint corners must stay this far inside the edges during the search")
    raster_cell_m: float = field(float, "m", positive=True, high=2.0, doc="cell of the road raster used by the search")

    def validate(self, where: str) -> None:
        """Cross-field checks; raise :class:`ConfigError` naming ``where``."""
        dt = self.integration_step_s
        for key in ("primitive_duration_s", "check_step_s", "replan_period_s", "bicycle_dt_s"):
            if not _is_multiple(getattr(self, key), dt):
                raise ConfigError(f"{where}: field '{key}' [s] must be a whole multiple of "
                                  f"'integration_step_s' ({dt} s), got {getattr(self, key)}")
        if self.planning_time_s > 0 and not _is_multiple(self.planning_time_s, dt):
            raise ConfigError(f"{where}: field 'planning_time_s' [s] must be a whole multiple of "
                              f"'integration_step_s' ({dt} s), got {self.planning_time_s}")
        for key in ("check_step_s", "bicycle_dt_s"):
            if not _is_multiple(self.primitive_duration_s, getattr(self, key)):
                raise ConfigError(f"{where}: field 'primitive_duration_s' must be a whole multiple of '{key}'")
        if self.planning_time_s > self.replan_period_s:
            raise ConfigError(f"{where}: field 'planning_time_s' ({self.planning_time_s} s) must be <= "
                              f"'replan_period_s' ({self.replan_period_s} s)")
        if self.replan_period_s > self.horizon_primitives * self.primitive_duration_s:
            raise ConfigError(f"{where}: field 'replan_period_s' must not exceed the horizon "
                              f"(horizon_primitives x primitive_duration_s)")
        for key, lo, hi in (("esm_r_offsets_radps", 0.0, 2.0), ("esm_beta_offsets_rad", 0.0, 1.5),
                            ("esm_speed_offsets_mps", -10.0, 10.0), ("straight_speed_fractions", -1.0, 1.0),
                            ("feasibility_check_fractions", 0.0, 1.0)):
            values = getattr(self, key)
            if len(values) == 0:
                raise ConfigError(f"{where}: field '{key}' must list at least one number")
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ConfigError(f"{where}: field '{key}' must list numbers, got {v!r}")
                if not lo <= v <= hi:
                    raise ConfigError(f"{where}: field '{key}' values must lie in [{lo}, {hi}], got {v}")
            object.__setattr__(self, key, tuple(float(v) for v in values))

    @property
    def steps_per_primitive(self) -> int:
        """Integration steps in one primitive."""
        return int(round(self.primitive_duration_s / self.integration_step_s))

    @property
    def horizon_s(self) -> float:
        """Planning horizon k_hor * Ts [s]."""
        return self.horizon_primitives * self.primitive_duration_s

    def to_dict(self) -> dict:
        """Plain dict (lists for the pattern fields), e.g. for summary.json."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


def load_planner_config(path: str | Path | None = None) -> PlannerConfig:
    """Load a :class:`PlannerConfig` from YAML (default: the shipped default).

    Raises:
        ConfigError: missing/unknown key, bad value, or inconsistent timing.
    """
    return load_dataclass(PlannerConfig, Path(path) if path is not None else DEFAULT_CONFIG_PATH)
