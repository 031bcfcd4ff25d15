"""Scenarios: the file format round trip, built-ins, the seeded generator, bad files."""

from __future__ import annotations

import json

import pytest
import torch

import torchprox as tp
from torchprox.scenarios import (BUILTIN_SCENARIOS, Scenario, builtin_scenario, cross_room, load_scenario,
                                 random_scenario, save_scenario, visit_group)


@pytest.mark.parametrize("name", list(BUILTIN_SCENARIOS))
def test_builtin_round_trips_through_a_file(tmp_path, name):
    s = builtin_scenario(name)
    path = save_scenario(s, tmp_path / f"{name}.json")
    again = load_scenario(path)
    assert again == Scenario.from_dict(s.to_dict())
    assert torch.equal(again.people, s.people) and again.start == s.start and again.goal == s.goal
    assert load_scenario(name).name == s.name


def test_thesis_scenarios_are_there():
    assert set(BUILTIN_SCENARIOS) >= {"cross-room", "visit-2", "visit-3", "visit-4", "visit-5", "visit-4-inward",
                                      "visit-4-outward", "approach-1", "learning"}
    assert len(builtin_scenario("visit-5").people) == 5
    assert builtin_scenario("approach-1").task == "approach"


def test_learning_scenario_is_identifiable():
    """SPEC: relationships near 0, 0.3, 0.5, 0.8 and 1, both genders, near and far, oblique."""
    s = builtin_scenario("learning")
    rel = sorted(s.people[:, 6].tolist())
    assert rel == pytest.approx([0.0, 0.3, 0.5, 0.8, 1.0], abs=0.05)
    assert set(s.people[:, 5].tolist()) == {0.0, 1.0}
    dist = torch.linalg.vector_norm(s.people[:, :2] - s.robot(), dim=-1)
    assert (dist < 3.0).any() and (dist > 3.0).any()  # both sides of the Near/Far border
    # the robot meets nobody head-on or from straight behind: heading vs bearing to the robot
    bearing = torch.atan2(s.robot()[1] - s.people[:, 1], s.robot()[0] - s.people[:, 0])
    off = torch.remainder(bearing - s.people[:, 4] + torch.pi, 2 * torch.pi) - torch.pi
    assert ((off.abs() > 0.5) & (off.abs() < torch.pi - 0.5)).all()


def test_cross_room_counts_vary_independently():
    for men in range(7):
        for fam in range(7):
            p = cross_room(men, fam).people
            assert int((p[:, 5] == 0).sum()) == men and int((p[:, 6] < 0.5).sum()) == fam
    assert torch.equal(cross_room(0, 0).people[:, :5], cross_room(6, 6).people[:, :5])  # same places
    with pytest.raises(tp.InvalidInputError):
        cross_room(7, 0)


def test_visit_facing():
    inward, outward = visit_group(4, "inward"), visit_group(4, "outward")
    assert torch.allclose(inward.people[:, :2], outward.people[:, :2])
    centre = inward.people[:, :2].mean(0)
    to_centre = centre - inward.people[:, :2]
    heading = torch.stack([torch.cos(inward.people[:, 4]), torch.sin(inward.people[:, 4])], -1)
    assert ((heading * to_centre).sum(-1) > 0).all()
    heading_out = torch.stack([torch.cos(outward.people[:, 4]), torch.sin(outward.people[:, 4])], -1)
    assert ((heading_out * to_centre).sum(-1) < 0).all()


def test_random_scenario_is_seeded():
    a, b, c = random_scenario(1), random_scenario(1), random_scenario(2)
    assert torch.equal(a.people, b.people) and not torch.equal(a.people, c.people)
    d = torch.cdist(a.people[:, :2], a.people[:, :2]) + torch.eye(5) * 99
    assert d.min() >= 1.2


def test_occupancy_rasterises_boxes():
    s = Scenario(name="box", description="", task="cross", people=torch.zeros(0, 7, dtype=torch.float64),
                 start=(0.5, 0.5), goal=(3.5, 3.5), room=(4.0, 4.0), resolution=0.5,
                 obstacles=(((1.0, 1.0), (2.0, 2.0)),))
    occ = s.occupancy()
    assert occ.shape == (8, 8) and occ.sum() == 4 and occ[2:4, 2:4].all()


def test_bad_files(tmp_path):
    good = builtin_scenario("visit-2").to_dict()
    cases = {
        "trunc.json": (json.dumps(good)[:50], "not a complete JSON"),
        "other.json": (json.dumps({"a": 1}), "not a torchprox scenario"),
        "version.json": (json.dumps({**good, "version": 7}), "unknown scenario version 7"),
        "task.json": (json.dumps({**good, "task": "dance"}), "task must be one of"),
        "start.json": (json.dumps({**good, "robot": {"start": [50, 1], "goal": None}}), "start must be a point"),
        "gender.json": (json.dumps({**good, "people": [{**good["people"][0], "gender": 3.0}]}), "gender"),
        "missing.json": (json.dumps({**good, "people": [{"x": 1.0}]}), "lacks"),
    }
    for name, (text, match) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(tp.ModelFormatError, match=match):
            load_scenario(tmp_path / name)
    with pytest.raises(tp.InvalidInputError, match="no built-in scenario or file"):
        load_scenario("nowhere")


def test_people_must_stand_in_the_room():
    doc = builtin_scenario("visit-2").to_dict()
    doc["people"][0]["x"] = 50.0
    with pytest.raises(tp.ModelFormatError, match="outside the room"):
        Scenario.from_dict(doc)


def test_tasks_need_their_people():
    doc = builtin_scenario("visit-2").to_dict()
    doc["people"] = []
    with pytest.raises(tp.ModelFormatError, match="at least one person"):
        Scenario.from_dict(doc)
    doc = builtin_scenario("approach-1").to_dict()
    doc["people"] = doc["people"] * 2
    with pytest.raises(tp.ModelFormatError, match="exactly one person"):
        Scenario.from_dict(doc)
