# The default planner without the line guidance (costs.w_line_m_per_m2 = 0):
# the default of 2026-12-18 before the line guidance, with the improvement
# searches and the obstacle gates; it reproduces the tables measured with that
# default bit for bit (docs/planner.md, "Line guidance").
base: default

costs:
  w_line_m_per_m2: 0.0
timing:
  search_deadline_s: 0.0       # nor the cycle's deadline, newer (docs/planner.md, "The cycle's deadline")
terminal:
  failsafe_partial_candidates: 1  # nor the recovery search among a partial plan's deepest nodes, new with it
