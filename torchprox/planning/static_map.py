"""A scenario's static map: what of a room does not move while people do (decision 16).

:func:`static_map` builds it once per room, obstacle set and robot footprint and keeps it
(:class:`StaticMap`, read-only arrays): the planners' tasks, the feedback sources, the learners'
stops and the closed loop all read the same one instead of inflating the obstacles again.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..costmap import Grid
from ..scenarios import Scenario
from ..validate import check_instance
from .objective import inflate_obstacles

if TYPE_CHECKING:
    from ..robot import RobotModel

__all__ = ["StaticMap", "static_map"]

#: The most static maps kept (one per room, obstacle set and footprint radius).
MAX_KEPT = 16


@dataclass(frozen=True, eq=False)
class StaticMap:
    """A scenario's static map for one robot footprint.

    Attributes:
        grid: the scenario's planning :class:`~torchprox.costmap.Grid`.
        boxes: (H, W) bool, read-only: the cells the obstacle boxes overlap by any area
            (:meth:`~torchprox.scenarios.Scenario.occupancy` with ``cover=True``,
            ``beyond_room=False``).
        lethal: (H, W) bool, read-only: the cells where the robot's base may not stand: the boxes'
            cells and the space beyond the room inflated, with the walls, by the footprint's
            circumscribed radius (:func:`~torchprox.planning.objective.inflate_obstacles`). Every
            point of a free cell has the whole footprint, at any heading, inside the room and off
            every box.
        radius: the footprint's circumscribed radius (m) the obstacles are inflated by.
    """

    grid: Grid
    boxes: np.ndarray
    lethal: np.ndarray
    radius: float


_KEPT: dict[tuple, StaticMap] = {}
_LOCK = threading.Lock()


def static_map(scenario: Scenario, robot: RobotModel | None = None) -> StaticMap:
    """The :class:`StaticMap` of ``scenario`` for ``robot`` (a :class:`~torchprox.robot.RobotModel`;
    default the shipped robot), built on first use and kept (at most :data:`MAX_KEPT`), keyed by
    the room, its resolution, the obstacle boxes and the footprint's circumscribed radius: all it
    depends on."""
    from ..robot import default_robot

    check_instance("scenario", scenario, Scenario)
    robot = default_robot() if robot is None else robot
    radius = float(robot.footprint().circumscribed_radius)
    boxes_key = tuple((float(x0), float(y0), float(x1), float(y1)) for (x0, y0), (x1, y1) in scenario.obstacles)
    key = (tuple(float(v) for v in scenario.room), float(scenario.resolution), boxes_key, radius)
    with _LOCK:
        kept = _KEPT.get(key)
    if kept is not None:
        return kept
    grid = scenario.grid()
    boxes = scenario.occupancy(cover=True, beyond_room=False)
    lethal = inflate_obstacles(scenario.occupancy(cover=True), grid, radius, walls=True)
    for a in (boxes, lethal):
        a.flags.writeable = False
    made = StaticMap(grid, boxes, lethal, radius)
    with _LOCK:
        if len(_KEPT) >= MAX_KEPT:
            _KEPT.pop(next(iter(_KEPT)))
        _KEPT[key] = made
    return made
