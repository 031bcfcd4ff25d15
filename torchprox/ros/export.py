"""What a ROS 2 navigation stack loads without torchprox: a map_server map of a scenario's social
costs and a Nav2 parameter file for a costmap layer driven by the ONNX model (``docs/deploy.md``).

Written for Nav2 (ROS 2); the conversions below are nav2_map_server's ``map_io`` and
``nav2_costmap_2d::StaticLayer``'s, which ROS 1's map_server does not share.

The maps (:func:`ros_cost_image`, :func:`export_ros`)
    Binary PGMs whose pixel values *are* ``costmap_2d`` costs (:func:`~torchprox.costmap.to_ros_costmap`):
    0 free, 1-250 the social cost (``rint(252 cost / A)`` for the model's amplitude ``A``, capped
    at :data:`MAX_SOCIAL_COST`), 254 lethal (the scenario's walls and obstacles). 253 (inscribed)
    is left to Nav2's inflation layer, which computes it from the robot's footprint. Row 0 of the
    image is the top (largest y) row, as map_server expects, and the YAML's ``origin`` is the
    lower-left corner. ``STEM_costmap`` holds the scenario's people as seen from its start (a
    snapshot: a fixed scene, RViz, a robot without a people detector); ``STEM_map`` the
    obstacles alone, for the static layer under a live social layer, which would otherwise count
    the snapshot's people beside the live ones.

    The YAML reads the pixels back into the same costs through Nav2's own conversions:
    ``mode: scale``, ``negate: 1`` (occupancy ``p = pixel / 255``), ``free_thresh: 0.0`` and
    ``occupied_thresh: 0.996``. nav2_map_server then publishes ``rint(100 p / 0.996)`` (100 for
    254), and the static layer with ``trinary_costmap: false`` turns an OccupancyGrid value ``v``
    into ``floor(254 v / 100)``: every cost comes back within 2 of the PGM's (254 stays lethal,
    0 and 1 come back free, the OccupancyGrid having 100 levels). The cap at 250 keeps the
    social costs at OccupancyGrid 98 and below: Nav2 releases with the costmap parameter
    ``inscribed_obstacle_cost_value`` (default 99) read 99 as the inscribed cost 253, which
    would turn a person's centre (251-252) into an obstacle. :func:`nav2_costs_from_pgm` is
    that chain, written out for the tests.

The layer parameters (:func:`nav2_layer_params`) and the node
    A Nav2 parameter file that uses Nav2's own layers only: the static layer serves the
    obstacle map, and a second ``nav2_costmap_2d::StaticLayer`` named ``social_layer``
    subscribes to :data:`SOCIAL_MAP_TOPIC`. There the node written beside it
    (``STEM_social_map_node.py``, from ``torchprox/data/social_map_node.py``: numpy,
    onnxruntime, PyYAML and rclpy, no torch) publishes the detected people's costs as an
    OccupancyGrid, evaluating the exported ONNX model on the map's cell centres each cycle. It
    publishes ``rint(100 c / 254)`` for costmap_2d costs ``c`` capped at 250, which the static
    layer turns back into ``floor(254 v / 100)``: the chain above without the image.

Paths (:func:`export_ros`'s ``map_dir``)
    Nothing of the exporting machine is written: the Nav2 parameter file names the model and the
    obstacle map by their bare file names (``STEM.onnx``, ``STEM_map.yaml``), or under
    ``map_dir`` (``--map-dir DIR``), the folder where the files will live on the robot. Nav2
    does not resolve a parameter's path against the parameter file: map_server opens
    ``yaml_filename``, and the node its ``model_path`` and ``map_yaml``, relative to the
    process's working directory. So either start the nodes in the export's folder, or export
    with ``map_dir`` the folder's absolute path on the robot. Inside a map YAML, ``image`` *is*
    resolved against the YAML's own folder (nav2_map_server's ``map_io``), so the bare
    ``STEM_map.pgm`` written there works wherever the folder goes (docs/deploy.md).
"""

from __future__ import annotations

import json
import os
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING

import numpy as np
import torch

from ..costmap import INSCRIBED_OBSTACLE, LETHAL_OBSTACLE, social_cost_map, to_ros_costmap
from ..errors import InvalidInputError, OutputExistsError
from ..io import atomic_path, atomic_write_text
from ..scenarios import Scenario
from ..social import SocialModel
from ..validate import check_bool, check_instance

