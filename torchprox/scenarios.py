"""Scenarios: people with states and social factors, static obstacles, the room, the robot's start
and goal; a documented JSON file format, the thesis' built-in scenarios, and a seeded generator.

The file format (``*.json``, UTF-8, version 2; version-1 files still load) is specified in
``docs/scenarios.md``: every field, its unit, default and limits. In short::

    {"format": "torchprox.scenario", "version": 1, "name": "cross-room", "description": "...",
     "task": "cross",                                                 # or "visit", "approach"
     "room": {"width": 10.0, "height": 8.0, "resolution": 0.05},      # metres; origin (0, 0)
     "robot": {"start": [0.7, 0.7], "yaw": 0.0, "goal": [9.3, 7.3]},  # m, rad; goal null for visit/approach
     "people": [{"x": 3.0, "y": 2.5, "vx": 0.0, "vy": 0.0, "heading": 1.57,
                 "gender": 0.0, "relationship": 0.9}],                # m, m/s, rad, 0..1, 0..1
     "obstacles": [{"min": [4.0, 0.0], "max": [4.2, 3.0]}]}           # axis-aligned boxes, metres

Version 2 adds people who walk: a person may carry ``"waypoints": [[x, y], ...]`` (m), ``"speed"``
(preferred walking speed, m/s) and ``"loop"`` (walk the waypoints round and round), and the
scenario a ``"crowd"`` object with the closed loop's settings (:class:`CrowdSettings`). A file
that uses neither is written as version 1, so every version-1 file reads and writes as before.

A person's ``vx``, ``vy`` and ``heading`` default to 0 (a missing ``heading`` is 0 rad: facing
+x); ``resolution`` to 0.05 m, ``yaw`` to 0 rad, ``description`` to "", ``obstacles`` to none.
The room's walls are the grid's edges (planners treat everything outside the grid as lethal).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .costmap import MAX_GRID_CELLS, Grid, grid_cells
from .errors import FileFormatError, InvalidInputError
from .io import atomic_write_text, read_json
from .metrics import PERSON_RADIUS, ROBOT_RADIUS
from .social import PEOPLE_COLUMNS, validate_people
from .validate import brief, finite_real

__all__ = [
    "BUILTIN_SCENARIOS",
    "CROWD_SCENARIOS",
    "MAX_NAME_LENGTH",
    "MAX_OBSTACLES",
    "MAX_PEOPLE",
    "MAX_WAYPOINTS",
    "MIN_CLEARANCE",
    "TASKS",
    "WAYPOINT_MARGIN",
    "CrowdSettings",
    "Scenario",
    "Walk",
    "builtin_scenario",
    "cross_room",
    "load_scenario",
    "random_scenario",
    "save_scenario",
    "visit_group",
]

FORMAT = "torchprox.scenario"
VERSION = 2
#: The versions :func:`load_scenario` reads (version 1 has no walks and no crowd settings).
READS = (1, 2)
#: The most waypoints one person's walk holds.
MAX_WAYPOINTS = 1000
#: The least distance (m) of a waypoint from the room's walls: their potential holds a walker about
#: 0.65 m off a wall, and a waypoint is reached within 0.5 m, so nearer the wall it never would be.
WAYPOINT_MARGIN = 0.3
#: The fastest preferred walking speed (m/s) a walk may ask for (a brisk walk is about 1.8 m/s).
MAX_WALKING_SPEED = 3.0
TASKS = ("cross", "visit", "approach")

#: The most people a scenario holds (the thesis' have 1 to 8; every planner and cost map is
#: linear in the count, so a million-person file would only hang them).
MAX_PEOPLE = 1000
#: The most obstacle boxes a scenario holds (each is rasterised over the whole grid).
MAX_OBSTACLES = 10_000
#: The longest scenario name, in characters.
MAX_NAME_LENGTH = 200
#: The least distance (m) between the robot's start or goal and a person's centre:
#: ``PERSON_RADIUS + ROBOT_RADIUS`` (0.2 + 0.25 = 0.45 m, :mod:`torchprox.metrics`), the distance
#: at which their bodies touch (clearance 0). Closer, the robot would stand inside the person.
MIN_CLEARANCE = PERSON_RADIUS + ROBOT_RADIUS


@dataclass(frozen=True)
class Walk:
    """Where one person walks (file format version 2, ``people[i].waypoints/speed/loop``).

    Attributes:
        waypoints: ((x, y), ...) metres inside the room, at most :data:`MAX_WAYPOINTS`; the person
            heads for each in turn (reached within 0.5 m) and leaves the scene at the last one
            (a door), unless ``loop``. Empty: the person keeps walking along their initial
            velocity ``(vx, vy)`` and leaves the scene at the room's edge.
        speed: preferred walking speed (m/s, in (0, :data:`MAX_WALKING_SPEED`]); None: the speed of
            the initial velocity, or 1.2 m/s when that is zero.
        loop: after the last waypoint, head for the first again (a flow that keeps crossing).
    """

    waypoints: tuple[tuple[float, float], ...] = ()
    speed: float | None = None
    loop: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.waypoints, tuple):
            raise InvalidInputError(f"waypoints: must be a tuple of (x, y) points in metres, "
                                    f"got {brief(self.waypoints)}")
        if len(self.waypoints) > MAX_WAYPOINTS:
            raise InvalidInputError(f"waypoints: {len(self.waypoints)} points, more than the {MAX_WAYPOINTS}-point "
                                    "limit (torchprox.scenarios.MAX_WAYPOINTS)")
        for k, p in enumerate(self.waypoints):
            _pair(f"waypoints[{k}]", p)
        if self.speed is not None:
            v = finite_real(self.speed)
            if v is None or not 0.0 < v <= MAX_WALKING_SPEED:
                raise InvalidInputError(f"speed: must be a walking speed in (0, {MAX_WALKING_SPEED:g}] m/s, "
                                        f"got {brief(self.speed)}")
        if not isinstance(self.loop, bool):
            raise InvalidInputError(f"loop: must be true or false, got {brief(self.loop)}")
        if self.loop and len(self.waypoints) < 2:
            raise InvalidInputError("loop: a looping walk needs at least two waypoints")

    def to_dict(self) -> dict[str, Any]:
        """The file-format fields (only those that differ from the defaults)."""
        out: dict[str, Any] = {}
        if self.waypoints:
            out["waypoints"] = [list(p) for p in self.waypoints]
        if self.speed is not None:
            out["speed"] = self.speed
        if self.loop:
            out["loop"] = True
        return out


_CROWD_LIMITS: dict[str, tuple[float, float]] = {
    "duration_s": (0.1, 3600.0), "people_hz": (1.0, 100.0), "replan_hz": (0.1, 50.0),
    "goal_tolerance_m": (0.01, 5.0), "position_jitter_m": (0.0, 5.0), "speed_jitter": (0.0, 0.9),
}


@dataclass(frozen=True)
class CrowdSettings:
    """The closed loop's settings of a scenario whose people walk (file format version 2,
    ``"crowd"``; ``docs/crowd.md``).

    Attributes:
        duration_s: the episode's time limit (s, 0.1..3600), rounded up to whole steps: it ends
            there as a timeout.
        people_hz: the people's (and the controller's) update rate (Hz, 1..100; default 10).
        replan_hz: the robot's replanning rate on the current social map (Hz, 0.1..50, at most
            ``people_hz``, which it must divide into whole steps; default 2).
        goal_tolerance_m: the robot has arrived within this distance of its goal (m; default 0.25).
        position_jitter_m: each episode moves every person's start by up to this much in x and y
            (uniform, seeded; m; default 0.25), so that seeds give different episodes.
        speed_jitter: each episode scales every walker's preferred speed by ``1 + U(-j, j)``
            (default 0.1).
    """

    duration_s: float = 60.0
    people_hz: float = 10.0
    replan_hz: float = 2.0
    goal_tolerance_m: float = 0.25
    position_jitter_m: float = 0.25
    speed_jitter: float = 0.1

    def __post_init__(self) -> None:
        for name, (lo, hi) in _CROWD_LIMITS.items():
            v = finite_real(getattr(self, name))
            if v is None or not lo <= v <= hi:
                raise InvalidInputError(f"crowd.{name}: must be a number in [{lo:g}, {hi:g}], "
                                        f"got {brief(getattr(self, name))}")
        if self.replan_hz > self.people_hz:
            raise InvalidInputError(f"crowd.replan_hz: {self.replan_hz:g} Hz is faster than people_hz "
                                    f"({self.people_hz:g} Hz); the robot replans at most once a step")
        ratio = self.people_hz / self.replan_hz
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise InvalidInputError(f"crowd.replan_hz: people_hz / replan_hz must be a whole number of steps, got "
                                    f"{self.people_hz:g} / {self.replan_hz:g} = {ratio:.6g}")

    def to_dict(self) -> dict[str, float]:
        """The file-format ``crowd`` object (every field)."""
        return {name: float(getattr(self, name)) for name in _CROWD_LIMITS}


@dataclass(frozen=True, eq=False)
class Scenario:
    """One planning problem (file format: ``docs/scenarios.md``).

    Attributes:
        name, description: identifier (a non-empty string of at most :data:`MAX_NAME_LENGTH`
            characters) and one-line description.
        task: ``"cross"`` (start to goal), ``"visit"`` (visit everyone, §4.3) or ``"approach"``
            (approach one person, §5.2).
        people: (N, 7) float tensor ``[x m, y m, vx m/s, vy m/s, heading rad, gender, relationship]``,
            N <= :data:`MAX_PEOPLE`, everyone inside the room.
        start: (x, y) robot start, metres, inside the room and at least :data:`MIN_CLEARANCE` m
            from every person's centre; ``yaw`` its heading, rad (finite).
        goal: (x, y) or None (visit/approach tasks pick approach poses); as ``start``.
        room: (width, height) in metres, from the origin.
        resolution: planning grid cell size, metres; the grid may have at most
            :data:`torchprox.costmap.MAX_GRID_CELLS` cells.
        obstacles: axis-aligned boxes ``((x0, y0), (x1, y1))`` in metres, ``x1 > x0``, ``y1 > y0``;
            at most :data:`MAX_OBSTACLES`.
        walks: () (nobody walks anywhere: a snapshot), or one :class:`Walk` or None per person
            (None: the person stands, or walks at their fixed velocity in the snapshot tasks);
            waypoints inside the room. Version 2.
        crowd: the closed loop's :class:`CrowdSettings` (None: the defaults where the loop runs).
            Version 2.

    Raises:
        InvalidInputError: any of the above fails; the message names the field as the file
            format does (``robot.start``, ``people[2]``, ``room.resolution``, ...).
    """

    name: str
    description: str
    task: str
    people: torch.Tensor
    start: tuple[float, float]
    goal: tuple[float, float] | None
    room: tuple[float, float]
    resolution: float = 0.05
    yaw: float = 0.0
    obstacles: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = field(default_factory=tuple)
    walks: tuple[Walk | None, ...] = ()
    crowd: CrowdSettings | None = None

    def __post_init__(self) -> None:
        """Check every field, in file order, naming the field of the first problem found."""
        self._check_labels()
        w, h = self._check_room()
        self._check_people(w, h)
        self._check_task()
        self._check_obstacles()
        self._check_walks(w, h)
        if self.crowd is not None and not isinstance(self.crowd, CrowdSettings):
            raise InvalidInputError(f"crowd: must be a torchprox.scenarios.CrowdSettings or None, "
                                    f"got {brief(self.crowd)}")

    def _check_labels(self) -> None:
        if not isinstance(self.name, str) or not 0 < len(self.name) <= MAX_NAME_LENGTH:
            raise InvalidInputError(f"name: must be a non-empty string of at most {MAX_NAME_LENGTH} characters, "
                                    f"got {brief(self.name)}")
        if not isinstance(self.description, str):
            raise InvalidInputError(f"description: must be a string, got {brief(self.description)}")
        if self.task not in TASKS:
            raise InvalidInputError(f"task: must be one of {TASKS}, got {brief(self.task)}")

    def _check_room(self) -> tuple[float, float]:
        """The room's (width, height) m, checked with its resolution and the robot's yaw."""
        w, h = _pair("room", self.room)
        if not (w > 0 and h > 0):
            raise InvalidInputError(f"room: must be a positive (width, height) in metres, got {self.room!r}")
        res = finite_real(self.resolution)
        if res is None or not res > 0:
            raise InvalidInputError(f"room.resolution: must be a positive number of metres, "
                                    f"got {brief(self.resolution)}")
        cells = grid_cells((w, h), res)
        if cells > MAX_GRID_CELLS:
            raise InvalidInputError(f"room.resolution: resolution {res:g} m gives {cells:.1e} cells for the {w:g} m x "
                                    f"{h:g} m room, more than the {MAX_GRID_CELLS:,}-cell limit "
                                    "(torchprox.costmap.MAX_GRID_CELLS)")
        if finite_real(self.yaw) is None:
            raise InvalidInputError(f"robot.yaw: must be a finite angle in rad, got {brief(self.yaw)}")
        return w, h

    def _check_people(self, w: float, h: float) -> None:
        """The people, inside the room, and the robot's start and goal clear of their bodies."""
        if not isinstance(self.people, torch.Tensor) or self.people.dim() != 2:
            raise InvalidInputError(f"people: must be an (N, 7) tensor, got {brief(self.people)}")
        if len(self.people) > MAX_PEOPLE:
            raise InvalidInputError(f"people: {len(self.people)} people, more than the {MAX_PEOPLE:,}-person limit "
                                    "(torchprox.scenarios.MAX_PEOPLE)")
        validate_people(self.people)
        xy = self.people[:, :2].tolist()
        for i, (x, y) in enumerate(xy):
            if not (0 <= x <= w and 0 <= y <= h):
                raise InvalidInputError(f"people[{i}]: stands outside the room, at ({x:g}, {y:g}) m (the room is "
                                        f"{w:g} m x {h:g} m from the origin)")
        for label, p in (("robot.start", self.start), ("robot.goal", self.goal)):
            if p is None:
                continue
            px, py = _pair(label, p)
            if not (0 <= px <= w and 0 <= py <= h):
                raise InvalidInputError(f"{label}: must be a point inside the {w:g} m x {h:g} m room, got {p!r}")
            for i, (x, y) in enumerate(xy):
                d = math.hypot(px - x, py - y)
                if d < MIN_CLEARANCE:
                    raise InvalidInputError(
                        f"{label}: ({px:g}, {py:g}) m is {d:.3g} m from the centre of people[{i}]: the robot (radius "
                        f"{ROBOT_RADIUS} m) would stand inside their body (radius {PERSON_RADIUS} m); keep it at "
                        f"least {MIN_CLEARANCE:g} m away (torchprox.scenarios.MIN_CLEARANCE)")

    def _check_task(self) -> None:
        if self.task == "cross" and self.goal is None:
            raise InvalidInputError("robot.goal: a 'cross' scenario needs a goal")
        if self.task == "visit" and len(self.people) == 0:
            raise InvalidInputError("people: a 'visit' scenario needs at least one person to visit")
        if self.task == "approach" and len(self.people) != 1:
            raise InvalidInputError(f"people: an 'approach' scenario has exactly one person, got {len(self.people)}")

    def _check_obstacles(self) -> None:
        if len(self.obstacles) > MAX_OBSTACLES:
            raise InvalidInputError(f"obstacles: {len(self.obstacles)} boxes, more than the {MAX_OBSTACLES:,}-box "
                                    "limit (torchprox.scenarios.MAX_OBSTACLES)")
        for i, box in enumerate(self.obstacles):
            if len(box) != 2:
                raise InvalidInputError(f"obstacles[{i}]: must be a box ((x0, y0), (x1, y1)), got {brief(box)}")
            (x0, y0), (x1, y1) = _pair(f"obstacles[{i}].min", box[0]), _pair(f"obstacles[{i}].max", box[1])
            if not (x1 > x0 and y1 > y0):
                raise InvalidInputError(f"obstacles[{i}]: obstacle box must have max > min, got {box!r}")

    def _check_walks(self, w: float, h: float) -> None:
        if not isinstance(self.walks, tuple):
            raise InvalidInputError(f"walks: must be a tuple with one Walk or None per person, "
                                    f"got {brief(self.walks)}")
        if self.walks:
            if len(self.walks) != len(self.people):
                raise InvalidInputError(f"walks: one walk (or None) per person, got {len(self.walks)} for "
                                        f"{len(self.people)} people")
            for i, walk in enumerate(self.walks):
                if walk is None:
                    continue
                if not isinstance(walk, Walk):
                    raise InvalidInputError(f"people[{i}]: walk must be a torchprox.scenarios.Walk or None, "
                                            f"got {brief(walk)}")
                for k, (x, y) in enumerate(walk.waypoints):
                    m = WAYPOINT_MARGIN
                    if not (m <= x <= w - m and m <= y <= h - m):
                        raise InvalidInputError(
                            f"people[{i}].waypoints[{k}]: ({x:g}, {y:g}) m must lie in the {w:g} m x {h:g} m room at "
                            f"least {WAYPOINT_MARGIN:g} m from its walls (the walls' push keeps a walker about 0.65 m "
                            "off, and a waypoint counts as reached within 0.5 m)")
                if not walk.waypoints and not float(torch.linalg.vector_norm(self.people[i, 2:4])) > 0:
                    raise InvalidInputError(f"people[{i}]: a walk without waypoints walks on along the person's "
                                            "velocity (vx, vy), which is zero: give waypoints or a velocity")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]  # mutable tensor inside

    def grid(self) -> Grid:
        """The room as a planning :class:`Grid` at ``resolution``."""
        return Grid.from_size((0.0, 0.0), self.room, self.resolution)

    def occupancy(self, *, cover: bool = False, beyond_room: bool = True) -> np.ndarray:
        """(H, W) bool occupancy of :meth:`grid`.

        Args:
            cover: False (default): the cells whose centre lies in an obstacle box, the map a
                robot's occupancy grid would show (what ``torchprox.ros`` exports). True: every
                cell that a box, or the space outside the room, overlaps by any area, so that the
                cells' squares cover every obstacle: what collision checking needs (the planners'
                lethal cells, :func:`~torchprox.planning.tasks.lethal_cells`).
            beyond_room: with ``cover``, whether the cells that reach beyond the room count (default
                True; False: the boxes alone).
        """
        grid = self.grid()
        xs, ys = (a.numpy() for a in grid.axes(torch.float64))
        occ = np.zeros(grid.shape, dtype=bool)
        if not cover:
            for (x0, y0), (x1, y1) in self.obstacles:
                occ |= ((ys >= y0) & (ys <= y1))[:, None] & ((xs >= x0) & (xs <= x1))[None, :]
            return occ
        half = grid.resolution / 2.0
        tol = 1e-9 * grid.resolution  # a box edge on a cell border overlaps the cell beyond by nothing
        lo_x, hi_x, lo_y, hi_y = xs - half, xs + half, ys - half, ys + half
        for (x0, y0), (x1, y1) in self.obstacles:
            occ |= ((lo_y < y1 - tol) & (hi_y > y0 + tol))[:, None] & ((lo_x < x1 - tol) & (hi_x > x0 + tol))[None, :]
        if beyond_room:
            width, height = self.room  # the grid rounds the room up to whole cells: what lies beyond is wall
            occ |= (hi_y > height + tol)[:, None] | (hi_x > width + tol)[None, :]
        return occ

    def robot(self) -> torch.Tensor:
        """(2,) float64 robot start position."""
        return torch.tensor(self.start, dtype=torch.float64)

    @property
    def walking(self) -> bool:
        """Whether anyone has a :class:`Walk` or the scenario has :class:`CrowdSettings` (a version-2
        scenario, for the closed loop of :mod:`torchprox.crowd`)."""
        return any(w is not None and bool(w.to_dict()) for w in self.walks) or self.crowd is not None

    def to_dict(self) -> dict[str, Any]:
        """The file-format document (``docs/scenarios.md``): version 2 when :attr:`walking`, else
        version 1 (the same document as before version 2 existed)."""
        people = [dict(zip(PEOPLE_COLUMNS, map(float, row), strict=False)) for row in self.people.tolist()]
        for i, walk in enumerate(self.walks):
            if walk is not None:
                people[i].update(walk.to_dict())
        doc = {
            "format": FORMAT, "version": VERSION if self.walking else 1, "name": self.name,
            "description": self.description,
            "task": self.task, "room": {"width": self.room[0], "height": self.room[1], "resolution": self.resolution},
            "robot": {"start": list(self.start), "yaw": self.yaw,
                      "goal": None if self.goal is None else list(self.goal)},
            "people": people,
            "obstacles": [{"min": list(a), "max": list(b)} for a, b in self.obstacles],
        }
        if self.crowd is not None:
            doc["crowd"] = self.crowd.to_dict()
        return doc

    @classmethod
    def from_dict(cls, doc: Any, source: str = "scenario") -> Scenario:
        """Parse a file-format document (``docs/scenarios.md``); ``source`` (the file) names it in
        error messages.

        Every field is checked: the known fields only (a misspelt ``"headng"`` is refused, not read
        as the default), JSON numbers (not strings or booleans) that are finite, the ranges and
        limits of :class:`Scenario`.

        Raises:
            FileFormatError: naming ``source`` and the field, e.g.
                ``room.json: people[2].heading: must be a finite number, got inf``.
        """
        r = _Reader(str(source))
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise FileFormatError(f"{source}: not a torchprox scenario (expected format {FORMAT!r})")
        version = doc.get("version")
        if isinstance(version, bool) or version not in READS:
            raise FileFormatError(f"{source}: unknown scenario version {brief(version)} (reads "
                                  f"{', '.join(map(str, READS))})")
        r.fields("", doc, ("format", "version", "name", "task", "room", "robot", "people"),
                 ("description", "obstacles") + (("crowd",) if version >= 2 else ()))
        name = r.string("name", doc["name"])
        description = r.string("description", doc.get("description", ""))
        task = doc["task"]
        if not isinstance(task, str) or task not in TASKS:
            raise r.fail("task", f"must be one of {TASKS}, got {brief(task)}")
        room = r.fields("room", doc["room"], ("width", "height"), ("resolution",))
        width = r.number("room.width", room["width"], lo=0.0, strict=True)
        height = r.number("room.height", room["height"], lo=0.0, strict=True)
        resolution = r.number("room.resolution", room.get("resolution", 0.05), lo=0.0, strict=True)
        robot = r.fields("robot", doc["robot"], ("start",), ("yaw", "goal"))
        start = r.point("robot.start", robot["start"])
        yaw = r.number("robot.yaw", robot.get("yaw", 0.0))
        goal = None if robot.get("goal") is None else r.point("robot.goal", robot["goal"])
        people = r.items("people", doc["people"], MAX_PEOPLE, "torchprox.scenarios.MAX_PEOPLE")
        rows = []
        walks: list[Walk | None] = []
        for i, person in enumerate(people):
            f = f"people[{i}]"
            r.fields(f, person, ("x", "y", "gender", "relationship"),
                     ("vx", "vy", "heading") + (("waypoints", "speed", "loop") if version >= 2 else ()))
            row = [r.number(f"{f}.{c}", person.get(c, 0.0)) for c in PEOPLE_COLUMNS]
            walks.append(r.walk(f, person))
            for c in ("gender", "relationship"):
                if not 0.0 <= row[PEOPLE_COLUMNS.index(c)] <= 1.0:
                    raise r.fail(f"{f}.{c}", f"must lie in [0, 1], got {row[PEOPLE_COLUMNS.index(c)]!r}")
            rows.append(row)
        boxes = []
        for i, box in enumerate(r.items("obstacles", doc.get("obstacles", []), MAX_OBSTACLES,
                                        "torchprox.scenarios.MAX_OBSTACLES")):
            r.fields(f"obstacles[{i}]", box, ("min", "max"))
            boxes.append((r.point(f"obstacles[{i}].min", box["min"]), r.point(f"obstacles[{i}].max", box["max"])))
        crowd = None
        if "crowd" in doc:
            given = r.fields("crowd", doc["crowd"], (), tuple(_CROWD_LIMITS))
            try:
                crowd = CrowdSettings(**{k: r.number(f"crowd.{k}", v) for k, v in given.items()})
            except InvalidInputError as exc:
                raise FileFormatError(f"{source}: {exc}") from None
        try:
            return cls(name=name, description=description, task=task, people=_people(rows), start=start, goal=goal,
                       room=(width, height), resolution=resolution, yaw=yaw, obstacles=tuple(boxes),
                       walks=tuple(walks) if any(w is not None for w in walks) else (), crowd=crowd)
        except InvalidInputError as exc:  # the checks across fields: they name the field already
            raise FileFormatError(f"{source}: {exc}") from None


