"""Scenarios: the file format round trip, built-ins, the seeded generator, bad files."""

from __future__ import annotations

import json

import pytest
import torch

import torchprox as tp
from torchprox.scenarios import (
    BUILTIN_SCENARIOS,
    Scenario,
    builtin_scenario,
    cross_room,
    load_scenario,
    random_scenario,
    save_scenario,
    visit_group,
)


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
    descriptions = [builtin_scenario(n).description for n in BUILTIN_SCENARIOS]
    assert len(set(descriptions)) == len(descriptions)  # `torchprox scenarios` tells each one apart


def test_learning_scenario_is_identifiable():
    """By design: relationships near 0, 0.3, 0.5, 0.8 and 1, both genders, near and far, oblique."""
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
        "task.json": (json.dumps({**good, "task": "dance"}), "task: must be one of"),
        "start.json": (json.dumps({**good, "robot": {"start": [50, 1], "goal": None}}), "robot.start: must be a point"),
        "gender.json": (json.dumps({**good, "people": [{**good["people"][0], "gender": 3.0}]}),
                        r"people\[0\].gender: must lie in \[0, 1\]"),
        "missing.json": (json.dumps({**good, "people": [{"x": 1.0}]}), r"people\[0\].y: missing"),
    }
    for name, (text, match) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(tp.FileFormatError, match=f"{name}: {match}"):
            load_scenario(tmp_path / name)
    with pytest.raises(tp.InvalidInputError, match="no built-in scenario or file"):
        load_scenario("nowhere")


def test_people_must_stand_in_the_room():
    doc = builtin_scenario("visit-2").to_dict()
    doc["people"][0]["x"] = 50.0
    with pytest.raises(tp.FileFormatError, match=r"scenario: people\[0\]: stands outside the room"):
        Scenario.from_dict(doc)


def test_tasks_need_their_people():
    doc = builtin_scenario("visit-2").to_dict()
    doc["people"] = []
    with pytest.raises(tp.FileFormatError, match="at least one person"):
        Scenario.from_dict(doc)
    doc = builtin_scenario("approach-1").to_dict()
    doc["people"] = doc["people"] * 2
    with pytest.raises(tp.FileFormatError, match="exactly one person"):
        Scenario.from_dict(doc)


# ---- the scenario loader lets no nonsense through


def _write(tmp_path, doc_or_text, name="room.json"):
    path = tmp_path / name
    path.write_text(doc_or_text if isinstance(doc_or_text, str) else json.dumps(doc_or_text))
    return path


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity"])
def test_non_standard_numbers_are_refused(tmp_path, token):
    text = json.dumps(builtin_scenario("demo").to_dict()).replace('"yaw": 0.0', f'"yaw": {token}')
    assert token in text
    with pytest.raises(tp.FileFormatError, match=f"room.json: non-standard JSON constant {token}"):
        load_scenario(_write(tmp_path, text))


def test_non_finite_numbers_are_refused_with_their_field(tmp_path):
    text = json.dumps(builtin_scenario("demo").to_dict()).replace('"yaw": 0.0', '"yaw": 1e999')  # read as inf
    with pytest.raises(tp.FileFormatError, match="room.json: robot.yaw: must be a finite number, got inf"):
        load_scenario(_write(tmp_path, text))
    doc = builtin_scenario("demo").to_dict()
    doc["robot"]["yaw"] = float("nan")  # a Python document can hold a real NaN
    with pytest.raises(tp.FileFormatError, match="doc.json: robot.yaw: must be a finite number, got nan"):
        Scenario.from_dict(doc, "doc.json")
    doc = builtin_scenario("demo").to_dict()
    doc["people"][2]["heading"] = float("inf")
    with pytest.raises(tp.FileFormatError, match=r"people\[2\].heading: must be a finite number, got inf"):
        Scenario.from_dict(doc, "doc.json")


def test_grid_size_is_capped(tmp_path):
    from torchprox.costmap import MAX_GRID_CELLS

    doc = builtin_scenario("demo").to_dict()
    doc["room"]["resolution"] = 1e-6
    with pytest.raises(tp.FileFormatError, match=r"room.json: room.resolution: resolution 1e-06 m gives 8.0e\+13 "
                                                 r"cells .* more than the 16,000,000-cell limit"):
        load_scenario(_write(tmp_path, doc))
    assert MAX_GRID_CELLS == 16_000_000
    for name in BUILTIN_SCENARIOS:  # every built-in is far below it
        s = builtin_scenario(name)
        assert s.grid().shape[0] * s.grid().shape[1] * 100 < MAX_GRID_CELLS


