#!/usr/bin/env python3
"""torchprox social map node for ROS 2 / Nav2: runs an exported ONNX model on the people a robot
detects and publishes their costs as a nav_msgs/OccupancyGrid for Nav2's StaticLayer.

``torchprox export --format ros`` writes this file as ``STEM_social_map_node.py``, STEM being
the export's stem (the model file's name without its suffix, or the preset's name), beside
``STEM.onnx`` (the model), ``STEM_map.yaml`` + ``STEM_map.pgm`` (the obstacle map, whose grid
the costs are published on), ``STEM_costmap.yaml`` + ``STEM_costmap.pgm`` (a snapshot with the
scenario's people) and ``STEM_nav2.yaml`` (this node's parameters, map_server's and the
costmap's). It needs numpy, onnxruntime and PyYAML, and rclpy, nav_msgs, std_msgs and tf2_ros to
run as a node (not torch, not torchprox). docs/deploy.md describes it. Start it in the folder of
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
        heading (rad), gender (0 man .. 1 woman), relationship (0 family .. 1 stranger).
    map_topic: where the OccupancyGrid goes (the social layer's ``map_topic``).
    head_frame, map_frame: TF frames; the perception range is measured from the head frame's
        floor point (torchprox decision 14).
    amplitude: the model's cost that maps to costmap_2d's 252.
    publish_rate_hz: how often to publish (Hz).

OccupancyGrid values (:meth:`SocialMap.occupancy`): costmap_2d costs ``c = 252 cost / A``
capped at :data:`MAX_SOCIAL_COST` (250), then ``v = rint(100 c / 254)``, at most 98. The static
layer (``trinary_costmap: false``) turns ``v`` back into ``floor(254 v / 100)``. Nav2 releases
with ``inscribed_obstacle_cost_value`` (default 99) read 99 as the inscribed cost 253, hence the
cap: a person's costs never turn into obstacles.
"""

from __future__ import annotations

import math
from pathlib import Path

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
    """

    def __init__(self, model_path: str, map_yaml: str, amplitude: float = 1.0) -> None:
        import onnxruntime as ort
        import yaml

        if not (isinstance(amplitude, (int, float)) and math.isfinite(amplitude) and amplitude > 0):
            raise ValueError(f"amplitude must be a positive number, got {amplitude!r}")
        self.session = ort.InferenceSession(str(model_path))
        meta = yaml.safe_load(Path(map_yaml).read_text(encoding="utf-8"))
        for key in ("image", "resolution", "origin"):
            if key not in meta:
                raise ValueError(f"{map_yaml}: the map YAML has no {key!r}")
        self.resolution = float(meta["resolution"])
        self.origin = (float(meta["origin"][0]), float(meta["origin"][1]))
        self.width, self.height = _pgm_size(Path(map_yaml).parent / meta["image"])
        self.amplitude = float(amplitude)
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


def main() -> None:  # pragma: no cover - needs a ROS 2 installation
    import rclpy
    from nav_msgs.msg import OccupancyGrid
    from rclpy.node import Node
    from rclpy.time import Time
    from std_msgs.msg import Float32MultiArray
    from tf2_ros import Buffer, TransformListener

    class SocialMapNode(Node):
        def __init__(self) -> None:
            super().__init__("torchprox_social_map")
            p = {k: self.declare_parameter(k, v).value for k, v in (
                ("model_path", "model.onnx"), ("map_yaml", "model_map.yaml"), ("people_topic", "/people"),
                ("map_topic", "/torchprox/social_map"), ("head_frame", "Head"), ("map_frame", "map"),
                ("amplitude", 1.0), ("publish_rate_hz", 5.0))}
            self.map = SocialMap(p["model_path"], p["map_yaml"], p["amplitude"])
            self.map_frame, self.head_frame = p["map_frame"], p["head_frame"]
            self.people = np.zeros((0, 7), dtype=np.float32)
            self.tf = Buffer()
            self.listener = TransformListener(self.tf, self)
            self.create_subscription(Float32MultiArray, p["people_topic"], self.on_people, 10)
            self.pub = self.create_publisher(OccupancyGrid, p["map_topic"], 1)
            self.create_timer(1.0 / p["publish_rate_hz"], self.publish)

        def on_people(self, msg) -> None:
            data = np.asarray(msg.data, dtype=np.float32)
            if data.size % 7:
                self.get_logger().error(f"people message of {data.size} floats is not N x 7; ignored")
                return
            self.people = data.reshape(-1, 7)

        def publish(self) -> None:
            try:
                t = self.tf.lookup_transform(self.map_frame, self.head_frame, Time())
            except Exception as exc:  # noqa: BLE001 (TF not ready yet: tf2_ros raises several lookup error types)
                self.get_logger().warn(f"no {self.map_frame} -> {self.head_frame} transform: {exc}", once=True)
                return
            robot = np.array([t.transform.translation.x, t.transform.translation.y], dtype=np.float32)
            grid = OccupancyGrid()
            grid.header.frame_id = self.map_frame
            grid.header.stamp = self.get_clock().now().to_msg()
            grid.info.resolution = self.map.resolution
            grid.info.width, grid.info.height = self.map.width, self.map.height
            grid.info.origin.position.x, grid.info.origin.position.y = self.map.origin
            grid.info.origin.orientation.w = 1.0
            grid.data = self.map.occupancy(self.people, robot).ravel().tolist()
            self.pub.publish(grid)

    rclpy.init()
    node = SocialMapNode()
    try:
        rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":  # pragma: no cover
    main()
