"""The ROS export: the map_server map of social costs and the Nav2 layer parameters."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import yaml

import torchprox as tp
from torchprox.cli import main
from torchprox.costmap import social_cost_map, to_ros_costmap
from torchprox.planning.tasks import _head
from torchprox.robot import RobotModel
from torchprox.ros import nav2_costs_from_pgm, read_pgm, ros_cost_image, write_pgm
from torchprox.scenarios import builtin_scenario, load_scenario


def test_map_server_and_static_layer_give_the_costs_back():
    every = np.arange(255, dtype=np.uint8)[None, :]
    every = every[every != 253][None, :]  # 253 (inscribed) is never written
    back = nav2_costs_from_pgm(every).astype(int)
    assert np.abs(back - every.astype(int)).max() <= 2
    assert back[0, 0] == 0 and back[0, -1] == 254  # free stays free, lethal stays lethal
    assert (np.diff(back[0, :-1]) >= 0).all()  # the order of costs is kept
    # OccupancyGrid's 100 levels: cost 1 rounds to free, every cost from 2 up stays a cost; 252 stays below lethal
    assert back[0, 1] == 0 and (back[0, 2:253] >= 1).all() and back[0, 252] < 254


def test_ros_image_is_the_costmap_flipped_to_image_rows():
    scenario = dataclasses.replace(builtin_scenario("demo"), obstacles=(((4.0, 0.0), (4.2, 3.0)),))
    model = tp.SocialModel.from_preset("thesis-initial")
    img = ros_cost_image(model, scenario)
    robot = RobotModel(dtype=torch.float64)
    head = _head(robot, scenario.start, scenario.yaw)
    cost = social_cost_map(model, scenario.people.float(), head.float(), scenario.grid())
    ref = to_ros_costmap(cost.double(), max_cost=float(model.amplitude.detach()),
                         occupancy=torch.from_numpy(scenario.occupancy())).numpy()
    assert img.shape == scenario.grid().shape and img.dtype == np.uint8
    assert np.array_equal(img[::-1], ref)
    assert (img[scenario.occupancy()[::-1]] == 254).all() and scenario.occupancy().any()
    # the top image row is the largest y: a person near the top wall shows in the top rows
    y_person = float(scenario.people[:, 1].max())
    row = int((scenario.room[1] - y_person) / scenario.grid().resolution)
    assert img[max(row - 3, 0):row + 4].max() > 100


def test_pgm_round_trip(tmp_path):
    img = np.random.default_rng(0).integers(0, 256, (7, 5), dtype=np.uint8)
    assert np.array_equal(read_pgm(write_pgm(tmp_path / "a.pgm", img)), img)
    (tmp_path / "b.pgm").write_text("P2\n# comment\n2 2\n255\n0 1\n2 254\n")
    assert read_pgm(tmp_path / "b.pgm").tolist() == [[0, 1], [2, 254]]
    with pytest.raises(ValueError, match="uint8"):
        write_pgm(tmp_path / "c.pgm", img.astype(np.int32))


def test_cli_ros_export_is_loadable_without_torchprox(tmp_path, capsys):
    assert main(["export", "thesis-truth", "--format", "ros", "--scenario", "demo", "--out", str(tmp_path)]) == 0
    assert "wrote" in capsys.readouterr().out
    meta = yaml.safe_load((tmp_path / "thesis-truth_costmap.yaml").read_text())
    assert {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"} <= set(meta)
    scenario = load_scenario("demo")
    assert meta["resolution"] == scenario.grid().resolution and meta["origin"][:2] == list(scenario.grid().origin)
    img = read_pgm(tmp_path / meta["image"])
    want = ros_cost_image(tp.SocialModel.from_preset("thesis-truth"), scenario)
    assert np.array_equal(img, want)
    nav2 = nav2_costs_from_pgm(img, negate=meta["negate"], occupied_thresh=meta["occupied_thresh"],
                               free_thresh=meta["free_thresh"])
    assert np.abs(nav2.astype(int) - want.astype(int)).max() <= 2
    params = yaml.safe_load((tmp_path / "thesis-truth_nav2.yaml").read_text())
    glob = params["global_costmap"]["global_costmap"]["ros__parameters"]
    assert glob["plugins"] == ["static_layer", "social_layer", "inflation_layer"]
    assert glob["trinary_costmap"] is False and glob["use_maximum"] is True
    assert {glob[k]["plugin"] for k in ("static_layer", "social_layer")} == {"nav2_costmap_2d::StaticLayer"}
    node = params["torchprox_social_map"]["ros__parameters"]
    assert glob["social_layer"]["map_topic"] == node["map_topic"]
    assert (tmp_path / node["map_yaml"]).exists() and node["amplitude"] == pytest.approx(1.0)
    import onnxruntime as ort

    sess = ort.InferenceSession(str(tmp_path / node["model_path"]))
    assert [i.name for i in sess.get_inputs()] == ["people", "points", "robot"]


@pytest.mark.parametrize("fmt", ["json", "fll", "fcl", "onnx"])
def test_cli_export_formats(tmp_path, fmt):
    assert main(["export", "thesis-initial", "--format", fmt, "--out", str(tmp_path)]) == 0
    assert (tmp_path / f"thesis-initial.{fmt}").stat().st_size > 0


def test_cli_export_errors(tmp_path, capsys):
    tp.export_model(tp.SocialFIS.from_preset("thesis-initial"), tmp_path / "fis.json")
    assert main(["export", str(tmp_path / "fis.json"), "--format", "ros", "--out", str(tmp_path)]) == 2
    assert "SocialModel" in capsys.readouterr().err
    assert main(["export", "thesis-initial", "--format", "fll", "--scenario", "demo", "--out", str(tmp_path)]) == 2
    assert "--format ros" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "none.json"), "--format", "json", "--out", str(tmp_path)]) == 2
