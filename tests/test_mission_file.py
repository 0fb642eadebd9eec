"""Mission files: bundled missions load, and every bad field is named in the error."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from tpqp.errors import MissionError
from tpqp.mission import bundled_missions, load_mission, mission_from_dict
from tpqp.octree import DEFAULT_INTERVENTION_RADIUS

GOOD = {
    "name": "t",
    "scene": "bop",
    "start": [9.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0],
    "waypoints": [
        {
            "name": "a",
            "kind": "inspection",
            "position": [5.0, 0.0, 1.0],
            "quaternion": [0.0, 0.0, 0.0, 1.0],
        },
        {
            "name": "b",
            "kind": "intervention",
            "position": [2.2, 0.0, 1.6],
            "quaternion": [0.0, 0.0, 1.0, 0.0],
            "action": {"turn_valve": {"angle_deg": 90, "valve": "valve2"}},
        },
    ],
}


def test_bundled_missions_load() -> None:
    names = bundled_missions()
    assert {"bop", "trap"} <= set(names)
    bop = load_mission("bop")
    kinds = [w.kind for w in bop.waypoints]
    assert kinds.count("inspection") >= 4
    assert "intervention" in kinds
    turns = [w.action for w in bop.waypoints if w.action is not None]
    assert len(turns) == 1
    assert math.degrees(turns[0].angle) == pytest.approx(90.0)
    for waypoint in bop.waypoints:
        assert np.linalg.norm(waypoint.quaternion) == pytest.approx(1.0, abs=1e-9)
    # intervention tolerances of the mission issue: 1 cm and 1 degree
    for waypoint in bop.waypoints:
        if waypoint.kind == "intervention":
            assert waypoint.position_tolerance <= 0.01
            assert waypoint.angle_tolerance <= math.radians(1.0) + 1e-12
        else:
            assert waypoint.position_tolerance <= 0.05
            assert waypoint.angle_tolerance <= math.radians(5.0) + 1e-12
    assert load_mission("trap").scene == "trap"


def test_good_dict_parses() -> None:
    mission = mission_from_dict(copy.deepcopy(GOOD))
    assert mission.waypoints[0].mode == 1 and mission.waypoints[1].mode == 2
    np.testing.assert_allclose(mission.intervention_center, [2.2, 0.0, 1.6])
    assert mission.waypoints[1].action is not None
    assert mission.waypoints[1].action.valve == "valve2"


def _with(path: list[object], value: object) -> dict:
    data = copy.deepcopy(GOOD)
    target = data
    for key in path[:-1]:
        target = target[key]  # type: ignore[index]
    if value is _DELETE:
        del target[path[-1]]  # type: ignore[arg-type]
    else:
        target[path[-1]] = value  # type: ignore[index]
    return data


_DELETE = object()


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (["waypoints", 0, "quaternion"], [0.0, 0.0, 0.0, 1.1], "waypoints[0].quaternion"),
        (["waypoints", 0, "quaternion"], [0.0, 0.0, 1.0], "waypoints[0].quaternion"),
        (["waypoints", 1, "position"], [1.0, "x", 2.0], "waypoints[1].position"),
        (["waypoints", 1, "position"], [1.0, float("nan"), 2.0], "waypoints[1].position"),
        (["waypoints", 0, "kind"], "survey", "waypoints[0].kind"),
        (["waypoints", 0, "position_tolerance"], -1.0, "waypoints[0].position_tolerance"),
        (["waypoints", 0, "speed"], 0.0, "waypoints[0].speed"),
        (["waypoints", 0, "colour"], "red", "waypoints[0]"),
        (["waypoints", 1, "action"], {"open_door": {}}, "waypoints[1].action"),
        (["waypoints", 1, "action", "turn_valve", "angle_deg"], 0.0, "angle_deg"),
        (["waypoints", 1, "action", "turn_valve", "valve"], _DELETE, "valve"),
        (["waypoints", 0, "position"], _DELETE, "position"),
        (["start"], [0.0] * 7, "start"),
        (["scene"], _DELETE, "scene"),
        (["waypoints"], [], "waypoints"),
        (["control_period"], -0.1, "control_period"),
        (["unknown_field"], 1, "unknown_field"),
    ],
)
def test_bad_fields_are_named(path: list[object], value: object, message: str) -> None:
    with pytest.raises(MissionError, match=message.replace("[", r"\[").replace("]", r"\]")):
        mission_from_dict(_with(path, value))


def test_action_only_on_intervention() -> None:
    data = copy.deepcopy(GOOD)
    data["waypoints"][0]["action"] = {"turn_valve": {"angle_deg": 90, "valve": "valve2"}}
    with pytest.raises(MissionError, match="only allowed on intervention"):
        mission_from_dict(data)


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="neither a bundled mission"):
        load_mission(tmp_path / "missing.yaml")
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("scene: [unclosed\n")
    with pytest.raises(MissionError, match="not valid YAML"):
        load_mission(bad_yaml)
    not_mapping = tmp_path / "list.yaml"
    not_mapping.write_text("- 1\n- 2\n")
    with pytest.raises(MissionError, match="mapping"):
        load_mission(not_mapping)
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(GOOD))
    data = copy.deepcopy(GOOD)
    data["waypoints"][0]["quaternion"] = [1.0, 1.0, 0.0, 0.0]
    bad_q = tmp_path / "bad_q.yaml"
    bad_q.write_text(yaml.safe_dump(data))
    assert load_mission(good).name == "t"
    with pytest.raises(MissionError, match=r"bad_q.yaml: waypoints\[0\].quaternion"):
        load_mission(bad_q)


@pytest.mark.parametrize("name", ["bop", "bop_corner", "trap"])
def test_mission_round_trips_through_a_document(name: str, tmp_path: Path) -> None:
    from tpqp.mission import mission_to_dict

    mission = load_mission(name)
    path = tmp_path / "again.yaml"
    path.write_text(yaml.safe_dump(mission_to_dict(mission)))
    again = load_mission(path)
    assert again.scene == mission.scene and again.frame == mission.frame
    np.testing.assert_array_equal(again.start, mission.start)
    assert len(again.waypoints) == len(mission.waypoints)
    for a, b in zip(again.waypoints, mission.waypoints, strict=True):
        assert (a.name, a.kind, a.action) == (b.name, b.kind, b.action)
        np.testing.assert_allclose(a.position, b.position)
        np.testing.assert_allclose(a.quaternion, b.quaternion)
        assert a.angle_tolerance == pytest.approx(b.angle_tolerance)
        assert (a.position_tolerance, a.timeout, a.speed) == (
            b.position_tolerance,
            b.timeout,
            b.speed,
        )


def test_intervention_radius_defaults_to_the_one_constant() -> None:
    """A mission without ``intervention_radius`` gets :data:`DEFAULT_INTERVENTION_RADIUS`."""
    assert "intervention_radius" not in GOOD
    assert mission_from_dict(copy.deepcopy(GOOD)).intervention_radius == (
        DEFAULT_INTERVENTION_RADIUS
    )
    given = mission_from_dict({**copy.deepcopy(GOOD), "intervention_radius": 3.5})
    assert given.intervention_radius == 3.5
