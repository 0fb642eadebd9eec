"""DAQP backend, called directly: a dual active-set method, deterministic to the bit.

DAQP needs a positive definite Hessian; a semi-definite one is handled by its own proximal-point
iterations (``eps_prox``), which converge to an exact minimiser.
"""

from __future__ import annotations

import numpy as np

from tpqp.solvers.backends import QPOutcome, QPProblem, QPSettings
from tpqp.solvers.backends.daqp_kernels import scaled_problem

__all__ = ["solve"]

ETA_PROX = 1e-12  # proximal iterations stop at this step (DAQP's default stops too early)
EXIT_OPTIMAL = (1, 2)  # optimal, optimal with a soft constraint (never used here)


def solve(problem: QPProblem, settings: QPSettings) -> QPOutcome:
    """Solve ``problem`` with DAQP (proximal regularisation ``settings.regularization``)."""
    import daqp

    n_var, n_in = problem.H.shape[0], problem.C.shape[0]
    C = np.ascontiguousarray(problem.C, dtype=np.float64).reshape(n_in, n_var)
    # rows scaled to unit norm (the same constraints): the primal tolerance is then one
    # number for rows of any magnitude; the multipliers are scaled back below. The objective
    # scaled to a unit Hessian entry (the same minimiser): the proximal steps then converge at
    # any magnitude of the rows. DAQP wants finite bounds: +-1e30 is its "no bound". (One
    # compiled call: daqp_kernels.scaled_problem.)
    norms = np.sqrt(np.einsum("ij,ij->i", C, C))
    H, g, C, lower, upper, scale = scaled_problem(
        np.ascontiguousarray(problem.H, dtype=np.float64),
        np.ascontiguousarray(problem.g, dtype=np.float64),
        C,
        np.ascontiguousarray(problem.lower, dtype=np.float64),
        np.ascontiguousarray(problem.upper, dtype=np.float64),
        norms,
    )
    try:
        x, _, exitflag, info = daqp.solve(
            H,
            g,
            C,
            upper,
            lower,
            np.zeros(n_in, dtype=np.int32),
            eps_prox=settings.regularization,
            eta_prox=ETA_PROX,
            iter_limit=max(1, settings.max_iter),
            primal_tol=settings.eps_abs,
        )
    except Exception as error:  # the extension raises its own types on bad input
        return QPOutcome(np.zeros(n_var), np.zeros(n_in), 0, False, type(error).__name__)
    found = int(exitflag) in EXIT_OPTIMAL
    z = np.asarray(info.get("lam", np.zeros(n_in)), dtype=np.float64)
    z = z * (scale / norms) if z.size == n_in else np.zeros(n_in)
    iterations = int(info.get("iterations", 1))
    return QPOutcome(np.asarray(x, dtype=np.float64), z, iterations, found, f"exitflag {exitflag}")