class _Reader:
    """Typed field access for one scenario document: every error a :class:`FileFormatError`
    naming the source and the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, message: str) -> FileFormatError:
        return FileFormatError(f"{self.source}: {field}: {message}" if field else f"{self.source}: {message}")

    def fields(self, field: str, value: Any, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
        """``value`` must be an object with every ``required`` field and no field beyond ``optional``."""
        if not isinstance(value, dict):
            raise self.fail(field, f"must be an object with fields {list(required + optional)}, got {brief(value)}")
        for k in required:
            if k not in value:
                raise self.fail(f"{field}.{k}" if field else k, "missing")
        for k in value:
            if k not in required and k not in optional:
                raise self.fail(field, f"unknown field {brief(k)} (known: {list(required + optional)})")
        return value

    def number(self, field: str, value: Any, *, lo: float | None = None, strict: bool = False) -> float:
        x = finite_real(value)
        if x is None:
            raise self.fail(field, f"must be a finite number, got {brief(value)}")
        if lo is not None and (x <= lo if strict else x < lo):
            raise self.fail(field, f"must be {'>' if strict else '>='} {lo:g}, got {x!r}")
        return x

    def point(self, field: str, value: Any) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(field, f"must be a point [x, y] in metres, got {brief(value)}")
        return self.number(f"{field}[0]", value[0]), self.number(f"{field}[1]", value[1])

    def walk(self, field: str, person: dict) -> Walk | None:
        """The person's :class:`Walk` (version 2 fields), or None when they have none."""
        if not any(k in person for k in ("waypoints", "speed", "loop")):
            return None
        points = self.items(f"{field}.waypoints", person.get("waypoints", []), MAX_WAYPOINTS,
                            "torchprox.scenarios.MAX_WAYPOINTS")
        waypoints = tuple(self.point(f"{field}.waypoints[{k}]", p) for k, p in enumerate(points))
        speed = None if person.get("speed") is None else self.number(f"{field}.speed", person["speed"])
        loop = person.get("loop", False)
        if not isinstance(loop, bool):
            raise self.fail(f"{field}.loop", f"must be true or false, got {brief(loop)}")
        try:
            return Walk(waypoints=waypoints, speed=speed, loop=loop)
        except InvalidInputError as exc:
            raise self.fail(field, str(exc)) from None

    def string(self, field: str, value: Any) -> str:
        if not isinstance(value, str):
            raise self.fail(field, f"must be a string, got {brief(value)}")
        return value

    def items(self, field: str, value: Any, limit: int, name: str) -> list:
        if not isinstance(value, list):
            raise self.fail(field, f"must be a list, got {brief(value)}")
        if len(value) > limit:
            raise self.fail(field, f"{len(value):,} entries, more than the {limit:,}-entry limit ({name})")
        return value


