"""The ROS export: the map_server maps, the Nav2 parameters and the social-map node."""

from __future__ import annotations

import ast
import dataclasses
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest
import torch
import yaml

import torchprox as tp
from torchprox.costmap import social_cost_map, to_ros_costmap
from torchprox.errors import OutputExistsError
from torchprox.robot import RobotModel
from torchprox.ros import (
    MAX_SOCIAL_COST,
    export_ros,
    nav2_costs_from_pgm,
    obstacle_image,
    read_pgm,
    ros_cost_image,
    ros_export_names,
    write_pgm,
)
from torchprox.scenarios import Scenario, builtin_scenario, load_scenario
from trainers.cli import main

WRITTEN = range(MAX_SOCIAL_COST + 1)  # the social costs an export writes, and 254 for obstacles


@pytest.mark.parametrize("inscribed", [99, None])  # Nav2 with and without inscribed_obstacle_cost_value
def test_map_server_and_static_layer_give_the_costs_back(inscribed):
    pixels = np.array([[*WRITTEN, 254]], dtype=np.uint8)
    back = nav2_costs_from_pgm(pixels, inscribed_value=inscribed).astype(int)[0]
    assert np.abs(back - pixels[0].astype(int)).max() <= 2
    assert back[0] == 0 and back[-1] == 254  # free stays free, lethal stays lethal
    assert back[1] == 0 and (back[2:-1] >= 1).all()  # 100 levels: cost 1 rounds to free, 2 and up stay costs
    assert (np.diff(back) >= 0).all() and back[:-1].max() < 253  # order kept; no person turns into an obstacle


def test_the_cap_is_needed_on_newer_nav2():
    # 251 and 252 would reach OccupancyGrid 99, which newer Nav2 reads as the inscribed cost 253
    back = nav2_costs_from_pgm(np.array([[251, 252]], dtype=np.uint8), inscribed_value=99)
    assert back.tolist() == [[253, 253]]


def test_ros_image_is_the_capped_costmap_flipped_to_image_rows():
    scenario = dataclasses.replace(builtin_scenario("demo"), obstacles=(((4.0, 0.0), (4.2, 3.0)),))
    model = tp.SocialModel.from_preset("thesis-initial")
    img = ros_cost_image(model, scenario)
    robot = RobotModel(dtype=torch.float64)
    head = robot.start_head_position(scenario)
    cost = social_cost_map(model, scenario.people.float(), head.float(), scenario.grid())
    ref = to_ros_costmap(cost.double(), max_cost=float(model.amplitude.detach()),
                         occupancy=torch.from_numpy(scenario.occupancy())).numpy()
    ref = np.where(ref == 254, 254, np.minimum(ref, MAX_SOCIAL_COST))
    assert img.shape == scenario.grid().shape and img.dtype == np.uint8
    assert np.array_equal(img[::-1], ref)
    assert set(np.unique(obstacle_image(scenario)).tolist()) == {0, 254}
    assert np.array_equal(obstacle_image(scenario) == 254, img == 254)


def test_image_rows_and_columns_are_where_map_server_puts_them():
    # one person at a known place, no walls: the brightest pixels (the capped plateau) centre on
    # the cell under them, at row H - 1 - floor((y - y0) / res) from the top, column floor((x - x0) / res)
    x, y = 2.33, 5.61
    s = Scenario(name="one", task="visit", people=torch.tensor([[x, y, 0, 0, 0, 0, 0.5]]), start=(8.0, 1.0),
                 goal=None, room=(10.0, 8.0), description="")
    img = ros_cost_image(tp.SocialModel.from_preset("thesis-initial"), s)
    h, _ = img.shape
    rows, cols = np.nonzero(img == img.max())
    assert abs(rows.mean() - (h - 1 - int(y / 0.05))) <= 1 and abs(cols.mean() - int(x / 0.05)) <= 1
    assert rows.max() - rows.min() < 10  # a small plateau, not a band


