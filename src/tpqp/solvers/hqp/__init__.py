"""Hierarchical QP: a lexicographic cascade of QPs with native inequalities at every level.

Level :math:`k` (rows :math:`l_k \\le A_k \\dot q \\le u_k`) is the QP

.. math::

    \\min_{\\dot q, w} \\; \\|w\\|^2 + \\lambda^2 \\|\\dot q - \\dot q_{k-1}\\|^2
    \\quad \\text{s.t.} \\quad l_k \\le A_k \\dot q + w \\le u_k, \\qquad
    l'_j \\le A_j \\dot q \\le u'_j \\;\\; (j < k),

where :math:`w` is the signed violation (0 for a row inside its set) and every higher level is
kept at its optimum through relaxed bounds :math:`l'_j = \\min(l_j, a_j)`,
:math:`u'_j = \\max(u_j, a_j)`, :math:`a_j = A_j \\dot q_j^*`: a met inequality keeps its bounds,
a violated one cannot get worse, an equality row is fixed at :math:`a_j`. The slacks make every
stage feasible, and the optimal slack is unique, so the cascade does not depend on which
minimiser a backend returns: the lexicographic optimum always exists and is found.

The equality rows fixed so far are eliminated, :math:`\\dot q = \\dot q_{k-1} + Z_{k-1} y` with
:math:`Z_{k-1}` an orthonormal basis of their null space (exact SVD, absolute rank tolerance);
set-based rows whose multiplier is non-zero at a stage's optimum are fixed the same way. With
:math:`\\lambda = 0` one last QP, :math:`\\min \\|\\dot q\\|^2` subject to every level's relaxed
bounds, picks the least-norm lexicographic optimum (unique: the answer does not depend on the
path). With :math:`\\lambda > 0` the per-level regularisation is the damped recursion.

Modules, one seam each:

- :mod:`~tpqp.solvers.hqp.solver`: the stage cascade, the iteration budget and the fallbacks;
- :mod:`~tpqp.solvers.hqp.stage`: the level's rows, the held rows and the stage QP;
- :mod:`~tpqp.solvers.hqp.shortcut`: the closed-form (KKT-certified) active-set stages;
- :mod:`~tpqp.solvers.hqp.kernels`: the closed form's compiled procedures (numba): the plain
  leading stages, a feasible point, one active-set guess;
- :mod:`tpqp.solvers.backends`: the QP backends (ProxQP, DAQP, any qpsolvers backend).
"""

from tpqp.solvers.hqp.solver import HQPSolver

__all__ = ["HQPSolver"]
