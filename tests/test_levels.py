"""Tests of tpqp.levels: construction, masks, violation, validation errors."""

from __future__ import annotations

import numpy as np
import pytest

from tpqp.errors import LevelError
from tpqp.jit import JIT_DISABLED
from tpqp.level_kernels import stacked_rows
from tpqp.levels import Level, check_levels

INF = np.inf


def make_level() -> Level:
    A = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 1.0]])
    return Level(A, [1.0, -INF, -2.0], [1.0, 0.5, 2.0], name="mixed")


def test_masks_and_shape() -> None:
    level = make_level()
    assert (level.m, level.n) == (3, 3)
    np.testing.assert_array_equal(level.equality_mask, [True, False, False])
    np.testing.assert_array_equal(level.inequality_mask, [False, True, True])
    assert not level.is_equality
    assert Level.equality(np.eye(2), [1.0, 2.0]).is_equality


def test_arrays_are_read_only_float64_copies() -> None:
    A = np.eye(2, dtype=np.int64)
    b = np.array([1, 2])
    level = Level.equality(A, b, name="copy")
    A[0, 0] = 5
    b[0] = 7
    assert level.A.dtype == np.float64 and level.A[0, 0] == 1.0
    assert level.lower[0] == 1.0 and level.upper[0] == 1.0
    for array in (level.A, level.lower, level.upper, level.equality_mask):
        with pytest.raises(ValueError):
            array[0] = 3  # type: ignore[index]
    with pytest.raises(AttributeError):
        level.name = "other"  # type: ignore[misc]


def test_violation_signed() -> None:
    level = make_level()
    # A dq = (2, 1, 3): row 0 above its target by 1, row 1 above 0.5 by 0.5, row 2 above 2 by 1
    np.testing.assert_allclose(level.violation([2.0, 1.0, 0.0]), [1.0, 0.5, 1.0 - 0.0])
    # A dq = (0, -5, -6): row 0 below 1 by 1, row 1 inside (no lower bound), row 2 below -2 by 4
    np.testing.assert_allclose(level.violation([0.0, -5.0, -1.0]), [-1.0, 0.0, -4.0])
    np.testing.assert_allclose(level.violation([1.0, 0.0, 0.0]), [0.0, 0.0, 0.0])


def test_violation_matches_distance_to_interval_brute_force() -> None:
    rng = np.random.default_rng(3)
    A = rng.standard_normal((20, 4))
    lower = rng.uniform(-1.0, 0.0, 20)
    upper = lower + rng.uniform(0.0, 1.0, 20)
    level = Level(A, lower, upper)
    for _ in range(20):
        dq = rng.standard_normal(4)
        value = A @ dq
        expected = np.array(
            [
                a - lo if a < lo else (a - up if a > up else 0.0)
                for a, lo, up in zip(value, lower, upper, strict=True)
            ]
        )
        np.testing.assert_allclose(level.violation(dq), expected, atol=1e-14)


def test_empty_level() -> None:
    level = Level(np.zeros((0, 5)), np.zeros(0), np.zeros(0), name="empty")
    assert (level.m, level.n) == (0, 5)
    assert level.is_equality
    assert level.violation(np.ones(5)).shape == (0,)
    shared = Level.empty(5, "empty")
    assert (shared.m, shared.n, shared.name) == (0, 5, "empty")
    assert Level.empty(5, "empty") is shared  # immutable: built once, shared
    assert Level.empty(6, "empty") is not shared and Level.empty(5, "other").name == "other"


