# The `uturn` scenario (tracks/uturn.yaml: 30 m straight, a left arc of 15 m
# radius over 180 deg, 30 m straight; 10 m wide; open) with a traffic cone on
# the minimum-time line at the apex.
#
# The cone is 0.5 m across its base, so a disc of radius 0.25 m. Its centre
# is where the OCP's minimum-time trajectory (python -m ocp.solve --track
# uturn) crosses the middle of the arc, s = 30 + 7.5 pi = 53.56 m: there the
# car's centre of gravity runs at d = 2.39 m (left of the centreline, towards
# the inside of the bend), i.e. at (x, y) = (42.61, 15.00) m.
name: uturn_cone
description: the uturn with a 0.5 m cone on the minimum-time line at the apex
width_m: 10.0
closed: false
segments:
  - straight: {length_m: 30.0}
  - arc: {radius_m: 15.0, angle_deg: 180.0, direction: left}
  - straight: {length_m: 30.0}
obstacles:
  - circle: {s_m: 53.56, d_m: 2.39, radius_m: 0.25}
