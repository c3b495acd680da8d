"""Roads: centrelines with widths, the Frenet frame and the footprint rule.

A road is a centreline parametrised by arc length ``s`` [m] with a left and a
right width [m] (MODEL.md section 3); ``d`` [m] is the lateral offset, left
positive. Enter through :func:`load_road` (a shipped name or a ``.yaml`` /
``.csv`` path). The package, one job a module (imports point one way:
``footprint <- frenet <- obstacles <- segments, tum_csv <- loader <- this``):

* :mod:`planner.road.footprint` -- the footprint rule (corners, on-road test,
  edge distance) and the OCP's closed-form corner offsets, one corner
  definition for both;
* :mod:`planner.road.frenet` -- :class:`Road`: the Hermite interpolant of the
  centreline, ``(s, d) <-> (x, y)``, wrapping of ``s`` on a closed road;
* :mod:`planner.road.protocol` -- :class:`RoadLike`, the interface the OCP
  types against;
* :mod:`planner.road.segments` -- segment YAML tracks (straights and arcs);
* :mod:`planner.road.tum_csv` -- TUM racetrack-database CSV tracks;
* :mod:`planner.road.obstacles` -- static obstacles (circles, rectangles,
  polygons): their strict loading, exact distances from the footprint, and
  the search's swept test;
* :mod:`planner.road.obstacle_constraints` -- the obstacles as smooth CasADi
  constraints on a disc cover of the car, shared by the OCP and the
  refinement, and their cross-sections on the road's normals (imported by
  them and by the gates only, not by this package);
* :mod:`planner.road.gates` -- the obstacles as gates, the search's early
  test for a child that can no longer pass one (imported by the search);
* :mod:`planner.road.edge_radius` -- the tightest inside edge near a point,
  for the search's sagitta bound between road checks (imported by the search);
* :mod:`planner.road.racing_line` -- the road's smooth racing line (least
  squared second differences within the widths, a QP), for the search's
  line guidance and the OCP's first guess (imported by them only);
* :mod:`planner.road.loader` -- :func:`load_road` and the shipped tracks folder.
"""
from __future__ import annotations

from planner.road.footprint import CORNER_SIGNS, corner_offsets
from planner.road.frenet import NODE_SPACING_M, OPEN_EXTENSION_M, Road, RoadSample
from planner.road.loader import OBSTACLES_DIR, TRACKS_DIR, load_road, shipped_obstacle_files, shipped_tracks
from planner.road.obstacles import (Circle, Obstacle, Polygon, Rectangle, footprint_clearance, load_obstacles,
                                    parse_obstacles)
from planner.road.protocol import RoadLike
from planner.road.segments import (CLOSURE_TOL_DEG, CLOSURE_TOL_M, load_segment_yaml,
                                   road_from_segments, straight_road)
from planner.road.tum_csv import (CSV_SMOOTHING_RMS_M, CSV_SPLINE_DEGREE, MAX_INNER_WIDTH_OF_RADIUS,
                                  TUM_HEADER, load_csv, read_tum_csv, road_from_points)

__all__ = [
    "CLOSURE_TOL_DEG", "CLOSURE_TOL_M", "CORNER_SIGNS", "CSV_SMOOTHING_RMS_M", "CSV_SPLINE_DEGREE",
    "MAX_INNER_WIDTH_OF_RADIUS", "NODE_SPACING_M", "OBSTACLES_DIR", "OPEN_EXTENSION_M", "TRACKS_DIR", "TUM_HEADER",
    "Circle", "Obstacle", "Polygon", "Rectangle", "Road", "RoadLike", "RoadSample", "corner_offsets",
    "footprint_clearance", "load_csv", "load_obstacles", "load_road", "load_segment_yaml", "parse_obstacles",
    "read_tum_csv", "road_from_points", "road_from_segments", "shipped_obstacle_files", "shipped_tracks",
    "straight_road",
]
