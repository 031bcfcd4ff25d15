#!/usr/bin/env python3
"""torchprox social map node for ROS 2 / Nav2: runs an exported ONNX model on the people a robot
detects and publishes their costs as a nav_msgs/OccupancyGrid for Nav2's StaticLayer.

``torchprox export --format ros`` writes this file as ``STEM_social_map_node.py``, STEM being
the export's stem (the model file's name without its suffix, or the preset's name), beside
``STEM.onnx`` (the model), ``STEM_map.yaml`` + ``STEM_map.pgm`` (the obstacle map, whose grid
the costs are published on), ``STEM_costmap.yaml`` + ``STEM_costmap.pgm`` (a snapshot with the
scenario's people) and ``STEM_nav2.yaml`` (this node's parameters, map_server's and the
costmap's). It needs numpy, onnxruntime and PyYAML, and rclpy, nav_msgs, std_msgs and
geometry_msgs to run as a node (not torch, not torchprox; ``pip install 'torchprox[ros]'`` brings
ROS 2's wheels); tf2_ros where it is installed. docs/deploy.md describes it. Start it in the folder of
the export (``STEM_nav2.yaml`` names the files there by bare name unless it was exported with
``--map-dir``; relative paths are opened against the working directory):

    python3 STEM_social_map_node.py --ros-args --params-file STEM_nav2.yaml

Parameters (node ``torchprox_social_map``, all in ``STEM_nav2.yaml``; the defaults are the
names of STEM ``model``):
    model_path: the ONNX model ``STEM.onnx`` (inputs people (N, 7), points (M, 2), robot (2,),
        float32; output cost (M,)).
    map_yaml: ``STEM_map.yaml``, the map whose grid the costs are published on (origin, resolution,
        size; its ``image`` is opened beside it).
    people_topic: std_msgs/Float32MultiArray, N x 7 row-major: x, y (m, map frame), vx, vy (m/s),
        heading (rad), gender (0 man .. 1 woman), relationship (0 family .. 1 stranger)
        (:func:`parse_people`; an empty message is no one in view; a malformed one is logged and
        ignored).
    people_timeout_s: people not refreshed for this long (s) are dropped.
    map_topic: where the OccupancyGrid goes (the social layer's ``map_topic``).
    head_frame, map_frame, use_tf: TF frames; the perception range is measured from the head
        frame's floor point (torchprox decision 14), looked up in TF where tf2_ros is installed
        and ``use_tf`` is true;
    head_topic, head_xy: else (and until TF has it) the latest geometry_msgs/PointStamped on
        ``head_topic``, or ``head_xy`` (m, map frame) until one arrives.
    amplitude: the model's cost that maps to costmap_2d's 252.
    publish_rate_hz: how often to publish at least (Hz); each people message also publishes a
        map at once, so a map follows the people by the model's computation, not by a tick.

A model or map that cannot be loaded is logged; the node stays up and tries again each cycle.

OccupancyGrid values (:meth:`SocialMap.occupancy`): costmap_2d costs ``c = 252 cost / A``
capped at :data:`MAX_SOCIAL_COST` (250), then ``v = rint(100 c / 254)``, at most 98. The static
layer (``trinary_costmap: false``) turns ``v`` back into ``floor(254 v / 100)``. Nav2 releases
with ``inscribed_obstacle_cost_value`` (default 99) read 99 as the inscribed cost 253, hence the
cap: a person's costs never turn into obstacles.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

#: The largest social cost written (costmap_2d units): 250 -> OccupancyGrid 98 -> 248 in Nav2.
MAX_SOCIAL_COST = 250
#: costmap_2d's cost at the model's amplitude A.
COST_AT_AMPLITUDE = 252


def costs_to_costmap(cost: np.ndarray, amplitude: float) -> np.ndarray:
    """Model costs -> costmap_2d costs (uint8), ``rint(252 cost / A)`` capped at 250."""
    return np.clip(np.rint(COST_AT_AMPLITUDE * np.asarray(cost, dtype=np.float64) / amplitude), 0,
                   MAX_SOCIAL_COST).astype(np.uint8)


def costmap_to_occupancy(costmap: np.ndarray) -> np.ndarray:
    """costmap_2d costs (0-250) -> OccupancyGrid values (int8, 0-98) that Nav2's StaticLayer reads back."""
    return np.rint(np.asarray(costmap, dtype=np.float64) * 100 / 254).astype(np.int8)