def test_pgm_round_trip_and_errors(tmp_path):
    img = np.random.default_rng(0).integers(0, 256, (7, 5), dtype=np.uint8)
    assert np.array_equal(read_pgm(write_pgm(tmp_path / "a.pgm", img)), img)
    (tmp_path / "b.pgm").write_text("P2\n# comment\n2 2\n255\n0 1\n2 254\n")
    assert read_pgm(tmp_path / "b.pgm").tolist() == [[0, 1], [2, 254]]
    with pytest.raises(ValueError, match="uint8"):
        write_pgm(tmp_path / "c.pgm", img.astype(np.int32))
    for name, text, match in [("d", "P2\n2 x\n255\n", "not a PGM header"), ("e", "P2\n1 1\n9\n10\n", "exceeds maxval"),
                              ("f", "P2\n2 2\n255\n1 2\n", "expected 4 pixels"), ("g", "P2 2", "truncated")]:
        (tmp_path / f"{name}.pgm").write_text(text)
        with pytest.raises(ValueError, match=match):
            read_pgm(tmp_path / f"{name}.pgm")
    with pytest.raises(ValueError, match="cannot read"):
        read_pgm(tmp_path / "missing.pgm")


def test_cli_ros_export_is_loadable_without_torchprox(tmp_path, capsys):
    assert main(["export", "thesis-truth", "--format", "ros", "--scenario", "demo", "--out", str(tmp_path)]) == 0
    assert "wrote" in capsys.readouterr().out
    scenario = load_scenario("demo")
    want = ros_cost_image(tp.SocialModel.from_preset("thesis-truth"), scenario)
    for name, expected in (("costmap", want), ("map", obstacle_image(scenario))):
        meta = yaml.safe_load((tmp_path / f"thesis-truth_{name}.yaml").read_text())
        assert {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"} <= set(meta)
        assert meta["mode"] == "scale"
        assert meta["resolution"] == scenario.grid().resolution and meta["origin"][:2] == list(scenario.grid().origin)
        img = read_pgm(tmp_path / meta["image"])
        assert np.array_equal(img, expected)
        nav2 = nav2_costs_from_pgm(img, negate=meta["negate"], occupied_thresh=meta["occupied_thresh"],
                                   free_thresh=meta["free_thresh"])
        assert np.abs(nav2.astype(int) - expected.astype(int)).max() <= 2
    params = yaml.safe_load((tmp_path / "thesis-truth_nav2.yaml").read_text())
    glob = params["global_costmap"]["global_costmap"]["ros__parameters"]
    assert glob["plugins"] == ["static_layer", "social_layer", "inflation_layer"]
    assert glob["trinary_costmap"] is False and glob["use_maximum"] is True
    assert {glob[k]["plugin"] for k in ("static_layer", "social_layer")} == {"nav2_costmap_2d::StaticLayer"}
    node = params["torchprox_social_map"]["ros__parameters"]
    assert glob["social_layer"]["map_topic"] == node["map_topic"]
    local = params["local_costmap"]["local_costmap"]["ros__parameters"]  # the controller sees the people too
    assert local["plugins"] == ["social_layer", "inflation_layer"] and local["social_layer"] == glob["social_layer"]
    assert local["trinary_costmap"] is False and local["use_maximum"] is True
    # the static layer gets the obstacles alone, so the live people are not counted twice; bare
    # names, opened in the export's folder on the robot
    assert params["map_server"]["ros__parameters"]["yaml_filename"] == node["map_yaml"] == "thesis-truth_map.yaml"
    assert node["amplitude"] == pytest.approx(1.0) and node["head_frame"] == "Head"
    import onnxruntime as ort

    sess = ort.InferenceSession(str(tmp_path / node["model_path"]))
    assert [i.name for i in sess.get_inputs()] == ["people", "points", "robot"]


def test_exported_node_publishes_the_models_costs_without_torch(tmp_path):
    assert main(["export", "thesis-initial", "--format", "ros", "--out", str(tmp_path)]) == 0
    node = json.loads(json.dumps(yaml.safe_load((tmp_path / "thesis-initial_nav2.yaml").read_text())
                                 ["torchprox_social_map"]["ros__parameters"]))
    people = [[2.0, 1.5, 0.0, 0.0, 1.0, 0.0, 0.1], [6.0, 5.0, 0.5, 0.0, 3.0, 1.0, 0.9]]
    probe = f"""
import importlib.util, json, sys
import numpy as np
spec = importlib.util.spec_from_file_location("node", {str(tmp_path / 'thesis-initial_social_map_node.py')!r})
mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)
m = mod.SocialMap({node['model_path']!r}, {node['map_yaml']!r}, {node['amplitude']!r})
occ = m.occupancy(np.array({people!r}), np.array([1.0, 1.0]))
empty = m.occupancy(np.zeros((0, 7)), np.array([1.0, 1.0]))
assert "torch" not in sys.modules, "the node pulled in torch"
np.save("occ.npy", occ); print(json.dumps([m.width, m.height, int(empty.max())]))
"""
    res = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    width, height, empty_max = json.loads(res.stdout)
    scenario = load_scenario("learning")
    assert (height, width) == scenario.grid().shape and empty_max == 0
    occ = np.load(tmp_path / "occ.npy")
    with torch.no_grad():
        cost = social_cost_map(tp.SocialModel.from_preset("thesis-initial"), torch.tensor(people),
                               torch.tensor([1.0, 1.0]), scenario.grid())
    want = np.minimum(to_ros_costmap(cost, max_cost=1.0).numpy(), MAX_SOCIAL_COST)
    back = np.floor(254 * occ.astype(np.float64) / 100)  # what the static layer makes of it
    assert occ.dtype == np.int8 and 0 <= occ.min() and occ.max() <= 98  # never Nav2's inscribed 99
    assert np.abs(back - want).max() <= 2 and want.max() > 200


@pytest.mark.parametrize("fmt", ["json", "fll", "fcl", "onnx"])
def test_cli_export_formats(tmp_path, fmt):
    assert main(["export", "thesis-initial", "--format", fmt, "--out", str(tmp_path)]) == 0
    assert (tmp_path / f"thesis-initial.{fmt}").stat().st_size > 0


def test_cli_export_errors(tmp_path, capsys):
    tp.export_model(tp.SocialFIS.from_preset("thesis-initial"), tmp_path / "fis.json")
    assert main(["export", str(tmp_path / "fis.json"), "--format", "ros", "--out", str(tmp_path)]) == 2
    assert "SocialModel" in capsys.readouterr().err
    assert main(["export", "thesis-initial", "--format", "fll", "--scenario", "learning", "--out", str(tmp_path)]) == 2
    assert "--format ros" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "none.json"), "--format", "json", "--out", str(tmp_path)]) == 2


