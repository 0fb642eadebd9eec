"""The recursion's passes are bounded by its rows, and a solve stopped by the cap says so.

``RecursiveSolver`` caps the passes of its activation search at ``max_passes`` (by default
``5 m_inequality + 1`` for ``"tangent_cone"`` and ``3 m_inequality + 1`` for ``"paper"``); the
exchanges, the settling of dependent rows and the repair of a stranded level add a fixed
number per level (:func:`tpqp.solvers.recursive.iteration_bound`). These tests hold every
solve of random stacks to that bound, with the default cap and with caps too small for the
search, and check that a capped solve reports it in its status and message.
"""

from __future__ import annotations

import numpy as np
import pytest
from fuzz_stacks import stack_from_seed

from tpqp.levels import Level
from tpqp.solvers import RecursiveSolver
from tpqp.solvers.recursive import iteration_bound

ACTIVATIONS = ["tangent_cone", "paper"]


def default_cap(levels: list[Level], activation: str) -> int:
    m_inequality = sum(int((~level.equality_mask).sum()) for level in levels)
    return (5 if activation == "tangent_cone" else 3) * m_inequality + 1


def box_stack(seed: int, n: int = 6) -> list[Level]:
    """Box rows and walls that a task and a posture push out: activations, held rows,
    releases and letting go (many passes per solve)."""
    rng = np.random.default_rng(seed)
    return [
        Level(np.eye(n), -0.2 * np.ones(n), 0.2 * np.ones(n), name="box"),
        Level(rng.normal(size=(6, n)), -rng.uniform(0, 0.5, 6), np.full(6, np.inf), name="walls"),
        Level.equality(rng.normal(size=(3, n)), 3.0 * rng.normal(size=3), name="task"),
        Level.equality(np.eye(n), rng.normal(size=n), name="posture"),
    ]


def stacks() -> list[list[Level]]:
    return [stack_from_seed(seed).levels for seed in range(150)] + [
        box_stack(seed) for seed in range(30)
    ]


@pytest.mark.parametrize("activation", ACTIVATIONS)
def test_passes_stay_within_the_bound_of_the_rows(activation: str) -> None:
    solver = RecursiveSolver(activation=activation)
    most = 0
    for index, levels in enumerate(stacks()):
        result = solver.solve(levels)
        bound = iteration_bound(default_cap(levels, activation), len(levels))
        assert 1 <= result.iterations <= bound, index
        most = max(most, result.iterations)
    assert most >= 6  # the stacks exercise the search, not only single passes


@pytest.mark.parametrize("activation", ACTIVATIONS)
@pytest.mark.parametrize("cap", [1, 2, 3, 4])
def test_a_small_cap_bounds_the_passes_and_is_reported(activation: str, cap: int) -> None:
    """(The paper's rule needs at most 5 passes on these stacks: 4 is the largest cap that
    some of them meet; the tangent-cone rule meets 5 on most.)"""
    solver = RecursiveSolver(activation=activation, max_passes=cap)
    capped = 0
    for index, levels in enumerate(stacks()[::3]):
        result = solver.solve(levels)
        assert 1 <= result.iterations <= iteration_bound(cap, len(levels)), index
        if "max_passes" in result.message:
            capped += 1
            assert f"max_passes = {cap} reached" in result.message, index
            # the paper's rule fails; the tangent-cone rule projects on the leading sets and
            # says so (or fails when not even the first level's sets have a common point)
            expected = ("failed",) if activation == "paper" else ("suboptimal", "failed")
            assert result.status in expected, index
    assert capped > 0  # the cap was met by some of them


def test_the_default_cap_grows_with_the_set_based_rows() -> None:
    """A stack with more set-based rows gets a larger cap: the bound is the rows', not a
    constant (the same box stack with the walls repeated)."""
    levels = box_stack(0)
    walls = levels[1]
    doubled = Level(
        np.vstack([walls.A, walls.A]),
        np.concatenate([walls.lower, walls.lower]),
        np.concatenate([walls.upper, walls.upper]),
        name="walls",
    )
    small = default_cap(levels, "tangent_cone")
    large = default_cap([levels[0], doubled, *levels[2:]], "tangent_cone")
    assert large == small + 5 * walls.m
    assert iteration_bound(large, 4) - iteration_bound(small, 4) == 5 * walls.m