@pytest.mark.parametrize(
    ("A", "lower", "upper", "fragment"),
    [
        (np.ones(3), np.ones(1), np.ones(1), "2-D"),
        (np.ones((2, 3)), np.ones(3), np.ones(2), "lower must have shape (2,)"),
        (np.ones((2, 3)), np.ones(2), np.ones((2, 1)), "upper must have shape (2,)"),
        (np.array([[1.0, np.nan]]), [0.0], [1.0], "NaN in row 0"),
        (np.array([[1.0, 0.0], [1.0, np.inf]]), [0.0, 0.0], [1.0, 1.0], "inf in row 1"),
        (np.eye(2), [0.0, np.nan], [1.0, 1.0], "lower is NaN in row 1"),
        (np.eye(2), [0.0, 0.0], [np.nan, 1.0], "upper is NaN in row 0"),
        (np.eye(2), [0.0, 2.0], [1.0, 1.0], "row 1 has lower 2.0 > upper 1.0"),
        (np.eye(2), [0.0, INF], [1.0, INF], "equality row 1 has an infinite target"),
        (np.eye(2), [-INF, 0.0], [-INF, 1.0], "equality row 0 has an infinite target"),
    ],
)
def test_invalid_levels_raise_naming_level_and_row(
    A: np.ndarray, lower: np.ndarray, upper: np.ndarray, fragment: str
) -> None:
    with pytest.raises(LevelError, match="'bad'") as info:
        Level(A, lower, upper, name="bad")
    assert fragment in str(info.value)


def test_equality_with_infinite_target_rejected() -> None:
    with pytest.raises(LevelError, match="infinite target"):
        Level.equality(np.eye(2), [1.0, np.inf], name="task")


def test_inf_bounds_allowed_on_open_side() -> None:
    level = Level(np.eye(2), [-INF, 0.0], [1.0, INF])
    np.testing.assert_allclose(level.violation([3.0, -2.0]), [2.0, -2.0])


def test_violation_wrong_size() -> None:
    with pytest.raises(LevelError, match=r"dq must have shape \(3,\)"):
        make_level().violation(np.zeros(4))


def test_check_levels() -> None:
    assert check_levels([make_level(), Level.equality(np.ones((1, 3)), [0.0])]) == 3
    with pytest.raises(LevelError, match=r"level 1 \('wide'\) has n = 4"):
        check_levels([make_level(), Level.equality(np.ones((1, 4)), [0.0], name="wide")])
    with pytest.raises(LevelError, match="no levels"):
        check_levels([])
    with pytest.raises(LevelError, match="not a Level"):
        check_levels([make_level(), np.eye(3)])


def random_level(rng: np.random.Generator, m: int, n: int, name: str) -> Level:
    A = rng.normal(size=(m, n))
    lower = rng.normal(size=m)
    upper = lower + rng.uniform(0.0, 1.0, size=m) * rng.integers(0, 2, size=m)
    lower[rng.uniform(size=m) < 0.2] = -INF
    return Level(A, lower, upper, name)


def test_stack_equals_the_validating_constructor_on_stacked_rows() -> None:
    rng = np.random.default_rng(0)
    parts = [random_level(rng, m, 5, f"part{m}") for m in (3, 0, 4, 1)]
    stacked = Level.stack(parts, "joined")
    expected = Level(
        np.vstack([p.A for p in parts]),
        np.concatenate([p.lower for p in parts]),
        np.concatenate([p.upper for p in parts]),
        "joined",
    )
    assert (stacked.name, stacked.m, stacked.n) == ("joined", 8, 5)
    for field in ("A", "lower", "upper", "equality_mask"):
        np.testing.assert_array_equal(getattr(stacked, field), getattr(expected, field))
        assert not getattr(stacked, field).flags.writeable
    single = Level.stack(parts[:1], "alone")
    assert single.name == "alone" and single.A is parts[0].A  # shared, not copied


