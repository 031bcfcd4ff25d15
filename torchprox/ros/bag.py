"""ROS 2 bags of torchprox runs: what a ROS user opens in Foxglove or RViz (``rosbags``, MCAP).

:func:`write_bag` writes a rosbag2 folder (format version 9, MCAP storage, the ROS 2 Kilted
message definitions of the ``rosbags`` type store) with these topics, every message stamped
with the simulation's time (seconds from 0, as ``builtin_interfaces/Time`` and as the bag's
receive time) and in the ``map`` frame:

* ``/social_costmap`` (``nav_msgs/OccupancyGrid``): the social costs the robot planned on, in
  the values the exported social-map node publishes (0-98 for the social costs, ``rint(100 c /
  254)`` of :func:`~torchprox.costmap.to_ros_costmap`'s ``c`` capped at 250; 100 where lethal),
  row 0 at the bottom;
* ``/robot_pose`` (``geometry_msgs/PoseStamped``): the robot's base (x, y, yaw);
* ``/robot_path`` (``nav_msgs/Path``): each plan;
* ``/people_markers`` (``visualization_msgs/MarkerArray``): one cylinder per person (id = the
  person's index, 0.4 m wide), deleted while the person is out of the scene.

Why ``rosbags``: a maintained pure-Python reader and writer of rosbag2 (and MCAP) with the ROS
message definitions built in, so a bag is written without a ROS installation and opens in any
ROS 2 tool. The folder is written beside its final name and renamed into place: it is whole or
not there. ``pip install 'torchprox[bag]'`` installs it.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..costmap import Grid, to_ros_costmap
from ..errors import InvalidInputError, OutputExistsError, require_extra

__all__ = ["BAG_TOPICS", "occupancy_values", "require_rosbags", "write_bag"]

#: topic -> message type of every topic :func:`write_bag` writes.
BAG_TOPICS = {"/social_costmap": "nav_msgs/msg/OccupancyGrid", "/robot_pose": "geometry_msgs/msg/PoseStamped",
              "/robot_path": "nav_msgs/msg/Path", "/people_markers": "visualization_msgs/msg/MarkerArray"}
#: The diameter (m) and height of a person's marker.
PERSON_MARKER_M = (0.4, 1.7)


def occupancy_values(cost, amplitude: float) -> np.ndarray:
    """(H, W) int8 OccupancyGrid values of a social cost map (the exported node's: the
    ``costmap_2d`` value of :func:`~torchprox.costmap.to_ros_costmap` with ``max_cost =
    amplitude``, capped at 250, times 100/254, rounded), 100 where the cost is ``inf``."""
    c = torch.as_tensor(np.asarray(cost, dtype=np.float64))
    lethal = torch.isinf(c)
    ros = to_ros_costmap(torch.where(lethal, torch.zeros_like(c), c), max_cost=float(amplitude)).numpy()
    values = np.rint(np.minimum(ros, 250).astype(np.float64) * 100.0 / 254.0)
    return np.where(lethal.numpy(), 100, values).astype(np.int8)


def require_rosbags() -> None:
    """Raise :class:`~torchprox.errors.MissingExtraError` now if ``rosbags`` is not installed
    (before a long run that would write bags at its end)."""
    _typestore()


def _typestore():
    typesys = require_extra("rosbags.typesys", "bag", "writing a ROS 2 bag", package="rosbags")
    return typesys.get_typestore(typesys.Stores.ROS2_KILTED)


class _Messages:
    """Message constructors of the type store, with the fields a torchprox bag leaves unset."""

    def __init__(self, ts, frame: str) -> None:
        self.t, self.frame = ts.types, frame

    def stamp(self, seconds: float):
        sec = math.floor(seconds)
        return self.t["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=round((seconds - sec) * 1e9) % 10**9)

    def header(self, seconds: float):
        return self.t["std_msgs/msg/Header"](stamp=self.stamp(seconds), frame_id=self.frame)

    def pose(self, x: float, y: float, yaw: float = 0.0, z: float = 0.0):
        t = self.t
        return t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
                                          orientation=t["geometry_msgs/msg/Quaternion"](
                                              x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))

    def pose_stamped(self, seconds: float, x: float, y: float, yaw: float):
        return self.t["geometry_msgs/msg/PoseStamped"](header=self.header(seconds), pose=self.pose(x, y, yaw))

    def path(self, seconds: float, points: np.ndarray):
        pts = np.asarray(points, dtype=np.float64)
        yaws = np.arctan2(np.diff(pts[:, 1]), np.diff(pts[:, 0])) if len(pts) > 1 else np.zeros(1)
        yaws = np.append(yaws, yaws[-1])
        return self.t["nav_msgs/msg/Path"](header=self.header(seconds), poses=[
            self.pose_stamped(seconds, p[0], p[1], float(a)) for p, a in zip(pts, yaws, strict=True)])

    def grid(self, seconds: float, grid: Grid, values: np.ndarray):
        t = self.t
        h, w = grid.shape
        info = t["nav_msgs/msg/MapMetaData"](map_load_time=self.stamp(seconds), resolution=float(grid.resolution),
                                             width=int(w), height=int(h),
                                             origin=self.pose(grid.origin[0], grid.origin[1]))
        return t["nav_msgs/msg/OccupancyGrid"](header=self.header(seconds), info=info,
                                               data=np.ascontiguousarray(values, dtype=np.int8).reshape(-1))

    def markers(self, seconds: float, people: np.ndarray, present: np.ndarray):
        t = self.t
        d, height = PERSON_MARKER_M
        out = []
        for i, (row, here) in enumerate(zip(people, present, strict=True)):
            yaw = math.atan2(float(row[3]), float(row[2])) if len(row) >= 4 and (row[2] or row[3]) else 0.0
            out.append(t["visualization_msgs/msg/Marker"](
                header=self.header(seconds), ns="people", id=i, type=3, action=0 if here else 2,
                pose=self.pose(row[0], row[1], yaw, z=height / 2),
                scale=t["geometry_msgs/msg/Vector3"](x=d, y=d, z=height),
                color=t["std_msgs/msg/ColorRGBA"](r=0.85, g=0.33, b=0.1, a=0.9),
                lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False, points=[],
                colors=[], texture_resource="",
                texture=t["sensor_msgs/msg/CompressedImage"](header=self.header(seconds), format="",
                                                             data=np.zeros(0, dtype=np.uint8)),
                uv_coordinates=[], text=f"person {i}", mesh_resource="",
                mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
                mesh_use_embedded_materials=False))
        return t["visualization_msgs/msg/MarkerArray"](markers=out)


def write_bag(path: str | os.PathLike, grid: Grid, *, poses: Sequence[tuple[float, float, float, float]] = (),
              paths: Sequence[tuple[float, Any]] = (), people: Sequence[tuple[float, Any, Any]] = (),
              maps: Sequence[tuple[float, Any]] = (), amplitude: float = 1.0, frame_id: str = "map",
              overwrite: bool = False) -> Path:
    """Write a ROS 2 bag (module docstring) at ``path`` (a folder, as rosbag2 makes them).

    Args:
        path: the bag's folder; refused if it exists unless ``overwrite``.
        grid: the :class:`~torchprox.costmap.Grid` of the maps.
        poses: ``(t s, x m, y m, yaw rad)`` of the robot's base.
        paths: ``(t s, (P, 2) m)`` of each plan.
        people: ``(t s, (N, >= 4) rows x, y, vx, vy, ..., (N,) bool present)``.
        maps: ``(t s, (H, W) social cost)`` (``inf`` lethal).
        amplitude: the cost that maps to ``costmap_2d`` 252 (:func:`occupancy_values`).
        frame_id: the frame of every message.
        overwrite: replace an existing bag at ``path``.

    Returns:
        The bag's folder.

    Raises:
        MissingExtraError: ``rosbags`` is not installed.
        OutputExistsError: ``path`` exists and ``overwrite`` is False.
        InvalidInputError: a time that is negative or not finite, or a map not of ``grid``'s shape.
    """
    ts = _typestore()  # first: a missing rosbags is a MissingExtraError naming the extra
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{str(path)!r} already exists; pass overwrite=True (--overwrite) to replace it")
    msgs = _Messages(ts, frame_id)
    records: list[tuple[float, str, Any]] = []
    for t_s, x, y, yaw in poses:
        records.append((t_s, "/robot_pose", msgs.pose_stamped(t_s, x, y, yaw)))
    for t_s, pts in paths:
        records.append((t_s, "/robot_path", msgs.path(t_s, pts)))
    for t_s, rows, here in people:
        records.append((t_s, "/people_markers", msgs.markers(t_s, np.asarray(rows, dtype=np.float64),
                                                             np.asarray(here, dtype=bool))))
    for t_s, cost in maps:
        c = np.asarray(cost, dtype=np.float64)
        if c.shape != tuple(grid.shape):
            raise InvalidInputError(f"maps: a map of shape {c.shape}, the grid is {tuple(grid.shape)}")
        records.append((t_s, "/social_costmap", msgs.grid(t_s, grid, occupancy_values(c, amplitude))))
    for t_s, _, _ in records:
        if not (math.isfinite(t_s) and t_s >= 0):
            raise InvalidInputError(f"a message time must be finite and >= 0 s, got {t_s!r}")
    records.sort(key=lambda r: r[0])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    bag = tmp / path.name
    try:
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conns = {topic: writer.add_connection(topic, kind, typestore=ts) for topic, kind in BAG_TOPICS.items()}
            for t_s, topic, msg in records:
                writer.write(conns[topic], round(t_s * 1e9), ts.serialize_cdr(msg, BAG_TOPICS[topic]))
        if path.exists():
            shutil.rmtree(path)
        os.replace(bag, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path
