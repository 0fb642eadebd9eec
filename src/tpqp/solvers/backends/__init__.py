"""QP backends of the hierarchical QP: one module per backend behind one function signature.

Every backend solves the dense QP

.. math::

    \\min_x \\; \\tfrac12 x^T H x + g^T x \\quad \\text{s.t.} \\quad l \\le C x \\le u

(:class:`QPProblem`, ``H`` positive semi-definite) within an iteration cap and returns a
:class:`QPOutcome`; it never raises: a breakdown is ``found=False`` with the backend's status.

- :mod:`~tpqp.solvers.backends.proxqp`: ``proxsuite.proxqp.dense`` (the native backend);
- :mod:`~tpqp.solvers.backends.daqp`: DAQP called directly (dual active set, deterministic,
  proximal-point iterations for a singular Hessian): the fallback of the native backend;
- :mod:`~tpqp.solvers.backends.qpsolvers_`: any other installed ``qpsolvers`` backend.
"""

from __future__ import annotations

from dataclasses import dataclass

from tpqp.levels import FloatArray

__all__ = ["QPOutcome", "QPProblem", "QPSettings", "available_backends"]

NATIVE_BACKEND = "proxsuite"
FALLBACK_BACKEND = "daqp"


@dataclass
class QPProblem:
    """Dense QP: ``min 0.5 x^T H x + g^T x`` subject to ``lower <= C x <= upper``."""

    H: FloatArray
    g: FloatArray
    C: FloatArray
    lower: FloatArray
    upper: FloatArray


@dataclass(frozen=True)
class QPSettings:
    """Accuracy asked of a backend (where it has such a setting).

    Attributes:
        eps_abs: Absolute primal / dual accuracy.
        duality_gap: Absolute duality-gap tolerance (ProxQP).
        max_iter: Iteration cap of this one solve.
        regularization: Proximal weight for backends that need a strictly convex Hessian.
    """

    eps_abs: float
    duality_gap: float
    max_iter: int
    regularization: float = 1e-6


@dataclass
class QPOutcome:
    """What a backend returned: ``x``, the multipliers ``z`` of the ``C`` rows (positive on an
    upper bound), iterations spent, whether a solution was found and the backend's status."""

    x: FloatArray
    z: FloatArray
    iterations: int
    found: bool
    status: str


def available_backends() -> list[str]:
    """``"proxsuite"`` then every installed ``qpsolvers`` backend."""
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        return [NATIVE_BACKEND]
    return [NATIVE_BACKEND, *qpsolvers.available_solvers]