def _strings(node):
    """Every string scalar of a parsed YAML document."""
    if isinstance(node, dict):
        return [s for v in node.values() for s in _strings(v)]
    if isinstance(node, list):
        return [s for v in node for s in _strings(v)]
    return [node] if isinstance(node, str) else []


def test_ros_export_is_portable(tmp_path):
    """nothing of the exporting machine in the parameter file; map_dir prefixes the paths."""
    model, scenario = tp.SocialModel.from_preset("thesis-initial"), builtin_scenario("demo")
    out = tmp_path / "exporting-machine-folder"
    written = export_ros(model, scenario, out, stem="m")
    assert [p.name for p in written] == ros_export_names("m") and all(p.is_file() for p in written[:-1])
    assert written[-1].is_dir() and (written[-1] / "package.xml").is_file()  # the ROS 2 package
    text = (out / "m_nav2.yaml").read_text()
    assert str(tmp_path) not in text and "exporting-machine-folder" not in text
    params = yaml.safe_load(text)
    node = params["torchprox_social_map"]["ros__parameters"]
    paths = [params["map_server"]["ros__parameters"]["yaml_filename"], node["model_path"], node["map_yaml"]]
    assert paths == ["m_map.yaml", "m.onnx", "m_map.yaml"] and all((out / p).is_file() for p in paths)
    files = [v for v in _strings(params) if re.search(r"\.(yaml|onnx|pgm|py)$", v)]  # (topics start with /)
    assert sorted(files) == sorted(paths) and not any(v.startswith(("/", "~")) or ":" in v for v in files)
    # the node's docstring names the files the export writes (STEM is the stem)
    source = (out / "m_social_map_node.py").read_text()
    names = set(re.findall(r"[\w*.-]+\.(?:py|yaml|onnx|pgm)\b", ast.get_docstring(ast.parse(source))))
    assert {"STEM_social_map_node.py", "STEM_nav2.yaml", "STEM.onnx", "STEM_map.yaml"} <= names
    for name in names:
        assert (out / name.replace("STEM", "m")).is_file(), name
    # its parameter defaults are the file names of export_ros's default stem
    assert '("model_path", "model.onnx")' in source and '("map_yaml", "model_map.yaml")' in source
    assert ros_export_names()[0] == "model.onnx" and ros_export_names()[4] == "model_map.yaml"
    # the map YAMLs name their images bare: map_server resolves them against the YAML's folder
    for name in ("m_map", "m_costmap"):
        assert yaml.safe_load((out / f"{name}.yaml").read_text())["image"] == f"{name}.pgm"
    for bad in ("", "  ", "a\nb", 3):
        with pytest.raises(tp.InvalidInputError, match="map_dir"):
            export_ros(model, scenario, tmp_path / "bad", map_dir=bad)
    assert not (tmp_path / "bad").exists()


