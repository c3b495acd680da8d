# The default planner with the refinement stage on (planner/refine.py): every
# searched plan that reaches the horizon with a recovery is refined by the
# horizon NLP and committed if it passes the checks (README, "Refinement").
# Off in the default because of its planning time; see the README.
base: default

refine:
  enabled: true
