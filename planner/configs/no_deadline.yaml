# The default planner without the cycle's wall-clock deadline
# (timing.search_deadline_s = 0): every search runs to its node budget, so a
# lap is the same on every machine, however slow or loaded, but a cycle may
# take longer than T_rep (docs/planner.md, "The cycle's deadline").
base: default
timing:
  search_deadline_s: 0.0
