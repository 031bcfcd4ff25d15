"""Simulated people: how they answer, the population they come from, and a survey of them.

Simulated people (decision 17, docs/decisions.md) -- :class:`SimulatedPeople`
    Each holds a hidden model (default ``thesis-truth``). Each trial (one person approached once)
    draws one log-normal factor ``exp(sd * N(0, 1))`` (``sd`` = :attr:`Noise.boundary_sd`, default
    0.10) that scales both of that person's boundaries, so the answer is ``too_close`` when
    ``z_true < 2 f``, ``too_far`` when ``z_true > 3 f`` (:func:`~torchprox.feedback.answers.answer_code`);
    then, with probability :attr:`Noise.flip` (default 0.05), the answer is replaced by a
    neighbouring one (``too_close`` and ``too_far`` by ``comfortable``; ``comfortable`` by either,
    with equal odds). Deterministic for a seed; :data:`NOISE_FREE` is a setting,
    :data:`DEFAULT_NOISE` the default. The ch. 4 reward of an episode is scored against the same
    trial's scaled boundaries (:meth:`~torchprox.social.SocialModel.with_spread_scale`), so a
    deterministic planner's ``dL = 0`` at the true means is gone (decision 17).

The population (decision 17) -- :func:`draw_people`, :func:`survey`
    Gender 0 or 1 with equal odds, relationship uniform on [0, 1], standing, facing any way, met
    1-6 m from the robot. A survey approaches each person from one bearing, drawn per person 55-75
    degrees to either side of their heading (inside the front cone,
    :data:`~torchprox.planning.tasks.FRONT_CONE`, where the lateral spread that the FIS gives
    acts most, eq. 3.4), along a staircase on the head distance (the psychophysicists' method of
    limits, which needs no model of the person): it starts at 3.5 m, steps 1 m closer after
    ``too_far`` and 1 m farther after ``comfortable`` or ``too_close``, halves the step at each
    reversal (down to 5 cm), and stays within [0.5, 3.5] m. The stops so gather at the person's
    interaction boundary ``B_i`` (where an answer tells most) and seldom cross ``B_p``.

Held-out evaluation -- :func:`held_out_map_error`
    The experimenter's measure of a learned model on scenes of the population none of which was
    seen in learning (it reads the hidden model: never a learner's input).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ..robot import default_robot
from ..social import SocialModel
from ..validate import FieldChecks, check_choice, check_instance, check_int
from .answers import (
    ANSWERS,
    INTERACTION_RADIUS,
    PRIVATE_RADIUS,
    answer_code,
    base_under_head,
    head_offset,
    stop_normalised_distance,
)
from .log import InteractionLog, interaction_at_stop

if TYPE_CHECKING:
    from ..robot import RobotModel

__all__ = ["DEFAULT_NOISE", "NOISE_FREE", "POPULATION", "Noise", "SimulatedPeople", "draw_people",
           "held_out_map_error", "survey", "survey_bearing", "survey_step"]

_MET_AT_M = (1.0, 6.0)
_SURVEY_HEAD_DISTANCE_M = (0.5, 3.5)
_SURVEY_BEARING_RAD = (11 * math.pi / 36, 5 * math.pi / 12)  # 55-75 degrees, either side
_SURVEY_STEP_M = 1.0
_SURVEY_MIN_STEP_M = 0.05
#: The population of people (decision 17) and the survey's design, documented in the module
#: docstring: gender 0 or 1, relationship uniform, standing, met 1-6 m from the robot; per person
#: one bearing 55-75 degrees to either side, and a staircase on the head distance within
#: [0.5, 3.5] m that starts at 3.5 m, steps 1 m and halves the step at each reversal.
POPULATION: dict[str, Any] = {"gender": (0.0, 1.0), "relationship": (0.0, 1.0), "speed_m_s": 0.0,
                              "met_at_m": _MET_AT_M, "survey_head_distance_m": _SURVEY_HEAD_DISTANCE_M,
                              "survey_bearing_abs_rad": _SURVEY_BEARING_RAD, "survey_start_m":
                              _SURVEY_HEAD_DISTANCE_M[1], "survey_step_m": _SURVEY_STEP_M,
                              "survey_min_step_m": _SURVEY_MIN_STEP_M}


#: The people's generator is seeded with ``[seed, _PEOPLE_STREAM]``: a stream of its own, so that a
#: learner seeded with the same number draws other numbers.
_PEOPLE_STREAM = 0x9E09_1E


@dataclass(frozen=True)
class Noise:
    """How simulated people's answers vary from trial to trial (decision 17).

    Attributes:
        boundary_sd: sd of the log of the per-trial factor on both boundaries (>= 0; 0.10: a
            person's boundaries vary by about 10 % from one approach to the next).
        flip: probability that an answer is replaced by a neighbouring one (in [0, 0.5]).
    """

    boundary_sd: float = 0.10
    flip: float = 0.05

    def __post_init__(self) -> None:
        c = FieldChecks(self)
        object.__setattr__(self, "boundary_sd", c.number("boundary_sd", lo=0.0, hi=1.0))
        object.__setattr__(self, "flip", c.number("flip", lo=0.0, hi=0.5))

    @property
    def free(self) -> bool:
        """Whether the people answer without noise."""
        return self.boundary_sd == 0.0 and self.flip == 0.0


#: The default: 10 % boundaries, 5 % flipped answers.
DEFAULT_NOISE = Noise()
#: Noise-free people (a setting, not the default).
NOISE_FREE = Noise(0.0, 0.0)


class SimulatedPeople:
    """People who answer as people do (module docstring; decision 17).

    Args:
        truth: their hidden model (default ``thesis-truth``, float64). Read only by the answers,
            the trial rewards and :meth:`SimulatedFeedback.hidden_truth` (the oracle).
        noise: a :class:`Noise` (default :data:`DEFAULT_NOISE`).
        seed: seeds the people's generator (int >= 0): the same seed gives the same answers.
    """

    def __init__(self, truth: SocialModel | None = None, *, noise: Noise = DEFAULT_NOISE, seed: int = 0) -> None:
        self._truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64) if truth is None else truth
        check_instance("truth", self._truth, SocialModel)
        self.noise = check_instance("noise", noise, Noise)
        self.seed = check_int("seed", seed, at_least=0)
        self._rng = np.random.default_rng([self.seed, _PEOPLE_STREAM])

    def trial_scales(self, n: int) -> np.ndarray:
        """(n,) the factors on the boundaries of ``n`` trials (1.0 each without noise)."""
        n = check_int("n", n, at_least=0)
        if self.noise.boundary_sd == 0.0:
            return np.ones(n)
        return np.exp(self.noise.boundary_sd * self._rng.standard_normal(n))

    def answer(self, people, heads, scales: np.ndarray | None = None) -> list[str]:
        """The answers of ``people`` (K, 7) to stops with head points ``heads`` (K, 2) m, one
        trial each (``scales``: the trials' boundary factors; drawn when None)."""
        with torch.no_grad():
            z = stop_normalised_distance(self._truth, people, heads).double().cpu().numpy()
        k = z.shape[0]
        f = self.trial_scales(k) if scales is None else np.asarray(scales, dtype=np.float64)
        codes = answer_code(z, PRIVATE_RADIUS * f, INTERACTION_RADIUS * f)
        if self.noise.flip > 0.0:
            flip = self._rng.random(k) < self.noise.flip
            side = self._rng.random(k) < 0.5
            codes = np.where(flip, np.where(codes == 1, np.where(side, 0, 2), 1), codes)
        return [ANSWERS[int(c)] for c in codes]

    def state_dict(self) -> dict[str, Any]:
        """The generator's state (plain data), to resume a run's people exactly."""
        return {"seed": self.seed, "rng": copy.deepcopy(self._rng.bit_generator.state)}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output."""
        self._rng.bit_generator.state = sd["rng"]


def draw_people(n: int, rng: np.random.Generator, *, robot_xy=(0.0, 0.0)) -> torch.Tensor:
    """(n, 7) float64 people from the population (module docstring): gender 0 or 1, relationship
    uniform on [0, 1], standing, heading uniform on [-pi, pi), at 1-6 m from ``robot_xy`` in a
    uniformly drawn direction."""
    n = check_int("n", n, at_least=0)
    r = rng.uniform(_MET_AT_M[0], _MET_AT_M[1], n)
    a = rng.uniform(-math.pi, math.pi, n)
    out = np.zeros((n, 7))
    out[:, 0] = robot_xy[0] + r * np.cos(a)
    out[:, 1] = robot_xy[1] + r * np.sin(a)
    out[:, 4] = rng.uniform(-math.pi, math.pi, n)
    out[:, 5] = rng.integers(0, 2, n).astype(np.float64)
    out[:, 6] = rng.uniform(0.0, 1.0, n)
    return torch.tensor(out, dtype=torch.float64)


def survey_bearing(rng: np.random.Generator) -> float:
    """A survey's bearing for one person (rad, relative to their heading): 55-75 degrees, to a
    side drawn with equal odds (module docstring)."""
    side = 1.0 if rng.random() < 0.5 else -1.0
    return side * float(rng.uniform(_SURVEY_BEARING_RAD[0], _SURVEY_BEARING_RAD[1]))


def survey_step(distance: float, step: float, last: int, answer: str) -> tuple[float, float, int]:
    """One staircase step of a survey (module docstring): from the head distance ``distance`` (m)
    and step ``step`` (m) that got ``answer``, and the last move's direction ``last`` (-1 closer,
    +1 farther, 0 none yet), the next ``(distance, step, direction)``: closer after ``too_far``,
    farther otherwise, the step halved at a reversal (at least 5 cm), within [0.5, 3.5] m."""
    check_choice("answer", answer, ANSWERS)
    move = -1 if answer == "too_far" else 1
    if last and move != last:
        step = max(_SURVEY_MIN_STEP_M, 0.5 * step)
    lo, hi = _SURVEY_HEAD_DISTANCE_M
    return min(hi, max(lo, distance + move * step)), step, move


def survey(people: SimulatedPeople, *, n_people: int, trials: int, seed: int = 0,
           robot: RobotModel | None = None) -> InteractionLog:
    """A simulated data collection (``torchprox survey``): ``n_people`` people drawn from the
    population, each approached ``trials`` times along the survey's staircase (module docstring);
    each trial is an
    episode of its own (one row: a log holds a person at most once per episode), person ids
    ``p0001``, ... (person i's trials are episodes ``i * trials`` to ``i * trials + trials - 1``).
    The design and the population draw
    from a generator seeded with ``seed``; the answers from ``people``'s own.

    Returns:
        The :class:`~torchprox.feedback.log.InteractionLog` (``n_people * trials`` rows).
    """
    n_people = check_int("n_people", n_people, at_least=1)
    trials = check_int("trials", trials, at_least=1)
    rng = np.random.default_rng(check_int("seed", seed, at_least=0))
    robot = default_robot() if robot is None else robot
    offset = head_offset(robot)
    crowd = draw_people(n_people, rng)
    log = InteractionLog()
    for i in range(n_people):
        person = crowd[i]
        th = float(person[4]) + survey_bearing(rng)
        yaw = math.atan2(-math.sin(th), -math.cos(th))  # facing the person
        d, step, last = _SURVEY_HEAD_DISTANCE_M[1], _SURVEY_STEP_M, 0
        for t in range(trials):  # each trial is its own episode: the same person, approached again
            hx, hy = float(person[0]) + d * math.cos(th), float(person[1]) + d * math.sin(th)
            bx, by = base_under_head((hx, hy), yaw, offset)
            ans = people.answer(person[None, :], torch.tensor([[hx, hy]], dtype=torch.float64))[0]
            log.append(interaction_at_stop(i * trials + t, f"p{i + 1:04d}", person, (bx, by), yaw, (hx, hy), ans))
            d, step, last = survey_step(d, step, last, ans)
    return log


def held_out_map_error(model: SocialModel, truth: SocialModel, *, scenes: int = 20, people_per_scene: int = 5,
                       seed: int = 4321) -> float:
    """The social-map error (mean squared difference of the two models' maps, Fig. 4.6a) averaged
    over ``scenes`` scenes drawn from the population, none of them seen in learning: each an
    8 x 8 m room at 0.1 m cells, the robot's head at its centre, ``people_per_scene`` people met
    1-6 m from it (clipped 0.3 m inside the walls). The scenes are the same for a given ``seed``."""
    from ..costmap import Grid, social_cost_map
    from ..metrics import social_map_error

    scenes = check_int("scenes", scenes, at_least=1)
    rng = np.random.default_rng(check_int("seed", seed, at_least=0))
    grid = Grid(origin=(0.0, 0.0), shape=(80, 80), resolution=0.1)
    robot = torch.tensor([4.0, 4.0], dtype=torch.float64)
    total = 0.0
    for _ in range(scenes):
        ppl = draw_people(people_per_scene, rng, robot_xy=(4.0, 4.0))
        ppl[:, :2] = ppl[:, :2].clamp(0.3, 7.7)
        with torch.no_grad():
            est = social_cost_map(model, ppl.to(model.dtype), robot.to(model.dtype), grid)
            tru = social_cost_map(truth, ppl.to(truth.dtype), robot.to(truth.dtype), grid)
        total += social_map_error(est, tru)
    return total / scenes


