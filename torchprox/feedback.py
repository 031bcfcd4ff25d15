"""What people say, and what a robot may learn from it (thesis §4.1-4.3 and ch. 5).

A person approached by the robot answers ``too_close``, ``comfortable`` or ``too_far`` (thesis
§5.2.2): ``too_close`` inside their private boundary ``B_p``, ``too_far`` outside their
interaction boundary ``B_i``, ``comfortable`` between. With the cost of eq. 3.2 a person's
boundaries are fixed *normalised* distances ``z`` (:func:`~torchprox.metrics.threshold_radius`):
``z = 2`` at ``B_p`` (``f = A e^-2``, :data:`~torchprox.social.PRIVATE_THRESHOLD`) and ``z = 3`` at
``B_i`` (``f = A e^-4.5``, :data:`~torchprox.metrics.INTERACTION_THRESHOLD`), where ``z`` is the
distance to the person in their own spread along the bearing (eqs. 3.3-3.4,
:meth:`~torchprox.social.PersonTerms.spread_along`).

Which distance a person judges (the model's convention, docs/feedback_log.md)
    The distance from the person's centre to the floor point of the robot's head frame at the
    stop, with the perception range of the FIS (SPEC decision 14) measured from that same point:
    the person's space *while the robot stands there*. :func:`stop_normalised_distance`.

Simulated people (SPEC decision 17) -- :class:`SimulatedPeople`
    Each holds a hidden model (default ``thesis-truth``). Each trial (one person approached once)
    draws one log-normal factor ``exp(sd * N(0, 1))`` (``sd`` = :attr:`Noise.boundary_sd`, default
    0.10) that scales both of that person's boundaries, so the answer is ``too_close`` when
    ``z_true < 2 f``, ``too_far`` when ``z_true > 3 f``; then, with probability :attr:`Noise.flip`
    (default 0.05), the answer is replaced by a neighbouring one (``too_close`` and ``too_far`` by
    ``comfortable``; ``comfortable`` by either, with equal odds). Deterministic for a seed;
    :data:`NOISE_FREE` is a setting, :data:`DEFAULT_NOISE` the default. The ch. 4 reward of an
    episode is scored against the same trial's scaled boundaries
    (:meth:`~torchprox.social.SocialModel.with_spread_scale`), so a deterministic planner's
    ``dL = 0`` at the true means is gone (SPEC decision 17).

What a learner may see (SPEC decision 19) -- :class:`FeedbackSource`
    A learner is given a source and nothing else: the scenario as the robot observes it, the
    robot's own starting model, and per episode the answers (and, for RL, the ch. 4 scalar).
    :class:`SimulatedFeedback` is live simulated people; :class:`LogFeedback` replays a
    :class:`~torchprox.interactions.InteractionLog` and holds no model of anyone. Only the oracle
    (``trainers``) calls :meth:`SimulatedFeedback.hidden_truth`, and it is labelled so.

The answer model a learner fits -- :func:`answer_log_likelihood`
    An ordinal model of the answer given the robot's own predicted ``z``: the same generative
    story with the learner's *assumed* noise (``sd``, ``lapse``; it does not read the simulator's).
    :func:`fit_answers` maximises it through :class:`~torchprox.social.SocialModel` (autograd).

The population (SPEC decision 17) -- :func:`draw_people`, :func:`survey`
    Gender 0 or 1 with equal odds, relationship uniform on [0, 1], standing, facing any way, met
    1-6 m from the robot. A survey approaches each person from one bearing, drawn per person 55-75
    degrees to either side of their heading (inside the front cone,
    :data:`~torchprox.planning.tasks.FRONT_CONE`, where the lateral spread that the FIS gives
    acts most, eq. 3.4), along a staircase on the head distance (the psychophysicists' method of
    limits, which needs no model of the person): it starts at 3.5 m, steps 1 m closer after
    ``too_far`` and 1 m farther after ``comfortable`` or ``too_close``, halves the step at each
    reversal (down to 5 cm), and stays within [0.5, 3.5] m. The stops so gather at the person's
    interaction boundary ``B_i`` (where an answer tells most) and seldom cross ``B_p``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from .errors import InvalidInputError
from .interactions import ANSWERS, Interaction, InteractionLog
from .metrics import INTERACTION_THRESHOLD, threshold_radius
from .metrics import reward as eq_4_4
from .scenarios import Scenario
from .social import PRIVATE_THRESHOLD, SocialModel
from .validate import FieldChecks, check_choice, check_instance, check_int, check_number

__all__ = ["DEFAULT_NOISE", "INTERACTION_RADIUS", "NOISE_FREE", "POPULATION", "PRIVATE_RADIUS", "FeedbackSource",
           "LogFeedback", "Noise", "SimulatedFeedback", "SimulatedPeople", "answer_log_likelihood",
           "answer_probabilities", "draw_people", "fit_answers", "free_parameters", "held_out_map_error",
           "search_means", "stop_for", "stop_normalised_distance", "survey", "survey_bearing", "survey_step"]

#: ``z`` at the private boundary ``B_p`` (normalised distance, dimensionless): 2.
PRIVATE_RADIUS = float(threshold_radius(PRIVATE_THRESHOLD))
#: ``z`` at the interaction boundary ``B_i``: 3.
INTERACTION_RADIUS = float(threshold_radius(INTERACTION_THRESHOLD))
_MET_AT_M = (1.0, 6.0)
_SURVEY_HEAD_DISTANCE_M = (0.5, 3.5)
_SURVEY_BEARING_RAD = (11 * math.pi / 36, 5 * math.pi / 12)  # 55-75 degrees, either side
_SURVEY_STEP_M = 1.0
_SURVEY_MIN_STEP_M = 0.05
#: The population of people (SPEC decision 17) and the survey's design, documented in the module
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
    """How simulated people's answers vary from trial to trial (SPEC decision 17).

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


