"""The recursion's activation rules on small worked cases (docs/solvers.md, "RecursiveSolver").

``"tangent_cone"`` (default, Moe et al. 2016) activates a set-based row only while the solution
without it leaves its set and releases it when the solution with it released stays inside;
``"paper"`` activates every violated row and keeps it. Both activate consistent rows only, use
relative tolerances, and report ``"suboptimal"`` rather than ``"optimal"`` when a row is left
outside its set with freedom to move.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_solvers_equality import random_pairs, solver

from tpqp.levels import Level
from tpqp.solvers import HQPSolver, RecursiveSolver, SolverSettingsError

INF = np.inf
TANGENT = RecursiveSolver()
PAPER = RecursiveSolver(activation="paper")
HQP = HQPSolver()


def solve_all(levels: list[Level]) -> dict[str, np.ndarray]:
    return {
        name: s.solve(levels).dq
        for name, s in (("tangent", TANGENT), ("paper", PAPER), ("hqp", HQP))
    }


def test_corner_both_walls_bind() -> None:
    """Walls x <= 1 and y <= 1, a task pulling to (2, 3): every rule stops in the corner."""
    walls = Level(np.eye(2), [-INF, -INF], [1.0, 1.0], name="walls")
    task = Level.equality(np.eye(2), [2.0, 3.0], name="task")
    for name, dq in solve_all([walls, task]).items():
        np.testing.assert_allclose(dq, [1.0, 1.0], atol=1e-7, err_msg=name)


def test_walls_of_two_levels_both_bind_under_every_rule() -> None:
    """Wall x <= 1 in level 0, wall y <= 1 in level 1, a task pulling to (2, 3): the first
    prediction leaves both sets, and each row is activated in its own level, so every rule
    stops in the corner. (The paper's rule once gave both rows the first row's level, where
    the deeper one belongs to no block and was never enforced: (1, 3), "suboptimal".)"""
    wall_x = Level(np.array([[1.0, 0.0]]), [-INF], [1.0], name="wall_x")
    wall_y = Level(np.array([[0.0, 1.0]]), [-INF], [1.0], name="wall_y")
    task = Level.equality(np.eye(2), [2.0, 3.0], name="task")
    for name, dq in solve_all([wall_x, wall_y, task]).items():
        np.testing.assert_allclose(dq, [1.0, 1.0], atol=1e-7, err_msg=name)
    result = PAPER.solve([wall_x, wall_y, task])
    assert result.status == "optimal", result.message
    assert [level.active.tolist() for level in result.levels[:2]] == [[True], [True]]


def test_corner_releases_the_row_the_other_makes_redundant() -> None:
    """x <= 1 and x + y <= 2.5, task (2, 1): both rows leave their sets at the first prediction.
    The tangent-cone rule releases x + y <= 2.5 (with x held at 1 the task keeps it inside at
    (1, 1), the QP optimum); the paper's rule keeps both at their borders: (1, 1.5)."""
    sets = Level(np.array([[1.0, 0.0], [1.0, 1.0]]), [-INF, -INF], [1.0, 2.5], name="sets")
    task = Level.equality(np.eye(2), [2.0, 1.0], name="task")
    tangent = TANGENT.solve([sets, task])
    np.testing.assert_allclose(tangent.dq, [1.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(tangent.dq, HQP.solve([sets, task]).dq, atol=1e-7)
    np.testing.assert_array_equal(tangent.levels[0].active, [True, False])
    np.testing.assert_allclose(PAPER.solve([sets, task]).dq, [1.0, 1.5], atol=1e-9)


@pytest.mark.parametrize("angle_deg", [10.0, 30.0, 60.0, 85.0])
def test_wall_approached_at_an_angle_slides_along_it(angle_deg: float) -> None:
    """A wall n . dq <= 0 hit at an angle by a task pulling along x: the tool slides along the
    wall (the projection of the pull on it), with both rules and the QP."""
    angle = np.radians(angle_deg)
    normal = np.array([[np.cos(angle), np.sin(angle)]])
    wall = Level(normal, [-INF], [0.0], name="wall")
    task = Level.equality(np.eye(2), [1.0, 0.0], name="task")
    pull = np.array([1.0, 0.0])
    expected = pull - normal[0] * (normal[0] @ pull)
    for name, dq in solve_all([wall, task]).items():
        np.testing.assert_allclose(dq, expected, atol=1e-7, err_msg=name)


def test_row_held_at_the_border_is_released_when_the_task_pulls_away() -> None:
    """A distance row dq1 >= 0 that the task approached and pulled away from: a velocity box
    row at the top that a lower task does not need at its bound is released (tangent cone),
    so the lower level moving away from the wall keeps its freedom."""
    box = Level(np.eye(2), [-1.0, -1.0], [1.0, 1.0], name="box")
    wall = Level(np.array([[1.0, 0.0]]), [0.0], [INF], name="wall")
    # the first prediction (3, -3) leaves both box rows; held by the task, the wall row holds
    task = Level.equality(np.array([[1.0, -1.0]]), [6.0], name="task")
    posture = Level.equality(np.eye(2), [0.5, -3.0], name="posture")
    levels = [box, wall, task, posture]
    tangent = TANGENT.solve(levels)
    hqp = HQP.solve(levels)
    assert tangent.success and tangent.levels[0].satisfied and tangent.levels[1].satisfied
    np.testing.assert_allclose(tangent.dq, hqp.dq, atol=1e-7)
    np.testing.assert_allclose(tangent.residuals, hqp.residuals, atol=1e-7)


# -- issue 11: a feasible first level is kept, whatever the scale ------------------------------
def test_parallel_rows_activate_the_tighter_one() -> None:
    """x + y <= 1 and the looser copy 2x + 2y <= 3 (linearly dependent rows): activating both
    as equalities gave the least-squares compromise x + y = 1.4, outside the first set."""
    rows = Level(np.array([[1.0, 1.0], [2.0, 2.0]]), [-INF, -INF], [1.0, 3.0], name="rows")
    task = Level.equality(np.eye(2), [2.0, 0.0], name="task")
    for rule in (TANGENT, PAPER):
        result = rule.solve([rows, task])
        assert result.success and result.levels[0].satisfied, rule.name
        np.testing.assert_allclose(result.dq, [1.5, -0.5], atol=1e-9, err_msg=rule.name)


@pytest.mark.parametrize("scale", [1e-6, 1.0, 5e6])
def test_scaled_rows_give_the_same_dq(scale: float) -> None:
    """Rows scaled by up to 5e6 (bounds with them): the same dq as unscaled, to 1e-9."""
    rng = np.random.default_rng(5)
    A = rng.standard_normal((4, 8))
    center = rng.standard_normal(8)
    sets = Level(A[:3], A[:3] @ center - 0.3, A[:3] @ center + 0.2, name="sets")
    redundant = Level(np.vstack((A[3], 2.0 * A[3])), [-INF, -INF], [0.1, 0.5], name="copy")
    task = Level.equality(rng.standard_normal((6, 8)), 3.0 * rng.standard_normal(6), name="task")
    posture = Level.equality(np.eye(8), rng.standard_normal(8), name="posture")

    def scaled(level: Level) -> Level:
        return Level(level.A * scale, level.lower * scale, level.upper * scale, name=level.name)

    for rule in (TANGENT, PAPER):
        reference = rule.solve([sets, redundant, task, posture])
        result = rule.solve([scaled(sets), scaled(redundant), scaled(task), posture])
        np.testing.assert_allclose(result.dq, reference.dq, atol=1e-9, err_msg=rule.name)
        assert result.status == reference.status


def rank_deficient_set_level(rng: np.random.Generator, kind: str) -> Level:
    """6 rows of rank 3 at n = 8 around a feasible point: box (two-sided) or one-sided rows."""
    A = rng.standard_normal((6, 3)) @ rng.standard_normal((3, 8))
    value = A @ rng.standard_normal(8)
    lower = value - rng.uniform(0.0, 0.5, 6)
    upper = value + rng.uniform(0.0, 0.5, 6)
    if kind == "one-sided":
        lower[:] = -INF
    return Level(A, lower, upper, name=kind)


@pytest.mark.parametrize("kind", ["box", "one-sided"])
def test_rank_deficient_feasible_first_level_is_met_or_flagged(kind: str) -> None:
    """Over 60 random rank-deficient feasible first levels above a 6-D task and a posture, the
    default recursion meets every one (to 1e-6). Its greedy activation alone met 56 of 60
    two-sided (box) and 59 of 60 one-sided ones; the exact active set of a stranded level
    (and the last-resort projection) does the rest. The paper's rule is not held to this."""
    rng = np.random.default_rng(11 if kind == "box" else 12)
    for index in range(60):
        top = rank_deficient_set_level(rng, kind)
        task = Level.equality(rng.standard_normal((6, 8)), 3 * rng.standard_normal(6))
        posture = Level.equality(np.eye(8), rng.standard_normal(8))
        result = TANGENT.solve([top, task, posture])
        assert np.isfinite(result.dq).all()
        assert result.levels[0].residual <= 1e-6, (index, result.message)
        assert result.status in ("optimal", "suboptimal"), result.message


def test_equality_stacks_are_the_same_under_both_rules() -> None:
    for seed in range(30):
        pairs = random_pairs(seed)
        levels = [Level.equality(A, b) for A, b in pairs]
        tangent, paper = TANGENT.solve(levels), PAPER.solve(levels)
        np.testing.assert_array_equal(tangent.dq, paper.dq)
        np.testing.assert_array_equal(tangent.dq, solver("recursive").solve(levels).dq)
        assert tangent.iterations == paper.iterations == 1


def test_unknown_activation_is_refused() -> None:
    with pytest.raises(SolverSettingsError, match="activation"):
        RecursiveSolver(activation="icat")
    assert RecursiveSolver().activation == "tangent_cone"
    assert PAPER.name == "recursive[paper]" and TANGENT.name == "recursive"


def test_make_solver_passes_the_activation() -> None:
    from tpqp.solvers import make_solver

    paper = make_solver("recursive", activation="paper")
    assert isinstance(paper, RecursiveSolver) and paper.activation == "paper"
    assert make_solver("recursive").activation == "tangent_cone"


def test_velocity_limits_auto_scales_only_for_the_paper_rule() -> None:
    """The tangent-cone rule releases box rows it does not need, like the HQP, so it gets the
    velocity box as rows; the paper's rule, which keeps them, gets uniform scaling."""
    from tpqp.controller import _velocity_mode

    assert _velocity_mode("auto", TANGENT) == "level"
    assert _velocity_mode("auto", HQP) == "level"
    assert _velocity_mode("auto", PAPER) == "scale"
    assert _velocity_mode("scale", TANGENT) == "scale"


def box_task_posture(rng: np.random.Generator) -> list[Level]:
    """A velocity box (random half-widths 0.2-1), a 6-D task and a posture at n = 8."""
    n = 8
    box = Level(np.eye(n), -rng.uniform(0.2, 1.0, n), rng.uniform(0.2, 1.0, n), name="box")
    task = Level.equality(rng.standard_normal((6, n)), 3 * rng.standard_normal(6), name="task")
    posture = Level.equality(np.eye(n), rng.standard_normal(n), name="posture")
    return [box, task, posture]


def test_box_rows_are_swapped_to_the_lexicographic_optimum() -> None:
    """A velocity box under a task that exceeds it: which box rows to hold is a combination the
    tangent-cone trial (one row at a time) cannot always find. Letting go of held rows whose
    multiplier has the wrong sign gives the HQP's residuals on every one of 100 random stacks
    (measured on 300: 36 worse without it, 284 with the paper's rule)."""
    from tpqp.solvers import HQPSolver

    rng = np.random.default_rng(5)
    hqp = HQPSolver()
    for index in range(100):
        levels = box_task_posture(rng)
        result = TANGENT.solve(levels)
        reference = hqp.solve(levels)
        assert result.status == "optimal", (index, result.message)
        np.testing.assert_allclose(
            result.residuals, reference.residuals, rtol=1e-6, atol=1e-6, err_msg=str(index)
        )
