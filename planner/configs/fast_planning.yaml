# The default settings with a tighter corner-speed envelope: the envelope's
# corner radius gets 0.6 of the usable width (road less car) instead of all
# of it. The heuristic is less optimistic before corners, so the search
# closes fewer nodes: on the reference laps a third to a half fewer batch
# computations in the slow cycles, and the U-turn's median cycle in 35 ms
# instead of 70 ms. The laps are about 1 % slower: over the 24-start sweep of
# the three circuits, +0.7 % to +1.3 % on average (every lap completed, 0
# failed cycles). Measured with bench/bench_search_variants.py and
# ocp.sweep; see the README, "Planning time".
base: default
costs:
  envelope_width_share: 0.6
