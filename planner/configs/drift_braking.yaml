# The default planner whose corner-speed envelope brakes into curves at the
# car's quasi-steady braking-drift limit (costs.envelope_drift_braking;
# esm.limits.drift_braking), not at the rear axle's straight-line braking
# alone: the overspeed prune, the heuristic and the fail-safe tail then allow
# the later braking that a sliding car can do (docs/planner.md, "Drift braking
# in the envelope"). Measured, not the default.
base: default
costs:
  envelope_drift_braking: true
