"""ROS 2 bags of plans and crowd episodes (torchprox.ros.bag), read back with an independent
decoder: mcap with mcap-ros2-support, not the rosbags that wrote them."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("rosbags", reason="writing bags needs rosbags: pip install 'torchprox[bag]'")
mcap_reader = pytest.importorskip("mcap_ros2.reader", reason="the tests read bags with mcap-ros2-support")

from torchprox.costmap import social_cost_map, to_ros_costmap
from torchprox.crowd import cost_model, run_episode
from torchprox.errors import OutputExistsError
from torchprox.ros.bag import BAG_TOPICS, write_bag
from torchprox.scenarios import CrowdSettings, builtin_scenario, save_scenario
from torchprox.social import SocialModel
from trainers.cli import main
from trainers.runs.crowd_episodes import episode_bag, run_crowd


def _messages(bag: Path) -> dict[str, list]:
    """topic -> [(log time s, schema name, decoded message)] of the bag's one MCAP file."""
    files = list(bag.glob("*.mcap"))
    assert len(files) == 1 and (bag / "metadata.yaml").is_file()
    out: dict[str, list] = {}
    for m in mcap_reader.read_ros2_messages(str(files[0])):
        out.setdefault(m.channel.topic, []).append((m.log_time_ns / 1e9, m.schema.name, m.ros_msg))
    return out


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec / 1e9


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _node_values(cost: np.ndarray) -> np.ndarray:
    """What the exported social-map node publishes for these costs (tests/test_ros_live.py)."""
    ros = to_ros_costmap(torch.as_tensor(cost), max_cost=1.0).numpy().astype(np.float64)
    return np.rint(np.minimum(ros, 250) * 100 / 254)


def test_plan_bag_holds_the_plans_map_path_poses_and_people(tmp_path):
    assert main(["plan", "--scenario", "demo", "--out", str(tmp_path), "--bag"]) == 0
    plan = json.loads((tmp_path / "plan.json").read_text())
    got = _messages(tmp_path / "plan_bag")
    assert {t: got[t][0][1] for t in got} == BAG_TOPICS
    scenario = builtin_scenario("demo")
    grid = scenario.grid()
    (t, _, occ), = got["/social_costmap"]
    assert t == 0.0 and occ.header.frame_id == "map"
    assert (occ.info.height, occ.info.width) == grid.shape and occ.info.resolution == pytest.approx(grid.resolution)
    assert (occ.info.origin.position.x, occ.info.origin.position.y) == pytest.approx(grid.origin)
    from torchprox.robot import default_robot

    model = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    with torch.no_grad():
        cost = social_cost_map(model, scenario.people.double(), default_robot().start_head_position(scenario), grid)
    data = np.asarray(occ.data, dtype=np.int8).reshape(grid.shape)
    assert np.array_equal(data, _node_values(cost.numpy())) and data.max() > 0
    (_, _, path), = got["/robot_path"]
    assert np.allclose([[p.pose.position.x, p.pose.position.y] for p in path.poses], plan["path"])
    poses = got["/robot_pose"]
    assert np.allclose([(p.pose.position.x, p.pose.position.y) for _, _, p in poses], plan["path"])
    times = [t for t, _, _ in poses]
    assert times == sorted(times) and times[0] == 0.0 and [_stamp(p) for _, _, p in poses] == pytest.approx(times)
    length = float(np.linalg.norm(np.diff(np.asarray(plan["path"]), axis=0), axis=1).sum())
    assert times[-1] == pytest.approx(length / 0.5)  # 0.5 m/s along the plan
    (_, _, people), = got["/people_markers"]
    assert np.allclose([(m.pose.position.x, m.pose.position.y) for m in people.markers],
                       scenario.people[:, :2].double().numpy())
    assert {m.action for m in people.markers} == {0}


def test_an_episode_bag_has_every_step_plan_and_map_with_the_simulation_times(tmp_path):
    scene = builtin_scenario("crowd-group")
    scene = replace(scene, crowd=replace(scene.crowd, duration_s=3.0))
    name, model = cost_model("thesis-initial")
    ep = run_episode(scene, model, name=name, seed=1, keep_maps=True)
    assert len(ep.maps) == ep.record["replans"] and len(ep.plans) >= 1
    got = _messages(episode_bag(tmp_path / "bag", scene, ep))
    poses = got["/robot_pose"]
    assert len(poses) == len(ep.times)
    for (t, _, msg), want_t, (x, y, yaw) in zip(poses, ep.times, ep.robot, strict=True):
        assert t == pytest.approx(want_t, abs=1e-9) and _stamp(msg) == pytest.approx(want_t, abs=1e-9)
        assert (msg.pose.position.x, msg.pose.position.y) == (x, y)
        assert math.remainder(_yaw(msg.pose.orientation) - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert [t for t, _, _ in got["/robot_path"]] == pytest.approx([t for t, _ in ep.plans])
    for (_, _, msg), (_, pts) in zip(got["/robot_path"], ep.plans, strict=True):
        assert np.allclose([[p.pose.position.x, p.pose.position.y] for p in msg.poses], pts)
    maps = got["/social_costmap"]
    assert len(maps) == len(ep.maps)
    for (_, _, msg), (_, cost) in zip(maps, ep.maps, strict=True):
        assert np.array_equal(np.asarray(msg.data, dtype=np.int8).reshape(scene.grid().shape),
                              _node_values(cost.astype(np.float64)))
    markers = got["/people_markers"]
    assert len(markers) == len(ep.times)
    for (_, _, msg), rows, here in zip(markers, ep.people, ep.present, strict=True):
        assert [m.id for m in msg.markers] == list(range(len(rows)))
        assert [m.action == 0 for m in msg.markers] == list(here)  # a person out of the scene is deleted
        assert np.allclose([[m.pose.position.x, m.pose.position.y] for m in msg.markers], rows[:, :2])


def test_crowd_bag_writes_one_bag_per_episode_and_refuses_an_existing_bag(tmp_path):
    scene = builtin_scenario("crowd-group")
    path = save_scenario(replace(scene, crowd=replace(scene.crowd or CrowdSettings(), duration_s=1.0)),
                         tmp_path / "short.json")
    out = tmp_path / "run"
    run_crowd(scenario=str(path), models=("none", "thesis-initial"), episodes=1, out=str(out), figures=False,
              bags=True)
    assert sorted(p.name for p in (out / "bags").iterdir()) == ["none-seed-0", "thesis-initial-seed-0"]
    none_maps = _messages(out / "bags" / "none-seed-0")["/social_costmap"]
    assert none_maps and all(max(np.asarray(m.data, dtype=np.int8)) == 0 for _, _, m in none_maps)  # no costs
    with pytest.raises(OutputExistsError):
        write_bag(out / "bags" / "none-seed-0", scene.grid(), poses=[(0.0, 1.0, 1.0, 0.0)])
