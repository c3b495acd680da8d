# Default settings of the hybrid A* planner on the Equilibrium States Manifold
# (planner.config.PlannerConfig). SI units; the unit of each key is in its name
# or its comment. Seven sections; every key is required (this file has no
# 'base:'), unknown sections and keys are errors. A variant file may start
# with 'base: default' and give only the keys it changes.

timing:                        # time discretisation and node budget
  primitive_duration_s: 0.8    # [s] Ts, duration of one motion primitive (paper: 0.8)
  horizon_primitives: 8        # [-] k_hor, primitives in the horizon (paper: 8 -> 6.4 s)
  integration_step_s: 0.02     # [s] integration step of the primitives and of the output reference
  check_step_s: 0.1            # [s] sub-step at which the footprint is checked during the search
  replan_period_s: 0.8         # [s] T_rep, time between replanning cycles (paper: 0.8)
  planning_time_s: 0.8         # [s] T_plan, plan from the state predicted this far ahead (<= T_rep)
  max_expansions: 1000         # [-] N_timeout, node budget (closed nodes) per search (paper: 600)
  max_batches: 0               # [-] primitive batches (cache misses) the first search may compute (0 = no bound)
  search_deadline_s: 0.55      # [s] wall-clock deadline of a cycle's searches (0 = none): every cycle within T_rep; a lap on which it fires (late_plans > 0) depends on the machine
  collector_between_cycles: true  # pause the garbage collector during each replanning cycle (it runs between them): no full collection inside a search (timing only, the plans are the same)

grid:                          # hybrid A* grid cells
  cell_s_m: 3.0                # [m] along the road
  cell_d_m: 1.5                # [m] across the road
  cell_psi_rad: 0.25           # [rad] yaw angle
  cell_v_mps: 1.5              # [m/s] speed
  cell_beta_rad: 0.15          # [rad] side-slip angle
  cell_r_radps: 0.15           # [rad/s] yaw rate

primitives:                    # motion primitive families and their drivability
  # ESM family. Targets: (beta0 + db, r0 + dr) for every pair of the mirrored
  # offsets below (the paper: 11 x 9 within +/-0.4 rad/s and +/-0.3 rad,
  # denser near 0), snapped to the lattice; v from the ESM map plus the speed
  # offsets.
  esm_r_offsets_radps: [0.0, 0.02, 0.05, 0.1, 0.15, 0.22, 0.3, 0.4, 0.5]  # [rad/s], mirrored -> 17 values
  esm_beta_offsets_rad: [0.0, 0.04, 0.1, 0.18, 0.28, 0.4]  # [rad], mirrored -> 11 values
  esm_speed_offsets_mps: [-0.75, 0.0, 0.75]  # [m/s] speed offsets of each target around its ESM speed (0 = on the ESM)
  lattice_beta_rad: 0.01       # [rad] lattice of target side-slip angles
  lattice_r_radps: 0.01        # [rad/s] lattice of target yaw rates
  lattice_v_mps: 0.05          # [m/s] lattice of straight-driving target speeds
  accel_limit_scale: 1.0       # [-] share of the traction limit (esm.limits) a primitive may use
  brake_limit_scale: 1.0       # [-] share of the braking limit (esm.limits) a primitive may use
  # Straight family (beta = r = 0, any speed): speed changes as fractions of
  # the braking (negative) / traction (positive) limit over one primitive.
  straight_reach_beta_rad: 0.4     # [rad] offer straight targets from |beta| up to this
  straight_reach_r_radps: 0.5      # [rad/s] ... and |r| up to this
  straight_speed_fractions: [-1.0, -0.5, 0.0, 0.5, 1.0]   # [-]
  straight_slip_ramp: false     # the straight family's speed follows its rear-slip ramp (rate-limited from the start's), not a constant rate from its start
  # Bicycle family (linear tyres, paper eq. 8).
  bicycle_enabled: true        # also expand bicycle primitives near straight driving
  bicycle_beta_lin_rad: 0.1    # [rad] beta_lin, |beta| bound of the linear region
  bicycle_r_lin_radps: 0.4     # [rad/s] r_lin, |r| bound of the linear region
  bicycle_n_delta: 5           # [-] steering values over the ESM's linear-region range
  bicycle_n_lam: 5             # [-] rear-slip values over the ESM's linear-region range
  bicycle_dt_s: 0.1            # [s] RK4 step of the bicycle model
  # Drivability of every primitive against the full model: at these fractions
  # of the primitive, the mean acceleration it needs (along and across the
  # path) must be within the tolerance of one the model produces with some
  # input of the grid over the whole input box.
  feasibility_tol_mps2: 0.4    # [m/s^2] largest gap to the nearest acceleration of the input grid
  feasibility_n_delta: 13      # [-]
  feasibility_n_lam: 11        # [-]
  feasibility_check_fractions: [0.25, 0.75]   # [-]
  # Full-model transient family: from the start's inputs, ramp to a target on
  # an even grid over the whole input box (plus the start's own inputs), hold,
  # and integrate all six states on the model. Drift entries, flips and exits.
  transient_enabled: true
  transient_n_delta: 9         # [-] steering targets over [-delta_max, delta_max]
  transient_n_lam: 5           # [-] rear-slip targets over [lam_min, lam_max]
  transient_ramp_s: 0.2        # [s] ramp time of the inputs (longer where the rate limits below need it), then held
  # Input rate limits of every family (and of a refined plan): a committed
  # plan's inputs never move faster, so an actuator can follow them.
  delta_rate_max_radps: 3.0    # [rad/s] steering rate limit (a large value, e.g. 1000, lifts it)
  lam_rate_max_ps: 5.0         # [1/s] rear-slip rate limit
  transient_beta_max_rad: 1.3  # [rad] children ending beyond this |beta| are dropped
  transient_beta_peak_max_rad: 0.0  # [rad] children beyond this |beta| at any sample are dropped (0 = no bound but the end's)
  side_speed_max_mps: 0.0  # [m/s] the search drops children beyond this sideways speed v|sin(beta)| at any sample (0 = no bound; a tracked root's children are held to it only if some keep it)
  transient_speed_margin_mps: 0.0  # [m/s] transient children may go this far above the car's top speed (0: never above it)
  transient_rk4_step_s: 0.04   # [s] RK4 step of the rollouts (output samples between nodes: cubic Hermite)

