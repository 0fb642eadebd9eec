"""The package's import graph: no module below the viewers takes part in an import cycle."""

from __future__ import annotations

import pytest

grimp = pytest.importorskip("grimp")


def cycles_of(edges: dict[str, list[str]]) -> list[set[str]]:
    """Strongly connected components of more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            node, child = work.pop()
            if child == 0:
                index[node] = low[node] = len(index)
                stack.append(node)
                on_stack.add(node)
            targets = edges[node]
            if child < len(targets):
                work.append((node, child + 1))
                target = targets[child]
                if target not in index:
                    work.append((target, 0))
                elif target in on_stack:
                    low[node] = min(low[node], index[target])
                continue
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    components.append(component)
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
    return components


def import_cycles() -> list[set[str]]:
    """The import cycles among the modules of tpqp (type-checking imports included)."""
    graph = grimp.build_graph("tpqp")
    return cycles_of(
        {
            module: sorted(graph.find_modules_directly_imported_by(module))
            for module in graph.modules
        }
    )


def test_cycle_finder() -> None:
    """The check can fail: the cycles of a small graph are found, and only those."""
    edges = {
        "a": ["b"],
        "b": ["c"],
        "c": ["a", "d"],
        "d": ["e"],
        "e": ["d"],
        "f": ["a"],
        "g": [],
    }
    assert sorted(map(sorted, cycles_of(edges))) == [["a", "b", "c"], ["d", "e"]]
    assert cycles_of({"a": ["b"], "b": []}) == []


def test_robot_and_spheres_form_no_cycle() -> None:
    cycles = import_cycles()
    assert not [cycle for cycle in cycles if {"tpqp.robot", "tpqp.spheres"} & cycle]


def test_no_cycle_outside_the_viewers() -> None:
    """Every module of the robot, scene, tasks, levels, solvers, control and mission layers is in
    no import cycle (tpqp.viz, the top layer, is left out of this check)."""
    cycles = [
        cycle for cycle in import_cycles() if not all(m.startswith("tpqp.viz") for m in cycle)
    ]
    assert not cycles, f"import cycles: {[sorted(cycle) for cycle in cycles]}"