@pytest.mark.parametrize("where", ["start", "goal"])
def test_robot_inside_a_person_is_refused(tmp_path, where):
    from torchprox.scenarios import MIN_CLEARANCE

    assert MIN_CLEARANCE == pytest.approx(0.45)  # metrics.PERSON_RADIUS + metrics.ROBOT_RADIUS
    doc = builtin_scenario("demo").to_dict()
    p = doc["people"][1]
    doc["robot"][where] = [p["x"] + 0.1, p["y"]]
    with pytest.raises(tp.FileFormatError, match=rf"room.json: robot.{where}: .* is 0.1 m from the centre of "
                                                 r"people\[1\]: the robot .* would stand inside their body"):
        load_scenario(_write(tmp_path, doc))
    doc["robot"][where] = [p["x"] + 0.46, p["y"]]  # just clear of them: fine
    load_scenario(_write(tmp_path, doc))
    with pytest.raises(tp.InvalidInputError, match="would stand inside their body"):  # the API refuses it too
        Scenario(name="x", description="", task="cross", people=torch.tensor([[1.0, 1.0, 0, 0, 0, 0, 0.5]]),
                 start=(1.2, 1.0), goal=(3.0, 3.0), room=(4.0, 4.0))


def test_missing_heading_means_zero_and_is_documented(tmp_path):
    from pathlib import Path

    doc = builtin_scenario("demo").to_dict()
    for key in ("heading", "vx", "vy"):
        del doc["people"][0][key]
    s = load_scenario(_write(tmp_path, doc))
    assert s.people[0, 2:5].tolist() == [0.0, 0.0, 0.0]  # heading 0 rad: facing +x
    text = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text()
    assert "`heading`" in text and "facing +x" in text and "defaults to 0" in text


@pytest.mark.parametrize("change, match", [
    (lambda d: d["people"][0].update(headng=1.0), r"people\[0\]: unknown field 'headng'"),
    (lambda d: d["people"][0].update(x="3.0"), r"people\[0\].x: must be a finite number, got '3.0'"),
    (lambda d: d["people"][0].update(gender=True), r"people\[0\].gender: must be a finite number, got True"),
    (lambda d: d["people"][0].update(x=10**400), r"people\[0\].x: must be a finite number"),
    (lambda d: d["room"].update(width=-1), "room.width: must be > 0"),
    (lambda d: d["room"].update(resolution=0), "room.resolution: must be > 0"),
    (lambda d: d["robot"].update(start=[1.0]), r"robot.start: must be a point \[x, y\]"),
    (lambda d: d["robot"].update(goal=None), "robot.goal: a 'cross' scenario needs a goal"),
    (lambda d: d.update(name=3), "name: must be a string"),
    (lambda d: d.update(name=""), "name: must be a non-empty string"),
    (lambda d: d.update(people={}), "people: must be a list"),
    (lambda d: d.update(people=[d["people"][0]] * 1001), "people: 1,001 entries, more than the 1,000-entry limit"),
    (lambda d: d.update(obstacles=[{"min": [1, 1], "max": [0, 2]}]), r"obstacles\[0\]: obstacle box must have max"),
    (lambda d: d.update(obstacles=[{"min": [1, 1]}]), r"obstacles\[0\].max: missing"),
    (lambda d: d.update(extra=1), "unknown field 'extra'"),
    (lambda d: d.update(version=True), "unknown scenario version True"),
])
def test_malformed_fields_are_named(tmp_path, change, match):
    doc = builtin_scenario("demo").to_dict()
    change(doc)
    with pytest.raises(tp.FileFormatError, match="room.json: " + match):
        load_scenario(_write(tmp_path, doc))


def test_random_scenarios_keep_clear_of_the_robot():
    from torchprox.scenarios import MIN_CLEARANCE

    for seed in range(5):
        s = random_scenario(seed, margin=0.0)  # a margin below the bodies' contact is raised to it
        d = torch.linalg.vector_norm(s.people[:, :2] - s.robot(), dim=-1)
        assert bool((d >= MIN_CLEARANCE).all())


def test_unreadable_paths(tmp_path):
    with pytest.raises(tp.FileFormatError, match="cannot read the scenario file"):
        load_scenario(tmp_path)  # a directory
    with pytest.raises(tp.InvalidInputError, match="no built-in scenario or file"):
        load_scenario("bad\0name.json")
    with pytest.raises(tp.InvalidInputError, match="no built-in scenario or file"):
        load_scenario(3)