class SocialMap:
    """The node's computation, without ROS: the ONNX model on the map's cell centres.

    Args:
        model_path: the exported ``.onnx``.
        map_yaml: a map_server YAML; its ``resolution``, ``origin`` and image size give the grid.
        amplitude: the model's amplitude ``A``.
        threads: onnxruntime's intra-op threads (0: one per core, onnxruntime's default). Its
            threads never spin while idle here, so that they leave the cores to the robot's other
            processes between maps.
    """

    def __init__(self, model_path: str, map_yaml: str | None, amplitude: float = 1.0, *,
                 grid: tuple[float, tuple[float, float], int, int] | None = None, threads: int = 1) -> None:
        import onnxruntime as ort

        if not (isinstance(amplitude, (int, float)) and math.isfinite(amplitude) and amplitude > 0):
            raise ValueError(f"amplitude must be a positive number, got {amplitude!r}")
        if not (isinstance(threads, int) and threads >= 0):
            raise ValueError(f"threads must be an int >= 0 (0: one per core), got {threads!r}")
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        options.add_session_config_entry("session.inter_op.allow_spinning", "0")
        self.session = ort.InferenceSession(str(model_path), sess_options=options)
        self.amplitude = float(amplitude)
        if grid is None:
            import yaml

            if map_yaml is None:
                raise ValueError("give a map YAML or a grid")
            meta = yaml.safe_load(Path(map_yaml).read_text(encoding="utf-8"))
            for key in ("image", "resolution", "origin"):
                if key not in meta:
                    raise ValueError(f"{map_yaml}: the map YAML has no {key!r}")
            width, height = _pgm_size(Path(map_yaml).parent / meta["image"])
            grid = (float(meta["resolution"]), (float(meta["origin"][0]), float(meta["origin"][1])), width, height)
        self.set_grid(*grid)

    def set_grid(self, resolution: float, origin: tuple[float, float], width: int, height: int) -> None:
        """Publish on this grid from now on: ``resolution`` m a cell, ``origin`` (x, y) m of the
        bottom-left corner, ``width`` x ``height`` cells (a map the robot already has: a
        map_server YAML, or its ``nav_msgs/OccupancyGrid``'s ``info``). ValueError for a grid
        that is empty, not finite or of a non-positive resolution."""
        vals = (float(resolution), float(origin[0]), float(origin[1]))
        if not (all(math.isfinite(v) for v in vals) and vals[0] > 0 and int(width) > 0 and int(height) > 0):
            raise ValueError(f"a grid needs a positive resolution and size and a finite origin, got resolution "
                             f"{resolution!r}, origin {origin!r}, {width} x {height} cells")
        self.resolution, self.origin = vals[0], (vals[1], vals[2])
        self.width, self.height = int(width), int(height)
        xs = self.origin[0] + (np.arange(self.width) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(self.height) + 0.5) * self.resolution
        self.points = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2).astype(np.float32)

    def costs(self, people: np.ndarray, robot: np.ndarray) -> np.ndarray:
        """(height, width) float32 model costs; row 0 is the bottom row (OccupancyGrid order)."""
        people = np.asarray(people, dtype=np.float32).reshape(-1, 7)
        robot = np.asarray(robot, dtype=np.float32).reshape(2)
        if len(people) == 0:
            return np.zeros((self.height, self.width), dtype=np.float32)
        (cost,) = self.session.run(["cost"], {"people": people, "points": self.points, "robot": robot})
        return cost.reshape(self.height, self.width)

    def occupancy(self, people: np.ndarray, robot: np.ndarray) -> np.ndarray:
        """(height, width) int8 OccupancyGrid values of the people's costs (module docstring)."""
        return costmap_to_occupancy(costs_to_costmap(self.costs(people, robot), self.amplitude))


def _pgm_size(path: Path) -> tuple[int, int]:
    tokens: list[bytes] = []
    for raw in path.read_bytes().split(b"\n"):
        line = raw.split(b"#", 1)[0]
        tokens += line.split()
        if len(tokens) >= 3:
            break
    if len(tokens) < 3 or tokens[0] not in (b"P2", b"P5"):
        raise ValueError(f"{path}: not a PGM image")
    return int(tokens[1]), int(tokens[2])