def _pair(field: str, value: Any) -> tuple[float, float]:
    """Two finite numbers, or InvalidInputError naming ``field``."""
    try:
        a, b = value
    except (TypeError, ValueError):
        raise InvalidInputError(f"{field}: must be two numbers, got {brief(value)}") from None
    x, y = finite_real(a), finite_real(b)
    if x is None or y is None:
        raise InvalidInputError(f"{field}: must be two finite numbers, got {brief(value)}")
    return x, y


def save_scenario(scenario: Scenario, path: str | os.PathLike) -> Path:
    """Write ``scenario`` as JSON (``docs/scenarios.md``), atomically; returns the path."""
    return atomic_write_text(path, json.dumps(scenario.to_dict(), indent=1, allow_nan=False) + "\n")


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """A built-in scenario by name (see :data:`BUILTIN_SCENARIOS`) or a scenario file
    (``docs/scenarios.md``), read strictly (:func:`torchprox.io.read_json`: UTF-8, standard JSON
    without ``NaN``/``Infinity``, at most 64 MiB) and checked field by field
    (:meth:`Scenario.from_dict`).

    Raises:
        InvalidInputError: neither a built-in name nor an existing file.
        FileFormatError: the file is unreadable or not a valid scenario; the message names the
            file and the field.
    """
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_SCENARIOS:
        return builtin_scenario(name_or_path)
    try:
        path = Path(name_or_path)
        exists = path.exists()
    except (TypeError, ValueError, OSError):  # not a path; a NUL byte; a name too long
        exists = False
    if not exists:
        raise InvalidInputError(f"no built-in scenario or file named {brief(str(name_or_path))}; "
                                f"built-ins: {', '.join(BUILTIN_SCENARIOS)}")
    return Scenario.from_dict(read_json(path, "scenario file"), str(path))


