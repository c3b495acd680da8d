# The default planner with the first search only: no improvement searches
# (costs.improve_weights empty), the paper's single weighted A* per cycle and the
# default before 2026-12-18 (docs/planner.md, "Improvement searches"), and without
# the obstacle gates of the same day; it reproduces the earlier tables bit for bit.
base: default
costs:
  improve_weights: []
  prune_obstacles: false       # nor the obstacle gates (planner/road/gates.py), also new that day
