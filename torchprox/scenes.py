"""Built-in scenes (the scenario file format and the thesis' scenarios come with the planner)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .costmap import Grid
from .social import People

__all__ = ["Scene", "default_scene"]


@dataclass(frozen=True)
class Scene:
    """People in a room, and where the robot stands.

    Attributes:
        name: identifier.
        people: the :class:`People` (N of them).
        robot: (2,) robot floor position (m).
        grid: the room as a :class:`Grid`.
    """

    name: str
    people: People
    robot: torch.Tensor
    grid: Grid


def default_scene(dtype: torch.dtype = torch.float32) -> Scene:
    """A 10 m x 8 m room with five people of mixed gender, relationship and speed; the robot in
    the lower-left corner, so that some people are Near (< 3 m) and some Far."""
    people = People.from_records(
        [
            {"x": 2.5, "y": 2.0, "heading": 0.8, "gender": 0.0, "relationship": 0.05},  # familiar man
            {"x": 5.0, "y": 5.5, "vx": 1.0, "vy": 0.2, "heading": 0.2, "gender": 1.0, "relationship": 0.95},
            {"x": 7.5, "y": 2.5, "heading": 2.6, "gender": 0.0, "relationship": 0.9},  # standing stranger man
            {"x": 8.0, "y": 6.5, "vx": -0.4, "vy": -0.4, "heading": -2.36, "gender": 1.0, "relationship": 0.3},
            {"x": 3.0, "y": 6.0, "heading": -1.2, "gender": 0.2, "relationship": 0.5},
        ],
        dtype=dtype,
    )
    return Scene("default", people, torch.tensor([0.8, 0.8], dtype=dtype), Grid.from_size((0.0, 0.0), (10.0, 8.0), 0.05))
