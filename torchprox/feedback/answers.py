"""What a person answers, and the model of it that a learner fits (thesis §5.2.2, §4.1).

A person approached by the robot answers one of :data:`ANSWERS`: ``too_close`` inside their
private boundary ``B_p``, ``too_far`` outside their interaction boundary ``B_i``, ``comfortable``
between (:func:`answer_code`, the one rule every simulated person and participant answers by).
With the cost of eq. 3.2 a person's boundaries are fixed *normalised* distances ``z``
(:func:`~torchprox.social.threshold_radius`): ``z = 2`` at ``B_p`` (``f = A e^-2``,
:data:`~torchprox.social.PRIVATE_THRESHOLD`) and ``z = 3`` at ``B_i`` (``f = A e^-4.5``,
:data:`~torchprox.social.INTERACTION_THRESHOLD`), where ``z`` is the distance to the person in
their own spread along the bearing (eqs. 3.3-3.4, :meth:`~torchprox.social.PersonTerms.spread_along`).

Which distance a person judges (the stop convention, docs/feedback_log.md)
    The distance from the person's centre to the floor point of the robot's head frame at the
    stop, with the perception range of the FIS (decision 14, docs/decisions.md) measured from
    that same point: the person's space *while the robot stands there*.
    :func:`stop_normalised_distance`; :func:`stop_for` places a stop at a chosen ``z``.

The answer model a learner fits -- :func:`answer_log_likelihood`
    An ordinal model of the answer given the robot's own predicted ``z``: the simulated people's
    generative story (:mod:`torchprox.feedback.people`) with the learner's *assumed* noise
    (``sd``, ``lapse``; it does not read the simulator's).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..errors import InvalidInputError
from ..social import INTERACTION_THRESHOLD, PRIVATE_THRESHOLD, SocialModel, threshold_radius
from ..validate import check_number

__all__ = ["ANSWERS", "ANSWER_REWARDS", "INTERACTION_RADIUS", "PRIVATE_RADIUS", "answer_code", "answer_log_likelihood",
           "answer_probabilities", "answers_reward", "base_under_head", "head_offset", "stop_at_distance",
           "stop_for", "stop_geometry", "stop_normalised_distance"]

#: The three answers, in code order 0, 1, 2 (a feedback log's ``answer`` column).
ANSWERS = ("too_close", "comfortable", "too_far")

#: What one answer is worth to an RL learner paid by the answers themselves (``signal="answers"``,
#: decision 24): +1 ``comfortable``, -1 ``too_close`` (discomfort), -0.5 ``too_far`` (a stop that
#: wasted the person's time but did not intrude; the smaller penalty keeps intrusion the worse error).
ANSWER_REWARDS = {"too_close": -1.0, "comfortable": 1.0, "too_far": -0.5}

#: ``z`` at the private boundary ``B_p`` (normalised distance, dimensionless): 2.
PRIVATE_RADIUS = float(threshold_radius(PRIVATE_THRESHOLD))
#: ``z`` at the interaction boundary ``B_i``: 3.
INTERACTION_RADIUS = float(threshold_radius(INTERACTION_THRESHOLD))


def answer_code(value, private, interaction) -> np.ndarray:
    """The answer codes (indices into :data:`ANSWERS`) of stops at ``value`` given each person's
    two boundaries, in the same unit (metres, or normalised distances): 0 (``too_close``) where
    ``value < private``, 2 (``too_far``) where ``value > interaction``, else 1 (``comfortable``).
    Broadcasts; returns an int64 array of the broadcast shape (a 0-d array for scalars)."""
    v = np.asarray(value, dtype=np.float64)
    return np.where(v < private, 0, np.where(v > interaction, 2, 1)).astype(np.int64)


def answers_reward(answers) -> float:
    """An episode's reward made from its answers alone: the mean of :data:`ANSWER_REWARDS` over
    ``answers`` (a sequence of :data:`ANSWERS` names), in [-1, 1]; 0 for an episode that asked
    nobody (nothing learned, nothing lost). Raises :class:`~torchprox.errors.InvalidInputError`
    for a name that is not an answer."""
    values = []
    for a in answers:
        if a not in ANSWER_REWARDS:
            raise InvalidInputError(f"unknown answer {a!r}; the answers are {', '.join(ANSWERS)}")
        values.append(ANSWER_REWARDS[a])
    return float(sum(values) / len(values)) if values else 0.0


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
    terms, front_term, side = stop_geometry(model, people, heads)
    return torch.sqrt(2.0 * (front_term + terms.k_lat[:, 0] * side * side))


def stop_geometry(model: SocialModel, people, heads):
    """The parts of :func:`stop_normalised_distance` that a change of the lateral spread leaves
    alone: ``(terms, front_term, side)`` with ``z = sqrt(2 (front_term + k_lat side^2))``, where
    ``terms`` is the (K, 1) :class:`~torchprox.social.PersonTerms` of each person seen from their
    own stop, ``front_term`` (K,) is ``k_f front^2`` (the frontal or rear ``1/(2 sigma^2)`` times
    the squared distance along the heading, dimensionless) and ``side`` (K,) m the signed lateral
    offset; ``k_lat = 1 / (2 sigma_s^2)`` (eqs. 3.3-3.4). Same arguments and errors as
    :func:`stop_normalised_distance`."""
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
    return terms, k_f * front * front, side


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
    return _stop_along(px, py, ux, uy, d, head_offset)


def stop_at_distance(person, bearing: float, distance: float, *, head_offset=(0.0, 0.0)
                     ) -> tuple[tuple[float, float], float, tuple[float, float]]:
    """Where the robot stops with its head floor point ``distance`` (m, > 0) from ``person``
    (7,) along ``bearing`` (rad, relative to their heading), facing them: the stop of a design
    that needs no model (:func:`stop_for`'s, with the distance given). Returns ``((stop x,
    stop y) m of the base, yaw rad, (head x, head y) m)``; ``head_offset`` as :func:`stop_for`'s."""
    distance = check_number("distance", distance, lo=0.0, lo_open=True)
    bearing = check_number("bearing", bearing, lo=-math.pi, hi=math.pi)
    p = torch.as_tensor(person, dtype=torch.float64).reshape(-1)
    if p.shape != (7,) or not bool(torch.isfinite(p).all()):
        raise InvalidInputError(f"person must be 7 finite numbers, got shape {tuple(p.shape)}")
    heading = float(p[4])
    return _stop_along(float(p[0]), float(p[1]), math.cos(heading + bearing), math.sin(heading + bearing), distance,
                       head_offset)