def test_ros_export_does_not_overwrite_without_asking(tmp_path):
    """a second export into the folder raises before writing; overwrite=True
    replaces it (here with map_dir: the robot's folder prefixes every path)."""
    model, scenario = tp.SocialModel.from_preset("thesis-initial"), builtin_scenario("demo")
    written = export_ros(model, scenario, tmp_path, stem="m")
    before = {p.name: p.read_bytes() for p in written if p.is_file()}
    package = written[-1].name
    other = tp.SocialModel.from_preset("thesis-truth")
    with pytest.raises(OutputExistsError, match=r"m\.onnx.*--overwrite"):
        export_ros(other, builtin_scenario("cross-room"), tmp_path, stem="m", map_dir="/opt/robot/maps")
    assert {p.name: p.read_bytes() for p in written if p.is_file()} == before
    # one file of an export is enough, and it is the one named; nothing else is written
    (tmp_path / "n_nav2.yaml").write_text("mine\n")
    with pytest.raises(OutputExistsError, match="n_nav2.yaml"):
        export_ros(model, scenario, tmp_path, stem="n")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*before, package, "n_nav2.yaml"])
    assert (tmp_path / "n_nav2.yaml").read_text() == "mine\n"
    rewritten = export_ros(other, scenario, tmp_path, stem="m", map_dir="/opt/robot/maps/", overwrite=True)
    assert [p.name for p in rewritten] == [*before, package]
    assert (tmp_path / "m.onnx").read_bytes() != before["m.onnx"]
    text = (tmp_path / "m_nav2.yaml").read_text()
    assert str(tmp_path) not in text
    params = yaml.safe_load(text)
    node = params["torchprox_social_map"]["ros__parameters"]
    assert params["map_server"]["ros__parameters"]["yaml_filename"] == node["map_yaml"] == "/opt/robot/maps/m_map.yaml"
    assert node["model_path"] == "/opt/robot/maps/m.onnx"
    assert [v for v in _strings(params) if v.endswith((".yaml", ".onnx"))] == [
        "/opt/robot/maps/m_map.yaml", "/opt/robot/maps/m.onnx", "/opt/robot/maps/m_map.yaml"]
    with pytest.raises(tp.InvalidInputError, match="overwrite"):
        export_ros(model, scenario, tmp_path / "o", overwrite="yes")


def test_the_node_reads_people_msgs_people_with_gender_and_relationship_from_tags(tmp_path):
    """people_msgs/People (Nav2's and ROS 1's social layers' input) as the node's (N, 7) rows;
    duck-typed messages, since people_msgs is not among the PyPI wheels."""
    import importlib.util
    from types import SimpleNamespace as NS

    assert main(["export", "thesis-initial", "--format", "ros", "--out", str(tmp_path)]) == 0
    spec = importlib.util.spec_from_file_location("node", tmp_path / "thesis-initial_social_map_node.py")
    node = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(node)

    def person(name, x, y, vx, vy, **tags):
        return NS(name=name, position=NS(x=x, y=y, z=0.0), velocity=NS(x=vx, y=vy, z=0.0), reliability=1.0,
                  tagnames=list(tags), tags=[str(v) for v in tags.values()])

    msg = NS(people=[person("ann", 2.0, 1.5, 0.0, 0.5, gender=1.0, relationship=0.1),
                     person("bo", 6.0, 5.0, 0.0, 0.0)])
    rows = node.people_from_people_msg(msg, gender=0.5, relationship=1.0)
    assert rows.dtype == np.float32 and rows.shape == (2, 7)
    assert np.allclose(rows[0], [2.0, 1.5, 0.0, 0.5, math.pi / 2, 1.0, 0.1])  # heading along the velocity
    assert np.allclose(rows[1], [6.0, 5.0, 0.0, 0.0, 0.0, 0.5, 1.0])  # still: heading 0; the defaults
    assert node.people_from_people_msg(NS(people=[])).shape == (0, 7)
    for bad, match in ((person("cy", 1.0, 1.0, 0.0, 0.0, relationship="family"), "not a number"),
                       (person("di", 1.0, 1.0, 0.0, 0.0, gender=2.0), r"gender 2.0 is not in \[0, 1\]"),
                       (person("ed", float("nan"), 1.0, 0.0, 0.0), "not finite")):
        with pytest.raises(ValueError, match=match):
            node.people_from_people_msg(NS(people=[bad]))
