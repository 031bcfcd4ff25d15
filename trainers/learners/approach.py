"""The ``gradient`` learner of the approach study (thesis §5.2): one participant, one approach at a time.

Signed gradient steps through the differentiable model. The stop lies at ``d(theta) = 2.5 s(phi;
sigma_f, sigma_s(theta))`` from the person along the chosen bearing ``phi`` (eqs. 3.3-3.4 and the
FIS, eqs. 2.3-2.4; the same expression as :func:`torchprox.feedback.tuning.approach_errors`),
differentiable in the means ``theta``. ``too_far`` asks for a smaller ``d``, ``too_close`` for a
larger one, ``comfortable`` for no change. The learner takes the step that changes ``d`` by ``-/+
eta`` metres to first order, ``theta <- clip(theta -/+ eta g / |g|^2, 0, 1)`` with ``g = dd/dtheta``
(each mean moving at most 0.25; a mean at 0 or 1 that the step would push past it is left out of
``g``, a projected gradient), and adapts ``eta`` as Rprop does (Riedmiller & Braun 1993): times 1.2
after an answer in the same direction as the last (at most 0.5 m), times 0.5 after a reversal, from
0.2 m. The answer gives only a direction, so the step size has to be searched for; halving on a
reversal brackets the band like a bisection. The robot knows where it stopped, though not where the
person's boundaries are: when a step moved the stop the wrong way (the linear step overshot a curved
stretch), it goes back to where that step started and tries half of it (a backtracking line search),
and halves ``eta``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from torchprox.feedback.participants import ApproachFeedback, ApproachRecord
from torchprox.feedback.tuning import INITIAL_MEANS, RELATIONSHIP_TERMS, order_means, set_relationship_means
from torchprox.planning.tasks import APPROACH_RADIUS
from torchprox.social import SocialModel

__all__ = ["ApproachGradient"]

_ETA0, _ETA_MAX, _GROW, _SHRINK, _MAX_MOVE = 0.2, 0.5, 1.2, 0.5, 0.25


class ApproachGradient:
    """The ``gradient`` learner of the study (module docstring) on one participant's
    :class:`~torchprox.feedback.participants.ApproachFeedback`: signed, Rprop-sized steps of the relationship
    means along the gradient of the stop distance. One :meth:`step` is one approach, its answer
    and the update after it.

    Args:
        feedback: the participant's feedback (its ``base``, ``participant`` and ``robot``).
    """

    grid_state = None  # the means move continuously
    walk_state = None
    exploration_rate = None
    done = False
    batch = 1

    def __init__(self, feedback: ApproachFeedback) -> None:
        self.feedback = feedback
        self.theta = np.array(INITIAL_MEANS, dtype=np.float64)
        self.eta, self.last = _ETA0, 0
        # the best stop so far under the current answer: (means, stop m, the step taken from there)
        self.anchor: tuple[np.ndarray, float, np.ndarray] | None = None
        self.iteration = 0
        self._made: tuple[SocialModel, tuple[float, float, float], ApproachRecord] | None = None

    @property
    def model(self) -> SocialModel:
        """The base model with the current means (the model of the next approach)."""
        return set_relationship_means(self.feedback.base, self.theta)

    def approach(self) -> ApproachRecord:
        """The approach the current model makes: its means, stop distance (m) and the answer."""
        return self._approach()[2]

    def _approach(self) -> tuple[SocialModel, tuple[float, float, float], ApproachRecord]:
        if self._made is None:
            model = self.model
            pose, rec = self.feedback.approach_with(model)
            self._made = model, pose, ApproachRecord(means=tuple(self.theta.tolist()), distance=rec.distance,
                                                     answer=rec.answer, reward=rec.reward, pose=rec.pose)
        return self._made

    def step(self) -> dict[str, float]:
        """Approach with the current model, hear the answer, and update the means."""
        model, pose, rec = self._approach()
        self._made = None
        self.iteration += 1
        sign = {"too_far": 1, "too_close": -1, "comfortable": 0}[rec.answer]
        d = rec.distance
        theta, anchor = self.theta, self.anchor
        if sign == 0:
            self.last, self.anchor = 0, None
        elif sign == self.last and anchor is not None and sign * (d - anchor[1]) >= 0:
            # the last step did not move the stop the way asked (the linear step overshot):
            # back to where it started, half as far along the same direction
            move = 0.5 * anchor[2]
            self.eta *= _SHRINK
            self.anchor = (anchor[0], anchor[1], move)
            self.theta = order_means(anchor[0] + move)
        else:
            if self.last:
                self.eta = min(self.eta * _GROW, _ETA_MAX) if sign == self.last else self.eta * _SHRINK
            self.last = sign
            g = _distance_gradient(model, self.feedback, pose)
            # projected gradient: a mean at a bound that the step would push past it cannot move,
            # so leave it out of the step (else the normalised step is spent on it and nothing moves)
            ahead = -sign * g
            g = np.where(((theta <= 0.0) & (ahead < 0)) | ((theta >= 1.0) & (ahead > 0)), 0.0, g)
            norm2 = float(g @ g)
            if norm2 >= 1e-12:  # else the means no longer move the stop: nothing to step along
                move = np.clip(-sign * self.eta * g / norm2, -_MAX_MOVE, _MAX_MOVE)
                self.anchor = (theta.copy(), d, move)
                self.theta = order_means(theta + move)  # ordered, in [0, 1] (decision 21)
        return {"distance/m": d, "reward/env": rec.reward}

    def state_dict(self) -> dict[str, Any]:
        """The means, the step size and the search's memory (plain data and numpy arrays)."""
        return {"theta": self.theta.copy(), "eta": self.eta, "last": self.last, "iteration": self.iteration,
                "anchor": None if self.anchor is None else [self.anchor[0].copy(), self.anchor[1],
                                                             self.anchor[2].copy()]}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output."""
        self.theta = np.array(sd["theta"], dtype=np.float64)
        self.eta, self.last, self.iteration = float(sd["eta"]), int(sd["last"]), int(sd["iteration"])
        a = sd["anchor"]
        self.anchor = None if a is None else (np.array(a[0], dtype=np.float64), float(a[1]),
                                              np.array(a[2], dtype=np.float64))
        self._made = None


def _distance_gradient(model: SocialModel, feedback: ApproachFeedback, pose) -> np.ndarray:
    """``dd/dtheta``: the gradient in the means of the pose-level stop distance ``2.5 s(phi)``
    along the bearing of ``pose`` (:func:`torchprox.feedback.participants.stop_pose`; module docstring)."""
    scenario = feedback.scenario
    x, y, _ = pose
    people = scenario.people.to(torch.float64)
    head = feedback.robot.start_head_position(scenario)
    params = [model.fis.inputs["relationship"][t].mean for t in RELATIONSHIP_TERMS]
    terms = model.person_terms(people, head.detach())
    phi = math.atan2(y - float(people[0, 1]), x - float(people[0, 0])) - float(people[0, 4])
    d = APPROACH_RADIUS * terms.spread_along(phi)[0]
    grads = torch.autograd.grad(d, params, allow_unused=True)
    return np.array([0.0 if v is None else float(v) for v in grads])
