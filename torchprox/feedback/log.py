"""Feedback logs: the record of a robot's interactions with people, as a CSV file (docs/feedback_log.md).

One row is one *interaction*: one approach of one person in one episode, with what the robot
observed of the person (position, velocity, heading, gender, relationship), where the robot
stopped (base pose and the floor point of its head frame), the person's answer (one of
:data:`ANSWERS`) and, optionally, the episode's scalar reward (eq. 4.4) and the robot's own RL
grid state (:mod:`torchprox.feedback.tuning`). A log holds only what a robot observes and what a person
says: never a true spread, boundary or parameter of the person's hidden model.

* :class:`Interaction`: one row, validated field by field;
* :class:`InteractionLog`: a chronological list of rows, validated across rows (episodes
  non-decreasing, a person at most once per episode, ``reward`` and ``robot_state`` constant
  within an episode);
* :func:`write_interactions` (atomic), :func:`read_interactions` and :func:`parse_interactions`
  (strict and all-or-nothing: a whole log or a :class:`~torchprox.errors.FileFormatError` naming
  the file, the row as a spreadsheet numbers it, the header being row 1, and the field).
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import math
import os
import re
import unicodedata
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, overload

import torch

from ..errors import FileFormatError, InvalidInputError
from ..io import atomic_write_text
from ..social import D_MAX
from ..validate import brief, check_choice, check_instance, check_int, check_number
from .answers import ANSWERS

__all__ = ["COLUMNS", "LOG_VERSION", "MAX_ANGLE_RAD", "MAX_COORDINATE_M", "MAX_HEAD_DISTANCE_M", "MAX_HEAD_OFFSET_M",
           "MAX_LOG_BYTES", "MAX_PERSON_LENGTH", "MAX_SPEED_M_S", "N_STATES", "Interaction", "InteractionLog",
           "interaction_at_stop", "parse_interactions", "read_interactions", "write_interactions"]

#: The states of the RL grid that a row's ``robot_state`` indexes (decision 8: 11 values for each
#: of the three relationship means, :mod:`torchprox.feedback.tuning`).
N_STATES = 11**3

#: The version of the log format this module writes and reads (the ``version`` column).
LOG_VERSION = 1

#: The columns of a version-1 log, in file order (the header line).
COLUMNS = ("version", "episode", "person", "x", "y", "vx", "vy", "heading", "gender", "relationship",
           "stop_x", "stop_y", "stop_yaw", "head_x", "head_y", "answer", "reward", "robot_state")

#: The largest log :func:`read_interactions` reads, in bytes (256 MiB).
MAX_LOG_BYTES = 256 * 1024 * 1024

#: The longest person id, in characters.
MAX_PERSON_LENGTH = 64

#: The smallest floor distance (m) between the person and the robot's head point at a stop.
_MIN_HEAD_DISTANCE = 1e-6
#: The largest |coordinate| (m) of a position in a log (a person, a stop, a head point): a map of a
#: building or a campus, 2 km across; a larger value is a unit or export error, not a room.
MAX_COORDINATE_M = 1000.0
#: The largest |vx|, |vy| (m/s) of an observed person: a sprint.
MAX_SPEED_M_S = 10.0
#: The largest |angle| (rad) of a heading or a yaw: any number of turns a tracker may accumulate.
MAX_ANGLE_RAD = 1000.0
#: The farthest (m) the robot's head point may be from the person at a stop: the perception
#: range's documented end (:data:`~torchprox.social.D_MAX`); a person does not judge a robot farther off.
MAX_HEAD_DISTANCE_M = D_MAX
#: The farthest (m) the head point may be from the robot's base at its stop (a robot's head is
#: over its base: 3.8 cm behind its centre on the shipped robot).
MAX_HEAD_OFFSET_M = 2.0

# The float fields, in COLUMNS order: (check_number's bounds, the description that both Interaction's
# and the reader's messages use); _WHAT describes every column (``version`` is the file's, not an Interaction's).
_M = f"a number in [-{MAX_COORDINATE_M:g}, {MAX_COORDINATE_M:g}] (m)"
_MS = f"a number in [-{MAX_SPEED_M_S:g}, {MAX_SPEED_M_S:g}] (m/s)"
_RAD = f"a number in [-{MAX_ANGLE_RAD:g}, {MAX_ANGLE_RAD:g}] (rad)"
_XY = {"lo": -MAX_COORDINATE_M, "hi": MAX_COORDINATE_M}
_V = {"lo": -MAX_SPEED_M_S, "hi": MAX_SPEED_M_S}
_A = {"lo": -MAX_ANGLE_RAD, "hi": MAX_ANGLE_RAD}
_UNIT = "a finite number in [0, 1]"
_PERSON_WHAT = (f"a text id of 1 to {MAX_PERSON_LENGTH} characters, without control characters or leading or "
                "trailing whitespace")
_FLOAT_FIELDS: dict[str, tuple[dict[str, Any], str]] = {
    "x": (_XY, _M), "y": (_XY, _M), "vx": (_V, _MS), "vy": (_V, _MS), "heading": (_A, _RAD),
    "gender": ({"lo": 0.0, "hi": 1.0}, _UNIT), "relationship": ({"lo": 0.0, "hi": 1.0}, _UNIT),
    "stop_x": (_XY, _M), "stop_y": (_XY, _M), "stop_yaw": (_A, _RAD), "head_x": (_XY, _M), "head_y": (_XY, _M),
}
_WHAT = {
    "version": f"the log version {LOG_VERSION}",
    "episode": "an int >= 0",
    "person": _PERSON_WHAT,
    **{name: what for name, (_, what) in _FLOAT_FIELDS.items()},
    "answer": "one of " + ", ".join(ANSWERS),
    "reward": "empty or a finite number >= 0",
    "robot_state": f"empty or an int in [0, {N_STATES})",
}
# Number cells: plain ASCII decimals, as repr() and spreadsheets write them (no NaN, inf, "_", spaces or hex).
_FLOAT_CELL = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_INT_CELL = re.compile(r"[+-]?\d{1,30}", re.ASCII)
# Characters a person id may not hold: control characters, surrogates (not encodable as UTF-8) and the
# Unicode line and paragraph separators (which some readers split lines on).
_BAD_CATEGORIES = frozenset({"Cc", "Cs", "Zl", "Zp"})


def _field_error(message: str, field: str, problem: str | None = None) -> InvalidInputError:
    """The error of an Interaction field failing its check, carrying for the reader ``_field``, the
    field, and ``_problem``, what is wrong when it is more than "expected <what the field holds>"."""
    exc = InvalidInputError(message)
    exc._field, exc._problem = field, problem  # type: ignore[attr-defined]
    return exc


def _person_ok(value: str) -> bool:
    return (0 < len(value) <= MAX_PERSON_LENGTH and value == value.strip()
            and not any(unicodedata.category(c) in _BAD_CATEGORIES for c in value))


def _head_problem(x: float, y: float, head_x: float, head_y: float, stop_x: float, stop_y: float) -> str | None:
    """What is wrong with where the head point lies (None: nothing): off the person, within the
    perception range of them, and over the robot's base."""
    d = math.hypot(head_x - x, head_y - y)
    at = f"the head point (head_x, head_y) = ({head_x!r}, {head_y!r})"
    if d < _MIN_HEAD_DISTANCE:
        return (f"{at} must be at least {_MIN_HEAD_DISTANCE:g} m from the person's (x, y) = ({x!r}, {y!r}), got a "
                f"distance of {d!r} m")
    if d > MAX_HEAD_DISTANCE_M:
        return (f"{at} must be at most {MAX_HEAD_DISTANCE_M:g} m from the person's (x, y) = ({x!r}, {y!r}), got a "
                f"distance of {d:.6g} m")
    offset = math.hypot(head_x - stop_x, head_y - stop_y)
    if offset > MAX_HEAD_OFFSET_M:
        return (f"{at} must be at most {MAX_HEAD_OFFSET_M:g} m from the robot's base at (stop_x, stop_y) = "
                f"({stop_x!r}, {stop_y!r}), got {offset:.6g} m")
    return None