def people_from_people_msg(msg, gender: float = 0.5, relationship: float = 1.0) -> np.ndarray:
    """A ``people_msgs/People`` message (what Nav2's and ROS 1's social layers read) -> (N, 7)
    float32 rows: ``x, y`` from each person's ``position``, ``vx, vy`` from ``velocity``, the
    heading along the velocity (0 for a person standing still: people_msgs carries no heading),
    and gender and relationship from the person's ``tags`` under ``tagnames`` ``"gender"`` and
    ``"relationship"`` (numbers in [0, 1]), else the ``gender`` and ``relationship`` given (the
    node's parameters ``default_gender``, 0.5, and ``default_relationship``, 1.0: a stranger).
    Raises ValueError naming the person and the field for a value that is not a finite number or
    a tag outside [0, 1]."""
    rows = []
    for i, person in enumerate(getattr(msg, "people", [])):
        name = getattr(person, "name", "") or f"#{i}"
        tags = dict(zip(list(getattr(person, "tagnames", [])), list(getattr(person, "tags", [])), strict=False))
        row = [person.position.x, person.position.y, person.velocity.x, person.velocity.y]
        row.append(math.atan2(row[3], row[2]) if (row[2] or row[3]) else 0.0)
        for key, default in (("gender", gender), ("relationship", relationship)):
            try:
                value = float(tags[key]) if key in tags else float(default)
            except ValueError:
                raise ValueError(f"person {name}: tag {key!r} = {tags[key]!r} is not a number") from None
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"person {name}: {key} {value!r} is not in [0, 1]")
            row.append(value)
        if not all(math.isfinite(v) for v in row):
            raise ValueError(f"person {name}: position or velocity {row[:4]} is not finite")
        rows.append(row)
    return np.asarray(rows, dtype=np.float32).reshape(-1, 7)


def parse_people(data) -> np.ndarray:
    """A people message's floats -> (N, 7) float32 rows (module docstring). An empty message is
    no one in view. Raises ValueError, naming the problem, for a length that is not a multiple
    of 7 or a value that is not finite."""
    arr = np.asarray(data, dtype=np.float32).reshape(-1)
    if arr.size % 7:
        raise ValueError(f"people message of {arr.size} floats is not N x 7 (x, y, vx, vy, heading, gender, "
                         "relationship)")
    rows = arr.reshape(-1, 7)
    bad = ~np.isfinite(rows)
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        raise ValueError(f"people message: row {r}, column {c} is {float(rows[r, c])!r}, not a finite number")
    return rows


