"""Initial guesses of the collocation NLP.

* :func:`simple_guess` -- on the centreline, heading along the road, with a
  curvature-limited speed profile ``v <= sqrt(a_lat / |kappa|)`` (``a_lat`` =
  ``options.guess_lat_acc_g`` g) clipped to the car's speed range and
  limited by the straight-line traction and braking of the model, ``beta = 0``,
  ``r = v kappa``, kinematic steering, zero slip.
* :func:`trajectory_guess` -- a given :class:`planner.trajectory.Trajectory`
  (a planner's drive, or another OCP solution) resampled on the mesh in ``s``.

Both fill the axle loads with the exact load transfer of the model at the
guessed states and inputs, so the algebraic equations hold at the start.
"""
from __future__ import annotations


import numpy as np

from esm.model import dynamics
from ocp.errors import OcpError
from ocp.problem import LoadIndex, SpatialInput, SpatialState
from ocp.transcription import NU, NX, NZ, Transcription, speed_profile  # noqa: F401 (re-exported)


def _loads(tr: Transcription, xc: np.ndarray, u: np.ndarray) -> np.ndarray:
    S, U, Z = SpatialState, SpatialInput, LoadIndex
    uc = np.repeat(u[:, None, :], tr.d, axis=1)
    dyn = dynamics(tr.problem.vehicle, tr.problem.surface, xc[..., S.V], xc[..., S.BETA], xc[..., S.R],
                   uc[..., U.DELTA], uc[..., U.LAM])
    z = np.empty(xc.shape[:-1] + (NZ,))
    z[..., Z.FZF], z[..., Z.FZR] = dyn.Fzf, dyn.Fzr
    return z


def _assemble(tr: Transcription, states_at, inputs_at) -> np.ndarray:
    """Guess vector from functions of s giving states (.., NX) and inputs (.., NU)."""
    x = states_at(tr.s_nodes)
    x[0] = tr.problem.start.vector()
    xc = states_at(tr.s_coll.ravel()).reshape(tr.N, tr.d, NX)
    s_mid = 0.5 * (tr.s_nodes[:-1] + tr.s_nodes[1:])
    u = inputs_at(s_mid)
    w = tr.pack(x, xc, u, _loads(tr, xc, u))
    return np.clip(w, tr.lbx, tr.ubx)


def simple_guess(tr: Transcription) -> np.ndarray:
    """Scaled guess vector: centreline, curvature-limited speeds (module doc)."""
    p = tr.problem
    veh = p.vehicle
    grid = np.linspace(p.start.s_m, p.s_end_m, max(50, 4 * tr.N + 1))
    kappa = tr.road.kappa(grid)
    v = speed_profile(grid, kappa, p.start.v_mps, veh, p.surface, p.options.guess_lat_acc_g)
    S, U = SpatialState, SpatialInput

    def states_at(s: np.ndarray) -> np.ndarray:
        out = np.zeros((len(s), NX))
        vs = np.interp(s, grid, v)
        out[:, S.V] = vs
        out[:, S.R] = vs * tr.road.kappa(np.minimum(s, p.s_end_m - 1e-9))
        return out

    def inputs_at(s: np.ndarray) -> np.ndarray:
        out = np.zeros((len(s), NU))
        out[:, U.DELTA] = np.clip(np.arctan(veh.wheelbase_m * tr.road.kappa(s)),
                                  -veh.delta_max_rad, veh.delta_max_rad)
        return out

    return _assemble(tr, states_at, inputs_at)


def trajectory_guess(tr: Transcription, trajectory) -> np.ndarray:
    """Scaled guess vector from a time-domain trajectory with ``s_m``, ``d_m``.

    The samples are taken in order of increasing ``s_m`` (repeats dropped)
    and interpolated linearly at the mesh nodes and collocation points;
    ``xi = psi - theta(s)`` is wrapped to (-pi, pi].

    Raises:
        OcpError: the trajectory does not cover the start of the problem or
            has fewer than two samples.
    """
    p = tr.problem
    s = np.asarray(trajectory.s_m, dtype=float)
    if len(s) < 2:
        raise OcpError("warm start: the trajectory has fewer than two samples")
    keep = np.concatenate([[True], s[1:] > np.maximum.accumulate(s)[:-1] + 1e-9])
    s = s[keep]
    if s[0] > p.start.s_m + 1.0 or s[-1] < p.start.s_m + 0.5 * p.length_m:
        raise OcpError(f"warm start: the trajectory covers s in [{s[0]:.1f}, {s[-1]:.1f}] m, "
                       f"the problem [{p.start.s_m:.1f}, {p.s_end_m:.1f}] m")
    theta = tr.road.theta(np.clip(s, p.start.s_m, None))
    psi = np.asarray(trajectory.psi_rad, dtype=float)[keep]
    xi = np.angle(np.exp(1j * (psi - theta)))
    S, U = SpatialState, SpatialInput
    cols = {S.N: np.asarray(trajectory.d_m, dtype=float)[keep], S.XI: xi,
            S.V: np.asarray(trajectory.v_mps, dtype=float)[keep],
            S.BETA: np.asarray(trajectory.beta_rad, dtype=float)[keep],
            S.R: np.asarray(trajectory.yaw_rate_radps, dtype=float)[keep]}
    ucols = {U.DELTA: np.asarray(trajectory.delta_rad, dtype=float)[keep],
             U.LAM: np.asarray(trajectory.lam, dtype=float)[keep]}

    def states_at(q: np.ndarray) -> np.ndarray:
        out = np.zeros((len(q), NX))
        for k, c in cols.items():
            out[:, k] = np.interp(q, s, c)
        return out

    def inputs_at(q: np.ndarray) -> np.ndarray:
        out = np.zeros((len(q), NU))
        for k, c in ucols.items():
            out[:, k] = np.interp(q, s, c)
        return out

    return _assemble(tr, states_at, inputs_at)