@pytest.mark.parametrize(("first", "second"), [(3, 4), (0, 2), (5, 0), (8, 1)])
def test_two_parts_stack_in_one_call_as_concatenate_would(first: int, second: int) -> None:
    """Two parts go through level_kernels.stacked_rows: the bytes of np.concatenate, fresh
    read-only arrays, compiled and plain Python alike."""
    rng = np.random.default_rng(first * 10 + second)
    parts = [random_level(rng, first, 6, "a"), random_level(rng, second, 6, "b")]
    stacked = Level.stack(parts, "two")
    for field in ("A", "lower", "upper", "equality_mask"):
        expected = np.concatenate([getattr(p, field) for p in parts])
        array = getattr(stacked, field)
        assert array.dtype == expected.dtype and array.shape == expected.shape
        assert array.tobytes() == expected.tobytes()
        assert not array.flags.writeable and array.flags.c_contiguous
        assert not any(np.shares_memory(array, getattr(p, field)) for p in parts)
    plain = stacked_rows if JIT_DISABLED else stacked_rows.py_func
    arrays = [getattr(p, f) for p in parts for f in ("A", "lower", "upper", "equality_mask")]
    for compiled, reference in zip(stacked_rows(*arrays), plain(*arrays), strict=True):
        assert compiled.tobytes() == reference.tobytes()


def test_stack_rejects_bad_parts() -> None:
    level = make_level()
    with pytest.raises(LevelError, match="nothing to stack"):
        Level.stack([], "joined")
    with pytest.raises(LevelError, match="part 1 .* n = 2 columns"):
        Level.stack([level, Level(np.zeros((1, 2)), [0.0], [1.0])], "joined")
    with pytest.raises(LevelError, match="part 0 is a ndarray"):
        Level.stack([np.zeros((1, 3))], "joined")  # type: ignore[list-item]
    with pytest.raises(LevelError, match="name must be a string"):
        Level.stack([level], 3)  # type: ignore[arg-type]


def test_from_finite_rows_equals_the_constructor_and_shares_fresh_bounds() -> None:
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 3))
    lower = rng.normal(size=4)
    upper = lower + 0.5
    level = Level.from_finite_rows(A, lower, upper, "task", fresh=True)
    expected = Level(A, lower, upper, "task")
    for field in ("A", "lower", "upper", "equality_mask"):
        np.testing.assert_array_equal(getattr(level, field), getattr(expected, field))
        assert not getattr(level, field).flags.writeable
    assert level.lower is lower and level.upper is upper  # fresh: frozen in place
    assert level.A is not A and A.flags.writeable  # the caller's matrix is copied
    target = rng.normal(size=4)
    equality = Level.from_finite_rows(A, target, target, "eq")
    assert equality.is_equality and equality.lower is equality.upper
    checked = Level.from_finite_rows(A, lower.copy(), upper.copy(), "task", matrix_checked=True)
    np.testing.assert_array_equal(checked.A, expected.A)
    with pytest.raises(LevelError, match="row 1 has lower"):  # the bounds are still checked
        Level.from_finite_rows(
            A[:2], np.array([0.0, 2.0]), np.array([1.0, 1.0]), matrix_checked=True
        )


@pytest.mark.parametrize(
    ("A", "lower", "upper", "match"),
    [
        (np.array([[1.0, np.nan]]), np.zeros(1), np.ones(1), "A has NaN in row 0"),
        (np.array([[1.0, 0.0], [0.0, np.inf]]), np.zeros(2), np.ones(2), "A has inf in row 1"),
        (np.eye(2), np.array([0.0, 2.0]), np.array([1.0, 1.0]), "row 1 has lower 2.0 > upper"),
        (np.eye(2), np.array([0.0, np.nan]), np.ones(2), "lower is NaN in row 1"),
        (np.eye(2), np.zeros(3), np.ones(3), r"lower must have shape \(2,\)"),
        (np.ones(3), np.zeros(3), np.ones(3), "A must be 2-D"),
        ([[1.0, "a"]], np.zeros(1), np.ones(1), "not a rectangular array of numbers"),
    ],
)
def test_from_finite_rows_rejects_what_the_constructor_rejects(
    A: object, lower: np.ndarray, upper: np.ndarray, match: str
) -> None:
    with pytest.raises(LevelError, match=match):
        Level.from_finite_rows(A, lower, upper, "task")  # type: ignore[arg-type]


def test_from_finite_rows_infinite_equality_target() -> None:
    target = np.array([1.0, np.inf])
    with pytest.raises(LevelError, match="infinite target"):
        Level.from_finite_rows(np.eye(2), target, target, "task")