def _people(rows: Sequence[Sequence[float]]) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float64).reshape(-1, 7)


def _facing(x: float, y: float, tx: float, ty: float) -> float:
    return math.atan2(ty - y, tx - x)


def cross_room(n_men: int | None = None, n_familiar: int | None = None, *, n_people: int = 6) -> Scenario:
    """§3.4 / Fig. 3.7: cross a 10 m x 8 m room from bottom-left to top-right between ``n_people``
    standing people. ``n_men`` people are men (gender 0), the rest women (1); ``n_familiar`` are
    familiar (relationship 0.05), the rest strangers (0.95). Defaults: mixed (half and half).
    People stand staggered across the diagonal, 2.2-2.8 m apart, so that the gaps between them,
    and so the path, depend on how large their personal spaces are estimated to be."""
    n_men = n_people // 2 if n_men is None else n_men
    n_familiar = n_people // 2 if n_familiar is None else n_familiar
    if not (0 <= n_men <= n_people and 0 <= n_familiar <= n_people):
        raise InvalidInputError(f"n_men and n_familiar must lie in 0..{n_people}, got {n_men}, {n_familiar}")
    spots = [(2.5, 3.5), (4.0, 1.8), (4.5, 5.5), (6.0, 3.8), (7.5, 2.2), (7.0, 6.2), (2.0, 6.0), (8.5, 4.5)]
    if n_people > len(spots):
        raise InvalidInputError(f"n_people must be <= {len(spots)}, got {n_people}")
    # people are ranked in an order that alternates across the room; the first n_men in that
    # order are men and the last n_familiar familiar, so that the two counts vary independently
    order = [0, 3, 5, 1, 4, 2, 6, 7][:n_people]
    rows = []
    for rank, i in enumerate(order):
        x, y = spots[i]
        heading = [0.6, 2.2, -0.4, 1.2, -2.6, 0.2, -1.3, 2.9][i]
        man = rank < n_men
        familiar = n_people - 1 - rank < n_familiar
        rows.append((x, y, 0.0, 0.0, heading, 0.0 if man else 1.0, 0.05 if familiar else 0.95))
    return Scenario(
        name="cross-room", task="cross", people=_people(rows), start=(0.7, 0.7), goal=(9.3, 7.3), room=(10.0, 8.0),
        description=f"§3.4 cross the room past {n_people} people ({n_men} men, {n_familiar} familiar)",
    )