costs:                         # cost (metres of progress lost), heuristic, envelope, prunes
  heuristic_weight: 1.5        # [-] >= 1; 1 = admissible A*, larger = greedier
  improve_weights: [1.2]       # [-] heuristic weights of improvement searches after the first (each must cost less to replace it; [] = none)
  improve_max_batches: 120     # [-] primitive batches one improvement search may compute before it gives up
  cycle_max_batches: 0         # [-] batches one cycle may compute over the first and the improvement searches (an improvement gets what is left; 0 = no shared bound)
  improve_time_max_s: 0.0      # [s] wall-clock backstop (0 = off): improvement searches stop once the cycle has planned this long; makes laps machine-dependent
  augmentations_enabled: true  # false = plain search: the terms below off, weight 1, top-speed bound
  heuristic_envelope: true     # bound progress by an ESM corner-speed envelope (else accelerate to v_max)
  envelope_window_m: 20.0      # [m] window of the curvature average of the envelope
  envelope_width_share: 1.0    # [-] share of the usable width (road - car) added to the corner radius
  envelope_on_line: false      # true = the envelope also knows the smooth racing line: radius max(line's, centreline's + width), centreline progress per metre driven on the line
  envelope_line_scope: all     # with envelope_on_line: all = everywhere the envelope is used; heuristic = the heuristic's progress bound only
  envelope_drift_braking: false  # true = into curves the envelope brakes at the car's quasi-steady braking-drift limit (esm.limits.drift_braking: 4-5.6 m/s^2 on gravel against the rear axle's 2.4), not at the straight-line rear braking
  envelope_beta_max_rad: 1.0   # [rad] corner speeds of the envelope from equilibria with |beta| up to this
  prune_lateral: true          # drop children that cannot turn away from the nearer edge in time (at the friction limit)
  lateral_accel_share: 1.0     # [-] share of the tyres' friction limit D g for that check (1 = the physical bound)
  prune_obstacles: true        # drop children that cannot reach either side of an obstacle ahead (friction limit)
  obstacle_reach_m: 25.0       # [m] how far ahead of a child that test looks
  prune_overspeed: true        # drop children above the braking envelope (needs heuristic_envelope)
  w_overspeed_m_per_mps: 10.0  # [m/(m/s)] per m/s above the braking envelope at the node (0 = off)
  w_dv_m_per_mps2: 0.0         # [m/(m/s)^2] per squared speed change of a primitive (0 = off)
  w_dbeta_m_per_rad2: 0.0      # [m/rad^2] per squared side-slip change (0 = off)
  w_dr_m_per_radps2: 0.0       # [m/(rad/s)^2] per squared yaw-rate change (0 = off)
  w_edge_m: 0.0                # [m] at the road edge, quadratic to 0 at edge_band_m (0 = off)
  edge_band_m: 1.0             # [m] band inside the edges where the edge cost applies
  w_siblings_m: 0.0            # [m] times the share of infeasible siblings (0 = off)
  w_line_m_per_m2: 2.0         # [m/m^2] line guidance: per primitive, per squared metre off the road's smooth racing line at its end (0 = off)
  line_margin_m: 0.5           # [m] that line keeps half the car's width plus this from each edge
  terminal_extra_primitives: 0  # [-] terminal value: the bound's progress lost over this many primitives after the horizon, added to a horizon node's cost (0 = off)