def _stop_along(px: float, py: float, ux: float, uy: float, d: float, head_offset
                ) -> tuple[tuple[float, float], float, tuple[float, float]]:
    yaw = math.atan2(-uy, -ux)
    hx, hy = px + d * ux, py + d * uy
    return base_under_head((hx, hy), yaw, head_offset), yaw, (hx, hy)


def base_under_head(head, yaw: float, head_offset=(0.0, 0.0)) -> tuple[float, float]:
    """``(x, y)`` m of the robot's base at heading ``yaw`` (rad) that puts its head floor point,
    ``head_offset`` (2,) m in the base frame (:func:`head_offset`), on ``head`` (2,) m."""
    ox, oy = float(head_offset[0]), float(head_offset[1])
    hx, hy = float(head[0]), float(head[1])
    return hx - (ox * math.cos(yaw) - oy * math.sin(yaw)), hy - (ox * math.sin(yaw) + oy * math.cos(yaw))


def head_offset(robot) -> tuple[float, float]:
    """(x, y) m of the head frame's floor point in the base frame of ``robot`` (a
    :class:`~torchprox.robot.RobotModel`) at the zero head pose: the ``head_offset`` of
    :func:`stop_for` (3.8 cm behind the base centre on the shipped robot)."""
    h = robot.head_floor_position(torch.zeros(3, dtype=torch.float64))
    return float(h[0]), float(h[1])
