"""The closed loop among walking people (torchprox.crowd, torchprox crowd) and the scenario
format's version 2 (walks and crowd settings)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchprox.crowd import (
    RECORD_KEYS,
    NoSocialCost,
    PepperLimits,
    cost_model,
    footprint_distance,
    optimal_length,
    run_episode,
    step_min_distance,
    time_to_collision,
)
from torchprox.errors import FileFormatError, InvalidInputError
from torchprox.metrics import PERSON_RADIUS
from torchprox.robot import RobotModel
from torchprox.scenarios import (
    BUILTIN_SCENARIOS,
    CROWD_SCENARIOS,
    CrowdSettings,
    Scenario,
    Walk,
    builtin_scenario,
    load_scenario,
    save_scenario,
)


@pytest.fixture(scope="module")
def robot():
    return RobotModel(dtype=torch.float64)


def _short(name: str, seconds: float) -> Scenario:
    s = builtin_scenario(name)
    return replace(s, crowd=replace(s.crowd or CrowdSettings(), duration_s=seconds))


# ------------------------------------------------------------------------------ format version 2

def test_crowd_scenes_are_built_in_and_round_trip_as_version_2(tmp_path):
    for name in CROWD_SCENARIOS:
        assert name in BUILTIN_SCENARIOS
        s = builtin_scenario(name)
        assert s.walking and s.task == "cross"
        path = save_scenario(s, tmp_path / f"{name}.json")
        doc = json.loads(path.read_text())
        assert doc["version"] == 2 and "crowd" in doc
        assert load_scenario(path) == s


def test_version_1_scenarios_still_write_and_read_as_version_1(tmp_path):
    s = builtin_scenario("demo")
    doc = s.to_dict()
    assert doc["version"] == 1 and "crowd" not in doc and all("waypoints" not in p for p in doc["people"])
    path = tmp_path / "v1.json"
    path.write_text(json.dumps(doc))
    assert load_scenario(path) == s


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["people"][0].update(waypoints=[[99.0, 1.0]]), "people[0].waypoints[0]"),
    (lambda d: d["people"][0].update(waypoints=[[1.0, 1.0]], speed=0.0), "speed"),
    (lambda d: d["people"][0].update(waypoints=[[1.0, 1.0]], loop=True), "loop"),
    (lambda d: d["people"][0].update(waypoints=[[1.0, 1.0], [2.0, 2.0]], loop="yes"), "people[0].loop"),
    (lambda d: d["people"][0].update(waypoints="north"), "people[0].waypoints"),
    (lambda d: d["crowd"].update(replan_hz=20.0), "crowd.replan_hz"),
    (lambda d: d["crowd"].update(duration_s=-1.0), "crowd.duration_s"),
    (lambda d: d["crowd"].update(warp=1.0), "unknown field 'warp'"),
    (lambda d: d.update(version=1), "unknown field 'crowd'"),
])
def test_bad_version_2_fields_are_refused_by_name(tmp_path, edit, message):
    doc = builtin_scenario("crowd-group").to_dict()
    doc["people"][0].pop("waypoints", None)
    edit(doc)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_scenario(path)


def test_walks_must_match_the_people():
    s = builtin_scenario("crowd-group")
    with pytest.raises(InvalidInputError, match="one walk"):
        replace(s, walks=(None,))
    with pytest.raises(InvalidInputError, match="speed"):
        Walk(waypoints=((1.0, 1.0),), speed=9.0)


# -------------------------------------------------------------------------------- the geometry

def test_footprint_distance_by_hand():
    box = (-0.2, 0.2, -0.3, 0.3)
    centres = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.7], [0.1, 0.1]])
    d = footprint_distance(centres, np.array([0.0, 0.0, 0.0]), box)
    np.testing.assert_allclose(d, [0.8, 0.7, math.hypot(0.3, 0.4), 0.0])
    turned = footprint_distance(np.array([[1.0, 0.0]]), np.array([0.0, 0.0, math.pi / 2]), box)
    np.testing.assert_allclose(turned, [0.7])  # the long side now faces +x


def test_step_min_distance_sees_a_pass_through_between_samples():
    # the person crosses the robot's line mid-step: both ends are 1 m away, the middle 0.1 m
    r0, r1 = np.array([0.0, 0.0]), np.array([0.0, 0.0])
    q0, q1 = np.array([[-1.0, 0.1]]), np.array([[1.0, 0.1]])
    np.testing.assert_allclose(step_min_distance(r0, r1, q0, q1), [0.1])
    # both moving, in parallel: the distance stays 0.5
    np.testing.assert_allclose(step_min_distance(r0, np.array([1.0, 0.0]), np.array([[0.0, 0.5]]),
                                                 np.array([[1.0, 0.5]])), [0.5])


def test_time_to_collision_by_hand():
    # head-on at 2 m/s closing speed, 2.45 m apart: the 0.45 m discs touch after 1 s
    assert time_to_collision(np.array([[2.45, 0.0]]), np.array([[-2.0, 0.0]])) == pytest.approx(1.0)
    assert time_to_collision(np.array([[2.45, 0.0]]), np.array([[2.0, 0.0]])) == math.inf  # moving apart
    assert time_to_collision(np.array([[0.3, 0.0]]), np.array([[0.0, 0.0]])) == 0.0  # already touching
    assert time_to_collision(np.array([[2.0, 1.0]]), np.array([[-1.0, 0.0]])) == math.inf  # passes 1 m off


# -------------------------------------------------------------------------------- the loop

def test_an_episode_is_deterministic_per_seed_and_seeds_differ(robot):
    s = _short("crowd-crossing", 4.0)
    name, model = cost_model("thesis-initial")
    a, b = (run_episode(s, model, name=name, seed=3, robot=robot) for _ in range(2))
    c = run_episode(s, model, name=name, seed=4, robot=robot)
    strip = lambda r: {k: v for k, v in r.items() if k != "wall_s"}
    assert strip(a.record) == strip(b.record)
    np.testing.assert_array_equal(a.robot, b.robot)
    np.testing.assert_array_equal(a.people, b.people)
    assert not np.array_equal(a.people[0], c.people[0])  # another seed jitters the people's starts
    assert list(a.record)[:len(RECORD_KEYS)] == list(RECORD_KEYS)
    assert a.record["timeout"] and not a.record["success"] and a.record["time_to_goal_s"] is None
    assert a.record["steps"] == 40 and a.record["replans"] == 8  # 10 Hz, replanning at 2 Hz


def test_people_walk_toward_their_waypoints_and_react_to_the_robot(robot):
    s = _short("crowd-corridor", 3.0)
    ep = run_episode(s, NoSocialCost(), name="none", seed=0, robot=robot)
    start, end = ep.people[0, :8, 0], ep.people[-1, :8, 0]
    assert (end < start - 2.0).all()  # the eight head-on walkers went 3 s toward x = 0.4
    assert ep.present.all()


def test_a_collision_ends_the_episode(robot):
    # a person stands 0.46 m off the start along the footprint's corner diagonal: their body
    # (0.2 m) overlaps the footprint's corner (0.32 m from the centre) though the centres are
    # farther apart than MIN_CLEARANCE: a collision at the first step
    fp = robot.footprint()
    a = math.atan2(fp.y_max, fp.x_max)
    x, y = 2.0 + 0.46 * math.cos(a), 2.0 + 0.46 * math.sin(a)
    person = torch.tensor([[x, y, 0.0, 0.0, 0.0, 0.0, 0.5]], dtype=torch.float64)
    s = Scenario(name="corner", description="", task="cross", people=person,
                 start=(2.0, 2.0), goal=(5.0, 2.0), room=(6.0, 4.0), resolution=0.1,
                 crowd=CrowdSettings(duration_s=5.0, position_jitter_m=0.0))
    ep = run_episode(s, NoSocialCost(), name="none", seed=0, robot=robot)
    r = ep.record
    assert r["collision"] and r["end"] == "collision" and not r["success"] and r["steps"] == 1 and r["spl"] == 0.0
    assert footprint_distance(np.array([[x, y]]), np.array([2.0, 2.0, 0.0]),
                              (fp.x_min, fp.x_max, fp.y_min, fp.y_max))[0] < PERSON_RADIUS
    # the same distance straight ahead leaves room: the footprint's front is 0.2125 m out
    # (0.2475 m from the person's centre): one step, no collision
    s2 = replace(s, people=torch.tensor([[2.46, 2.0, 0.0, 0.0, 0.0, 0.0, 0.5]], dtype=torch.float64),
                 crowd=replace(s.crowd, duration_s=0.1))
    r2 = run_episode(s2, NoSocialCost(), name="none", seed=0, robot=robot).record
    assert r2["steps"] == 1 and not r2["collision"] and r2["timeout"]


def test_an_empty_room_reaches_the_goal_within_pepper_limits(robot):
    s = Scenario(name="empty", description="", task="cross", people=torch.zeros((0, 7), dtype=torch.float64),
                 start=(1.0, 2.0), goal=(6.0, 2.0), room=(7.0, 4.0), resolution=0.1,
                 crowd=CrowdSettings(duration_s=30.0))
    ep = run_episode(s, NoSocialCost(), name="none", seed=0, robot=robot)
    r = ep.record
    assert r["success"] and r["end"] == "goal" and r["min_person_distance_m"] is None and r["min_ttc_s"] is None
    v = np.linalg.norm(np.diff(ep.robot[:, :2], axis=0), axis=1) / 0.1
    assert v.max() <= 0.55 + 1e-9
    assert np.abs(np.diff(v)).max() / 0.1 <= 0.55 + 1e-6
    assert r["time_to_goal_s"] >= 4.75 / 0.55  # 5 m less the 0.25 m tolerance at the top speed
    assert optimal_length(s) == pytest.approx(4.75)  # 5 m to the goal, less the 0.25 m tolerance
    assert r["spl"] == pytest.approx(4.75 / r["path_length_m"]) and r["spl"] > 0.98
    assert r["interaction_degree"] == 0.0 and r["space_compliance"] == 0.0


def test_bad_arguments_are_refused():
    with pytest.raises(InvalidInputError, match="task 'cross'"):
        run_episode(builtin_scenario("visit-2"), NoSocialCost())
    with pytest.raises(InvalidInputError, match="planner"):
        run_episode(builtin_scenario("crowd-group"), NoSocialCost(), planner="astar")
    with pytest.raises(InvalidInputError, match="cost_map"):
        run_episode(builtin_scenario("crowd-group"), object())
    with pytest.raises(InvalidInputError, match="neither none"):
        cost_model("no-such-model")
    with pytest.raises(InvalidInputError, match="PepperLimits.max_speed"):
        PepperLimits(max_speed=0.0)
    with pytest.raises(InvalidInputError, match="truth"):
        run_episode(builtin_scenario("crowd-group"), NoSocialCost(), truth="thesis-truth")
    with pytest.raises(InvalidInputError, match="optimal_length_m"):
        run_episode(builtin_scenario("crowd-group"), NoSocialCost(), optimal_length_m=-1.0)


def test_the_crowd_command_writes_its_files_and_resumes(tmp_path):
    from trainers.cli import main

    s = _short("crowd-group", 2.0)
    path = save_scenario(s, tmp_path / "short.json")
    out = tmp_path / "run"
    args = ["crowd", "--scenario", str(path), "--models", "none,ros-proxemic,thesis-initial", "--episodes", "2",
            "--out", str(out), "--no-progress", "--tensorboard"]
    assert main(args) == 0
    doc = json.loads((out / "episodes.json").read_text())
    recs = doc["episodes"]
    assert [(r["model"], r["seed"]) for r in recs] == [(m, s) for m in ("none", "ros-proxemic", "thesis-initial")
                                                       for s in (0, 1)]
    assert all(set(RECORD_KEYS) <= set(r) for r in recs)
    assert sorted(p.name for p in (out / "figures").iterdir()) == sorted(
        f"{m}-seed-{s}.png" for m in ("none", "ros-proxemic", "thesis-initial") for s in (0, 1))
    table = (out / "table.md").read_text()
    assert all(m in table for m in ("none", "ros-proxemic", "thesis-initial"))
    assert (out / "table.csv").read_text().startswith("model,episodes,success_rate")
    assert main(args) == 2  # refuses to overwrite
    # resume with one more episode each: the first two are kept, not rerun
    doc["episodes"] = [r for r in recs if r["seed"] == 0]
    (out / "episodes.json").write_text(json.dumps(doc))
    assert main(args[:-1] + ["--resume", "--no-figures"]) == 0
    again = json.loads((out / "episodes.json").read_text())["episodes"]
    assert [{k: v for k, v in r.items() if k != "wall_s"} for r in again] == \
        [{k: v for k, v in r.items() if k != "wall_s"} for r in recs]


@pytest.mark.parametrize("after", [1, 3])
def test_a_sigint_with_two_workers_keeps_every_finished_episode(tmp_path, after):
    """Ctrl-C during ``torchprox crowd --workers 2`` once ``after`` episodes have finished (a real
    SIGINT to the command's process): every finished episode is in episodes.json, and --resume runs
    only the rest (the kept records come back untouched, wall_s included)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    # 20 s scenes (about a second an episode): the signal lands while episodes are still to run
    path = save_scenario(_short("crowd-group", 20.0), tmp_path / "short.json")
    out = tmp_path / "run"
    args = [sys.executable, "-m", "trainers.cli", "crowd", "--scenario", str(path), "--models", "none,ros-proxemic",
            "--episodes", "4", "--workers", "2", "--out", str(out), "--no-progress", "--no-figures"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    records = out / "episodes.json"
    deadline = time.monotonic() + 240
    count = 0
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            count = len(json.loads(records.read_text())["episodes"])
        except (FileNotFoundError, ValueError):
            count = 0
        if count >= after:
            break
        time.sleep(0.05)
    assert proc.poll() is None, f"the run ended before {after} episodes: {proc.communicate()}"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 130, err
    kept = json.loads(records.read_text())["episodes"]
    assert len(kept) >= after and "kept in" in err and "--resume" in err, err
    assert len(kept) < 8, "nothing was left to interrupt"
    resumed = subprocess.run(args + ["--resume"], capture_output=True, text=True, env=env, timeout=300, check=False)
    assert resumed.returncode == 0, resumed.stderr
    final = json.loads(records.read_text())["episodes"]
    assert sorted((r["model"], r["seed"]) for r in final) == sorted((m, k) for m in ("none", "ros-proxemic")
                                                                    for k in range(4))
    assert all(r in final for r in kept)  # untouched: kept, not run again


_coord = st.floats(-5.0, 5.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(_coord, min_size=8, max_size=8))
def test_step_min_distance_is_the_minimum_over_the_step(v):
    r0, r1, q0, q1 = (np.array(v[i:i + 2]) for i in range(0, 8, 2))
    d = step_min_distance(r0, r1, q0[None], q1[None])[0]
    f = np.linspace(0.0, 1.0, 2001)[:, None]
    brute = np.linalg.norm((q0 + f * (q1 - q0)) - (r0 + f * (r1 - r0)), axis=1)
    assert d <= brute.min() + 1e-12 and d >= brute.min() - 1e-2 * (1 + np.abs(np.array(v)).max())


@settings(max_examples=60, deadline=None)
@given(st.lists(_coord, min_size=4, max_size=4))
def test_time_to_collision_is_the_first_touch(v):
    p, w = np.array(v[:2]), np.array(v[2:])
    t = time_to_collision(p[None], w[None])
    if t == 0.0:
        assert np.linalg.norm(p) <= 0.45
    elif math.isfinite(t):
        assert np.linalg.norm(p + t * w) == pytest.approx(0.45, abs=1e-9)
        assert all(np.linalg.norm(p + s * w) > 0.45 - 1e-9 for s in np.linspace(0.0, t, 50))
    else:  # never within 0.45 m, now or later
        s = np.linspace(0.0, 100.0, 20001)[:, None]
        assert (np.linalg.norm(p + s * w, axis=1) > 0.45 - 1e-6).all()


def test_optimal_length_goes_round_a_box_in_straight_lines(robot):
    # a wall of a box between start and goal: the way round its end, string-pulled, not the lattice
    s = Scenario(name="box", description="", task="cross", people=torch.zeros((0, 7), dtype=torch.float64),
                 start=(1.0, 1.0), goal=(7.0, 1.0), room=(8.0, 5.0), resolution=0.1,
                 obstacles=(((3.9, 0.0), (4.1, 3.0)),))
    length = optimal_length(s, robot)
    r = float(robot.footprint().circumscribed_radius)
    # above the box's middle the lethal band reaches 3 + r: any way passes above it (a lower bound);
    # over the inflated box's square corners, a cell higher, is a way (an upper bound)
    lower = 2 * math.dist((1.0, 1.0), (4.0, 3.0 + r)) - 0.25
    upper = 2 * math.dist((1.0, 1.0), (3.9 - r, 3.1 + r)) + (0.2 + 2 * r) - 0.25
    assert lower <= length <= upper


def test_the_episode_figure_gives_time_along_every_track_and_names_the_end_dot(robot):
    from torchprox.plotting import plot_episode

    s = _short("crowd-crossing", 3.0)
    name, model = cost_model("thesis-initial")
    ep = run_episode(s, model, name=name, seed=0, robot=robot)
    fig = plot_episode(s, ep)
    ax = fig.axes[0]
    labels = ax.get_legend_handles_labels()[1]
    assert "person, a dot every 1 s (colour: time)" in labels
    assert any(lab.startswith("person at the end (") for lab in labels)
    timed = [c for c in ax.collections if c.get_array() is not None]
    robot_dots, *people_dots = timed[::-1]  # the robot is drawn last
    assert people_dots and all(c.norm.vmin == robot_dots.norm.vmin and c.norm.vmax == robot_dots.norm.vmax
                               for c in people_dots)  # one time scale: the colour bar reads for everyone
