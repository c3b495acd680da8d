# The `mixed_circuit` (tracks/mixed_circuit.yaml: closed, counter-clockwise,
# 10 m wide, 995.575 m, radii 15-50 m) with three static obstacles:
#
#   1  a parked car (4.5 m x 1.9 m) on the back straight (s = 500-700 m,
#      heading west), 100 m into it, slewed 1.2 rad from the direction of
#      travel with its nose against the right-hand edge: it blocks about half
#      of the road (4.9 m of the 10 m, d = -5.0 to -0.1 m);
#   2  a cone (0.5 m across) at the hairpin's apex (s = 404.9 m, middle of the
#      180 deg left arc of 15 m radius), 3 m inside the centreline;
#   3  a block of debris (a quadrilateral) near the left edge of the straight
#      after the first corner (x = 140 m, heading north, s = 162.8-222.8 m).
name: mixed_circuit_obstacles
description: mixed_circuit with a parked car half-blocking the back straight, a cone at the hairpin apex and debris
width_m: 10.0
closed: true
segments:
  - straight: {length_m: 100.0}
  - arc: {radius_m: 40.0, angle_deg: 90.0, direction: left}
  - straight: {length_m: 60.0}
  - arc: {radius_m: 25.0, angle_deg: 90.0, direction: right}
  - arc: {radius_m: 25.0, angle_deg: 90.0, direction: left}
  - straight: {length_m: 80.0}
  - arc: {radius_m: 15.0, angle_deg: 180.0, direction: left}
  - straight: {length_m: 40.0}
  - arc: {radius_m: 20.0, angle_deg: 90.0, direction: right}
  - straight: {length_m: 200.0}
  - arc: {radius_m: 50.0, angle_deg: 90.0, direction: left}
  - straight: {length_m: 90.0}
  - arc: {radius_m: 30.0, angle_deg: 90.0, direction: left}
  - straight: {length_m: 80.0}
obstacles:
  - rectangle: {s_m: 599.9, d_m: -2.55, length_m: 4.5, width_m: 1.9, heading_rad: 1.2}
  - circle: {s_m: 404.9, d_m: 3.0, radius_m: 0.25}
  - polygon: {points: [[135.4, 68.0], [138.6, 70.0], [137.2, 73.0], [135.3, 72.4]]}
