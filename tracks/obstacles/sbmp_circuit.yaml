# Obstacles for the paper authors' test circuit, sbmp_circuit.csv (in the
# shared track data, not shipped here: python -m planner drive --track
# ../shared/data/tracks/sbmp_circuit.csv --obstacles sbmp_circuit). Closed,
# clockwise, 1109.7 m, 10 m wide (5 m + 5 m). All three are placed in road
# coordinates (s along the centreline from the file's first point, d left
# positive), so they follow the smoothed centreline.
description: a parked car on the long fast bend, a cone in the tight right-hander at s = 540 m, a barrier on the right of the last long bend
obstacles:
  # a parked car (4.5 m x 1.9 m) along the left edge of the fast section
  - rectangle: {s_m: 350.0, d_m: 3.2, length_m: 4.5, width_m: 1.9, heading_rad: 0.0}
  # a cone (0.5 m across) on the inside of the tight right-hander (radius about 13 m)
  - circle: {s_m: 540.0, d_m: -3.0, radius_m: 0.25}
  # a barrier block, 5 m long, across the right 3 m of the road
  - polygon: {sd_points: [[950.0, -5.5], [955.0, -5.5], [955.0, -2.5], [950.0, -2.5]]}
