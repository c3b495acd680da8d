"""The check shared by the OCP tests: a transcription's own derivatives
(``jac_g``, ``grad_f``, ``hess_lag``) against CasADi's differentiation of
its assembled NLP, at a random point inside the bounds (clipped to +/-2)."""
from __future__ import annotations

import casadi as ca
import numpy as np


def assert_nlp_derivatives_match(tr, seed: int) -> None:
    """Assert that the Jacobian of the constraints, the gradient of the
    objective and the upper triangle of the Hessian of the Lagrangian
    (objective weight 0.7, random multipliers) of the transcription ``tr``
    equal CasADi's, at a point drawn with ``seed``."""
    w, f, g = tr.nlp["x"], tr.nlp["f"], tr.nlp["g"]
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(tr.lbx, -2.0), np.minimum(tr.ubx, 2.0)
    w0 = lo + (hi - lo) * rng.uniform(0.2, 0.8, lo.size)
    lam = rng.normal(size=g.numel())
    p = ca.DM(0, 1)
    jac_ref = ca.Function("j", [w], [ca.jacobian(g, w)])(w0)
    grad_ref = ca.Function("gr", [w], [ca.gradient(f, w)])(w0)
    hess_ref = ca.Function("h", [w], [ca.triu(ca.hessian(0.7 * f + ca.dot(ca.DM(lam), g), w)[0])])(w0)
    jac = tr.derivatives["jac_g"](w0, p)[1]
    grad = tr.derivatives["grad_f"](w0, p)[1]
    hess = tr.derivatives["hess_lag"](w0, p, 0.7, lam)
    assert np.allclose(np.array(ca.densify(jac)), np.array(ca.densify(jac_ref)), rtol=1e-9, atol=1e-9)
    assert np.allclose(np.array(grad), np.array(grad_ref), rtol=1e-9, atol=1e-12)
    assert np.allclose(np.array(ca.densify(hess)), np.array(ca.densify(hess_ref)), rtol=1e-8, atol=1e-8)
