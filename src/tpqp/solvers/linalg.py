"""Small dense linear-algebra helpers for the priority recursion.

The recursion is carried out in null-space coordinates: with :math:`Z_{i-1}` an orthonormal
basis of the null space of every active row above level :math:`i`, the projector of eq. (5) is
:math:`P_{A,i-1} = Z_{i-1} Z_{i-1}^T` and

.. math::

    (J_i P_{A,i-1})^{\\dagger} = Z_{i-1} (J_i Z_{i-1})^{\\dagger},

so one SVD of the small matrix :math:`\\bar J_i = J_i Z_{i-1}` gives both the step and the next
basis :math:`Z_i = Z_{i-1} V_0` (:math:`V_0`: right singular vectors of singular values at or
below the rank tolerance). The projectors are exact; only the step may be damped.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from tpqp.levels import FloatArray

__all__ = [
    "full_svd",
    "null_space_update",
    "numerical_rank",
    "prioritized_step",
    "row_norms",
    "spectral_norm",
]


def full_svd(matrix: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(U, s, Vt)`` of ``matrix`` with square ``U`` and ``Vt`` (``full_matrices=True``).

    The same LAPACK routine as :func:`numpy.linalg.svd` (``dgesdd``) called directly, which
    saves numpy's per-call overhead on the small matrices of a control step; an empty matrix
    or a LAPACK error (e.g. NaN entries) goes through :func:`numpy.linalg.svd`, which raises
    :class:`numpy.linalg.LinAlgError` as before.
    """
    if matrix.size:
        U, s, Vt, info = lapack.dgesdd(matrix, compute_uv=1, full_matrices=1)
        if info == 0:
            return U, s, Vt
    U, s, Vt = np.linalg.svd(matrix, full_matrices=True)
    return U, s, Vt


def numerical_rank(singular_values: FloatArray, tolerance: float) -> int:
    """Number of singular values above ``tolerance`` (absolute); they come sorted descending
    from LAPACK, so the count stops at the first one at or below it (usually the last)."""
    rank = singular_values.size
    values = singular_values.tolist()
    while rank and values[rank - 1] <= tolerance:
        rank -= 1
    return rank


def row_norms(matrix: FloatArray) -> FloatArray:
    """Euclidean norm of every row of ``matrix`` without overflow or underflow of the squares
    (each row is divided by its largest magnitude first; rows scaled from 1e-300 to 1e300)."""
    if matrix.shape[0] == 0 or matrix.shape[1] == 0:
        return np.zeros(matrix.shape[0])
    largest = np.abs(matrix).max(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        if (largest > 0).all():  # the usual case: the same quotients without the mask
            unit = matrix / largest[:, None]
        else:
            unit = np.divide(
                matrix, largest[:, None], out=np.zeros_like(matrix), where=largest[:, None] > 0
            )
    return largest * np.sqrt(np.einsum("ij,ij->i", unit, unit))


def spectral_norm(matrix: FloatArray) -> float:
    """Largest singular value of ``matrix`` (``numpy.linalg.norm(matrix, 2)``), 0 when empty.

    The singular values come from LAPACK ``dgesdd`` without vectors, as in numpy, called
    directly; a LAPACK error goes through :func:`numpy.linalg.norm`.
    """
    if matrix.size == 0:
        return 0.0
    _, s, _, info = lapack.dgesdd(matrix, compute_uv=0)
    if info == 0:
        return float(s.max())
    return float(np.linalg.norm(matrix, 2))


def prioritized_step(
    J: FloatArray,
    error: FloatArray,
    null_basis: FloatArray,
    *,
    damping: float,
    rank_tolerance: float,
) -> tuple[FloatArray, FloatArray]:
    """One level of the Siciliano-Slotine recursion.

    Computes :math:`\\delta = Z (J Z)^{\\dagger} e` (exact pseudo-inverse with an absolute
    singular-value cut-off) or, with damping :math:`\\lambda > 0`,
    :math:`\\delta = Z\\,\\bar J^T(\\bar J \\bar J^T + \\lambda^2 I)^{-1} e`, and the null-space
    basis of the stack extended by ``J``.

    Args:
        J: Active rows of the level, shape ``(k, n)``.
        error: :math:`e = \\dot x - J \\dot q_{i-1}`, shape ``(k,)``.
        null_basis: :math:`Z_{i-1}`, shape ``(n, r)``, orthonormal columns.
        damping: :math:`\\lambda \\ge 0`.
        rank_tolerance: Singular values of :math:`J Z` at or below this are zero.

    Returns:
        ``(delta, next_null_basis)`` of shapes ``(n,)`` and ``(n, r')``.
    """
    n, r = null_basis.shape
    if r == 0 or J.shape[0] == 0:
        return np.zeros(n), null_basis
    projected = J @ null_basis
    U, s, Vt = full_svd(projected)
    rank = numerical_rank(s, rank_tolerance)
    k = s.size
    if damping > 0.0:
        gains = s / (s * s + damping * damping)
        coordinates = Vt[:k].T @ (gains * (U[:, :k].T @ error))
    else:
        coordinates = Vt[:rank].T @ ((U[:, :rank].T @ error) / s[:rank])
    return null_basis @ coordinates, null_basis @ Vt[rank:].T


def null_space_update(J: FloatArray, null_basis: FloatArray, rank_tolerance: float) -> FloatArray:
    """Basis of :math:`\\{Z y : J Z y = 0\\}`: ``Z V_0`` from the SVD of :math:`J Z`.

    Singular values at or below ``rank_tolerance`` (absolute) count as zero, as in
    :func:`prioritized_step`.
    """
    if null_basis.shape[1] == 0 or J.shape[0] == 0:
        return null_basis
    _, s, Vt = full_svd(J @ null_basis)
    rank = numerical_rank(s, rank_tolerance)
    return null_basis @ Vt[rank:].T