if TYPE_CHECKING:
    from ..robot import RobotModel

__all__ = ["FREE_THRESH", "MAP_MODE", "MAX_SOCIAL_COST", "OCCUPIED_THRESH", "SOCIAL_MAP_TOPIC", "export_ros",
           "map_yaml", "nav2_costs_from_pgm", "nav2_layer_params", "obstacle_image", "read_pgm", "ros_cost_image",
           "ros_export_names", "write_pgm"]

#: map_server's mode for graded costs (trinary, the default, would make every social cell unknown).
MAP_MODE = "scale"
#: Thresholds that make map_server + the static layer give back the PGM's costs (module docstring).
FREE_THRESH = 0.0
OCCUPIED_THRESH = 0.996
#: The largest social cost written: 250 -> OccupancyGrid 98 -> 248 in Nav2 (module docstring).
MAX_SOCIAL_COST = 250
#: Where the node of docs/deploy.md publishes the people's costs for the social layer.
SOCIAL_MAP_TOPIC = "/torchprox/social_map"


def _check_model(model) -> SocialModel:
    """``model``, which must be a :class:`SocialModel` (the ros export needs the people's costs)."""
    return check_instance("model", model, SocialModel, what="a SocialModel (the ros export needs one)")


def ros_cost_image(model: SocialModel, scenario: Scenario, *, robot: RobotModel | None = None) -> np.ndarray:
    """(H, W) uint8 image, row 0 at the top: the scenario's social costs seen from its start
    (perception range from the head frame's floor point, decision 14) in ``costmap_2d``
    values capped at :data:`MAX_SOCIAL_COST`, its obstacles lethal (254)."""
    from ..robot import default_robot

    _check_model(model)
    check_instance("scenario", scenario, Scenario)
    robot = default_robot() if robot is None else robot
    head = robot.start_head_position(scenario)
    with torch.no_grad():
        cost = social_cost_map(model, scenario.people.to(model.dtype), head.to(model.dtype), scenario.grid())
    ros = to_ros_costmap(cost.double().cpu(), max_cost=float(model.amplitude.detach()),
                         occupancy=torch.from_numpy(scenario.occupancy())).numpy()
    ros = np.where(ros < LETHAL_OBSTACLE, np.minimum(ros, MAX_SOCIAL_COST), ros).astype(np.uint8)
    return np.ascontiguousarray(ros[::-1])


def obstacle_image(scenario: Scenario) -> np.ndarray:
    """(H, W) uint8 image, row 0 at the top: the scenario's obstacles lethal (254), the rest free (0)."""
    check_instance("scenario", scenario, Scenario)
    occ = scenario.occupancy()
    return np.ascontiguousarray(np.where(occ, LETHAL_OBSTACLE, 0).astype(np.uint8)[::-1])