@dataclass(frozen=True)
class Interaction:
    """One approach of one person: what the robot observed, where it stopped, what the person said.

    Attributes:
        episode: the episode (int >= 0; numpy ints are accepted and stored as int).
        person: the person's text id (1 to :data:`MAX_PERSON_LENGTH` characters, no control
            characters, no leading or trailing whitespace).
        x, y: the person's observed position (m, world frame; at most :data:`MAX_COORDINATE_M` in
            magnitude, as every position here).
        vx, vy: the person's observed velocity (m/s, world frame; at most :data:`MAX_SPEED_M_S`).
        heading: the person's observed heading (rad; at most :data:`MAX_ANGLE_RAD` in magnitude).
        gender: 0 (male) .. 1 (female), or a detector's probability.
        relationship: 0 (family) .. 1 (stranger).
        stop_x, stop_y: the robot's base position at the stop (m).
        stop_yaw: the robot's heading at the stop (rad; at most :data:`MAX_ANGLE_RAD`).
        head_x, head_y: the floor point of the robot's head frame at the stop (m): the point the
            person judges the distance to; 1e-6 m to :data:`MAX_HEAD_DISTANCE_M` from ``(x, y)``
            and at most :data:`MAX_HEAD_OFFSET_M` from the base ``(stop_x, stop_y)``.
        answer: one of :data:`ANSWERS`.
        reward: the episode's scalar reward (eq. 4.4, dimensionless, finite, >= 0), or None.
        robot_state: the robot's RL grid state of its model in that episode (an int in
            ``[0, 1331)``, :data:`N_STATES`), or None.

    Every number must be a finite real (Python or numpy; a bool is refused); floats are stored as
    ``float`` and ints as ``int``.

    Raises:
        InvalidInputError: a field is wrong; the message names it (``Interaction.<field>``) and its value.
    """

    episode: int
    person: str
    x: float
    y: float
    vx: float
    vy: float
    heading: float
    gender: float
    relationship: float
    stop_x: float
    stop_y: float
    stop_yaw: float
    head_x: float
    head_y: float
    answer: str
    reward: float | None = None
    robot_state: int | None = None

    def __post_init__(self) -> None:
        def fail(field: str, exc: Exception | None = None) -> InvalidInputError:
            message = str(exc) if isinstance(exc, InvalidInputError) else \
                f"Interaction.{field} must be {_WHAT[field]}, got {brief(getattr(self, field))}"
            return _field_error(message, field)

        def put(field: str, value: Any) -> None:
            object.__setattr__(self, field, value)

        name = "Interaction."
        try:
            put("episode", check_int(name + "episode", self.episode, at_least=0, what=_WHAT["episode"]))
        except InvalidInputError as exc:
            raise fail("episode", exc) from None
        if not isinstance(self.person, str) or not _person_ok(self.person):
            raise fail("person")
        put("person", str(self.person))
        for field, (bounds, what) in _FLOAT_FIELDS.items():
            try:
                put(field, check_number(name + field, getattr(self, field), **bounds, what=what))
            except (InvalidInputError, OverflowError) as exc:  # OverflowError: an int past float range
                raise fail(field, exc) from None
        answer = str(self.answer) if isinstance(self.answer, str) else self.answer
        try:
            put("answer", check_choice(name + "answer", answer, ANSWERS))
        except InvalidInputError as exc:
            raise fail("answer", exc) from None
        if self.reward is not None:
            try:
                put("reward", check_number(name + "reward", self.reward, lo=0.0, what="None or a finite number >= 0"))
            except (InvalidInputError, OverflowError) as exc:
                raise fail("reward", exc) from None
        if self.robot_state is not None:
            try:
                put("robot_state", check_int(name + "robot_state", self.robot_state, at_least=0,
                                             at_most=N_STATES - 1, what=f"None or an int in [0, {N_STATES})"))
            except InvalidInputError as exc:
                raise fail("robot_state", exc) from None
        problem = _head_problem(self.x, self.y, self.head_x, self.head_y, self.stop_x, self.stop_y)
        if problem is not None:
            raise _field_error(f"Interaction.head_x, head_y: {problem}", "head_x", problem)

    def observed(self) -> tuple[float, float, float, float, float, float, float]:
        """``(x m, y m, vx m/s, vy m/s, heading rad, gender, relationship)``: the person as the
        robot observed them, one row of the (N, 7) people tensor of
        :class:`~torchprox.scenarios.Scenario` and :class:`~torchprox.SocialModel`."""
        return (self.x, self.y, self.vx, self.vy, self.heading, self.gender, self.relationship)

    @property
    def answer_code(self) -> int:
        """The answer's code: ``ANSWERS.index(answer)`` (0 too_close, 1 comfortable, 2 too_far)."""
        return ANSWERS.index(self.answer)

    def _cells(self) -> list[str]:
        """The row's cells in :data:`COLUMNS` order (floats with repr(), None as an empty cell)."""
        out = [str(LOG_VERSION)]
        for f in fields(self):
            v = getattr(self, f.name)
            out.append("" if v is None else repr(v) if isinstance(v, float) else str(v))
        return out


