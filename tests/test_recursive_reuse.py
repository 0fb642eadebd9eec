"""The compiled activation search and its reuse within a solve give the numbers of the
straightforward Python path.

``RecursiveSolver`` runs its activation search as one compiled kernel
(``recursion_search.activation_search``), which keeps, within one solve, the state of every
activity it has recursed (a release test that restores an activity met before takes its state
instead of a pass). The private switch ``_reference = True`` runs the search as the Python loop
over the step kernels (``_activate_reference``) and recomputes every pass and sets test; both
paths must give the same velocity bitwise, the same status, passes and message, on random
stacks of ``fuzz_stacks.py`` and on stacks whose activations go through held rows and releases.
"""

from __future__ import annotations

import numpy as np
import pytest
from fuzz_stacks import stack_from_seed

from tpqp.levels import Level
from tpqp.solvers import RecursiveSolver
from tpqp.solvers.base import SolveResult

SETTINGS = [
    {"activation": "tangent_cone"},
    {"activation": "paper"},
    {"activation": "tangent_cone", "damping": 0.05},
]


def pair(**settings: object) -> tuple[RecursiveSolver, RecursiveSolver]:
    fast = RecursiveSolver(**settings)  # type: ignore[arg-type]
    reference = RecursiveSolver(**settings)  # type: ignore[arg-type]
    reference._reference = True
    return fast, reference


def assert_same(fast: SolveResult, reference: SolveResult, label: str) -> None:
    assert fast.status == reference.status, label
    assert fast.iterations == reference.iterations, label
    assert fast.message == reference.message, label
    np.testing.assert_array_equal(fast.dq, reference.dq, err_msg=label)
    for a, b in zip(fast.levels, reference.levels, strict=True):
        assert a.residual == b.residual, label


@pytest.mark.parametrize("settings", SETTINGS, ids=lambda s: "-".join(map(str, s.values())))
def test_reuse_matches_reference_on_random_stacks(settings: dict[str, object]) -> None:
    fast, reference = pair(**settings)
    passes = []
    for seed in range(300):
        levels = stack_from_seed(seed).levels
        result = fast.solve(levels)
        assert_same(result, reference.solve(levels), f"seed {seed}")
        passes.append(result.iterations)
    # the stacks exercise activations and release tests, not only single passes
    assert max(passes) >= 4


def test_reuse_matches_reference_with_held_rows() -> None:
    """Box rows of a high level that the lower tasks push out (held rows, releases, stages)."""
    rng = np.random.default_rng(7)
    fast, reference = pair()
    for trial in range(60):
        n = 6
        box = Level(np.eye(n), -0.2 * np.ones(n), 0.2 * np.ones(n), name="box")
        walls = Level(rng.normal(size=(4, n)), -rng.uniform(0, 0.5, 4), np.full(4, np.inf))
        task = Level.equality(rng.normal(size=(3, n)), rng.normal(size=3), name="task")
        rest = Level.equality(np.eye(n), rng.normal(size=n), name="posture")
        levels = [box, walls, task, rest]
        assert_same(fast.solve(levels), reference.solve(levels), f"trial {trial}")