def visit_group(n: int, facing: str = "inward") -> Scenario:
    """§4.3: visit each of ``n`` (2..5) people standing in a conversation group of radius 1.2 m
    centred at (6, 4) in a 10 m x 8 m room, facing into (``"inward"``) or out of (``"outward"``)
    the group's centre. Social factors cycle through familiar/acquaintance/stranger, both genders."""
    if not 2 <= n <= 5:
        raise InvalidInputError(f"n must be 2..5, got {n}")
    if facing not in ("inward", "outward"):
        raise InvalidInputError(f"facing must be 'inward' or 'outward', got {facing!r}")
    cx, cy, radius = 6.0, 4.0, 1.2
    rel = [0.1, 0.9, 0.4, 0.7, 0.2]
    gen = [0.0, 1.0, 1.0, 0.0, 1.0]
    rows = []
    for i in range(n):
        a = math.pi + 2 * math.pi * i / n + 0.3  # start off the robot's straight line
        x, y = cx + radius * math.cos(a), cy + radius * math.sin(a)
        heading = _facing(x, y, cx, cy) + (0.0 if facing == "inward" else math.pi)
        rows.append((x, y, 0.0, 0.0, math.remainder(heading, 2 * math.pi), gen[i], rel[i]))
    name = f"visit-{n}" if facing == "inward" else f"visit-{n}-outward"
    return Scenario(name=name, task="visit", people=_people(rows), start=(1.0, 1.0), goal=None, room=(10.0, 8.0),
                    description=f"§4.3 visit {n} people in a group, facing {facing} (Tables 4.2, 4.3)")


