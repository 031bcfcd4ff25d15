"""The ``oracle``: a white-box upper bound that READS THE HIDDEN MODEL (impossible with real people).

It tunes the relationship means (or every MF parameter) by gradient descent on
:func:`feedback_surrogate`, which evaluates the people's true spreads: a signed,
continuous error no person can report (decision 19). It is kept only to show how far a
learner could get if it could see inside people's heads, and is labelled so in every table, help
text and doc; the gradient learner that learns from answers alone is :mod:`trainers.learners.gradient`.

One *iteration* is one optimiser step; it costs no interaction (it asks nobody). Each step
evaluates the surrogate (the mean squared error, in the people's own true spreads, of where the
robot stops when it approaches them, a differentiable stand-in for eq. 4.4; docs/learning.md, "The
oracle"), back-propagates through the
:class:`~torchprox.social.SocialModel` and its :class:`~torchprox.social.SocialFIS`, and takes an
Adam step. Constraints stay valid: standard deviations and sigmoid steepnesses are parametrized
(``torch.nn.utils.parametrize``, they cannot leave their domains), and the relationship means are
projected back onto [0, 1] after each step (the relationship input's range, as the RL learners'
grid, decision 13). The run stops by itself when the surrogate falls to ``tolerance`` or after
``max_iterations``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any, ClassVar

import torch

from torchprox.errors import InvalidInputError
from torchprox.feedback import SimulatedFeedback
from torchprox.feedback.participants import ApproachFeedback
from torchprox.feedback.tuning import RELATIONSHIP_TERMS, approach_errors, order_means_
from torchprox.scenarios import Scenario
from torchprox.social import SocialModel
from torchprox.validate import check_instance
from trainers.learners.config import OracleConfig

__all__ = ["OracleConfig", "OracleLearner", "feedback_surrogate"]


class OracleLearner:
    """Gradient descent on the white-box surrogate (module docstring: it reads the hidden model);
    a :class:`~trainers.learners.base.Learner`.

    Args:
        problem: live simulated people, a :class:`~torchprox.feedback.SimulatedFeedback`: its
            ``base`` model (copied) is tuned on its ``scenario`` against
            :meth:`~torchprox.feedback.SimulatedFeedback.hidden_truth`. A log has no hidden model
            to read: a :class:`~torchprox.feedback.LogFeedback` is refused.
        config: an :class:`~trainers.learners.config.OracleConfig`.
    """

    Config: ClassVar[type] = OracleConfig
    reads_hidden_model: ClassVar[bool] = True
    uses_reward_cache: ClassVar[bool] = False
    interactions_per_iteration = 0  # it asks nobody
    grid_state = None  # the means move continuously
    walk_state = None
    exploration_rate = None
    batch = 1

    def __init__(self, problem: SimulatedFeedback, config: OracleConfig | None = None) -> None:
        check_instance("problem", problem, SimulatedFeedback,
                       "live simulated people (torchprox.feedback.SimulatedFeedback): the oracle reads their hidden "
                       "model, which a log does not have")
        self.config = OracleConfig() if config is None else config
        check_instance("config", self.config, OracleConfig)
        torch.manual_seed(self.config.seed)
        self.model = copy.deepcopy(problem.base)
        self.truth, self.scenario = problem.hidden_truth(), problem.scenario
        self._means = [self.model.fis.inputs["relationship"][t].mean for t in RELATIONSHIP_TERMS]
        params = self._means if self.config.parameters == "means" else list(self.model.fis.parameters())
        for p in self.model.parameters():
            p.requires_grad_(False)
        for p in params:
            p.requires_grad_(True)
        self.optimizer = torch.optim.Adam(params, lr=self.config.lr)
        self.iteration = 0
        self.loss = float(self._surrogate().detach())

    @classmethod
    def configure(cls, seed: int, options: Mapping[str, Any]) -> OracleConfig:
        """``OracleConfig(seed=seed, **options)``."""
        return OracleConfig(seed=seed, **options)

    @classmethod
    def default_iterations(cls, config: OracleConfig) -> int:
        """``max_iterations`` (it may stop earlier, at convergence)."""
        return config.max_iterations

    @classmethod
    def planned(cls, config: OracleConfig, iterations: int | None) -> int:
        """At most ``iterations`` and ``max_iterations`` (fewer at convergence)."""
        return min(iterations or config.max_iterations, config.max_iterations)

    @classmethod
    def online(cls, feedback: ApproachFeedback, *, trials: int, seed: int):
        """Not in the approach study: there is no surrogate of one participant's boundaries."""
        raise InvalidInputError("the oracle has no approach-study form (it reads a scenario's hidden model)")

    def _surrogate(self) -> torch.Tensor:
        return feedback_surrogate(self.model, self.truth, self.scenario)

    #: What :meth:`criterion` measures (lower is better).
    criterion_name: ClassVar[str] = "feedback surrogate against the hidden model"

    def criterion(self, model: SocialModel) -> float:
        """The oracle's own criterion for ``model``: :func:`feedback_surrogate` against the hidden
        model (lower is better)."""
        with torch.no_grad():
            return float(feedback_surrogate(model, self.truth, self.scenario))

    @property
    def done(self) -> bool:
        """Whether the run has converged (surrogate <= tolerance) or used its iterations."""
        return self.loss <= self.config.tolerance or self.iteration >= self.config.max_iterations

    def step(self) -> dict[str, float]:
        """One optimiser step; returns the surrogate before the step and the gradient norm."""
        self.optimizer.zero_grad(set_to_none=True)
        loss = self._surrogate()
        if not torch.isfinite(loss):
            raise InvalidInputError(f"the feedback surrogate is not finite ({float(loss)}) at iteration "
                                    f"{self.iteration}")
        loss.backward()
        grads = [p.grad for g in self.optimizer.param_groups for p in g["params"] if p.grad is not None]
        grad_norm = float(torch.linalg.vector_norm(torch.stack([g.norm() for g in grads]))) if grads else 0.0
        self.optimizer.step()
        order_means_(self._means)  # ordered means in [0, 1] (decision 21)
        self.iteration += 1
        before = float(loss.detach())
        self.loss = float(self._surrogate().detach())
        return {"loss/surrogate": before, "loss/grad_norm": grad_norm}

    def means(self) -> tuple[float, float, float]:
        """The current relationship means (Fam, Acq, Str)."""
        fam, acq, stranger = (float(v) for v in self.model.fis.relationship_means.detach())
        return fam, acq, stranger

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly: the model's raw parameters, Adam's state, the
        iteration and the config."""
        return {"config": asdict(self.config), "model": copy.deepcopy(self.model.state_dict()),
                "optimizer": copy.deepcopy(self.optimizer.state_dict()), "iteration": self.iteration,
                "loss": self.loss}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the config must match)."""
        if sd.get("config") != asdict(self.config):
            raise InvalidInputError("checkpoint was written with another OracleConfig: "
                                    f"{sd.get('config')} != {asdict(self.config)}")
        with torch.no_grad():
            self.model.load_state_dict(sd["model"])
        self.optimizer.load_state_dict(sd["optimizer"])
        self.iteration = int(sd["iteration"])
        self.loss = float(sd["loss"])


def feedback_surrogate(model: SocialModel, truth: SocialModel, scenario: Scenario) -> torch.Tensor:
    """Scalar ``mean_i (r_i - 2.5)^2`` of :func:`approach_errors`, every person seen from the
    scenario's start (not from each leg's start, nor from the head frame's floor point, 3.8 cm
    behind the base centre on the shipped robot): the oracle's differentiable stand-in for eq. 4.4's
    reward (docs/learning.md §5). It READS THE HIDDEN MODEL: a signed, continuous error no person
    can report, so only the oracle, a white-box upper bound, uses it. Zero when the estimated
    spread along each bearing is the true one; it is a model of the feedback, not the planned task
    itself."""
    robot = torch.tensor(scenario.start, dtype=model.dtype, device=model.device)
    return approach_errors(model, truth, scenario.people.to(model.dtype), robot).pow(2).mean()
