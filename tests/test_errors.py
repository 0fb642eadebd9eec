"""Every error of tpqp has one home, ``tpqp.errors``, and is exported at the top level."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import pkgutil

import pytest

import tpqp
from tpqp import errors


def error_classes() -> list[type[BaseException]]:
    """The exception and warning classes that ``tpqp.errors`` defines."""
    return [
        value
        for value in vars(errors).values()
        if inspect.isclass(value)
        and issubclass(value, (errors.TpqpError, errors.TpqpWarning))
        and value.__module__ == errors.__name__
    ]


def test_errors_module_defines_the_known_classes() -> None:
    names = {cls.__name__ for cls in error_classes()}
    # the walk below is only meaningful if it finds them
    assert {"TpqpError", "ObstacleError", "SphereDefinitionError", "RunFileError"} <= names
    assert {"ViewerError", "RecorderError", "SolverSettingsError"} <= names


@pytest.mark.parametrize("cls", error_classes(), ids=lambda cls: cls.__name__)
def test_every_error_is_exported_from_tpqp(cls: type[BaseException]) -> None:
    assert getattr(tpqp, cls.__name__, None) is cls
    assert cls.__name__ in tpqp.__all__


def test_no_tpqp_error_is_defined_outside_errors_module() -> None:
    """Walk every submodule: a TpqpError subclass found there was defined in ``tpqp.errors``
    (old import paths such as ``tpqp.report.RunFileError`` re-export the same class)."""
    strays = []
    for info in pkgutil.walk_packages(tpqp.__path__, prefix="tpqp."):
        if info.name.endswith("__main__"):
            continue  # importing it runs the CLI
        if info.name.startswith("tpqp.viz") and importlib.util.find_spec("meshcat") is None:
            continue
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if (
                inspect.isclass(value)
                and issubclass(value, errors.TpqpError)
                and value.__module__ != errors.__name__
            ):
                strays.append(f"{info.name}.{name}")
    assert not strays, f"TpqpError subclasses defined outside tpqp.errors: {strays}"


@pytest.mark.parametrize(
    ("module", "name"),
    [
        ("tpqp.obstacles", "ObstacleError"),
        ("tpqp.spheres", "SphereDefinitionError"),
        ("tpqp.report", "RunFileError"),
        ("tpqp.solvers", "SolverSettingsError"),
        ("tpqp.solvers.recursive", "SolverSettingsError"),
        ("tpqp.viz", "ViewerError"),
        ("tpqp.viz", "RecorderError"),
    ],
)
def test_old_import_paths_still_work(module: str, name: str) -> None:
    if module.startswith("tpqp.viz"):
        pytest.importorskip("meshcat")
    assert getattr(importlib.import_module(module), name) is getattr(errors, name)


def test_every_error_derives_from_a_builtin_exception() -> None:
    """Generic handlers (``except ValueError``) keep working: each error has a built-in base
    besides TpqpError."""
    for cls in error_classes():
        if cls is errors.TpqpError or issubclass(cls, Warning):
            continue
        builtins = [base for base in cls.__mro__ if base.__module__ == "builtins"]
        assert set(builtins) - {Exception, BaseException, object}, cls.__name__