def _approach() -> Scenario:
    return Scenario(name="approach-1", task="approach", people=_people([(6.0, 4.0, 0.0, 0.0, math.pi, 0.0, 0.5)]),
                    start=(1.0, 4.0), goal=None, room=(10.0, 8.0),
                    description="§5.2 approach one person who faces the robot")


def _learning() -> Scenario:
    # By design: relationships near 0, 0.3, 0.5, 0.8, 1; both genders; near (< 3 m) and far from the
    # start; met at oblique angles (headings about 45-60 deg off the line from the robot)
    spots = [(2.6, 2.4, 0.0, 0.0), (4.6, 1.4, 1.0, 0.3), (7.2, 2.6, 0.0, 0.5), (3.4, 5.6, 1.0, 0.8),
             (7.0, 6.0, 0.0, 1.0)]
    rows = []
    for x, y, g, r in spots:
        heading = math.remainder(_facing(x, y, 1.0, 1.0) + 0.9, 2 * math.pi)
        rows.append((x, y, 0.0, 0.0, heading, g, r))
    return Scenario(name="learning", task="visit", people=_people(rows), start=(1.0, 1.0), goal=None, room=(10.0, 8.0),
                    description="default learning scenario: relationships 0-1, both genders, near and far, oblique")


def _demo() -> Scenario:
    rows = [(2.5, 2.0, 0.0, 0.0, 0.8, 0.0, 0.05), (5.0, 5.5, 1.0, 0.2, 0.2, 1.0, 0.95),
            (7.5, 2.5, 0.0, 0.0, 2.6, 0.0, 0.9), (8.0, 6.5, -0.4, -0.4, -2.36, 1.0, 0.3),
            (3.0, 6.0, 0.0, 0.0, -1.2, 0.2, 0.5)]
    return Scenario(name="demo", task="cross", people=_people(rows), start=(0.8, 0.8), goal=(9.2, 7.2),
                    room=(10.0, 8.0),
                    description="five people of mixed gender, relationship and speed (torchprox render draws it)")


