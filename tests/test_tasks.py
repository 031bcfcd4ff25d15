"""Planning a scenario's task end to end, and the `torchprox plan` command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.metrics import normalised_distance
from torchprox.planning import TRRTConfig, cost_at
from torchprox.planning.tasks import (
    APPROACH_RADIUS,
    FAILURE_KINDS,
    FRONT_CONE,
    GOAL_IN_COLLISION,
    ITERATION_BUDGET_EXHAUSTED,
    NO_COLLISION_FREE_PATH,
    NO_FREE_APPROACH_POSE,
    NO_PATH_UNDER_C_MAX,
    START_IN_COLLISION,
    plan_scenario,
)
from torchprox.scenarios import BUILTIN_SCENARIOS, Scenario, builtin_scenario
from trainers.cli import main


def _no_constant(name):
    raise AssertionError(f"plan.json holds {name}, which is not JSON")


def _scenario(task, people, start, goal, room, obstacles=()):
    return Scenario(name="failing", description="", task=task, start=start, goal=goal, room=room, obstacles=obstacles,
                    people=torch.tensor(people, dtype=torch.float64).reshape(-1, 7))


A_PERSON = [0.0, 0.0, 0.0, 0.5, 0.5]  # after x, y: vx, vy (standing), heading (facing +x), neutral factors
FREE = ((0.5, 1.0), (2.5, 1.0), (3.0, 2.0))  # start, goal, room (m) of a small empty cross task
#: every way a plan fails, on small scenarios (a 3 m x 2 m room plans in a fraction of a second)
FAILURES = {
    "start in an obstacle": (_scenario("cross", [], *FREE, (((0.3, 0.8), (0.7, 1.2)),)), {},
                             START_IN_COLLISION, "the start (0.50, 1.00) m lies in an obstacle"),
    "start beside an obstacle": (_scenario("cross", [], *FREE, (((0.75, 0.8), (0.9, 1.2)),)), {},
                                 START_IN_COLLISION, "circumscribed radius"),
    "goal in an obstacle": (_scenario("cross", [], *FREE, (((2.3, 0.8), (2.7, 1.2)),)), {},
                            GOAL_IN_COLLISION, "the goal (2.50, 1.00) m lies in an obstacle"),
    "goal on the wall": (_scenario("cross", [], (0.5, 1.0), (3.0, 1.0), (3.0, 2.0)), {},
                         GOAL_IN_COLLISION, "outside the room"),
    "tiny iteration budget": (_scenario("cross", [], *FREE), {"config": TRRTConfig(max_iterations=1)},
                              ITERATION_BUDGET_EXHAUSTED, "max_iterations = 1"),
    "a wall across (T-RRT)": (_scenario("cross", [], *FREE, (((1.4, 0.0), (1.6, 2.0)),)),
                              {"config": TRRTConfig(max_iterations=50)}, NO_COLLISION_FREE_PATH, "separate the start"),
    "a wall across (grid)": (_scenario("cross", [], *FREE, (((1.4, 0.0), (1.6, 2.0)),)), {"planner": "grid"},
                             NO_COLLISION_FREE_PATH, "separate the start"),
    "a person across a corridor": (_scenario("cross", [[2.0, 0.5, *A_PERSON]], (0.5, 0.5), (3.5, 0.5), (4.0, 1.0)),
                                   {"config": TRRTConfig(c_max=0.05, max_iterations=50)}, NO_PATH_UNDER_C_MAX,
                                   "crosses cells costing more than c_max = 0.05"),
    "a goal above c_max": (_scenario("cross", [[1.5, 0.5, *A_PERSON]], (0.5, 0.5), (2.0, 0.5), (3.0, 1.0)),
                           {"config": TRRTConfig(c_max=0.5)}, NO_PATH_UNDER_C_MAX, "itself costs"),
    # every approach candidate (about 1.1-1.3 m out) lies outside the 1.2 m room
    "no approach pose": (_scenario("approach", [[0.6, 0.6, *A_PERSON]], (0.1, 0.1), None, (1.2, 1.2)), {},
                         NO_FREE_APPROACH_POSE, "leg 1/1 (to person 0): every candidate"),
    # person 0 stands in an obstacle; person 1, nearer, is visited first, then the robot gives up on 0
    "no approach pose on a later leg": (_scenario("visit", [[3.5, 1.5, 0, 0, math.pi, 0.5, 0.5], [1.0, 1.5, *A_PERSON]],
                                                  (0.5, 0.5), None, (4.0, 3.0), (((2.3, 0.0), (4.0, 3.0)),)), {},
                                        NO_FREE_APPROACH_POSE, "leg 2/2 (to person 0)"),
}


@pytest.mark.parametrize("name", list(BUILTIN_SCENARIOS))
def test_every_builtin_scenario_is_solvable(name):
    """Decision 5: the Hall-derived output sets must leave every built-in scenario solvable."""
    s = builtin_scenario(name)
    out = plan_scenario(s, seed=0)
    assert out.success, out.legs
    assert np.allclose(out.path[0], s.start)
    if s.goal is not None:
        assert np.allclose(out.path[-1], s.goal)
    assert len(out.waypoints) == (1 if s.task == "cross" else len(s.people))
    # the reference is optimal over 16-connected lattice polylines, not over all paths: with costs
    # its bias exceeds the free-space 2.75 % (docs/metrics.md section 9: smoothed T-RRT plans came
    # up to 7 % below it). Far below it would mean a mis-evaluated objective: a tripwire at 10 %.
    assert out.cost >= 0.9 * out.optimal_cost
    assert np.isfinite(out.true_optimal_length_m) and out.true_optimal_length_m > 0


def test_approach_poses_lie_between_the_estimated_boundaries():
    s = builtin_scenario("visit-3")
    model = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    out = plan_scenario(s, model, seed=1)
    for leg in out.legs:
        i = leg["person"]
        r = normalised_distance(np.array([leg["goal"]]), s.people[i:i + 1], np.array(leg["start"]), model)
        assert r[0, 0] == pytest.approx(APPROACH_RADIUS, abs=1e-6)
        # in the person's front cone: their heading and the pose's bearing within FRONT_CONE
        x, y, _, _, heading = s.people[i, :5].tolist()
        bearing = math.atan2(leg["goal"][1] - y, leg["goal"][0] - x) - heading
        assert abs(math.remainder(bearing, 2 * math.pi)) <= FRONT_CONE + 1e-9
    assert FRONT_CONE == pytest.approx(math.radians(75.0))


def test_plans_avoid_obstacles_and_are_seeded():
    s = builtin_scenario("cross-room")
    from dataclasses import replace

    s = replace(s, obstacles=(((4.5, 0.0), (4.9, 3.0)),))
    a, b = plan_scenario(s, seed=3), plan_scenario(s, seed=3)
    assert np.array_equal(a.path, b.path)
    occ = s.occupancy()
    pts = np.concatenate([np.linspace(p, q, 50) for p, q in zip(a.path[:-1], a.path[1:], strict=False)])
    assert np.isfinite(cost_at(np.where(occ, np.inf, 0.0), s.grid(), pts)).all()


def test_plan_command_writes_json_and_png(tmp_path, capsys):
    assert main(["plan", "--scenario", "approach-1", "--seed", "2", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "plan.json").read_text(), parse_constant=_no_constant)
    for key in ("path", "start", "goal", "length_m", "cost", "optimal_length_m", "optimal_cost",
                "interaction_degree", "unacceptable_degree", "min_distance_m", "plan_seconds", "failure_reason",
                "spl", "min_person_distance_m", "min_body_clearance_m", "space_compliance", "intimate_fraction",
                "personal_fraction", "social_fraction", "heading_change_rad", "timings_s"):
        assert key in doc, key
    # where the time goes, phase by phase
    assert set(doc["timings_s"]) == {"map", "inflation", "search", "smoothing", "reference", "metrics"}
    assert all(v >= 0 for v in doc["timings_s"].values()) and doc["timings_s"]["search"] > 0
    assert 0 < doc["spl"] <= 1 and doc["min_body_clearance_m"] < doc["min_person_distance_m"]
    assert doc["intimate_fraction"] + doc["personal_fraction"] + doc["social_fraction"] <= 1 + 1e-12
    assert doc["success"] is True and doc["failure_reason"] is None and doc["failure_kind"] is None
    assert doc["path"][0] == doc["start"] and doc["seed"] == 2
    assert (tmp_path / "plan.png").stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out


def test_plan_command_with_an_exported_model_and_a_scenario_file(tmp_path):
    model = tp.SocialModel.from_preset("thesis-truth")
    tp.export_model(model, tmp_path / "m.json")
    from torchprox.scenarios import save_scenario

    save_scenario(builtin_scenario("visit-2"), tmp_path / "s.json")
    assert main(["plan", "--scenario", str(tmp_path / "s.json"), "--model", str(tmp_path / "m.json"),
                 "--out", str(tmp_path / "o")]) == 0
    assert json.loads((tmp_path / "o" / "plan.json").read_text())["model"].endswith("m.json")
    tp.export_model(model.fis, tmp_path / "f.json")
    assert main(["plan", "--scenario", "visit-2", "--model", str(tmp_path / "f.json"), "--out", str(tmp_path)]) == 2


def test_one_objective_for_trrt_and_the_reference():
    from torchprox.planning import TRRTConfig

    out = plan_scenario(builtin_scenario("demo"), seed=0, config=TRRTConfig(cost_weight=0.0))
    assert out.cost >= out.optimal_cost / 1.0275 - 1e-9  # both measured with weight 0
    with pytest.raises(tp.InvalidInputError, match="seed"):
        plan_scenario(builtin_scenario("demo"), seed=1.5)
    with pytest.raises(tp.InvalidInputError, match="scenario must be"):
        plan_scenario("demo")


def test_planning_map_is_the_first_legs_map():
    from torchprox.planning.objective import inflate_obstacles
    from torchprox.planning.tasks import _legs, _visit_order, planning_map
    from torchprox.robot import RobotModel
    from torchprox.social import SocialModel

    s = builtin_scenario("demo")
    model = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    robot = RobotModel(dtype=torch.float64)
    inflated = inflate_obstacles(s.occupancy(), s.grid(), robot.footprint().circumscribed_radius)
    _, _, first, _, _ = next(_legs(model, s, robot, inflated, _visit_order(s, s.start)))
    m = planning_map(s)
    np.testing.assert_array_equal(m, first)
    assert m.shape == s.grid().shape
    # seen from elsewhere, the perception range (decision 14) changes the lateral spreads
    assert not np.array_equal(planning_map(s, position=(9.0, 1.0)), m)
    with pytest.raises(tp.InvalidInputError, match="model must be"):
        planning_map(s, model.fis)


def test_grid_planner_as_the_robots_planner_gives_dl_zero_at_the_truth():
    from torchprox.social import SocialModel

    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    s = builtin_scenario("visit-2")
    out = plan_scenario(s, truth, truth=truth, planner="grid")
    assert out.success and out.dl == 0.0 and out.cost == out.optimal_cost
    assert all(leg["iterations"] is None for leg in out.legs)
    assert plan_scenario(s, planner="grid").dl != 0.0  # the initial model's approach poses differ
    with pytest.raises(tp.InvalidInputError, match="planner"):
        plan_scenario(s, planner="rrt*")


@pytest.mark.parametrize("case", list(FAILURES))
def test_a_failed_plan_says_why_in_standard_json(case):
    s, kwargs, kind, detail = FAILURES[case]
    out = plan_scenario(s, seed=0, **kwargs)
    assert not out.success and out.failure_kind == kind and kind in FAILURE_KINDS
    assert out.failure_reason.startswith(f"{kind}: leg ") and detail in out.failure_reason, out.failure_reason
    failed = [leg for leg in out.legs if not leg["success"]]
    assert failed and failed[0]["failure_kind"] == kind and failed[0]["failure_reason"] == out.failure_reason
    assert all(leg["failure_reason"] is None for leg in out.legs if leg["success"])
    doc = out.to_json(s.start, s.goal)
    text = json.dumps(doc, allow_nan=False)  # raises on inf / NaN
    back = json.loads(text, parse_constant=_no_constant)
    assert back["success"] is False and back["failure_kind"] == kind and back["failure_reason"] == out.failure_reason
    assert back["length_m"] is None and back["cost"] is None and back["unacceptable_degree"] is None
    if case == "no approach pose on a later leg":  # the first leg was planned and scored
        assert [leg["person"] for leg in out.legs] == [1, 0] and out.legs[0]["success"]
        assert out.legs[1]["goal"] is None and len(out.waypoints) == 1


def test_a_failed_plan_command_writes_standard_json(tmp_path):
    from torchprox.scenarios import save_scenario

    s = FAILURES["start in an obstacle"][0]
    save_scenario(s, tmp_path / "s.json")
    assert main(["plan", "--scenario", str(tmp_path / "s.json"), "--out", str(tmp_path / "o")]) == 1
    doc = json.loads((tmp_path / "o" / "plan.json").read_text(), parse_constant=_no_constant)
    assert doc["success"] is False and doc["failure_kind"] == START_IN_COLLISION
    assert doc["failure_reason"].startswith("start in collision: leg 1/1 (start to goal): the start (0.50, 1.00) m")


def test_approach_stops_read_the_map_at_the_candidates_only_and_find_the_same_poses():
    """approach poses without making the whole map, bit for bit the poses (and the costs)
    that the merged map gives."""
    from torchprox.feedback.tuning import means_of, set_relationship_means
    from torchprox.planning.tasks import (
        _legs,
        _merged,
        _point_costs,
        _terms_at,
        _visit_order,
        approach_stops,
        lethal_cells,
    )
    from torchprox.robot import RobotModel
    from torchprox.scenarios import random_scenario
    from torchprox.social import SocialModel

    robot = RobotModel(dtype=torch.float64)
    base = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    rng = np.random.default_rng(0)
    scenes = [builtin_scenario("learning"), builtin_scenario("visit-4"), random_scenario(3, task="visit")]
    for scenario in scenes:
        inflated = lethal_cells(scenario, robot)
        for state in rng.integers(0, 1331, 3):
            model = set_relationship_means(base, means_of(int(state)))
            legs = list(_legs(model, scenario, robot, inflated, _visit_order(scenario, scenario.start)))
            want = [leg[1] for leg in legs if leg[1] is not None]
            assert [stop[1] for stop in approach_stops(scenario, model, robot=robot)] == want
            head = legs[-1][4]
            merged = _merged(model, scenario, head, inflated)
            pts = rng.uniform(-0.5, 10.5, (500, 2))
            lookup = _point_costs(model, scenario, _terms_at(model, scenario, head), inflated)
            np.testing.assert_array_equal(lookup(pts), cost_at(merged, scenario.grid(), pts))