def main() -> None:  # pragma: no cover - runs under ROS 2 (tests/test_ros_live.py starts it as a process)
    import time

    import rclpy
    from geometry_msgs.msg import PointStamped
    from nav_msgs.msg import OccupancyGrid
    from rclpy.node import Node
    from std_msgs.msg import Float32MultiArray

    class SocialMapNode(Node):
        def __init__(self) -> None:
            super().__init__("torchprox_social_map")
            p: dict[str, Any] = {k: self.declare_parameter(k, v).value for k, v in (
                ("model_path", "model.onnx"), ("map_yaml", "model_map.yaml"), ("people_topic", "people_array"),
                ("map_topic", "/torchprox/social_map"), ("head_topic", "head_point"), ("head_xy", [0.0, 0.0]),
                ("use_tf", True), ("head_frame", "Head"), ("map_frame", "map"), ("amplitude", 1.0),
                ("publish_rate_hz", 5.0), ("people_timeout_s", 2.0), ("people_msgs_topic", "people"),
                ("default_gender", 0.5), ("default_relationship", 1.0), ("grid_topic", ""), ("threads", 1))}
            self.params = p
            self.map: SocialMap | None = None
            self.map_frame, self.head_frame = p["map_frame"], p["head_frame"]
            self.people = np.zeros((0, 7), dtype=np.float32)
            self.people_at = -math.inf  # when the people last arrived (monotonic s)
            self.head = np.asarray(p["head_xy"], dtype=np.float32).reshape(2)
            self.tf = None
            if p["use_tf"]:
                try:  # tf2_ros is not among the PyPI wheels: the head point then comes from its topic
                    from tf2_ros import Buffer, TransformListener

                    self.tf = Buffer()
                    self.listener = TransformListener(self.tf, self)
                except ImportError:
                    self.get_logger().info(f"tf2_ros is not installed: the head floor point comes from "
                                           f"{p['head_topic']} (geometry_msgs/PointStamped) or head_xy")
            self.create_subscription(Float32MultiArray, p["people_topic"], self.on_people, 10)
            try:  # people_msgs/People, where a ROS install has it (not among the PyPI wheels)
                from people_msgs.msg import People

                self.create_subscription(People, p["people_msgs_topic"], self.on_people_msg, 10)
            except ImportError:
                self.get_logger().info(f"people_msgs is not installed: people come from {p['people_topic']} "
                                       "(std_msgs/Float32MultiArray, N x 7) only")
            self.create_subscription(PointStamped, p["head_topic"], self.on_head, 10)
            self.pub = self.create_publisher(OccupancyGrid, p["map_topic"], 1)
            self.grid: tuple[float, tuple[float, float], int, int] | None = None  # from grid_topic, if any
            if p["grid_topic"]:  # the robot's own map (map_server publishes it latched)
                from rclpy.qos import DurabilityPolicy, QoSProfile

                latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
                self.create_subscription(OccupancyGrid, p["grid_topic"], self.on_grid, latched)
            self.published_at = -math.inf
            self.create_timer(1.0 / p["publish_rate_hz"], self.tick)
            self.add_post_set_parameters_callback(self.on_parameters)
            self.load()

        def on_parameters(self, changed) -> None:
            """A new model or map without a restart: ``ros2 param set /torchprox_social_map
            model_path new.onnx`` (or map_yaml, amplitude) loads it for the next map; if it cannot
            be loaded, the error is logged and the model in use stays."""
            live = ("model_path", "map_yaml", "amplitude", "people_timeout_s")
            names = {q.name for q in changed if q.name in live}
            for q in changed:
                if q.name in names:
                    self.params[q.name] = q.value
            if names & {"model_path", "map_yaml", "amplitude"}:
                self.load()  # on failure self.map is left as it was

        def on_grid(self, msg) -> None:
            info = msg.info
            grid = (info.resolution, (info.origin.position.x, info.origin.position.y), info.width, info.height)
            try:
                if self.map is not None:
                    self.map.set_grid(*grid)
            except ValueError as exc:
                self.get_logger().error(f"{exc}; the grid in use is kept")
                return
            self.grid = grid
            self.get_logger().info(f"publishing on the grid of {self.params['grid_topic']}: {info.width} x "
                                   f"{info.height} at {info.resolution} m")

        def load(self) -> bool:
            """Load the model and the map; on failure log why and try again at the next tick."""
            try:
                self.map = SocialMap(self.params["model_path"], self.params["map_yaml"], self.params["amplitude"],
                                     grid=self.grid, threads=self.params["threads"])
            except Exception as exc:  # noqa: BLE001 (a missing file, a malformed model or YAML: log it, stay up)
                self.get_logger().error(f"cannot load the model {self.params['model_path']!r} or the map "
                                        f"{self.params['map_yaml']!r}: {exc}", throttle_duration_sec=10.0)
                return False
            self.get_logger().info(f"model {self.params['model_path']} on a {self.map.width} x {self.map.height} "
                                   f"grid at {self.map.resolution} m")
            return True

        def on_people(self, msg) -> None:
            try:
                self.people = parse_people(msg.data)
            except ValueError as exc:
                self.get_logger().error(f"{exc}; ignored, the last good people are kept")
                return
            self.people_at = time.monotonic()
            self.publish()  # at once: a map out per people message, not at the next tick

        def on_people_msg(self, msg) -> None:
            try:
                self.people = people_from_people_msg(msg, self.params["default_gender"],
                                                     self.params["default_relationship"])
            except ValueError as exc:
                self.get_logger().error(f"{exc}; ignored, the last good people are kept")
                return
            self.people_at = time.monotonic()
            self.publish()

        def on_head(self, msg) -> None:
            xy = np.array([msg.point.x, msg.point.y], dtype=np.float32)
            if not np.isfinite(xy).all():
                self.get_logger().error(f"head point {xy.tolist()} is not finite; ignored")
                return
            self.head = xy

        def head_point(self) -> np.ndarray:
            if self.tf is not None:
                from rclpy.time import Time

                try:
                    t = self.tf.lookup_transform(self.map_frame, self.head_frame, Time())
                except Exception:  # noqa: BLE001 (TF not ready yet: tf2_ros raises several lookup error types)
                    return self.head
                return np.array([t.transform.translation.x, t.transform.translation.y], dtype=np.float32)
            return self.head

        def tick(self) -> None:  # the timer: keep-alive, stale people, a moving head
            if time.monotonic() - self.published_at >= 0.9 / self.params["publish_rate_hz"]:
                self.publish()

        def publish(self) -> None:
            self.published_at = time.monotonic()
            if self.map is None and not self.load():
                return
            assert self.map is not None
            if time.monotonic() - self.people_at > self.params["people_timeout_s"] and len(self.people):
                self.get_logger().info(f"no people for {self.params['people_timeout_s']} s: dropped")
                self.people = np.zeros((0, 7), dtype=np.float32)
            grid = OccupancyGrid()
            grid.header.frame_id = self.map_frame
            grid.header.stamp = self.get_clock().now().to_msg()
            grid.info.resolution = self.map.resolution
            grid.info.width, grid.info.height = self.map.width, self.map.height
            grid.info.origin.position.x, grid.info.origin.position.y = self.map.origin
            grid.info.origin.orientation.w = 1.0
            grid.data = self.map.occupancy(self.people, self.head_point()).ravel().tolist()
            self.pub.publish(grid)

    rclpy.init()
    node = SocialMapNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":  # pragma: no cover
    main()