def stop_normalised_distance(model: SocialModel, people, heads) -> torch.Tensor:
    """``z``: each head floor point's distance from its person in that person's spread along the
    bearing, with the perception range measured from the head point itself (module docstring).

    Args:
        model: the model whose spreads are used (differentiable in its parameters).
        people: (K, 7) one person per interaction (``x, y, vx, vy, heading, gender, relationship``).
        heads: (K, 2) m, the robot's head floor point at each stop.

    Returns:
        (K,) ``z`` (dimensionless), in ``model``'s dtype: ``z < 2`` is inside ``B_p``.

    Each person is evaluated alone (a group of one, seen from their own stop), so a model made by
    :meth:`~torchprox.social.SocialModel.with_spread_scale` with one factor per person is refused
    here (a scalar factor works); :class:`SimulatedPeople` scales the thresholds instead, which is
    the same (``z / f < 2`` is ``z < 2 f``).

    Raises:
        InvalidInputError: bad shapes or values, or a head point on its person.
    """
    people = model.check_people(people)
    heads = torch.as_tensor(heads, dtype=model.dtype, device=model.device)
    if people.dim() != 2 or heads.shape != (people.shape[0], 2):
        raise InvalidInputError(f"people must be (K, 7) and heads (K, 2), got {tuple(people.shape)} and "
                                f"{tuple(heads.shape)}")
    if not bool(torch.isfinite(heads).all()):
        raise InvalidInputError("heads contains NaN or infinite values")
    terms = model.person_terms(people[:, None, :], heads)  # (K, 1): each person seen from their own stop
    dx = heads[:, 0] - people[:, 0]
    dy = heads[:, 1] - people[:, 1]
    if bool(((dx * dx + dy * dy) < 1e-12).any()):
        raise InvalidInputError("a head point lies on its person (distance 0)")
    c, s = terms.cos[:, 0], terms.sin[:, 0]
    front, side = dx * c + dy * s, dy * c - dx * s
    k_f = torch.where(front > 0, terms.k_front[:, 0], terms.k_back[:, 0])
    return torch.sqrt(2.0 * (k_f * front * front + terms.k_lat[:, 0] * side * side))