terminal:                      # terminal viability at the horizon: the search ends at a fast
                               # node, which must still be able to take the road that follows
  w_term_beta_m_per_rad2: 0.0    # [m/rad^2] per squared side-slip the road ahead does not call for (0 = off)
  w_term_r_m_per_radps2: 0.0     # [m/(rad/s)^2] per squared gap of r to v * kappa ahead (0 = off)
  w_term_course_m_per_rad2: 0.0  # [m/rad^2] per squared course error against the road (0 = off)
  w_term_overspeed_m_per_mps2: 0.0  # [m/(m/s)^2] per squared m/s above the share below of the braking envelope (0 = off)
  terminal_envelope_share: 0.9   # [-] share of the braking envelope the horizon node should keep below
  terminal_lookahead_s: 1.0      # [s] mean curvature ahead over [s, s + v T]
  terminal_beta_free_rad: 0.3    # [rad] side-slip drifting with the curve ahead left free
  terminal_kappa_straight_1pm: 0.005  # [1/m] |kappa ahead| below this counts as straight
  terminal_every_depth: false    # also in the heuristic before the horizon
  # Fail-safe tail (recursive feasibility): a horizon node is a goal, and a
  # plan is committed, only if a chain of at most failsafe_depth primitives
  # from its end stays on the road and within the braking envelope and ends
  # with |beta| <= failsafe_beta_max_rad.
  failsafe_enabled: true
  failsafe_depth: 2            # [-] primitives of the recovery chain at most
  failsafe_breadth: 6          # [-] calmest children followed per level
  failsafe_beta_max_rad: 0.15  # [rad]
  failsafe_partial_candidates: 4  # [-] a search without a safe horizon node returns the deepest, furthest node with a recovery among this many of its deepest (1 = the deepest alone)
  failsafe_extend: true        # a committed reference about to run out, with nothing committed to replace it, is extended by the recovery from its end (false = the drive ends no_plan there)
  goal_lookahead: false          # a horizon node is the goal only if one of its children stays on the road

road:                          # the road as the search sees it
  road_margin_m: 0.05          # [m] footprint corners stay this far inside the edges while searching
  raster_cell_m: 0.5           # [m] cell of the road raster used by the search

