"""Random 8-column stacks for the solver fuzz tests and ``benchmarks/fuzz_solvers.py``.

One generator, driven by a :class:`numpy.random.Generator`, serves both the property-based tests
(hypothesis draws the seed) and the seeded benchmark script. A stack has 2 to 5 levels of
equality, box, one-sided or mixed rows, some rank-deficient, nearly parallel or infeasible.
"Moderate" stacks keep magnitudes in 1e-2..1e2 without row scaling; the others scale rows by
1e-8..1e6. ``first_feasible`` tells whether the first level has a point inside every row by
construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tpqp.levels import Level

N_COLUMNS = 8
KINDS = ("equality", "box", "one_sided", "mixed")
STRUCTURES = ("plain", "rank_deficient", "nearly_parallel", "infeasible")


@dataclass(frozen=True)
class FuzzStack:
    """A random stack and how it was built."""

    levels: list[Level]
    moderate: bool
    first_feasible: bool
    kinds: tuple[str, ...]
    structures: tuple[str, ...]


def _rows(rng: np.random.Generator, m: int, structure: str, scale: float) -> np.ndarray:
    if structure == "rank_deficient" and m > 1:
        rank = int(rng.integers(1, min(m, N_COLUMNS)))
        A = rng.standard_normal((m, rank)) @ rng.standard_normal((rank, N_COLUMNS)) / np.sqrt(rank)
    elif structure == "nearly_parallel" and m > 1:
        base = rng.standard_normal(N_COLUMNS)
        A = base + 10.0 ** rng.uniform(-9, -4) * rng.standard_normal((m, N_COLUMNS))
    else:
        A = rng.standard_normal((m, N_COLUMNS))
    return scale * A


def random_level(
    rng: np.random.Generator, *, moderate: bool, kind: str, structure: str, name: str
) -> tuple[Level, bool]:
    """One level and whether it is feasible by construction."""
    m = int(rng.integers(1, 13))
    scale = 10.0 ** rng.uniform(-2, 2)
    A = _rows(rng, m, structure, scale)
    center = 10.0 ** rng.uniform(-2, 1) * rng.standard_normal(N_COLUMNS)
    value = A @ center
    width = np.abs(value).max(initial=0.0) + scale
    half = rng.uniform(0.01, 1.0, m) * width
    feasible = True
    if kind == "equality":
        lower = upper = value.copy()
        if structure == "infeasible" or rng.random() < 0.3:
            lower = upper = value + width * rng.standard_normal(m)
            feasible = m <= N_COLUMNS and structure == "plain"
    else:
        lower, upper = value - half, value + half
        if kind == "one_sided":
            open_upper = rng.random(m) < 0.5
            lower[~open_upper] = -np.inf
            upper[open_upper] = np.inf
        elif kind == "mixed":
            choice = rng.integers(0, 4, m)  # equality, box, no lower, no upper
            lower[choice == 0] = upper[choice == 0] = value[choice == 0]
            lower[choice == 2] = -np.inf
            upper[choice == 3] = np.inf
        if structure == "infeasible" and m > 1:
            # the first row twice with disjoint bounds: no point meets both
            A[1] = A[0]
            lower[0], upper[0] = value[0] - 2.0 * half[0], value[0] - half[0]
            lower[1], upper[1] = value[0] + half[0], value[0] + 2.0 * half[0]
            feasible = False
    if not moderate:
        row_scale = 10.0 ** rng.uniform(-8, 6, m)
        A = A * row_scale[:, None]
        with np.errstate(invalid="ignore"):
            lower = lower * row_scale
            upper = upper * row_scale
    if kind == "equality":
        return Level.equality(A, lower, name=name), feasible
    return Level(A, lower, upper, name=name), feasible


def random_stack(
    rng: np.random.Generator, moderate: bool | None = None, exclude: tuple[str, ...] = ()
) -> FuzzStack:
    """A random stack of 2-5 levels (moderate or not: half each when None); structures in
    ``exclude`` are replaced by ``"plain"``."""
    if moderate is None:
        moderate = bool(rng.random() < 0.5)
    count = int(rng.integers(2, 6))
    levels, kinds, structures = [], [], []
    first_feasible = False
    for index in range(count):
        kind = KINDS[int(rng.integers(len(KINDS)))]
        structure = STRUCTURES[int(rng.choice(4, p=[0.4, 0.25, 0.2, 0.15]))]
        if structure in exclude:
            structure = "plain"
        level, feasible = random_level(
            rng, moderate=moderate, kind=kind, structure=structure, name=f"{kind}{index}"
        )
        if index == 0:
            first_feasible = feasible
        levels.append(level)
        kinds.append(kind)
        structures.append(structure)
    return FuzzStack(levels, moderate, first_feasible, tuple(kinds), tuple(structures))


def stack_from_seed(
    seed: int, moderate: bool | None = None, exclude: tuple[str, ...] = ()
) -> FuzzStack:
    """:func:`random_stack` of ``numpy.random.default_rng(seed)``."""
    return random_stack(np.random.default_rng(seed), moderate, exclude)


def first_level_violated(stack: FuzzStack, dq: np.ndarray, tolerance: float = 1e-6) -> bool:
    """A feasible first level left by more than ``tolerance``, absolute and relative (to the
    level's row norms times ``|dq|`` and its finite bounds)."""
    if not stack.first_feasible:
        return False
    level = stack.levels[0]
    residual = float(np.linalg.norm(level.violation(dq)))
    bounds = np.concatenate((level.lower, level.upper))
    size = float(np.abs(bounds[np.isfinite(bounds)]).max(initial=0.0))
    size = max(size, float(np.linalg.norm(level.A, axis=1).max()) * float(np.linalg.norm(dq)))
    return residual > tolerance and residual > tolerance * size
