#!/usr/bin/env python3
"""A ROS 2 node that records a robot's approaches as a torchprox feedback log (torch-free).

Written beside the social-map node by ``torchprox export --format ros``. Each answer a person
gives (a ``std_msgs/String`` on ``answer_topic``) becomes one row of the CSV feedback log that
``torchprox fit`` reads (docs/feedback_log.md, log version 1): the person as the robot last saw
them (the people topic's N x 7 rows), where the robot's base stopped (``geometry_msgs/PoseStamped``
on ``pose_topic``) and the floor point under its head (``geometry_msgs/PointStamped`` on
``head_topic``), and what they answered.

The answer message is ``ANSWER`` or ``PERSON ANSWER``: ``ANSWER`` is ``too_close``,
``comfortable`` or ``too_far``; ``PERSON`` names the person, either an id of the ``person_ids``
parameter (one per row of the people array, in order) or a row index. Without ``PERSON`` the
person nearest the head point is the one answering (the one the robot just approached). Each
answer is an episode of its own, numbered on from the log's last one.

Every row is checked as the log's reader checks it (bounds, the head point within 20 m of the
person and 2 m of the base) before it is written: a row the reader would refuse is logged as an
error and not written, so the file stays one that ``fit`` reads. Rows are appended one whole
line at a time and flushed to disk (``fsync``) before the next message is taken, so a crash
loses at most the row in flight; a line left unfinished by a crash is cut off when the node
starts again. Needs rclpy, std_msgs and geometry_msgs, nothing else.

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=42 \\
        ./model_feedback_recorder_node.py --ros-args -p log_path:=feedback.csv
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any

#: The feedback log's columns (log version 1; torchprox.feedback.log.COLUMNS).
COLUMNS = ("version", "episode", "person", "x", "y", "vx", "vy", "heading", "gender", "relationship",
           "stop_x", "stop_y", "stop_yaw", "head_x", "head_y", "answer", "reward", "robot_state")
ANSWERS = ("too_close", "comfortable", "too_far")
#: The log's bounds (torchprox.feedback.log: MAX_COORDINATE_M, MAX_SPEED_M_S, MAX_ANGLE_RAD,
#: MAX_HEAD_DISTANCE_M, MAX_HEAD_OFFSET_M).
MAX_COORDINATE_M, MAX_SPEED_M_S, MAX_ANGLE_RAD = 1000.0, 10.0, 1000.0
MAX_HEAD_DISTANCE_M, MAX_HEAD_OFFSET_M, MIN_HEAD_DISTANCE_M = 20.0, 2.0, 1e-6


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """The heading (rad) of a quaternion's rotation about z (the base's yaw on the floor)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def parse_answer(text: str, ids: list[str], n_people: int) -> tuple[int | None, str]:
    """``(row of the person or None for the nearest, answer)`` of an answer message (module
    docstring); ValueError naming what is wrong."""
    parts = text.strip().rsplit(None, 1)
    answer = parts[-1] if parts else ""
    if answer not in ANSWERS:
        raise ValueError(f"answer {text!r}: the last word must be one of {', '.join(ANSWERS)}")
    if len(parts) == 1:
        return None, answer
    who = parts[0].strip()
    if who in ids:
        return ids.index(who), answer
    if who.isdigit() and int(who) < n_people:
        return int(who), answer
    raise ValueError(f"answer {text!r}: no person {who!r} in view (ids {ids or 'none'}, or a row below {n_people})")


def row_problem(row: dict[str, Any]) -> str | None:
    """What the log's reader would refuse in ``row`` (None: nothing)."""
    for name in ("x", "y", "stop_x", "stop_y", "head_x", "head_y"):
        if not (math.isfinite(row[name]) and abs(row[name]) <= MAX_COORDINATE_M):
            return f"{name} = {row[name]!r} is not within {MAX_COORDINATE_M:g} m of the origin"
    for name in ("vx", "vy"):
        if not (math.isfinite(row[name]) and abs(row[name]) <= MAX_SPEED_M_S):
            return f"{name} = {row[name]!r} is not a speed within {MAX_SPEED_M_S:g} m/s"
    for name in ("heading", "stop_yaw"):
        if not (math.isfinite(row[name]) and abs(row[name]) <= MAX_ANGLE_RAD):
            return f"{name} = {row[name]!r} is not an angle within {MAX_ANGLE_RAD:g} rad"
    for name in ("gender", "relationship"):
        if not (math.isfinite(row[name]) and 0.0 <= row[name] <= 1.0):
            return f"{name} = {row[name]!r} is not in [0, 1]"
    d = math.hypot(row["head_x"] - row["x"], row["head_y"] - row["y"])
    if not MIN_HEAD_DISTANCE_M <= d <= MAX_HEAD_DISTANCE_M:
        return f"the head point is {d:.6g} m from the person (at most {MAX_HEAD_DISTANCE_M:g} m, not on them)"
    offset = math.hypot(row["head_x"] - row["stop_x"], row["head_y"] - row["stop_y"])
    if offset > MAX_HEAD_OFFSET_M:
        return f"the head point is {offset:.6g} m from the robot's base (at most {MAX_HEAD_OFFSET_M:g} m)"
    person = row["person"]
    if not (0 < len(person) <= 64 and person == person.strip() and person.isprintable()):
        return f"person id {person!r} is not 1-64 printable characters without surrounding spaces"
    return None


