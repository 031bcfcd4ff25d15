"""What a ROS 2 navigation stack loads without torchprox: a map_server map of a scenario's social
costs and a Nav2 parameter file for a costmap layer driven by the ONNX model (``docs/deploy.md``).

Written for Nav2 (ROS 2); the conversions below are nav2_map_server's ``map_io`` and
``nav2_costmap_2d::StaticLayer``'s, which ROS 1's map_server does not share.

The map (:func:`ros_cost_image`, :func:`export_ros`)
    A binary PGM whose pixel values *are* ``costmap_2d`` costs (:func:`~torchprox.costmap.to_ros_costmap`):
    0 free, 1-252 the social cost scaled by the model's amplitude ``A`` (252 at ``A``), 254 lethal
    (the scenario's walls and obstacles). 253 (inscribed) is left to Nav2's inflation layer,
    which computes it from the robot's footprint. Row 0 of the image is the top (largest y) row,
    as map_server expects, and the YAML's ``origin`` is the lower-left corner.

    The YAML reads the pixels back into the same costs through Nav2's own conversions:
    ``mode: scale``, ``negate: 1`` (occupancy ``p = pixel / 255``), ``free_thresh: 0.0`` and
    ``occupied_thresh: 0.996``. nav2_map_server then publishes ``rint(100 p / 0.996)`` (100 for
    254), and the static layer with ``trinary_costmap: false`` turns an OccupancyGrid value ``v``
    into ``floor(254 v / 100)``: every cost comes back within 2 of the PGM's (254 stays lethal,
    0 and 1 come back free, the OccupancyGrid having 100 levels). :func:`nav2_costs_from_pgm` is that chain, written out for the tests.

The layer parameters (:func:`nav2_layer_params`)
    A Nav2 parameter file that uses Nav2's own layers only: the static layer serves the map
    above, and a second ``nav2_costmap_2d::StaticLayer`` named ``social_layer`` subscribes to
    :data:`SOCIAL_MAP_TOPIC`, where a small node publishes the people's costs as an
    OccupancyGrid, evaluating the exported ONNX model on the map's cell centres each cycle
    (``docs/deploy.md`` gives that evaluation in numpy and onnxruntime, tested). The values it
    publishes are ``rint(100 c / 254)`` for costmap_2d costs ``c``, which the static layer turns
    back into ``floor(254 v / 100)``, the chain above without the image.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import torch

from ._io import atomic_path, atomic_write_text
from .costmap import LETHAL_OBSTACLE, MAX_NON_OBSTACLE, social_cost_map, to_ros_costmap
from .errors import InvalidInputError
from .scenarios import Scenario
from .social import SocialModel

__all__ = ["FREE_THRESH", "MAP_MODE", "OCCUPIED_THRESH", "SOCIAL_MAP_TOPIC", "export_ros", "map_yaml",
           "nav2_costs_from_pgm", "nav2_layer_params", "read_pgm", "ros_cost_image", "write_pgm"]

#: map_server's mode for graded costs (trinary, the default, would make every social cell unknown).
MAP_MODE = "scale"
#: Thresholds that make map_server + the static layer give back the PGM's costs (module docstring).
FREE_THRESH = 0.0
OCCUPIED_THRESH = 0.996
#: Where the node of docs/deploy.md publishes the people's costs for the social layer.
SOCIAL_MAP_TOPIC = "/torchprox/social_map"


def ros_cost_image(model: SocialModel, scenario: Scenario, *, robot=None) -> np.ndarray:
    """(H, W) uint8 image, row 0 at the top: the scenario's social costs seen from its start
    (perception range from the head frame's floor point, SPEC decision 14) in ``costmap_2d``
    values, its obstacles lethal (254)."""
    from .planning.tasks import _head
    from .robot import RobotModel

    if not isinstance(model, SocialModel):
        raise InvalidInputError(f"the ros export needs a SocialModel, got {type(model).__name__}")
    if not isinstance(scenario, Scenario):
        raise InvalidInputError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    robot = RobotModel(dtype=torch.float64) if robot is None else robot
    head = _head(robot, scenario.start, scenario.yaw)
    with torch.no_grad():
        cost = social_cost_map(model, scenario.people.to(model.dtype), head.to(model.dtype), scenario.grid())
    ros = to_ros_costmap(cost.double().cpu(), max_cost=float(model.amplitude.detach()),
                         occupancy=torch.from_numpy(scenario.occupancy()))
    return np.ascontiguousarray(ros.numpy()[::-1])


def write_pgm(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write an (H, W) uint8 image as a binary PGM (P5, maxval 255), atomically."""
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8 or img.size == 0:
        raise InvalidInputError(f"image must be a non-empty (H, W) uint8 array, got {img.dtype} {img.shape}")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii"))
            fh.write(img.tobytes())
    return Path(path)


def read_pgm(path: str | os.PathLike) -> np.ndarray:
    """Read a PGM (P5 or P2, maxval <= 255) into an (H, W) uint8 array."""
    data = Path(path).read_bytes()
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:  # magic, width, height, maxval; '#' starts a comment
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        if end == pos:
            raise InvalidInputError(f"{str(path)!r}: truncated PGM header")
        tokens.append(data[pos:end])
        pos = end
    magic, w, h, maxval = tokens[0], int(tokens[1]), int(tokens[2]), int(tokens[3])
    if magic not in (b"P5", b"P2") or not 0 < maxval <= 255:
        raise InvalidInputError(f"{str(path)!r}: not an 8-bit PGM (magic {magic!r}, maxval {maxval})")
    if magic == b"P5":
        body = np.frombuffer(data[pos + 1:pos + 1 + w * h], dtype=np.uint8)
    else:
        body = np.array(data[pos:].split(), dtype=np.int64).astype(np.uint8)
    if body.size != w * h:
        raise InvalidInputError(f"{str(path)!r}: expected {w * h} pixels, found {body.size}")
    return body.reshape(h, w).copy()


def map_yaml(image: str, scenario: Scenario) -> str:
    """The map_server YAML for ``image`` (a file name beside the YAML) on ``scenario``'s grid."""
    grid = scenario.grid()
    x0, y0 = (float(v) for v in grid.origin)
    return (f"# map_server map of torchprox social costs: pixel values are costmap_2d costs\n"
            f"# (0 free, 1-252 social cost, 254 lethal); scale mode + negate give them back (docs/deploy.md)\n"
            f"image: {image}\n"
            f"mode: {MAP_MODE}\n"
            f"resolution: {float(grid.resolution)!r}\n"
            f"origin: [{x0!r}, {y0!r}, 0.0]\n"
            f"negate: 1\n"
            f"occupied_thresh: {OCCUPIED_THRESH!r}\n"
            f"free_thresh: {FREE_THRESH!r}\n")


def nav2_layer_params(model: SocialModel, onnx_file: str, map_yaml_file: str, *,
                      people_topic: str = "/people", social_map_topic: str = SOCIAL_MAP_TOPIC) -> str:
    """The Nav2 parameter YAML of the module docstring: the ``torchprox_social_map`` node's
    parameters (the ONNX model, the people topic, the map whose grid it publishes on, the
    amplitude ``A`` that maps to 252) and a ``global_costmap`` whose ``social_layer`` is Nav2's
    own ``StaticLayer`` subscribed to that node's OccupancyGrid."""
    if not isinstance(model, SocialModel):
        raise InvalidInputError(f"the ros export needs a SocialModel, got {type(model).__name__}")
    amplitude = float(model.amplitude.detach())
    return f"""# Nav2 parameters: torchprox social costs as a costmap layer (docs/deploy.md)
torchprox_social_map:   # the node of docs/deploy.md: runs the ONNX model, publishes an OccupancyGrid
  ros__parameters:
    model_path: "{onnx_file}"          # inputs people (N, 7), points (M, 2), robot (2,); output cost (M,)
    people_topic: "{people_topic}"                 # x, y, vx, vy, heading, gender, relationship per person
    map_yaml: "{map_yaml_file}"   # publish on this map's grid (origin, resolution, size)
    map_topic: "{social_map_topic}"
    amplitude: {amplitude:.6g}                     # the model's cost that maps to {MAX_NON_OBSTACLE}
    publish_rate_hz: 5.0
global_costmap:
  global_costmap:
    ros__parameters:
      track_unknown_space: false
      trinary_costmap: false   # keep graded costs (a costmap-wide setting: every StaticLayer reads it)
      use_maximum: true        # layers raise costs, never lower them
      plugins: ["static_layer", "social_layer", "inflation_layer"]
      static_layer:
        plugin: "nav2_costmap_2d::StaticLayer"
        map_subscribe_transient_local: true
      social_layer:
        plugin: "nav2_costmap_2d::StaticLayer"
        map_topic: "{social_map_topic}"
        map_subscribe_transient_local: false
        subscribe_to_updates: false
      inflation_layer:
        plugin: "nav2_costmap_2d::InflationLayer"
        inflation_radius: 0.55
        cost_scaling_factor: 3.0
"""


def export_ros(model: SocialModel, scenario: Scenario, out: str | os.PathLike, *, stem: str = "model",
               robot=None) -> list[Path]:
    """Write, in ``out``: ``<stem>.onnx`` (the model's cost function), ``<stem>_costmap.pgm`` and
    ``<stem>_costmap.yaml`` (the map, module docstring) and ``<stem>_nav2.yaml`` (the layer
    parameters). Returns the paths written."""
    from .export import export_model

    out = Path(out)
    image = ros_cost_image(model, scenario, robot=robot)
    written = [export_model(model, out / f"{stem}.onnx"),
               write_pgm(out / f"{stem}_costmap.pgm", image),
               atomic_write_text(out / f"{stem}_costmap.yaml", map_yaml(f"{stem}_costmap.pgm", scenario)),
               atomic_write_text(out / f"{stem}_nav2.yaml",
                                 nav2_layer_params(model, f"{stem}.onnx", f"{stem}_costmap.yaml"))]
    return written


def nav2_costs_from_pgm(image: np.ndarray, *, negate: int = 1, occupied_thresh: float = OCCUPIED_THRESH,
                        free_thresh: float = FREE_THRESH, lethal_threshold: int = 100) -> np.ndarray:
    """What Nav2 makes of the PGM: nav2_map_server's ``scale`` mode (``occ = shade`` with
    ``negate``, else ``1 - shade``; 100 above ``occupied_thresh``, 0 below ``free_thresh``, else
    ``rint(100 (occ - free) / (occupied - free))``), then the static layer's ``interpretValue``
    without ``trinary_costmap`` (254 at ``lethal_threshold`` and above, else
    ``floor(254 v / lethal_threshold)``). (H, W) uint8; no unknown cells (the PGM is opaque)."""
    shade = np.asarray(image, dtype=np.float64) / 255.0
    occ = shade if negate else 1.0 - shade
    value = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
    value = np.where(occ > occupied_thresh, 100, np.where(occ < free_thresh, 0, value))
    cost = np.where(value >= lethal_threshold, LETHAL_OBSTACLE, np.floor(value / lethal_threshold * LETHAL_OBSTACLE))
    return cost.astype(np.uint8)