class SimulatedPeople:
    """People who answer as people do (module docstring; SPEC decision 17).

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
        codes = np.where(z < PRIVATE_RADIUS * f, 0, np.where(z > INTERACTION_RADIUS * f, 2, 1))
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


def answer_probabilities(z, *, sd: float = 0.10, lapse: float = 0.05) -> torch.Tensor:
    """(K, 3) probabilities of ``too_close``, ``comfortable``, ``too_far`` given the predicted
    normalised distances ``z`` (K,) (an ordinal probit model in ``log z``; module docstring):
    ``P(too_close) = Phi((log 2 - log z) / sd)``, ``P(too_far) = Phi((log z - log 3) / sd)``, then
    mixed with a ``lapse`` probability of a neighbouring answer. Differentiable in ``z``."""
    sd = check_number("sd", sd, lo=0.0, lo_open=True)
    lapse = check_number("lapse", lapse, lo=0.0, hi=0.5)
    u = torch.log(z)
    close = torch.special.ndtr((math.log(PRIVATE_RADIUS) - u) / sd)
    far = torch.special.ndtr((u - math.log(INTERACTION_RADIUS)) / sd)
    comf = (1.0 - close - far).clamp_min(0.0)
    p = torch.stack([(1 - lapse) * close + 0.5 * lapse * comf, (1 - lapse) * comf + lapse * (close + far),
                     (1 - lapse) * far + 0.5 * lapse * comf], dim=-1)
    return p


def answer_log_likelihood(z, codes, *, sd: float = 0.10, lapse: float = 0.05) -> torch.Tensor:
    """(K,) log-probability of each answer (``codes`` (K,) int in {0, 1, 2}, :data:`ANSWERS`'
    order) under :func:`answer_probabilities`. Finite for ``lapse > 0`` whatever ``z``."""
    codes = torch.as_tensor(codes, dtype=torch.int64, device=z.device)
    p = answer_probabilities(z, sd=sd, lapse=lapse)
    return torch.log(p.gather(-1, codes[..., None])[..., 0].clamp_min(1e-300))


def free_parameters(model: SocialModel, parameters: str) -> list[torch.Tensor]:
    """The tensors :func:`fit_answers` frees for ``parameters``: ``"means"``, the three
    relationship means (Fam, Acq, Str), or ``"all"``, every FIS parameter. The model's own
    objects, so that one optimizer over them carries on from call to call."""
    check_choice("parameters", parameters, ("means", "all"))
    if parameters == "means":
        return [model.fis.inputs["relationship"][t].mean for t in ("Fam", "Acq", "Str")]
    return list(model.fis.parameters())


def fit_answers(model: SocialModel, log: InteractionLog, *, parameters: str = "means", prior: SocialModel | None = None,
                prior_sd: float = 0.1, sd: float = 0.10, lapse: float = 0.05, steps: int = 200, lr: float = 0.03,
                optimizer: torch.optim.Optimizer | None = None) -> dict[str, float]:
    """Maximum-likelihood fit of ``model``'s FIS to the answers of ``log`` (in place).

    The loss is the mean negative log-likelihood of the answers (:func:`answer_log_likelihood` of
    :func:`stop_normalised_distance`), plus, with ``parameters="all"``, a Gaussian prior pulling
    every raw FIS parameter toward ``prior``'s (default: ``model`` as it is on entry), ``0.5 sum
    ((p - p0) / prior_sd)^2 / K`` for K answers. Adam, ``steps`` steps at rate ``lr``; the
    relationship means are projected back onto [0, 1] after each step (the input's range).

    Args:
        model: the robot's model, changed in place.
        log: the interactions to fit (at least one).
        parameters: ``"means"`` (the three relationship means) or ``"all"`` (every FIS parameter).
        prior, prior_sd: the prior's centre and sd (raw parameter units), ``"all"`` only.
        sd, lapse: the learner's assumed answer noise (:func:`answer_probabilities`).
        steps, lr: Adam's steps and learning rate.
        optimizer: an Adam over :func:`free_parameters` to continue (warm start), else a new one.

    Returns:
        ``{"nll": mean negative log-likelihood at the end, "steps": steps}``.

    Raises:
        InvalidInputError: an empty log or a bad setting.
    """
    check_instance("log", log, InteractionLog)
    if not len(log):
        raise InvalidInputError("fit_answers needs at least one interaction, the log is empty")
    steps = check_int("steps", steps, at_least=0)
    prior_sd = check_number("prior_sd", prior_sd, lo=0.0, lo_open=True)
    people, heads = log.people(model.dtype).to(model.device), log.heads(model.dtype).to(model.device)
    codes = log.answer_codes().to(model.device)
    free = free_parameters(model, parameters)
    for p in model.parameters():
        p.requires_grad_(False)
    for q in free:
        q.requires_grad_(True)
    centre = None
    if parameters == "all":
        ref = model if prior is None else prior
        centre = [p.detach().clone() for p in free_parameters(ref, "all")]
    opt = torch.optim.Adam(free, lr=lr) if optimizer is None else optimizer
    means = free_parameters(model, "means")
    k = len(log)

    def loss_fn() -> torch.Tensor:
        loss = -answer_log_likelihood(stop_normalised_distance(model, people, heads), codes, sd=sd, lapse=lapse).mean()
        if centre is not None:
            loss = loss + 0.5 * sum(((p - c) / prior_sd).pow(2).sum() for p, c in zip(free, centre)) / k
        return loss

    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        loss = loss_fn()
        loss.backward()
        opt.step()
        with torch.no_grad():
            for m in means:
                m.clamp_(0.0, 1.0)
    with torch.no_grad():
        nll = float(-answer_log_likelihood(stop_normalised_distance(model, people, heads), codes, sd=sd,
                                           lapse=lapse).mean())
    for p in model.parameters():
        p.requires_grad_(False)
    return {"nll": nll, "steps": float(steps)}


def search_means(model: SocialModel, log: InteractionLog, *, values: Sequence[float] = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0),
                 sd: float = 0.10, lapse: float = 0.05) -> tuple[tuple[float, float, float], float]:
    """The relationship means on the grid ``values**3`` (216 triples by default) whose model (``model``
    with those means, everything else kept) gives the answers of ``log`` the smallest mean negative
    log-likelihood: a global start for :func:`fit_answers`, whose likelihood in the means has more
    than one local optimum (a mean that drifts past its people leaves them in no term's range).
    ``model`` is not changed. Returns ``((Fam, Acq, Str), nll)``. About 17 ms per triple for 100
    answers on this machine (a FIS evaluation per answer)."""
    import itertools

    check_instance("log", log, InteractionLog)
    if not len(log):
        raise InvalidInputError("search_means needs at least one interaction, the log is empty")
    probe = copy.deepcopy(model)
    means = free_parameters(probe, "means")
    people, heads = log.people(probe.dtype).to(probe.device), log.heads(probe.dtype).to(probe.device)
    codes = log.answer_codes().to(probe.device)
    best: tuple[tuple[float, float, float], float] | None = None
    with torch.no_grad():
        for triple in itertools.product([float(check_number("values", v, lo=0.0, hi=1.0)) for v in values], repeat=3):
            for p, v in zip(means, triple):
                p.fill_(v)
            nll = float(-answer_log_likelihood(stop_normalised_distance(probe, people, heads), codes, sd=sd,
                                               lapse=lapse).mean())
            if best is None or nll < best[1]:
                best = ((triple[0], triple[1], triple[2]), nll)
    assert best is not None
    return best


def stop_for(model: SocialModel, person, bearing: float, z: float, *, head_offset=(0.0, 0.0),
             iterations: int = 8) -> tuple[tuple[float, float], float, tuple[float, float]]:
    """Where the robot stops so that ``model`` predicts normalised distance ``z`` for ``person``.

    The head point lies along ``bearing`` (rad, relative to the person's heading; the front spread
    applies, so ``|bearing| <= pi/2``) at the distance ``d = z s(bearing; d)``: the spread depends
    on the perception range, which is ``d`` itself, so ``d`` is found by ``iterations`` fixed-point
    steps. The robot faces the person.

    Args:
        model: the robot's model.
        person: (7,) the person.
        bearing, z: the design (rad; normalised distance > 0).
        head_offset: (2,) m, the head floor point in the base frame (the shipped robot's is 3.8 cm
            behind the base centre): the base is placed so that the head lands on the point.

    Returns:
        ``((stop x, stop y) m of the base, yaw rad, (head x, head y) m)``.
    """
    z = check_number("z", z, lo=0.0, lo_open=True)
    bearing = check_number("bearing", bearing, lo=-math.pi / 2, hi=math.pi / 2)
    p = model.check_people(torch.as_tensor(person, dtype=torch.float64).reshape(1, 7).to(model.dtype))
    px, py, heading = float(p[0, 0]), float(p[0, 1]), float(p[0, 4])
    ux, uy = math.cos(heading + bearing), math.sin(heading + bearing)
    d = 0.5 * z
    with torch.no_grad():
        for _ in range(iterations):
            head = torch.tensor([[px + d * ux, py + d * uy]], dtype=model.dtype, device=model.device)
            spread = model.person_terms(p[:, None, :], head)
            d = z * float(spread.spread_along(bearing)[0, 0])
    yaw = math.atan2(-uy, -ux)
    hx, hy = px + d * ux, py + d * uy
    ox, oy = float(head_offset[0]), float(head_offset[1])
    bx, by = hx - (ox * math.cos(yaw) - oy * math.sin(yaw)), hy - (ox * math.sin(yaw) + oy * math.cos(yaw))
    return (bx, by), yaw, (hx, hy)


def _head_offset(robot) -> tuple[float, float]:
    h = robot.head_floor_position(torch.zeros(3, dtype=torch.float64))
    return float(h[0]), float(h[1])


def _default_robot():
    from .robot import RobotModel

    return RobotModel(dtype=torch.float64)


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


def survey(people: SimulatedPeople, *, n_people: int, trials: int, seed: int = 0, robot=None) -> InteractionLog:
    """A simulated data collection (``torchprox survey``): ``n_people`` people drawn from the
    population, each approached ``trials`` times along the survey's staircase (module docstring);
    each trial is an
    episode of its own (one row: a log holds a person at most once per episode), person ids
    ``p0001``, ... (person i's trials are episodes ``i * trials`` to ``i * trials + trials - 1``).
    The design and the population draw
    from a generator seeded with ``seed``; the answers from ``people``'s own.

    Returns:
        The :class:`~torchprox.interactions.InteractionLog` (``n_people * trials`` rows).
    """
    n_people = check_int("n_people", n_people, at_least=1)
    trials = check_int("trials", trials, at_least=1)
    rng = np.random.default_rng(check_int("seed", seed, at_least=0))
    robot = _default_robot() if robot is None else robot
    ox, oy = _head_offset(robot)
    crowd = draw_people(n_people, rng)
    log = InteractionLog()
    for i in range(n_people):
        person = crowd[i]
        th = float(person[4]) + survey_bearing(rng)
        yaw = math.atan2(-math.sin(th), -math.cos(th))  # facing the person
        d, step, last = _SURVEY_HEAD_DISTANCE_M[1], _SURVEY_STEP_M, 0
        for t in range(trials):  # each trial is its own episode: the same person, approached again
            hx, hy = float(person[0]) + d * math.cos(th), float(person[1]) + d * math.sin(th)
            bx = hx - (ox * math.cos(yaw) - oy * math.sin(yaw))
            by = hy - (ox * math.sin(yaw) + oy * math.cos(yaw))
            ans = people.answer(person[None, :], torch.tensor([[hx, hy]], dtype=torch.float64))[0]
            log.append(_interaction(i * trials + t, f"p{i + 1:04d}", person, (bx, by), yaw, (hx, hy), ans))
            d, step, last = survey_step(d, step, last, ans)
    return log


def _interaction(episode: int, pid: str, person, stop, yaw: float, head, answer: str,
                 reward: float | None = None, robot_state: int | None = None) -> Interaction:
    x, y, vx, vy, heading, gender, rel = (float(v) for v in person)
    return Interaction(episode=episode, person=pid, x=x, y=y, vx=vx, vy=vy, heading=heading, gender=gender,
                       relationship=rel, stop_x=float(stop[0]), stop_y=float(stop[1]), stop_yaw=float(yaw),
                       head_x=float(head[0]), head_y=float(head[1]), answer=answer, reward=reward,
                       robot_state=robot_state)


def held_out_map_error(model: SocialModel, truth: SocialModel, *, scenes: int = 20, people_per_scene: int = 5,
                       seed: int = 4321) -> float:
    """The social-map error (mean squared difference of the two models' maps, Fig. 4.6a) averaged
    over ``scenes`` scenes drawn from the population, none of them seen in learning: each an
    8 x 8 m room at 0.1 m cells, the robot's head at its centre, ``people_per_scene`` people met
    1-6 m from it (clipped 0.3 m inside the walls). The scenes are the same for a given ``seed``."""
    from .costmap import Grid, social_cost_map
    from .metrics import social_map_error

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


# ---------------------------------------------------------------------------------------------
# feedback sources: all a learner is given (SPEC decision 19)

#: ``stops(people (N, 7)) -> [(stop (x, y), yaw, head (x, y)) or None, ...]``: a learner's choice
#: of where to stop at each person of an episode (None: that person is not approached, as where
#: no stop the robot's body fits in is found).
StopChooser = Callable[[torch.Tensor], Sequence[tuple[tuple[float, float], float, tuple[float, float]] | None]]


@runtime_checkable
class FeedbackSource(Protocol):
    """What a learner is given (module docstring; SPEC decision 19).

    Attributes:
        scenario: the task as the robot observes it (room, people, start), or None for a log
            without one.
        base: the robot's own starting model (what it tunes), a copy per learner is its business.
        bound: the largest ch. 4 reward of an episode (``k1 N / eps``), for RL scales.
        log: every interaction so far (:class:`~torchprox.interactions.InteractionLog`).
    """

    scenario: Scenario | None
    base: SocialModel
    log: InteractionLog

    @property
    def bound(self) -> float: ...

    def episode(self, stops: StopChooser) -> list[Interaction]:
        """One episode of the gradient learner: everyone approached once, at ``stops``' choice
        (a person whose stop is None is left out)."""
        ...

    def reward(self, state: int) -> float:
        """One RL episode: the task planned with the grid state's means; the people answer at its
        approach poses (logged) and the episode's ch. 4 reward is returned."""
        ...


class SimulatedFeedback:
    """Live simulated people on a scenario (a :class:`FeedbackSource`).

    Args:
        scenario: a ``visit`` or ``approach`` scenario (its people are what the robot observes).
        people: the :class:`SimulatedPeople` (their hidden model, noise and seed).
        base: the robot's starting model (default ``thesis-initial``, float64).
        cache_dir: the noise-free reward cache's folder (:class:`~torchprox.tuning.FeedbackReward`;
            None: in memory).

    The RL reward of a state is eq. 4.4 on the task planned with the state's means (the grid
    planner, as :class:`~torchprox.tuning.FeedbackReward`), scored against the people of that
    episode: noise-free, the cached deterministic value (the thesis' protocol); with noise, the
    same plan scored against the trial's scaled boundaries (:func:`~torchprox.planning.tasks.score_plan`).
    """

    def __init__(self, scenario: Scenario | None = None, people: SimulatedPeople | None = None, *,
                 base: SocialModel | None = None, cache_dir=None) -> None:
        from .scenarios import builtin_scenario
        from .tuning import FeedbackReward

        self.scenario = builtin_scenario("learning") if scenario is None else check_instance("scenario", scenario,
                                                                                           Scenario)
        self.people = SimulatedPeople() if people is None else check_instance("people", people, SimulatedPeople)
        self.base = SocialModel.from_preset("thesis-initial", dtype=torch.float64) if base is None else base
        check_instance("base", self.base, SocialModel)
        self._reward = FeedbackReward(self.scenario, truth=self.people._truth, base=self.base, cache_dir=cache_dir)
        self.robot = self._reward.robot
        self.log = InteractionLog()
        self._episode = 0
        self._stops: dict[int, list] = {}
        self._plans: dict[int, tuple] = {}
        self._lethal: np.ndarray | None = None

    # the experimenter's side (the learn loop), never a learner's ---------------------------
    @property
    def experimenter(self):
        """The noise-free :class:`~torchprox.tuning.FeedbackReward` of the same people: the
        experimenter's measurements with the hidden model (learning curves, tables), not a
        learner's input."""
        return self._reward

    def hidden_truth(self) -> SocialModel:
        """The people's hidden model. Only the ``oracle`` learner calls this: a white-box upper
        bound, impossible with real people (SPEC decision 19)."""
        return self._reward.truth

    # what a learner may ask ---------------------------------------------------------------
    @property
    def bound(self) -> float:
        return self._reward.bound

    @property
    def interactions(self) -> int:
        """Interactions so far (SPEC decision 18)."""
        return len(self.log)

    def episode(self, stops: StopChooser) -> list[Interaction]:
        """Everyone approached once at ``stops``' choice (None leaves a person out); a stop where
        the robot's body does not fit (a lethal cell of :func:`~torchprox.planning.tasks.lethal_cells`:
        an obstacle or a wall within the footprint's radius, or outside the room) is refused with an
        :class:`~torchprox.errors.InvalidInputError` naming it (SPEC decision 16)."""
        from .planning.objective import cell_of

        people = self.scenario.people.to(torch.float64)
        chosen = list(stops(people.clone()))
        if len(chosen) != people.shape[0]:
            raise InvalidInputError(f"stops must give one stop per person ({people.shape[0]}), got {len(chosen)}")
        lethal = self.lethal()
        for i, c in enumerate(chosen):
            if c is None:
                continue
            try:
                (sx, sy), yaw, (hx, hy) = c
                stop = np.array([float(sx), float(sy)])
                float(yaw), float(hx), float(hy)
            except (TypeError, ValueError):
                raise InvalidInputError(f"stop for person {i} must be ((x, y) m, yaw rad, (head x, head y) m) or "
                                        f"None, got {c!r}") from None
            if not np.isfinite(stop).all():
                raise InvalidInputError(f"stop for person {i}: the position must be finite, got {c!r}")
            row, col, inside = cell_of(stop, self.scenario.grid())
            if not bool(inside) or lethal[row, col]:
                raise InvalidInputError(
                    f"stop for person {i} at ({float(c[0][0]):.2f}, {float(c[0][1]):.2f}) m: the robot's body does "
                    f"not fit there ({'outside the room' if not bool(inside) else 'an obstacle or a wall lies within'}"
                    f"{'' if not bool(inside) else ' the footprint radius'}; SPEC decision 16)")
        kept = [i for i, c in enumerate(chosen) if c is not None]
        if not kept:
            self._commit([])
            return []
        heads = torch.tensor([chosen[i][2] for i in kept], dtype=torch.float64)  # type: ignore[index]
        answers = self.people.answer(people[kept], heads)
        rows = [_interaction(self._episode, f"person{i}", people[i], chosen[i][0], chosen[i][1],  # type: ignore[index]
                             chosen[i][2], a) for i, a in zip(kept, answers)]  # type: ignore[index]
        self._commit(rows)
        return rows

    def lethal(self) -> np.ndarray:
        """(H, W) bool cells of the scenario's grid where the robot's base cannot stand (walls and
        obstacles inflated by its footprint: what the robot's own map tells it, not feedback)."""
        from .planning.tasks import lethal_cells

        if self._lethal is None:
            self._lethal = lethal_cells(self.scenario, self.robot)
        return self._lethal

    def reward(self, state: int) -> float:
        from .planning.tasks import approach_stops, score_plan
        from .tuning import check_state, means_of, set_relationship_means

        s = check_state(state)
        people = self.scenario.people.to(torch.float64)
        if s not in self._stops:  # the approach poses depend on the state only
            self._stops[s] = approach_stops(self.scenario, set_relationship_means(self.base, means_of(s)),
                                            robot=self.robot)
        stops = self._stops[s]
        if self.people.noise.free:
            r = self._reward(s).reward
            scales = np.ones(people.shape[0])
        else:
            outcome, legs = self._reward.plan(s)
            scales = self.people.trial_scales(people.shape[0])
            r = 0.0
            if outcome.success:
                day = score_plan(outcome, legs, self.scenario, self._reward.truth.with_spread_scale(scales),
                                 robot=self.robot, cost_weight=self._reward.cost_weight)
                r = float(eq_4_4(day.interaction_degree, day.unacceptable_degree, day.dl, **self._reward.weights))
        rows = []
        if stops:
            idx = [p for p, _, _, _ in stops]
            heads = torch.tensor(np.stack([h for _, _, _, h in stops]), dtype=torch.float64)
            answers = self.people.answer(people[idx], heads, scales[idx])
            rows = [_interaction(self._episode, f"person{p}", people[p], xy, yaw, h, a, reward=r, robot_state=s)
                    for (p, xy, yaw, h), a in zip(stops, answers)]
        self._commit(rows)
        return r

    def _commit(self, rows: list[Interaction]) -> None:
        self.log.extend(rows)
        self._episode += 1

    def state_dict(self) -> dict[str, Any]:
        """The people's generator and the episode counter (the log is saved beside it)."""
        return {"people": self.people.state_dict(), "episode": self._episode}

    def load_state_dict(self, sd: dict[str, Any], log: InteractionLog) -> None:
        """Restore :meth:`state_dict`'s output and the log written with it."""
        self.people.load_state_dict(sd["people"])
        self._episode = int(sd["episode"])
        self.log = log


class LogFeedback:
    """A recorded :class:`~torchprox.interactions.InteractionLog` replayed as a source: it holds
    no model of anyone (a :class:`FeedbackSource`).

    :meth:`episode` returns the log's episodes in order, whatever stops the learner would choose
    (the robot stopped where the log says); :meth:`reward` returns, for a state, the next unread
    episode recorded at that ``robot_state`` (an RL run replayed), and refuses a state the log
    has no further episode of.

    Args:
        log: the interactions.
        scenario: the scenario the log was recorded on (for RL learners and the bound), or None.
        base: the robot's starting model (default ``thesis-initial``).
    """

    def __init__(self, log: InteractionLog, *, scenario: Scenario | None = None,
                 base: SocialModel | None = None) -> None:
        self.recorded = check_instance("log", log, InteractionLog)
        self.scenario = scenario
        self.base = SocialModel.from_preset("thesis-initial", dtype=torch.float64) if base is None else base
        self.log = InteractionLog()
        self._episodes = log.episodes()
        self._next = 0
        self._by_state: dict[int, list[list[Interaction]]] = {}
        for ep in self._episodes:
            if ep[0].robot_state is not None:
                self._by_state.setdefault(ep[0].robot_state, []).append(ep)
        self._used: dict[int, int] = {}

    @property
    def bound(self) -> float:
        from .metrics import REWARD_EPS

        n = 0 if self.scenario is None else int(self.scenario.people.shape[0])
        return n / REWARD_EPS

    @property
    def interactions(self) -> int:
        return len(self.log)

    def episode(self, stops: StopChooser) -> list[Interaction]:
        if self._next >= len(self._episodes):
            raise InvalidInputError(f"the log holds {len(self._episodes)} episodes, all replayed")
        ep = self._episodes[self._next]
        self._next += 1
        self.log.extend(ep)
        return list(ep)

    def reward(self, state: int) -> float:
        from .tuning import check_state

        s = check_state(state)
        k = self._used.get(s, 0)
        eps = self._by_state.get(s, [])
        if k >= len(eps):
            raise InvalidInputError(f"the log holds no further episode at robot_state {s} ({len(eps)} recorded)")
        self._used[s] = k + 1
        self.log.extend(eps[k])
        reward = eps[k][0].reward
        if reward is None:
            raise InvalidInputError(f"the log's episode {eps[k][0].episode} at robot_state {s} has no reward")
        return float(reward)

