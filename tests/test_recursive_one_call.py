"""A recursion solve is one compiled call; a failed SVD in it is still named by its pass.

``RecursiveSolver.solve`` makes the first pass and the activation search in one call of
``recursion_search.activation_search`` (``first_pass=True``). When LAPACK fails inside it, the
solve names the pass as the two calls it fuses did: pass 1 when the first pass fails (the
velocity is then zero), pass 2 when the search does (the velocity is what the search had
reached). LAPACK does not fail on these stacks, so the failures are injected.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from tpqp.levels import Level
from tpqp.solvers import RecursiveSolver
from tpqp.solvers import recursive as recursive_module


def stack() -> list[Level]:
    rng = np.random.default_rng(3)
    n = 6
    return [
        Level(np.eye(n), -0.2 * np.ones(n), 0.2 * np.ones(n), name="box"),
        Level.equality(rng.normal(size=(3, n)), 3.0 * rng.normal(size=3), name="task"),
        Level.equality(np.eye(n), rng.normal(size=n), name="posture"),
    ]


def failing_search(run_first: bool) -> types.SimpleNamespace:
    """The search module with an ``activation_search`` that raises LinAlgError, after a
    whole real search when ``run_first``."""
    real = recursive_module._search()  # (before it is patched)

    def activation_search(*args: object) -> object:
        if run_first:
            real.activation_search(*args)
        raise np.linalg.LinAlgError("SVD did not converge")

    names = {name: getattr(real, name) for name in dir(real) if name.startswith("SEARCH_")}
    return types.SimpleNamespace(activation_search=activation_search, **names)


def test_a_failure_in_the_search_names_pass_2(monkeypatch: pytest.MonkeyPatch) -> None:
    levels = stack()
    solved = RecursiveSolver().solve(levels)
    assert solved.success and solved.iterations > 1
    search = failing_search(run_first=True)
    monkeypatch.setattr(recursive_module, "_search", lambda: search)
    result = RecursiveSolver().solve(levels)
    assert result.status == "failed"
    assert result.message == "SVD failed in pass 2: SVD did not converge"
    np.testing.assert_array_equal(result.dq, solved.dq)  # where the search had got to


def test_a_failure_in_the_first_pass_names_pass_1(monkeypatch: pytest.MonkeyPatch) -> None:
    def recurse_levels(*args: object) -> object:
        raise np.linalg.LinAlgError("SVD did not converge")

    search = failing_search(run_first=False)
    monkeypatch.setattr(recursive_module, "_search", lambda: search)
    kernels = types.SimpleNamespace(recurse_levels=recurse_levels)
    monkeypatch.setattr(recursive_module, "_kernels", lambda: kernels)
    result = RecursiveSolver().solve(stack())
    assert result.status == "failed"
    assert result.message == "SVD failed in pass 1: SVD did not converge"
    np.testing.assert_array_equal(result.dq, np.zeros(6))
