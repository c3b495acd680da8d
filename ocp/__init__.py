"""Minimum-time optimal control (OCP) of the drifting car on a road, and the
comparison report of the planner against that optimum.

Modules (none is imported here, so ``import ocp`` stays light), each
importing only those before it: problem -> guess -> mesh -> transcription
-> optimize (scenario between mesh and optimize):

* :mod:`ocp.problem` -- :class:`~ocp.problem.OcpProblem` (the description:
  car, surface, road, start state, end arc length, mesh, weights, options)
  and the settings that go with it;
* :mod:`ocp.scenario` -- the reference scenarios as problems
  (:func:`~ocp.scenario.scenario`, :func:`~ocp.scenario.scenario_problem`);
* :mod:`ocp.guess` -- first guesses (centreline, racing-line profile, a
  trajectory), as functions of the arc length;
* :mod:`ocp.mesh` -- where the mesh nodes go (the mesh rule);
* :mod:`ocp.transcription` -- the collocation NLP and its initial point;
* :mod:`ocp.optimize` -- :func:`~ocp.optimize.solve` (direct collocation in
  the spatial domain, Ipopt) and :func:`~ocp.optimize.mesh_study`;
* :mod:`ocp.result` -- :class:`~ocp.result.OcpResult`, saving results;
* :mod:`ocp.compare` -- planner-versus-optimum report (``python -m ocp.report``);
* :mod:`ocp.plots` -- figures (matplotlib), never imported by library code.

Command lines: ``python -m ocp.solve`` and ``python -m ocp.report``.
"""