class FeedbackLogFile:
    """The CSV file, appended one whole row at a time (module docstring)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.next_episode = 0
        data = self.path.read_bytes() if self.path.exists() else b""
        if data and not data.endswith(b"\n"):  # a crash mid-row: cut the unfinished line off
            data = data[: data.rfind(b"\n") + 1]
            with open(self.path, "r+b") as f:
                f.truncate(len(data))
                f.flush()
                os.fsync(f.fileno())
        if data:
            lines = data.decode("utf-8").splitlines()
            if not lines or tuple(next(csv.reader([lines[0]]))) != COLUMNS:
                raise ValueError(f"{self.path} is not a torchprox feedback log (its header is not the log's)")
            if len(lines) > 1:
                self.next_episode = int(next(csv.reader([lines[-1]]))[1]) + 1
        else:
            self._append(COLUMNS)

    def _append(self, cells) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, buf.getvalue().encode("utf-8"))
            os.fsync(fd)
        finally:
            os.close(fd)

    def append(self, row: dict[str, Any], robot_state: int | None = None) -> int:
        """Write ``row`` (COLUMNS' fields but version, episode, reward and robot_state) as the
        next episode; returns that episode."""
        episode = self.next_episode
        cells = ["1", str(episode)] + [repr(float(row[c])) if c not in ("person", "answer") else row[c]
                                       for c in COLUMNS[2:16]] + ["", "" if robot_state is None else str(robot_state)]
        self._append(cells)
        self.next_episode += 1
        return episode


def main() -> None:  # pragma: no cover - runs under ROS 2 (tests/test_ros_live.py starts it as a process)
    import rclpy
    from geometry_msgs.msg import PointStamped, PoseStamped
    from rclpy.node import Node
    from std_msgs.msg import Float32MultiArray, String

    class FeedbackRecorder(Node):
        def __init__(self) -> None:
            super().__init__("torchprox_feedback_recorder")
            p: dict[str, Any] = {k: self.declare_parameter(k, v).value for k, v in (
                ("log_path", "feedback_log.csv"), ("people_topic", "people_array"), ("person_ids", [""]),
                ("pose_topic", "robot_pose"), ("head_topic", "head_point"), ("answer_topic", "feedback_answer"),
                ("robot_state", -1))}
            self.ids = [i for i in p["person_ids"] if i]
            self.robot_state = None if p["robot_state"] < 0 else int(p["robot_state"])
            self.log = FeedbackLogFile(p["log_path"])
            self.people: list[list[float]] = []
            self.stop: tuple[float, float, float] | None = None
            self.head: tuple[float, float] | None = None
            self.create_subscription(Float32MultiArray, p["people_topic"], self.on_people, 10)
            self.create_subscription(PoseStamped, p["pose_topic"], self.on_pose, 10)
            self.create_subscription(PointStamped, p["head_topic"], self.on_head, 10)
            self.create_subscription(String, p["answer_topic"], self.on_answer, 10)
            self.get_logger().info(f"recording answers on {p['answer_topic']} into {p['log_path']} "
                                   f"(next episode {self.log.next_episode})")

        def on_people(self, msg) -> None:
            data = [float(v) for v in msg.data]
            if len(data) % 7:
                self.get_logger().error(f"people message of {len(data)} floats is not N x 7; ignored")
                return
            self.people = [data[i:i + 7] for i in range(0, len(data), 7)]

        def on_pose(self, msg) -> None:
            q = msg.pose.orientation
            self.stop = (msg.pose.position.x, msg.pose.position.y, yaw_of(q.x, q.y, q.z, q.w))

        def on_head(self, msg) -> None:
            self.head = (msg.point.x, msg.point.y)

        def on_answer(self, msg) -> None:
            if not self.people or self.stop is None or self.head is None:
                self.get_logger().error(f"answer {msg.data!r} before the people, the robot's pose and its head point "
                                        "were all received; not recorded")
                return
            try:
                who, answer = parse_answer(msg.data, self.ids, len(self.people))
            except ValueError as exc:
                self.get_logger().error(f"{exc}; not recorded")
                return
            hx, hy = self.head
            if who is None:
                who = min(range(len(self.people)),
                          key=lambda i: math.hypot(self.people[i][0] - hx, self.people[i][1] - hy))
            person = self.ids[who] if who < len(self.ids) else f"person{who}"
            row = dict(zip(COLUMNS[3:10], self.people[who], strict=True), person=person, answer=answer,
                       stop_x=self.stop[0], stop_y=self.stop[1], stop_yaw=self.stop[2],
                       head_x=self.head[0], head_y=self.head[1])
            problem = row_problem(row)
            if problem is not None:
                self.get_logger().error(f"answer {msg.data!r}: {problem}; not recorded (the log's reader "
                                        "would refuse it)")
                return
            episode = self.log.append(row, self.robot_state)
            self.get_logger().info(f"episode {episode}: {person} answered {answer}")

    rclpy.init()
    node = FeedbackRecorder()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):  # the rows are on disk already
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":  # pragma: no cover
    main()