def _crowd_crossing() -> Scenario:
    # a flow that keeps crossing the robot's line: ten people walking up and down a 12 m x 8 m hall,
    # each between y = 0.8 and 7.2 m on their own x, half starting upward, half downward
    rows, walks = [], []
    for i in range(10):
        x = 3.0 + 0.65 * i
        up = i % 2 == 0
        y = 1.0 + (0.63 * i) % 6.0 if up else 7.0 - (0.71 * i) % 6.0
        speed = 1.0 + 0.05 * (i % 5)
        heading = math.pi / 2 if up else -math.pi / 2
        relationship = [0.05, 0.3, 0.5, 0.8, 0.95][i % 5]
        rows.append((x, y, 0.0, speed if up else -speed, heading, float(i % 2 == 1), relationship))
        ends = [(x, 7.2), (x, 0.8)] if up else [(x, 0.8), (x, 7.2)]
        walks.append(Walk(waypoints=tuple(ends), speed=speed, loop=True))
    return Scenario(name="crowd-crossing", task="cross", people=_people(rows), start=(0.8, 4.0), goal=(11.2, 4.0),
                    room=(12.0, 8.0), resolution=0.1, walks=tuple(walks), crowd=CrowdSettings(duration_s=60.0),
                    description="crossing flow: 10 people walk to and fro across the robot's way in a 12 x 8 m hall")