closed_loop:                   # planning for a tracked plant (--plant other than ideal); unused with perfect actuation
  extra_margin_m: 0.25         # [m] extra clearance after a plan's first primitive: room for the tracking error
  root_margin_fallback: true  # tracked plans: no child of the measured car keeps the extra margin -> search from those that keep road.road_margin_m (false = a failed cycle)
  root_lateral_fallback: true  # tracked plans: every child of the measured car that keeps the road fails the lateral prune -> search from them without it at the root (false = a failed cycle)
  root_local_sagitta: false  # tracked plans: true = still no child of the measured car -> check its children against the bends near it (the local sagitta), on the road over the first half, road.road_margin_m over the second (false = a failed cycle; measured 2026-12-24: 1 failed cycle in 18 drives from s = 0 against 5, but BrandsHatch left the road once)
  local_sagitta: false         # tracked plans: sagitta against the road's tightest inside edge (true = the one near each node, as without a plant)
  steer_rate_share: 0.8        # [-] the primitives' steering rate stays within this share of the plant's limit
  transient_beta_max_rad: 1.0  # [rad] transient children ending beyond this |beta| are dropped (1.3 without a plant)
  transient_beta_peak_max_rad: 1.2  # [rad] tracked plans: transient children beyond this |beta| at any sample are dropped (the realisation bound beta_max_rad less the controller's overshoot)
  side_speed_max_mps: 20.0  # [m/s] tracked plans: primitives.side_speed_max_mps = this where lower (0 = leave it); a fast deep flick is what a mismatched car does not follow
  speed_margin_mps: 0.5         # [m/s] tracked plans: transients may go this far above the top speed (the measured car can be a little faster than its plan)
  beta_max_rad: 1.3            # [rad] a plan whose realisation (as the controller would drive it) goes beyond is not committed
  straight_slip_ramp: true     # tracked plans: the straight family's speed follows its rear-slip ramp (primitives.straight_slip_ramp)
  esm_moves: false             # tracked plans: the ESM family only holds the start's equilibrium (its moves are not trajectories of the model)
  stress_friction_share: 0.05   # [-] a plan is also realised with D this share lower and higher; it must keep |beta| <= beta_max_rad there too (0 = off)
  stress_inertia_share: 0.1    # [-] ... and with the yaw inertia this share lower and higher (0 = off)
  improve_searches: false       # tracked plans: the first search only (with the improvement searches Oschersleben from s0 = 1846 m and, before the line guidance, BrandsHatch left the road under lagged)
  reference_fallback: false     # tracked plans: true = no plan from the measured car's predicted state -> search again from the committed reference's state there (measured twice: Oschersleben from s0 = 1846 m then left the road, under lagged and, realised from the measured car, with D +15 %)
  recovery_root: true           # tracked plans: still no plan from the measured car -> the controller's stretch back onto the committed reference (one primitive's time), then a search from its end (false = a failed cycle; measured 2026-12-24 in the mismatch sweep, two runs: 2 and 4 failed cycles in the 50 and 52 finished drives, against 11 in 51 without it)
  fallback_realised_from: measured  # tracked plans: the fallback plan's realisation starts at the measured car's predicted state (reference = at the plan's own first state)
  commit_prefix: true  # tracked plans: the committed reference ends before the next switch and the new plan's realisation fails later -> commit the plan up to the last primitive boundary before the fault, if that lasts longer
  alternatives: 0               # tracked plans: a plan the controller would take off the road or past beta_max_rad -> resume its search without the failing primitive, up to this many plans (0 = keep the committed one)
  alternative_expansions: 300   # [-] nodes a resumed search may close
  alternatives_time_max_s: 0.4  # [s] no further alternative once the cycle has taken this long
  friction_adaptation: true     # tracked plans: estimate the road's peak friction D online and plan on that surface (planner/friction.py)
  friction_scale_step: 0.05     # [-] planning surfaces have D = nominal x a multiple of this
  friction_switch_threshold: 0.035  # [-] switch only when the estimate of D / nominal is further than this from the one planned on
  friction_std_max: 0.04        # [-] ... and the estimate's standard deviation is at most this
  friction_switch_sigmas: 2.0   # [-] ... and the estimate is further than this many standard deviations from it
  friction_plan_sigmas: 0.0     # [-] plan on the step nearest to the estimate less this many standard deviations
  friction_forgetting: 0.98     # [-] weight of older measurements per 0.2 s window (1 = never forget)

refine:                        # refinement of each searched plan into a locally optimal one (planner/refine.py)
  enabled: false               # the search always runs first; true = also solve the horizon NLP from its plan
  interval_s: 0.2              # [s] shooting interval (inputs linear in time between the nodes)
  rk4_substeps: 2              # [-] RK4 steps per shooting interval
  max_wall_time_s: 0.4         # [s] wall-clock backstop of one solve (the iteration cap below binds first)
  max_iterations: 30           # [-] iteration cap of one solve (deterministic); a capped solve keeps the searched plan
  search_time_max_s: 0.35      # [s] a search slower than this skips the refinement ('late'): search + solve fit in T_rep
  road_margin_m: 0.2           # [m] corners this far inside the edges at the shooting nodes
  w_rate_m: 0.01               # [m] per interval per squared rate (as a share of its limit): smoothness
  beta_max_rad: 1.3            # [rad] |side-slip| bound
  terminal_dv_mps: 0.5         # [m/s] end speed at most this above the searched plan's (which has a recovery)
  terminal_dbeta_rad: 0.1      # [rad] end side-slip within this of the searched plan's
  terminal_dr_radps: 0.1       # [rad/s] end yaw rate within this of the searched plan's
  w_mean_progress: 0.0         # [-] weight of the mean progress over the nodes beside the end (1.0 measured: U-turn 10.62 s against 9.88 s)
  terminal_ds_m: 25.0          # [m] end progress at most this beyond the searched plan's (beyond the trust region: off)
  terminal_dn_m: 1.0           # [m] end lateral offset within this of the searched plan's
  terminal_dxi_rad: 0.1        # [rad] end heading relative to the road within this of the searched plan's
  terminal_ddelta_rad: 1.2     # [rad] end steering within this of the searched plan's (1.2: off; 0.1 measured: U-turn 10.56 s against 9.88 s)
  terminal_dlam: 2.0           # [-] end rear slip within this of the searched plan's (2.0: off)
  warm_start_previous: true    # root on the last refined plan: warm-start from its solution, shifted
  min_gain_m: 0.01             # [m] commit only if the refined plan ends this much further along the road
