# The default planner with the first search only: no improvement searches
# (costs.improve_weights empty), the paper's single weighted A* per cycle and the
# default before 2026-12-18 (docs/planner.md, "Improvement searches"), and without
# the obstacle gates or the line guidance, both newer; it reproduces the earlier
# tables bit for bit.
base: default
costs:
  improve_weights: []
  prune_obstacles: false       # nor the obstacle gates (planner/road/gates.py), also new that day
  w_line_m_per_m2: 0.0         # nor the line guidance (planner/road/racing_line.py)
timing:
  search_deadline_s: 0.0       # nor the cycle's deadline, newer (docs/planner.md, "The cycle's deadline")
terminal:
  failsafe_partial_candidates: 1  # nor the recovery search among a partial plan's deepest nodes, new with it