def _crowd_corridor() -> Scenario:
    # a head-on corridor, 16 m x 3 m: eight people walk toward the robot in two lanes and leave by
    # the robot's end; two walk ahead of it, the way it goes, and leave by the far end
    rows, walks = [], []
    for i in range(8):
        lane = 1.0 if i % 2 == 0 else 2.0
        x = 5.0 + 1.4 * i
        speed = 1.0 + 0.04 * i
        rows.append((x, lane, -speed, 0.0, math.pi, float(i % 3 == 0), [0.05, 0.5, 0.95, 0.3][i % 4]))
        walks.append(Walk(waypoints=((0.4, lane),), speed=speed))
    for i, (x, lane) in enumerate(((2.6, 1.8), (3.8, 1.2))):
        rows.append((x, lane, 0.9, 0.0, 0.0, float(i), 0.8))
        walks.append(Walk(waypoints=((15.6, lane),), speed=0.9))
    return Scenario(name="crowd-corridor", task="cross", people=_people(rows), start=(0.8, 1.5), goal=(15.2, 1.5),
                    room=(16.0, 3.0), resolution=0.1, walks=tuple(walks), crowd=CrowdSettings(duration_s=60.0),
                    description="head-on corridor: 8 people walk toward the robot in a 16 x 3 m corridor, "
                                "2 ahead of it")


def _crowd_group() -> Scenario:
    # a standing conversation group of four across the robot's line, and four passers-by who walk
    # straight at constant velocity (no waypoints) and leave at the room's edge
    rows: list[tuple[float, ...]] = []
    cx, cy, radius = 5.0, 4.2, 0.8
    for i in range(4):
        a = math.pi / 4 + i * math.pi / 2
        x, y = cx + radius * math.cos(a), cy + radius * math.sin(a)
        rows.append((x, y, 0.0, 0.0, _facing(x, y, cx, cy), float(i % 2), [0.05, 0.5, 0.3, 0.95][i]))
    for x, y, vx, vy, g, r in ((3.0, 0.6, 0.1, 1.1, 0.0, 0.9), (7.2, 7.4, -0.1, -1.0, 1.0, 0.5),
                               (9.4, 1.2, -0.9, 0.5, 0.0, 0.2), (1.6, 7.2, 0.8, -0.7, 1.0, 0.95)):
        rows.append((x, y, vx, vy, math.atan2(vy, vx), g, r))
    return Scenario(name="crowd-group", task="cross", people=_people(rows), start=(0.8, 4.0), goal=(9.2, 4.0),
                    room=(10.0, 8.0), resolution=0.1, walks=(None,) * 8, crowd=CrowdSettings(duration_s=60.0),
                    description="a standing group of 4 across the robot's way and 4 passers-by at constant velocity")


#: The built-in scenarios whose people walk (``torchprox crowd``).
CROWD_SCENARIOS = ("crowd-crossing", "crowd-corridor", "crowd-group")

#: name -> builder of each built-in scenario.
BUILTIN_SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "cross-room": cross_room,
    "visit-2": lambda: visit_group(2),
    "visit-3": lambda: visit_group(3),
    "visit-4": lambda: visit_group(4),
    "visit-5": lambda: visit_group(5),
    "visit-4-inward": lambda: _renamed(visit_group(4, "inward"), "visit-4-inward",
                                       "§4.3 visit-4 under Table 4.3's name for it: 4 people facing inward"),
    "visit-4-outward": lambda: visit_group(4, "outward"),
    "approach-1": _approach,
    "learning": _learning,
    "demo": _demo,
    "crowd-crossing": _crowd_crossing,
    "crowd-corridor": _crowd_corridor,
    "crowd-group": _crowd_group,
}


def _renamed(s: Scenario, name: str, description: str) -> Scenario:
    from dataclasses import replace

    return replace(s, name=name, description=description)


def builtin_scenario(name: str) -> Scenario:
    """The built-in scenario ``name`` (``torchprox scenarios`` lists them)."""
    if name not in BUILTIN_SCENARIOS:
        raise InvalidInputError(f"unknown scenario {name!r}; built-ins: {', '.join(BUILTIN_SCENARIOS)}")
    return BUILTIN_SCENARIOS[name]()


def random_scenario(seed: int, *, n_people: int = 5, room: tuple[float, float] = (10.0, 8.0),
                    task: str = "cross", min_separation: float = 1.2, margin: float = 1.5) -> Scenario:
    """A seeded random scenario: ``n_people`` standing or walking people with uniform social
    factors, at least ``min_separation`` m apart and ``margin`` m from the start (bottom-left)
    and goal (top-right), and never closer to them than :data:`MIN_CLEARANCE`, whatever
    ``margin`` says. Same seed, same scenario."""
    rng = np.random.default_rng(seed)
    margin = max(margin, MIN_CLEARANCE)
    w, h = room
    start, goal = (0.7, 0.7), (w - 0.7, h - 0.7)
    rows: list[tuple[float, ...]] = []
    for _ in range(10000):
        if len(rows) == n_people:
            break
        x, y = rng.uniform(0.8, w - 0.8), rng.uniform(0.8, h - 0.8)
        if math.dist((x, y), start) < margin or math.dist((x, y), goal) < margin:
            continue
        if any(math.dist((x, y), r[:2]) < min_separation for r in rows):
            continue
        speed = rng.choice([0.0, rng.uniform(0.3, 1.3)])
        heading = rng.uniform(-math.pi, math.pi)
        rows.append((x, y, speed * math.cos(heading), speed * math.sin(heading), heading,
                     float(rng.integers(0, 2)), float(rng.uniform(0, 1))))
    if len(rows) < n_people:
        raise InvalidInputError(f"could not place {n_people} people {min_separation} m apart in a {w} x {h} m room")
    return Scenario(name=f"random-{seed}", task=task, people=_people(rows), start=start,
                    goal=goal if task == "cross" else None, room=room, description=f"random scenario, seed {seed}")
