"""Scenarios: people with states and social factors, static obstacles, the room, the robot's start
and goal; a documented JSON file format, the thesis' built-in scenarios, and a seeded generator.

File format (``*.json``, UTF-8), version 1::

    {"format": "torchprox.scenario", "version": 1,
     "name": "cross-room", "description": "...",
     "task": "cross" | "visit" | "approach",
     "room": {"width": 10.0, "height": 8.0, "resolution": 0.05},      # metres; origin (0, 0)
     "robot": {"start": [0.7, 0.7], "yaw": 0.0, "goal": [9.3, 7.3]},  # goal null for visit/approach
     "people": [{"x": 3.0, "y": 2.5, "vx": 0.0, "vy": 0.0, "heading": 1.57,
                 "gender": 0.0, "relationship": 0.9}, ...],          # m, m/s, rad, 0..1, 0..1
     "obstacles": [{"min": [4.0, 0.0], "max": [4.2, 3.0]}, ...]}     # axis-aligned boxes, metres

``vx``, ``vy`` and ``heading`` default to 0; ``obstacles`` to none. The room's walls are the grid's
edges (planners treat everything outside the grid as lethal).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ._io import atomic_write_text
from .costmap import Grid
from .errors import InvalidInputError, ModelFormatError
from .social import PEOPLE_COLUMNS, People, validate_people

__all__ = ["BUILTIN_SCENARIOS", "Scenario", "TASKS", "builtin_scenario", "cross_room", "load_scenario",
           "random_scenario", "save_scenario", "visit_group"]

FORMAT = "torchprox.scenario"
VERSION = 1
TASKS = ("cross", "visit", "approach")


@dataclass(frozen=True, eq=False)
class Scenario:
    """One planning problem.

    Attributes:
        name, description: identifier and one-line description.
        task: ``"cross"`` (start to goal), ``"visit"`` (visit everyone, §4.3) or ``"approach"``
            (approach one person, §5.2).
        people: (N, 7) float64 tensor ``[x m, y m, vx m/s, vy m/s, heading rad, gender, relationship]``.
        start: (x, y) robot start, metres; ``yaw`` its heading, rad.
        goal: (x, y) or None (visit/approach tasks pick approach poses).
        room: (width, height) in metres, from the origin.
        resolution: planning grid cell size, metres.
        obstacles: axis-aligned boxes ``((x0, y0), (x1, y1))`` in metres.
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

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise InvalidInputError(f"task must be one of {TASKS}, got {self.task!r}")
        w, h = self.room
        if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
            raise InvalidInputError(f"room must be a positive (width, height) in metres, got {self.room!r}")
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise InvalidInputError(f"resolution must be positive metres, got {self.resolution!r}")
        validate_people(self.people)
        outside = (self.people[:, 0] < 0) | (self.people[:, 0] > w) | (self.people[:, 1] < 0) | (self.people[:, 1] > h)
        if bool(outside.any()):
            raise InvalidInputError(f"people {outside.nonzero().flatten().tolist()} stand outside the room")
        for label, p in (("start", self.start), ("goal", self.goal)):
            if p is None:
                continue
            if not (len(p) == 2 and all(math.isfinite(v) for v in p) and 0 <= p[0] <= w and 0 <= p[1] <= h):
                raise InvalidInputError(f"{label} must be a point inside the {w} m x {h} m room, got {p!r}")
        if self.task == "cross" and self.goal is None:
            raise InvalidInputError("a 'cross' scenario needs a goal")
        if self.task == "visit" and len(self.people) == 0:
            raise InvalidInputError("a 'visit' scenario needs at least one person to visit")
        if self.task == "approach" and len(self.people) != 1:
            raise InvalidInputError(f"an 'approach' scenario has exactly one person, got {len(self.people)}")
        for box in self.obstacles:
            (x0, y0), (x1, y1) = box
            if not (x1 > x0 and y1 > y0):
                raise InvalidInputError(f"obstacle box must have max > min, got {box!r}")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]  # mutable tensor inside

    def grid(self) -> Grid:
        """The room as a planning :class:`Grid` at ``resolution``."""
        return Grid.from_size((0.0, 0.0), self.room, self.resolution)

    def occupancy(self) -> np.ndarray:
        """(H, W) bool: cells whose centre lies in an obstacle box."""
        grid = self.grid()
        xs, ys = (a.numpy() for a in grid.axes(torch.float64))
        occ = np.zeros(grid.shape, dtype=bool)
        for (x0, y0), (x1, y1) in self.obstacles:
            occ |= ((ys >= y0) & (ys <= y1))[:, None] & ((xs >= x0) & (xs <= x1))[None, :]
        return occ

    def robot(self) -> torch.Tensor:
        """(2,) float64 robot start position."""
        return torch.tensor(self.start, dtype=torch.float64)

    def to_dict(self) -> dict[str, Any]:
        """The file-format document (see the module docstring)."""
        people = [dict(zip(PEOPLE_COLUMNS, map(float, row))) for row in self.people.tolist()]
        return {
            "format": FORMAT, "version": VERSION, "name": self.name, "description": self.description,
            "task": self.task, "room": {"width": self.room[0], "height": self.room[1], "resolution": self.resolution},
            "robot": {"start": list(self.start), "yaw": self.yaw, "goal": None if self.goal is None else list(self.goal)},
            "people": people,
            "obstacles": [{"min": list(a), "max": list(b)} for a, b in self.obstacles],
        }

    @classmethod
    def from_dict(cls, doc: Any, source: str = "scenario") -> Scenario:
        """Parse a file-format document; :class:`ModelFormatError` names what is wrong."""
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise ModelFormatError(f"{source}: not a torchprox scenario (expected format {FORMAT!r})")
        if doc.get("version") != VERSION:
            raise ModelFormatError(f"{source}: unknown scenario version {doc.get('version')!r} (reads {VERSION})")
        try:
            room = doc["room"]
            robot = doc["robot"]
            people = People.from_records(doc["people"], dtype=torch.float64).tensor() if doc["people"] else \
                torch.zeros(0, 7, dtype=torch.float64)
            return cls(
                name=str(doc["name"]), description=str(doc.get("description", "")), task=str(doc["task"]),
                people=people, start=tuple(map(float, robot["start"])),
                goal=None if robot.get("goal") is None else tuple(map(float, robot["goal"])),
                room=(float(room["width"]), float(room["height"])), resolution=float(room.get("resolution", 0.05)),
                yaw=float(robot.get("yaw", 0.0)),
                obstacles=tuple((tuple(map(float, o["min"])), tuple(map(float, o["max"])))
                                for o in doc.get("obstacles", [])),
            )
        except InvalidInputError as exc:
            raise ModelFormatError(f"{source}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFormatError(f"{source}: malformed scenario: {exc!r}") from None


def save_scenario(scenario: Scenario, path: str | os.PathLike) -> Path:
    """Write ``scenario`` as JSON, atomically."""
    return atomic_write_text(path, json.dumps(scenario.to_dict(), indent=1) + "\n")


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """A built-in scenario by name (see :data:`BUILTIN_SCENARIOS`) or a scenario file."""
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_SCENARIOS:
        return builtin_scenario(name_or_path)
    path = Path(name_or_path)
    if not path.exists():
        raise InvalidInputError(f"no built-in scenario or file named {str(name_or_path)!r}; "
                                f"built-ins: {', '.join(BUILTIN_SCENARIOS)}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelFormatError(f"{path}: not a complete JSON document: {exc}") from None
    return Scenario.from_dict(doc, str(path))


def _people(rows: list[tuple[float, ...]]) -> torch.Tensor:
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
    # SPEC: relationships near 0, 0.3, 0.5, 0.8, 1; both genders; near (< 3 m) and far from the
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
                    room=(10.0, 8.0), description="five people of mixed gender, relationship and speed (make run)")


#: name -> builder of each built-in scenario.
BUILTIN_SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "cross-room": cross_room,
    "visit-2": lambda: visit_group(2),
    "visit-3": lambda: visit_group(3),
    "visit-4": lambda: visit_group(4),
    "visit-5": lambda: visit_group(5),
    "visit-4-inward": lambda: _renamed(visit_group(4, "inward"), "visit-4-inward"),
    "visit-4-outward": lambda: visit_group(4, "outward"),
    "approach-1": _approach,
    "learning": _learning,
    "demo": _demo,
}


def _renamed(s: Scenario, name: str) -> Scenario:
    from dataclasses import replace

    return replace(s, name=name)


def builtin_scenario(name: str) -> Scenario:
    """The built-in scenario ``name`` (``torchprox scenarios`` lists them)."""
    if name not in BUILTIN_SCENARIOS:
        raise InvalidInputError(f"unknown scenario {name!r}; built-ins: {', '.join(BUILTIN_SCENARIOS)}")
    return BUILTIN_SCENARIOS[name]()


def random_scenario(seed: int, *, n_people: int = 5, room: tuple[float, float] = (10.0, 8.0),
                    task: str = "cross", min_separation: float = 1.2, margin: float = 1.5) -> Scenario:
    """A seeded random scenario: ``n_people`` standing or walking people with uniform social
    factors, at least ``min_separation`` m apart and ``margin`` m from the start (bottom-left)
    and goal (top-right). Same seed, same scenario."""
    rng = np.random.default_rng(seed)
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
