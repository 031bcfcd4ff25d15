"""The gradient trainer: the relationship means (or every MF parameter) tuned by gradient descent
on :func:`torchprox.tuning.feedback_surrogate`, plain torch.

One *iteration* is one optimiser step (SPEC). Each step evaluates the surrogate (the mean squared
error, in the people's own true spreads, of where the robot stops when it approaches them, a
differentiable stand-in for eq. 4.4; docs/learning.md §6), back-propagates through the
:class:`~torchprox.social.SocialModel` and its :class:`~torchprox.social.SocialFIS`, and takes an
Adam step. Constraints stay valid: standard deviations and sigmoid steepnesses are parametrized
(``torch.nn.utils.parametrize``, they cannot leave their domains), and the relationship means are
projected back onto [0, 1] after each step (the relationship input's range, as the RL learners'
grid, decision 13). The run stops by itself when the surrogate falls to ``tolerance`` or after
``max_iterations``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass
from typing import Any

import torch

from torchprox.errors import InvalidInputError
from torchprox.scenarios import Scenario
from torchprox.social import SocialModel
from torchprox.tuning import RELATIONSHIP_TERMS, feedback_surrogate

from ._config import NUMBER, check_fields

__all__ = ["PARAMETER_SETS", "GradientConfig", "GradientTrainer"]

PARAMETER_SETS = ("means", "all")


@dataclass(frozen=True)
class GradientConfig:
    """Settings of :class:`GradientTrainer` (one source of defaults).

    Attributes:
        lr: Adam's learning rate (> 0). Default 0.01: a mean moves by about 0.01 per step, so 100
            steps can cross the whole [0, 1] range.
        max_iterations: the most optimiser steps (int >= 1). Default 100.
        tolerance: stop once the surrogate is at most this (>= 0; in squared spreads). Default
            1e-5: every approach pose within about 0.003 spreads of 2.5.
        parameters: ``"means"`` (default; the three relationship means, the RL learners' state)
            or ``"all"`` (every parameter of the FIS).
        seed: seeds torch's generator (the problem itself is deterministic). Default 0.
    """

    lr: float = 0.01
    max_iterations: int = 100
    tolerance: float = 1e-5
    parameters: str = "means"
    seed: int = 0

    def __post_init__(self) -> None:
        check_fields(self, [
            ("lr", NUMBER, lambda v: 0 < v < math.inf, "a finite number > 0"),
            ("tolerance", NUMBER, lambda v: 0 <= v < math.inf, "a finite number >= 0"),
            ("max_iterations", int, lambda v: v >= 1, "an int >= 1"),
            ("seed", int, lambda v: v >= 0, "an int >= 0"),
            ("parameters", str, lambda v: v in PARAMETER_SETS, f"one of {PARAMETER_SETS}"),
        ])


class GradientTrainer:
    """Gradient descent on the feedback surrogate (module docstring).

    Args:
        model: the robot's initial :class:`~torchprox.social.SocialModel` (copied; float64 is
            advised).
        truth: the people's hidden model (the simulated feedback).
        scenario: where the people are met.
        config: a :class:`GradientConfig`.
    """

    def __init__(self, model: SocialModel, truth: SocialModel, scenario: Scenario,
                 config: GradientConfig | None = None) -> None:
        for label, m in (("model", model), ("truth", truth)):
            if not isinstance(m, SocialModel):
                raise InvalidInputError(f"{label} must be a SocialModel, got {type(m).__name__}")
        if not isinstance(scenario, Scenario):
            raise InvalidInputError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        self.config = GradientConfig() if config is None else config
        if not isinstance(self.config, GradientConfig):
            raise InvalidInputError(f"config must be a GradientConfig, got {type(self.config).__name__}")
        torch.manual_seed(self.config.seed)
        self.model = copy.deepcopy(model)
        self.truth, self.scenario = truth, scenario
        self._means = [self.model.fis.inputs["relationship"][t].mean for t in RELATIONSHIP_TERMS]
        params = self._means if self.config.parameters == "means" else list(self.model.fis.parameters())
        for p in self.model.parameters():
            p.requires_grad_(False)
        for p in params:
            p.requires_grad_(True)
        self.optimizer = torch.optim.Adam(params, lr=self.config.lr)
        self.iteration = 0
        self.loss = float(self._surrogate().detach())

    def _surrogate(self) -> torch.Tensor:
        return feedback_surrogate(self.model, self.truth, self.scenario)

    @property
    def done(self) -> bool:
        """Whether the run has converged (surrogate <= tolerance) or used its iterations."""
        return self.loss <= self.config.tolerance or self.iteration >= self.config.max_iterations

    def step(self) -> dict[str, float]:
        """One optimiser step; returns the surrogate before the step and the gradient norm."""
        self.optimizer.zero_grad(set_to_none=True)
        loss = self._surrogate()
        if not torch.isfinite(loss):
            raise InvalidInputError(f"the feedback surrogate is not finite ({float(loss)}) at iteration {self.iteration}")
        loss.backward()
        grads = [p.grad for g in self.optimizer.param_groups for p in g["params"] if p.grad is not None]
        grad_norm = float(torch.linalg.vector_norm(torch.stack([g.norm() for g in grads]))) if grads else 0.0
        self.optimizer.step()
        with torch.no_grad():
            for mean in self._means:
                mean.clamp_(0.0, 1.0)
        self.iteration += 1
        before = float(loss.detach())
        self.loss = float(self._surrogate().detach())
        return {"loss": before, "grad_norm": grad_norm}

    def means(self) -> tuple[float, float, float]:
        """The current relationship means (Fam, Acq, Str)."""
        return tuple(float(v) for v in self.model.fis.relationship_means.detach())

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly: the model's raw parameters, Adam's state, the
        iteration and the config."""
        return {"config": asdict(self.config), "model": copy.deepcopy(self.model.state_dict()),
                "optimizer": copy.deepcopy(self.optimizer.state_dict()), "iteration": self.iteration,
                "loss": self.loss}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the config must match)."""
        if sd.get("config") != asdict(self.config):
            raise InvalidInputError("checkpoint was written with another GradientConfig: "
                                    f"{sd.get('config')} != {asdict(self.config)}")
        with torch.no_grad():
            self.model.load_state_dict(sd["model"])
        self.optimizer.load_state_dict(sd["optimizer"])
        self.iteration = int(sd["iteration"])
        self.loss = float(sd["loss"])
