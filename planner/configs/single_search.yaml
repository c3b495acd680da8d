# The default planner with the first search only: no improvement searches
# (costs.improve_weights empty), the paper's single weighted A* per cycle and the
# default before 2026-12-18 (docs/planner.md, "Improvement searches").
base: default
costs:
  improve_weights: []