_FIELD_NAMES = tuple(f.name for f in fields(Interaction))
assert COLUMNS == ("version", *_FIELD_NAMES)


class _Rules:
    """The cross-row rules of a log, checked one row at a time against the rows before it.

    ``label(i)`` names row ``i`` (0-based) in messages: ``"interaction 3"``, ``"row 5"``.
    """

    def __init__(self, label: Callable[[int], str]) -> None:
        self.label = label
        self.count = 0
        self.episode: int | None = None
        self.first = 0  # index of the current episode's first row
        self.last = 0  # index of the last row
        self.people: dict[str, int] = {}  # person -> index, in the current episode
        self.reward: float | None = None
        self.robot_state: int | None = None

    def copy(self) -> _Rules:
        out = copy.copy(self)
        out.people = dict(self.people)
        return out

    def problem(self, item: Interaction) -> tuple[str, str] | None:
        """``(field, message)`` for the first rule ``item`` breaks as the next row, else None."""
        if self.episode is None or item.episode > self.episode:
            return None
        if item.episode < self.episode:
            return "episode", (f"episodes must be non-decreasing (a log is chronological): episode {item.episode} "
                               f"comes after episode {self.episode} ({self.label(self.last)})")
        if item.person in self.people:
            return "person", (f"person {item.person!r} already appears in episode {item.episode} "
                              f"({self.label(self.people[item.person])}); a person is approached at most once "
                              "per episode")
        for field in ("reward", "robot_state"):
            have, got = getattr(self, field), getattr(item, field)
            if have != got:
                return field, (f"must be the same on every row of episode {item.episode}, or empty on all of them: "
                               f"{self.label(self.first)} has {_show(have)}, this row has {_show(got)}")
        return None

    def add(self, item: Interaction) -> None:
        """Take ``item`` as the next row (checked with :meth:`problem` first)."""
        if self.episode != item.episode:
            self.episode, self.first, self.people = item.episode, self.count, {}
            self.reward, self.robot_state = item.reward, item.robot_state
        self.people[item.person] = self.count
        self.last = self.count
        self.count += 1


