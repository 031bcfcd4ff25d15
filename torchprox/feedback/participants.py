"""The personalised approach study of thesis §5.2 (Figs. 5.10-5.15), simulated.

A robot approaches one person at a time, stops at the approach pose its model of that person
gives, and asks how that felt. Each simulated participant (:class:`Participant`) carries two
private boundaries in metres, measured from their centre (the simulation protocol, docs/decisions.md 17; §5.2.2):
the private boundary ``B_p`` and the quality-interaction boundary ``B_i > B_p``. The robot
never sees them; it sees only the answer (:func:`answer`):

* ``comfortable`` when it stopped at ``B_p <= d <= B_i``;
* ``too_far`` when ``d > B_i`` (the thesis' "hardly noticeable response": the estimated
  interaction area reaches past the person's);
* ``too_close`` when ``d < B_p`` (discomfort: the estimated private area falls short of theirs).

Geometry (:func:`approach_scenario`)
    The person stands at (6, 4) m in a 10 x 8 m room, the robot starts at (1, 4) m facing them,
    and the person's heading is turned 0.9 rad (52 degrees) away from the robot, as in the
    default learning scenario: the lateral spread, which the fuzzy model sets, acts only off a
    person's axis (eq. 3.4). Their distance from the robot's start (5 m, ``Far``) is the
    perception range (decision 14).

Stopping distance (:func:`stopping_distance`)
    The robot's approach pose is :func:`~torchprox.planning.tasks.approach_pose` on its estimated
    map: normalised distance 2.5 of the estimated personal space, halfway between the estimated
    ``B_p`` (2) and ``B_i`` (3), the candidate in the person's front cone nearest the robot. The
    robot stops there turned to face the person, to talk to them, and the stopping distance is
    the floor distance from the person's centre to the floor point under its head frame (the
    shipped robot's head, like Pepper's, sits 3.8 cm behind the base centre, so 3.8 cm farther from
    the person).

What the robot learns
    The three relationship means ``(mu_Fam, mu_Acq, mu_Str)`` of its own copy of the model for
    that person (eq. 4.2; every other parameter stays), so each person ends with a personal
    model (:func:`set_relationship_means`). ``too_far`` and ``too_close`` name which boundary the
    estimate missed; in this model both estimated boundaries follow from the same spreads
    (normalised distances 2 and 3), so the answer sets the direction of a change of the same
    parameters. The learners are :mod:`trainers.learners`' (``ApproachGradient`` and the RL
    learners' online form); the study is run by ``trainers.runs.approach_study``.

Settling (:func:`settled_trial`)
    ``distances[0]`` is the initial model's stop; the study has *settled* at the first trial
    from which every stop lies in ``[B_p, B_i]`` to the end of the run. It is ``None`` when the
    last stop is outside.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ..errors import FileFormatError, InvalidInputError
from ..io import read_json
from ..robot import default_robot
from ..scenarios import Scenario
from ..social import SocialModel
from ..validate import brief, check_instance, check_number, finite_real
from .answers import ANSWERS, answer_code

if TYPE_CHECKING:
    from ..robot import RobotModel

__all__ = ["MAX_NAME_LENGTH", "MAX_PARTICIPANTS", "PARTICIPANTS", "ApproachFeedback", "ApproachRecord",
           "Participant", "answer", "approach_scenario", "head_distance", "load_participants", "participants_document",
           "settled_trial", "stop_pose", "stopping_distance"]


#: The longest participant name, in characters (names become file names).
MAX_NAME_LENGTH = 64
#: The most participants a participants file holds (the study runs each one's learner in turn).
MAX_PARTICIPANTS = 1000

_PERSON_XY = (6.0, 4.0)
_START = (1.0, 4.0)
_ROOM = (10.0, 8.0)
_TURN = 0.9  # rad: the person's heading, turned away from the line to the robot (oblique approach)


@dataclass(frozen=True)
class Participant:
    """One simulated participant of the approach study (module docstring).

    Attributes:
        name: identifier (1 to :data:`MAX_NAME_LENGTH` ASCII letters, digits, ``-`` and ``_``;
            used in file names).
        gender: 0 (man) .. 1 (woman), the FIS input.
        relationship: 0 (family) .. 1 (stranger), the FIS input.
        b_p: private boundary ``B_p`` (m from the person's centre, > 0).
        b_i: quality-interaction boundary ``B_i`` (m, > ``b_p``).
    """

    name: str
    gender: float
    relationship: float
    b_p: float
    b_i: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not 0 < len(self.name) <= MAX_NAME_LENGTH \
                or not all(c.isascii() and (c.isalnum() or c in "-_") for c in self.name):
            raise InvalidInputError(f"Participant.name must be a non-empty string of at most {MAX_NAME_LENGTH} ASCII "
                                    f"letters, digits, '-' or '_', got {brief(self.name)}")
        for field in ("gender", "relationship", "b_p", "b_i"):
            lo, hi = (0.0, 1.0) if field in ("gender", "relationship") else (None, None)
            check_number(f"Participant {self.name!r}: {field}", getattr(self, field), lo=lo, hi=hi)
        if not 0.0 < self.b_p < self.b_i:
            raise InvalidInputError(f"Participant {self.name!r}: need 0 < B_p < B_i (m), got B_p={self.b_p!r}, "
                                    f"B_i={self.b_i!r}")

    def to_dict(self) -> dict[str, Any]:
        """``{"name", "gender", "relationship", "B_p", "B_i"}``: the participants-file entry."""
        return {"name": self.name, "gender": self.gender, "relationship": self.relationship, "B_p": self.b_p,
                "B_i": self.b_i}

    @classmethod
    def from_dict(cls, doc: Any, source: str = "participant") -> Participant:
        """Read a participants-file entry (see :meth:`to_dict`); ``source`` names it in error
        messages (:func:`load_participants` passes ``"<file>: participants[i]"``).

        Raises:
            FileFormatError: not an object, a missing or unknown key, a value of the wrong type
                (numbers must be JSON numbers, not strings or booleans) or out of range; the
                message names ``source`` and the key.
        """
        if not isinstance(doc, dict):
            raise FileFormatError(f"{source}: a participant must be a JSON object, got {brief(doc)}")
        need = ("name", "gender", "relationship", "B_p", "B_i")
        if set(doc) != set(need):
            missing, extra = [k for k in need if k not in doc], [k for k in doc if k not in need]
            raise FileFormatError(f"{source}: missing keys {missing}, unknown keys {brief(extra)} "
                                  f"(expected {list(need)})")
        name = doc["name"]
        if not isinstance(name, str) or not 0 < len(name) <= MAX_NAME_LENGTH \
                or not all(c.isascii() and (c.isalnum() or c in "-_") for c in name):
            raise FileFormatError(f"{source}: name: must be a non-empty string of at most {MAX_NAME_LENGTH} ASCII "
                                  f"letters, digits, '-' or '_' (it names files), got {brief(name)}")
        values = {}
        for key, lo, hi in (("gender", 0.0, 1.0), ("relationship", 0.0, 1.0), ("B_p", 0.0, None), ("B_i", 0.0, None)):
            x = finite_real(doc[key])
            if x is None:
                raise FileFormatError(f"{source}: {key}: must be a finite number, got {brief(doc[key])}")
            if hi is not None and not lo <= x <= hi:
                raise FileFormatError(f"{source}: {key}: must lie in [{lo:g}, {hi:g}], got {x!r}")
            if hi is None and not x > lo:
                raise FileFormatError(f"{source}: {key}: must be > 0 (metres), got {x!r}")
            values[key] = x
        if not values["B_p"] < values["B_i"]:
            raise FileFormatError(f"{source}: B_i: must be greater than B_p (m), got B_p={values['B_p']!r}, "
                                  f"B_i={values['B_i']!r}")
        try:
            return cls(name=name, gender=values["gender"], relationship=values["relationship"], b_p=values["B_p"],
                       b_i=values["B_i"])
        except InvalidInputError as exc:  # checked above
            raise FileFormatError(f"{source}: {exc}") from None


#: The five participants of the simulated study, in the roles of Figs. 5.11-5.15: the initial
#: model (``thesis-initial``) stops the robot outside ``B_i`` for persons 1, 2, 4 and 5 (at 2.21,
#: 1.88, 1.89 and 2.21 m) and inside ``B_p`` for person 3 (1.18 m against ``B_p`` = 1.4 m).
PARTICIPANTS: tuple[Participant, ...] = (
    Participant("person-1", gender=1.0, relationship=0.6, b_p=1.5, b_i=2.0),
    Participant("person-2", gender=1.0, relationship=0.3, b_p=1.2, b_i=1.6),
    Participant("person-3", gender=1.0, relationship=0.1, b_p=1.4, b_i=1.9),
    Participant("person-4", gender=0.0, relationship=0.8, b_p=1.1, b_i=1.5),
    Participant("person-5", gender=0.0, relationship=1.0, b_p=1.3, b_i=1.8),
)


def load_participants(path: str | os.PathLike) -> tuple[Participant, ...]:
    """Read a participants file: ``{"participants": [{"name", "gender", "relationship", "B_p",
    "B_i"}, ...]}`` (boundaries in metres; at least one and at most :data:`MAX_PARTICIPANTS`
    entries, names unique), read strictly (:func:`torchprox.io.read_json`: UTF-8, standard JSON
    without ``NaN``/``Infinity``, at most 64 MiB).

    Raises:
        FileFormatError: the file does not exist or cannot be read, is not standard JSON, or an
            entry is wrong (:meth:`Participant.from_dict`); the message names the file and the
            field, e.g. ``people.json: participants[2]: B_p: must be > 0 (metres), got -1.0``.
    """
    try:
        p = Path(path)
        exists = p.exists()
    except (TypeError, ValueError, OSError):  # not a path; a NUL byte; a name too long
        raise FileFormatError(f"participants file {brief(path)}: not a readable path") from None
    if not exists:
        raise FileFormatError(f"{p}: participants file does not exist")
    doc = read_json(p, "participants file")
    if not isinstance(doc, dict) or set(doc) != {"participants"}:
        raise FileFormatError(f"{p}: expected {{\"participants\": [ ... ]}} and no other key, got {brief(doc)}")
    entries = doc["participants"]
    if not isinstance(entries, list) or not 0 < len(entries) <= MAX_PARTICIPANTS:
        raise FileFormatError(f"{p}: participants: must be a list of 1 to {MAX_PARTICIPANTS:,} participants "
                              f"(torchprox.feedback.participants.MAX_PARTICIPANTS), got {brief(entries)}")
    people = tuple(Participant.from_dict(d, source=f"{p}: participants[{i}]") for i, d in enumerate(entries))
    names = [q.name for q in people]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise FileFormatError(f"{p}: participants: names must be unique, {dup!r} appears {names.count(dup)} times")
    return people


def answer(participant: Participant, distance: float) -> str:
    """The participant's answer (one of :data:`ANSWERS`) to a stop ``distance`` m from them."""
    d = check_number("distance", distance, lo=0, what="a finite number >= 0 (m)")
    return ANSWERS[int(answer_code(d, participant.b_p, participant.b_i))]


def approach_scenario(participant: Participant) -> Scenario:
    """The study's scenario for one participant (module docstring's geometry); task ``approach``."""
    check_instance("participant", participant, Participant)
    facing_robot = math.atan2(_START[1] - _PERSON_XY[1], _START[0] - _PERSON_XY[0])
    heading = math.remainder(facing_robot + _TURN, 2 * math.pi)
    people = torch.tensor([[*_PERSON_XY, 0.0, 0.0, heading, participant.gender, participant.relationship]],
                          dtype=torch.float32)
    return Scenario(name=f"approach-{participant.name}", task="approach", people=people, start=_START, goal=None,
                    room=_ROOM, description=f"§5.2 approach study: {participant.name}, met obliquely")


def stop_pose(model: SocialModel, participant: Participant,
              robot: RobotModel | None = None) -> tuple[float, float, float]:
    """``(x m, y m, yaw rad)``: where ``model`` makes the robot stop next to ``participant``
    (module docstring), turned to face them."""
    from ..planning.tasks import approach_pose, planning_map

    robot = default_robot() if robot is None else robot
    scenario = approach_scenario(participant)
    merged = planning_map(scenario, model, robot=robot)
    head = robot.start_head_position(scenario)
    goal = approach_pose(model, scenario, 0, head, merged, scenario.start)
    if goal is None:  # a lone person in an empty room always has a free pose
        raise InvalidInputError(f"no free approach pose next to {participant.name!r}")
    yaw = math.atan2(_PERSON_XY[1] - goal[1], _PERSON_XY[0] - goal[0])  # turned to face the person
    return goal[0], goal[1], yaw


def stopping_distance(model: SocialModel, participant: Participant, robot: RobotModel | None = None) -> float:
    """Floor distance (m) from ``participant``'s centre to the robot's head frame when ``model``
    makes it stop (:func:`stop_pose`; ``robot`` a :class:`~torchprox.robot.RobotModel`, default
    the shipped one)."""
    robot = default_robot() if robot is None else robot
    return head_distance(stop_pose(model, participant, robot), robot)


def head_distance(pose, robot: RobotModel | None = None) -> float:
    """Floor distance (m) from the study's person (at (6, 4) m, :func:`approach_scenario`) to the
    floor point under the robot's head frame at base ``pose`` ``(x m, y m, yaw rad)``: the
    stopping distance of a :func:`stop_pose`."""
    robot = default_robot() if robot is None else robot
    pose = torch.as_tensor(pose, dtype=torch.float64)
    return float(robot.distance_to(pose, torch.tensor(_PERSON_XY, dtype=torch.float64)))


@dataclass(frozen=True)
class ApproachRecord:
    """One approach: the means the robot used, where it stopped, and what the participant said.

    Attributes:
        means: (Fam, Acq, Str) relationship means of the robot's model.
        distance: stopping distance (m, :func:`stopping_distance`).
        answer: one of :data:`ANSWERS`.
        reward: +1 for "comfortable", -1 otherwise (§5.2.2's positive and negative rewards).
        pose: ``(x m, y m, yaw rad)`` of the robot's base at the stop (:func:`stop_pose`), or None.
    """

    means: tuple[float, float, float]
    distance: float
    answer: str
    reward: float
    pose: tuple[float, float, float] | None = None


class ApproachFeedback:
    """A participant's answers as a reward over the relationship-means grid of
    :mod:`torchprox.feedback.tuning`, for the reinforcement learners (``trainers.learners.env.TuningEnv`` takes it
    in place of a :class:`~torchprox.feedback.tuning.FeedbackReward`).

    ``feedback(state)`` is the :class:`ApproachRecord` of an approach with those means set into
    ``base`` (default ``thesis-initial``), memoised per state: the approach is deterministic, so
    asking again gives the same answer. :attr:`bound` is 1, the largest reward.
    """

    def __init__(self, participant: Participant, *, base: SocialModel | None = None,
                 robot: RobotModel | None = None) -> None:
        self._participant = check_instance("participant", participant, Participant)
        #: what the robot observes: the participant's position, heading, gender and relationship
        self.scenario = approach_scenario(participant)
        self.base = check_instance("base", SocialModel.from_preset("thesis-initial", dtype=torch.float64)
                                   if base is None else base, SocialModel)
        self.robot = default_robot() if robot is None else robot
        self._records: dict[int, ApproachRecord] = {}

    @property
    def bound(self) -> float:
        """The largest reward (1, "comfortable")."""
        return 1.0

    def __len__(self) -> int:
        return len(self._records)

    def __call__(self, state) -> ApproachRecord:
        from .tuning import check_state, means_of

        s = check_state(state)
        rec = self._records.get(s)
        if rec is None:
            rec = self._records[s] = self.evaluate(means_of(s))
        return rec

    def evaluate(self, means) -> ApproachRecord:
        """The approach with ``means`` (any reals) set into the base model (not memoised)."""
        from .tuning import set_relationship_means

        return self.evaluate_model(set_relationship_means(self.base, means))

    def evaluate_model(self, model: SocialModel) -> ApproachRecord:
        """The approach with ``model`` as the robot's model of the participant (not memoised)."""
        return self.approach_with(model)[1]

    def approach_with(self, model: SocialModel) -> tuple[tuple[float, float, float], ApproachRecord]:
        """One approach with ``model``: the stop pose ``(x m, y m, yaw rad)``
        (:func:`stop_pose`) and the :class:`ApproachRecord` of the participant's answer there.
        What a learner may ask; the participant's boundaries stay hidden
        (:meth:`hidden_participant` is the experimenter's)."""
        pose = stop_pose(model, self._participant, self.robot)
        d = head_distance(pose, self.robot)
        a = answer(self._participant, d)
        fam, acq, st = (float(v) for v in model.fis.relationship_means.detach().cpu().double().numpy())
        return pose, ApproachRecord(means=(fam, acq, st), distance=d, answer=a,
                                    reward=1.0 if a == "comfortable" else -1.0,
                                    pose=(float(pose[0]), float(pose[1]), float(pose[2])))

    def hidden_participant(self) -> Participant:
        """The participant with their hidden boundaries: the experimenter's (to score a run), never
        a learner's (decision 19)."""
        return self._participant


def settled_trial(distances, b_p: float, b_i: float) -> int | None:
    """The first trial (0-based; trial 0 is the initial model's stop) from which every stop in
    ``distances`` (m) lies in ``[b_p, b_i]`` to the end, or None when the last one does not."""
    d = np.asarray(distances, dtype=np.float64).reshape(-1)
    if d.size == 0 or not np.isfinite(d).all():
        raise InvalidInputError(f"distances must be a non-empty list of finite numbers (m), got {distances!r}")
    inside = (d >= b_p) & (d <= b_i)
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return int(outside[-1] + 1) if outside.size else 0


def participants_document(participants) -> dict[str, Any]:
    """``{"participants": [...]}``: a participants file for :func:`load_participants`."""
    return {"participants": [p.to_dict() for p in participants]}