def write_pgm(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write an (H, W) uint8 image as a binary PGM (P5, maxval 255), atomically."""
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8 or img.size == 0:
        raise InvalidInputError(f"image must be a non-empty (H, W) uint8 array, got {img.dtype} {img.shape}")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii"))
        fh.write(img.tobytes())
    return Path(path)


def read_pgm(path: str | os.PathLike) -> np.ndarray:
    """Read an 8-bit PGM (P5 or P2; maxval <= 255, values as stored, not rescaled) into an
    (H, W) uint8 array. Raises :class:`InvalidInputError` naming the file and the problem."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InvalidInputError(f"cannot read PGM {str(p)!r}: {exc.strerror or exc}") from None
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:  # magic, width, height, maxval; '#' starts a comment
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            nl = data.find(b"\n", pos)
            pos = len(data) if nl < 0 else nl + 1
            continue
        end = pos
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        if end == pos:
            raise InvalidInputError(f"{str(p)!r}: truncated PGM header")
        tokens.append(data[pos:end])
        pos = end
    if tokens[0] not in (b"P5", b"P2") or not all(t.isdigit() for t in tokens[1:]):
        raise InvalidInputError(f"{str(p)!r}: not a PGM header (got {b' '.join(tokens)!r})")
    w, h, maxval = (int(t) for t in tokens[1:])
    if w < 1 or h < 1 or not 0 < maxval <= 255:
        raise InvalidInputError(f"{str(p)!r}: need an 8-bit PGM of positive size, got {w}x{h}, maxval {maxval}")
    if tokens[0] == b"P5":
        body = np.frombuffer(data[pos + 1:pos + 1 + w * h], dtype=np.uint8).astype(np.int64)
    else:
        words = data[pos:].split()
        if not all(t.isdigit() for t in words):
            raise InvalidInputError(f"{str(p)!r}: a P2 pixel is not a non-negative integer")
        body = np.array([int(t) for t in words], dtype=np.int64)
    if body.size != w * h:
        raise InvalidInputError(f"{str(p)!r}: expected {w * h} pixels, found {body.size}")
    if body.size and body.max() > maxval:
        raise InvalidInputError(f"{str(p)!r}: pixel value {int(body.max())} exceeds maxval {maxval}")
    return body.astype(np.uint8).reshape(h, w)


def map_yaml(image: str, scenario: Scenario) -> str:
    """The map_server YAML for ``image`` (a file name beside the YAML) on ``scenario``'s grid."""
    grid = scenario.grid()
    x0, y0 = (float(v) for v in grid.origin)
    return (f"# map_server map from torchprox: pixel values are costmap_2d costs\n"
            f"# (0 free, 1-250 social cost, 254 lethal); scale mode + negate give them back (docs/deploy.md)\n"
            f"image: {json.dumps(image)}\n"
            f"mode: {MAP_MODE}\n"
            f"resolution: {float(grid.resolution)!r}\n"
            f"origin: [{x0!r}, {y0!r}, 0.0]\n"
            f"negate: 1\n"
            f"occupied_thresh: {OCCUPIED_THRESH!r}\n"
            f"free_thresh: {FREE_THRESH!r}\n")


def nav2_layer_params(model: SocialModel, onnx_file: str | os.PathLike, map_yaml_file: str | os.PathLike, *,
                      people_topic: str = "people_array", social_map_topic: str = SOCIAL_MAP_TOPIC,
                      head_frame: str = "Head") -> str:
    """The Nav2 parameter YAML of the module docstring:

    * ``map_server``: serves ``map_yaml_file`` (the obstacle map) for the static layer;
    * ``torchprox_social_map``: the node shipped beside it (``*_social_map_node.py``): the ONNX
      model, the people topic, the map whose grid it publishes on, the head frame and the
      amplitude ``A`` that maps to 252;
    * ``global_costmap``: the static layer, a ``social_layer`` that is Nav2's own
      ``StaticLayer`` subscribed to the node's OccupancyGrid, and the inflation layer;
    * ``local_costmap``: the same ``social_layer`` and inflation, so that the controller's
      rolling window sees the people as the planner does (the robot's own sensor layers go
      before them in ``plugins``).

    ``onnx_file`` and ``map_yaml_file`` are written as given (strings on the robot, not
    resolved here). A relative path is opened by map_server and the node relative to their
    working directory, not to this file's folder (module docstring, Paths): :func:`export_ros`
    writes bare file names, or names under its ``map_dir``."""
    _check_model(model)
    amplitude = float(model.amplitude.detach())  # written as a float: rclpy refuses 1 for a DOUBLE
    q = json.dumps  # a YAML-safe quoted string
    # the social layer (Nav2's StaticLayer on the node's OccupancyGrid, which it also copies into a
    # rolling window) and the inflation, the same in both costmaps
    layers = f"""      social_layer:
        plugin: "nav2_costmap_2d::StaticLayer"
        map_topic: {q(social_map_topic)}
        map_subscribe_transient_local: false
        subscribe_to_updates: false
      inflation_layer:
        plugin: "nav2_costmap_2d::InflationLayer"
        inflation_radius: 0.55
        cost_scaling_factor: 3.0
"""
    return f"""# Nav2 parameters: torchprox social costs as a costmap layer (docs/deploy.md)
map_server:
  ros__parameters:
    yaml_filename: {q(str(map_yaml_file))}   # the obstacles alone: the people come from the social layer
torchprox_social_map:   # the node written beside this file: runs the ONNX model, publishes an OccupancyGrid
  ros__parameters:
    model_path: {q(str(onnx_file))}   # inputs people (N, 7), points (M, 2), robot (2,); output cost (M,)
    map_yaml: {q(str(map_yaml_file))}   # publish on this map's grid (origin, resolution, size) ...
    grid_topic: ""   # ... or on the grid of the robot's own map on this topic (e.g. "map", map_server's)
    people_topic: {q(people_topic)}   # std_msgs/Float32MultiArray, N x 7: x, y, vx, vy, heading, gender, relationship
    people_msgs_topic: "people"   # people_msgs/People too, where installed (gender, relationship from its tags)
    default_gender: 0.5   # for a people_msgs person without a "gender" tag (0 man .. 1 woman)
    default_relationship: 1.0   # ... without a "relationship" tag (0 family .. 1 stranger)
    people_timeout_s: 2.0   # people not refreshed for this long are dropped
    map_topic: {q(social_map_topic)}
    head_frame: {q(head_frame)}   # the perception range is measured from this frame's floor point (TF) ...
    use_tf: true
    head_topic: "head_point"   # ... or from geometry_msgs/PointStamped here (no tf2_ros) ...
    head_xy: [0.0, 0.0]   # ... or this point (m, map frame) until one arrives
    map_frame: "map"
    amplitude: {amplitude!r}   # the model's cost that maps to 252 (social costs are capped at {MAX_SOCIAL_COST})
    publish_rate_hz: 5.0
    threads: 1   # onnxruntime's threads (0: one per core); they never spin while idle, leaving the cores to the robot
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
{layers}local_costmap:   # the controller's rolling window sees the people too
  local_costmap:
    ros__parameters:
      trinary_costmap: false
      use_maximum: true
      plugins: ["social_layer", "inflation_layer"]   # put the robot's sensor layers (obstacle_layer, voxel_layer) first
{layers}"""


def ros_export_names(stem: str = "model") -> list[str]:
    """The names :func:`export_ros` writes for ``stem``, in the order it writes them: its files,
    then the ROS 2 package's folder (:func:`~torchprox.ros.package.ros_package_name`)."""
    from .package import ros_package_name

    if not isinstance(stem, str) or not stem or "/" in stem or "\\" in stem:
        raise InvalidInputError(f"stem must be a file-name stem without a folder, got {stem!r}")
    return [f"{stem}.onnx", f"{stem}_costmap.pgm", f"{stem}_costmap.yaml", f"{stem}_map.pgm", f"{stem}_map.yaml",
            f"{stem}_nav2.yaml", f"{stem}_social_map_node.py", f"{stem}_feedback_recorder_node.py",
            ros_package_name(stem)]


def _robot_path(map_dir: str | None, name: str) -> str:
    """``name`` as the robot opens it: bare, or under ``map_dir`` (a POSIX folder on the robot)."""
    return name if map_dir is None else str(PurePosixPath(map_dir) / name)


def export_ros(model: SocialModel, scenario: Scenario, out: str | os.PathLike, *, stem: str = "model",
               robot: RobotModel | None = None, map_dir: str | None = None, overwrite: bool = False) -> list[Path]:
    """Write, in ``out`` (the names of :func:`ros_export_names`):

    * ``<stem>.onnx``: the model's cost function;
    * ``<stem>_costmap.pgm`` + ``.yaml``: the scenario's social costs and obstacles (module docstring);
    * ``<stem>_map.pgm`` + ``.yaml``: its obstacles alone, for the static layer;
    * ``<stem>_nav2.yaml``: the Nav2 parameters (:func:`nav2_layer_params`);
    * ``<stem>_social_map_node.py``: the ROS 2 node that feeds the social layer (numpy,
      onnxruntime, PyYAML and rclpy; no torch);
    * ``<stem>_feedback_recorder_node.py``: a ROS 2 node that records the robot's approaches and
      the people's answers as the feedback log ``torchprox fit`` reads (rclpy only);
    * ``torchprox_<stem>/``: all of it as a ROS 2 ``ament_python`` package with a launch file
      (:mod:`torchprox.ros.package`).

    Args:
        map_dir: the folder where these files will live on the robot (``--map-dir``; a POSIX
            path, best absolute, e.g. ``/opt/robot/maps``). The parameter file then names
            ``map_dir/<stem>.onnx`` and ``map_dir/<stem>_map.yaml``. None (default): bare file
            names, which map_server and the node open relative to their working directory, so
            start them in the folder the files are in (module docstring, Paths). Nothing of
            ``out`` is written into any file.
        overwrite: replace files of an earlier export. False (default): if any of the files
            exists in ``out``, raise :class:`~torchprox.errors.OutputExistsError` naming the
            first one, before anything is written.

    Returns the paths written."""
    from ..export import export_model

    names = ros_export_names(stem)
    if map_dir is not None:
        if isinstance(map_dir, os.PathLike):
            map_dir = os.fspath(map_dir)
        if not isinstance(map_dir, str) or not map_dir.strip() or any(ch in map_dir for ch in "\n\r\0"):
            raise InvalidInputError(f"map_dir must be a non-empty folder path (on the robot), got {map_dir!r}")
    check_bool("overwrite", overwrite)
    out = Path(out)
    if not overwrite:
        for name in names:
            if os.path.lexists(out / name):
                raise OutputExistsError(f"{str(out / name)!r} already exists; pass --overwrite (overwrite=True) "
                                        f"to replace it and the rest of the ros export")
    image = ros_cost_image(model, scenario, robot=robot)
    node_source = Path(__file__).resolve().parent.parent / "data" / "social_map_node.py"
    recorder_source = node_source.with_name("feedback_recorder_node.py")
    onnx, costmap_pgm, costmap_yaml, map_pgm, map_yaml_name, nav2, node, recorder, _ = names
    params = nav2_layer_params(model, _robot_path(map_dir, onnx), _robot_path(map_dir, map_yaml_name))
    written = [export_model(model, out / onnx),
               write_pgm(out / costmap_pgm, image),
               atomic_write_text(out / costmap_yaml, map_yaml(costmap_pgm, scenario)),
               write_pgm(out / map_pgm, obstacle_image(scenario)),
               atomic_write_text(out / map_yaml_name, map_yaml(map_pgm, scenario)),
               atomic_write_text(out / nav2, params),
               atomic_write_text(out / node, node_source.read_text(encoding="utf-8")),
               atomic_write_text(out / recorder, recorder_source.read_text(encoding="utf-8"))]
    for name in (node, recorder):
        os.chmod(out / name, 0o755)  # nodes a user (or ros2 run) can start as they are
    from .package import write_ros_package

    written.append(write_ros_package(out, stem, nav2_params=out / nav2,
                                     data=[out / onnx, out / map_pgm, out / map_yaml_name],
                                     nodes={"social_map_node": out / node, "feedback_recorder_node": out / recorder}))
    return written


def nav2_costs_from_pgm(image: np.ndarray, *, negate: int = 1, occupied_thresh: float = OCCUPIED_THRESH,
                        free_thresh: float = FREE_THRESH, lethal_threshold: int = 100,
                        inscribed_value: int | None = 99) -> np.ndarray:
    """What Nav2 makes of the PGM: nav2_map_server's ``scale`` mode (``occ = shade`` with
    ``negate``, else ``1 - shade``; 100 above ``occupied_thresh``, 0 below ``free_thresh``, else
    ``rint(100 (occ - free) / (occupied - free))``), then the static layer's ``interpretValue``
    without ``trinary_costmap``: 253 at ``inscribed_value`` (the costmap parameter
    ``inscribed_obstacle_cost_value`` of newer Nav2 releases, default 99; None for releases
    without it), 254 at ``lethal_threshold`` and above, else ``floor(254 v / lethal_threshold)``.
    (H, W) uint8; no unknown cells (the PGM is opaque)."""
    shade = np.asarray(image, dtype=np.float64) / 255.0
    occ = shade if negate else 1.0 - shade
    value = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
    value = np.where(occ > occupied_thresh, 100, np.where(occ < free_thresh, 0, value))
    cost = np.where(value >= lethal_threshold, LETHAL_OBSTACLE, np.floor(value / lethal_threshold * LETHAL_OBSTACLE))
    if inscribed_value is not None:
        cost = np.where(value == inscribed_value, INSCRIBED_OBSTACLE, cost)
    return cost.astype(np.uint8)