def _show(value: Any) -> str:
    return "empty" if value is None else repr(value)


def _interaction_label(i: int) -> str:
    return f"interaction {i}"


class InteractionLog:
    """A chronological list of :class:`Interaction` rows: a feedback log (module docstring).

    The cross-row rules hold at all times: episodes are non-decreasing; a person id appears at
    most once per episode; ``reward`` and ``robot_state`` are each the same on every row of an
    episode, or None on every row of it.

    Args:
        interactions: the rows, in order.

    Raises:
        InvalidInputError: an item is not an :class:`Interaction`, or a rule is broken; the
            message names the interaction (0-based) and the field.
    """

    __hash__ = None  # type: ignore[assignment]  # mutable

    def __init__(self, interactions: Iterable[Interaction] = ()) -> None:
        self._items: list[Interaction] = []
        self._rules = _Rules(_interaction_label)
        self.extend(interactions)

    @classmethod
    def _checked(cls, items: list[Interaction], rules: _Rules) -> InteractionLog:
        """A log of rows whose rules ``rules`` already checked (the reader's)."""
        log = cls()
        log._items, log._rules = items, rules
        rules.label = _interaction_label
        return log

    def _add_all(self, items: list[Interaction]) -> None:
        rules = self._rules.copy()
        for k, item in enumerate(items):
            check_instance(f"interactions[{k}]", item, Interaction)
            problem = rules.problem(item)
            if problem is not None:
                field, message = problem
                raise InvalidInputError(f"InteractionLog: interaction {rules.count} (episode {item.episode}, person "
                                        f"{item.person!r}), field {field!r}: {message}")
            rules.add(item)
        self._items.extend(items)
        self._rules = rules

    def append(self, interaction: Interaction) -> None:
        """Add ``interaction`` as the last row, checked against the rules and the rows there.

        Raises:
            InvalidInputError: it is not an :class:`Interaction` or breaks a rule (nothing is added).
        """
        check_instance("interaction", interaction, Interaction)
        self._add_all([interaction])

    def extend(self, interactions: Iterable[Interaction]) -> None:
        """Add ``interactions`` in order, all or nothing: on an error nothing is added.

        Raises:
            InvalidInputError: an item is not an :class:`Interaction`, or breaks a rule.
        """
        bad = InvalidInputError(f"interactions must be an iterable of Interaction, got {type(interactions).__name__}")
        if isinstance(interactions, (str, bytes, Interaction)):
            raise bad
        try:
            items = list(interactions)
        except TypeError:
            raise bad from None
        self._add_all(items)

    def __len__(self) -> int:
        """The number of rows K."""
        return len(self._items)

    def __iter__(self) -> Iterator[Interaction]:
        """The rows, in order."""
        return iter(self._items)

    @overload
    def __getitem__(self, index: int) -> Interaction: ...

    @overload
    def __getitem__(self, index: slice) -> InteractionLog: ...

    def __getitem__(self, index: int | slice) -> Interaction | InteractionLog:
        """Row ``index`` (an int), or the rows of a slice as a new log (a reversed slice that
        breaks the rules raises :class:`~torchprox.errors.InvalidInputError`)."""
        if isinstance(index, slice):
            return InteractionLog(self._items[index])
        return self._items[index]

    def __eq__(self, other: object) -> bool:
        """Logs are equal when they hold equal rows in the same order."""
        if not isinstance(other, InteractionLog):
            return NotImplemented
        return self._items == other._items

    def __repr__(self) -> str:
        return f"InteractionLog(interactions: {len(self._items)}, episodes: {len(self.episodes())})"

    def episodes(self) -> list[list[Interaction]]:
        """The rows grouped by episode, in order (one list per episode, rows in file order)."""
        return [list(group) for _, group in itertools.groupby(self._items, key=lambda r: r.episode)]

    def count(self, answer: str) -> int:
        """The number of rows whose answer is ``answer`` (one of :data:`ANSWERS`, checked)."""
        check_choice("answer", answer, ANSWERS)
        return sum(1 for r in self._items if r.answer == answer)

    def people(self, dtype: torch.dtype = torch.float64) -> torch.Tensor:
        """(K, 7) ``[x m, y m, vx m/s, vy m/s, heading rad, gender, relationship]``: every row's
        :meth:`Interaction.observed`, in a floating ``dtype`` (on the CPU)."""
        return torch.tensor([r.observed() for r in self._items], dtype=_float_dtype(dtype)).reshape(-1, 7)

    def heads(self, dtype: torch.dtype = torch.float64) -> torch.Tensor:
        """(K, 2) ``[head_x m, head_y m]``: the floor points of the robot's head at each stop, in a
        floating ``dtype`` (on the CPU)."""
        return torch.tensor([(r.head_x, r.head_y) for r in self._items], dtype=_float_dtype(dtype)).reshape(-1, 2)

    def answer_codes(self) -> torch.Tensor:
        """(K,) int64 answer codes in {0, 1, 2} (the index in :data:`ANSWERS`)."""
        return torch.tensor([r.answer_code for r in self._items], dtype=torch.int64)

    def to_csv(self) -> str:
        """The log as CSV text: the header line (:data:`COLUMNS`) and one line per row, ``"\\n"``
        line ends; floats written with ``repr()`` (they read back exactly), None as an empty cell,
        a cell quoted only when it must be (a person id with a comma or a quote)."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(COLUMNS)
        writer.writerows(r._cells() for r in self._items)
        return buf.getvalue()


def _float_dtype(dtype: Any) -> torch.dtype:
    if not isinstance(dtype, torch.dtype) or not dtype.is_floating_point:
        raise InvalidInputError(f"dtype must be a floating torch dtype, got {dtype!r}")
    return dtype


def interaction_at_stop(episode: int, person_id: str, person, stop, yaw: float, head, answer: str,
                        reward: float | None = None, robot_state: int | None = None) -> Interaction:
    """The :class:`Interaction` of one approach: ``person`` (7,) as the robot observed it
    (:data:`~torchprox.social.PEOPLE_COLUMNS`), the base ``stop`` (x, y) m and ``yaw`` rad, the
    head floor point ``head`` (x, y) m, the ``answer`` and, for an RL episode, its ``reward`` and
    ``robot_state``. Validated as every :class:`Interaction` is."""
    x, y, vx, vy, heading, gender, rel = (float(v) for v in person)
    return Interaction(episode=episode, person=person_id, x=x, y=y, vx=vx, vy=vy, heading=heading, gender=gender,
                       relationship=rel, stop_x=float(stop[0]), stop_y=float(stop[1]), stop_yaw=float(yaw),
                       head_x=float(head[0]), head_y=float(head[1]), answer=answer, reward=reward,
                       robot_state=robot_state)


def write_interactions(log: InteractionLog, path: str | os.PathLike) -> Path:
    """Write ``log`` to ``path`` as a feedback log (:meth:`InteractionLog.to_csv`, UTF-8 without a
    BOM), atomically: the file is whole or not there (an existing file is replaced whole).

    Returns:
        The path.

    Raises:
        InvalidInputError: ``log`` is not an :class:`InteractionLog`, or the file cannot be written.
    """
    check_instance("log", log, InteractionLog)
    return atomic_write_text(path, log.to_csv())


def _header_problem(header: list[str]) -> str:
    missing = [c for c in COLUMNS if c not in header]
    unknown = [c for c in header if c not in COLUMNS]
    repeated = sorted({c for c in header if c in COLUMNS and header.count(c) > 1}, key=COLUMNS.index)
    parts = []
    if missing:
        parts.append(f"missing columns {missing}")
    if unknown:
        parts.append(f"unknown columns {brief(unknown)}")
    if repeated:
        parts.append(f"repeated columns {repeated}")
    if not parts:
        parts.append(f"columns out of order: got {','.join(header)}")
    return (f"row 1: the header must be the {len(COLUMNS)} columns {','.join(COLUMNS)} (log version {LOG_VERSION}) "
            f"in this order: " + "; ".join(parts))


def _parse_cell(column: str, cell: str) -> Any:
    """A cell's value for Interaction (float, int, str or None); raises ValueError on bad syntax."""
    if column in _FLOAT_FIELDS or column == "reward":
        if column == "reward" and cell == "":
            return None
        if not _FLOAT_CELL.fullmatch(cell):
            raise ValueError
        return float(cell)
    if column in ("episode", "robot_state", "version"):
        if column == "robot_state" and cell == "":
            return None
        if not _INT_CELL.fullmatch(cell):
            raise ValueError
        return int(cell)
    return cell  # person, answer: checked by Interaction


