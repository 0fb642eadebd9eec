"""Test-session hooks shared by every test module."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Run the tests marked ``slow`` first (a stable sort keeps every other order), so that with
    ``pytest -n 2`` the long mission runs start at once and the other worker takes the many short
    tests meanwhile, instead of one long test running alone at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