def parse_interactions(text: str | bytes, source: str = "feedback log") -> InteractionLog:
    """Parse a feedback log (docs/feedback_log.md) strictly and all-or-nothing.

    Args:
        text: the file's content: UTF-8 bytes or text; a UTF-8 BOM at the start is skipped;
            ``\\n``, ``\\r\\n`` or ``\\r`` line ends.
        source: names the log in error messages (:func:`read_interactions` passes the path).

    Returns:
        The log (K rows; K = 0 for a header without rows).

    Raises:
        FileFormatError: the text is not UTF-8 or is empty, the header is not :data:`COLUMNS`
            (the message says which columns are missing, unknown, repeated or out of order), a row
            has the wrong number of cells or is not valid CSV, a cell is wrong (NaN and inf are
            refused) or a cross-row rule is broken. The message names ``source``, the row (the
            header is row 1, the first data row row 2) and the field, e.g. ``runs/x/feedback.csv:
            row 7, field 'answer': expected one of too_close, comfortable, too_far, got 'close'``.
    """
    if isinstance(text, (bytes, bytearray, memoryview)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise FileFormatError(f"{source}: not UTF-8 text (byte {exc.start})") from None
    elif not isinstance(text, str):
        raise InvalidInputError(f"text must be str or bytes, got {type(text).__name__}")
    text = text.removeprefix("\ufeff")
    if not text:
        raise FileFormatError(f"{source}: empty file: expected the header line {','.join(COLUMNS)}")
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    row = 1  # the row being read, as a spreadsheet numbers it
    items: list[Interaction] = []
    rules = _Rules(lambda i: f"row {i + 2}")
    try:
        header = next(reader, [])
        if tuple(header) != COLUMNS:
            raise FileFormatError(f"{source}: {_header_problem(header)}")
        row = 2
        for cells in reader:
            items.append(_parse_row(cells, row, source, rules))
            row += 1
    except csv.Error as exc:  # bad quoting, a field past csv.field_size_limit()
        raise FileFormatError(f"{source}: row {row}: not valid CSV ({exc})") from None
    return InteractionLog._checked(items, rules)


def _parse_row(cells: list[str], row: int, source: str, rules: _Rules) -> Interaction:
    where = f"{source}: row {row}"
    if len(cells) != len(COLUMNS):
        blank = " (a blank line)" if not cells else ""
        raise FileFormatError(f"{where}: expected {len(COLUMNS)} cells, got {len(cells)}{blank}")
    values: dict[str, Any] = {}
    for column, cell in zip(COLUMNS, cells, strict=False):
        try:
            values[column] = _parse_cell(column, cell)
        except ValueError:
            raise FileFormatError(f"{where}, field {column!r}: expected {_WHAT[column]}, got {brief(cell)}") from None
    if values.pop("version") != LOG_VERSION:
        raise FileFormatError(f"{where}, field 'version': unsupported log version {brief(cells[0])} (this "
                              f"torchprox reads log version {LOG_VERSION})")
    try:
        item = Interaction(**values)
    except InvalidInputError as exc:
        field = getattr(exc, "_field", None)
        if field is None:  # not expected: every check of Interaction names its field
            raise FileFormatError(f"{where}: {exc}") from None
        detail = getattr(exc, "_problem", None) or f"expected {_WHAT[field]}, got {brief(cells[COLUMNS.index(field)])}"
        raise FileFormatError(f"{where}, field {field!r}: {detail}") from None
    broken = rules.problem(item)
    if broken is not None:
        field, message = broken
        raise FileFormatError(f"{where}, field {field!r}: {message}")
    rules.add(item)
    return item


def read_interactions(path: str | os.PathLike) -> InteractionLog:
    """Read a feedback log file (:func:`parse_interactions`), at most :data:`MAX_LOG_BYTES` bytes.

    Returns:
        The whole log; nothing is ever half-loaded.

    Raises:
        FileFormatError: the path is not there, is a directory or cannot be read, the file is
            larger than :data:`MAX_LOG_BYTES`, or its content is wrong (:func:`parse_interactions`);
            the message names the file, and the row and field where there is one.
    """
    try:
        p = Path(os.fspath(path))
    except TypeError:
        raise FileFormatError(f"feedback log {brief(path)}: not a readable path") from None
    limit = MAX_LOG_BYTES
    try:
        with open(p, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            data = b"" if size > limit else fh.read(limit + 1)  # a larger file is refused unread
    except OSError as exc:  # not there, a directory, no permission
        raise FileFormatError(f"{p}: cannot read the feedback log: {exc.strerror or exc}") from None
    except ValueError as exc:  # open() refuses a path with a NUL byte
        raise FileFormatError(f"{p}: cannot read the feedback log: {exc}") from None
    if size > limit or len(data) > limit:
        raise FileFormatError(f"{p}: the feedback log is larger than the {limit:,}-byte limit "
                              f"(torchprox.feedback.log.MAX_LOG_BYTES)")
    return parse_interactions(data, source=str(p))
