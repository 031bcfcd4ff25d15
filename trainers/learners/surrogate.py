"""Gradient ascent on a surrogate of the episode reward: the ``gradient-reward`` learner (decision 24).

The RL learners and this one hear the same thing: one scalar per episode, eq. 4.4's reward of
the task planned with the proposed means and scored against that episode's people (the feedback
source's :meth:`~torchprox.feedback.FeedbackSource.reward`, on the grid of decision 8). What
differs is the method. The gradient learner (``gradient``) descends the answers' likelihood
through the differentiable FIS; this one has no model of how the reward arises, so it learns one
from the pairs it has seen:

1. **The surrogate** (:class:`RewardSurrogate`): Gaussian-process regression of the transformed
   reward (``reward_transform``, default ``log1p``) on the three relationship means, with a
   squared-exponential kernel of length scale ``lengthscale``; the prior variance is the variance
   of the observed states' mean rewards, the observation noise the pooled variance within repeated
   states (never a simulator's setting). Repeats of one state enter as their mean with the noise
   divided by their count: the same posterior as every repeat on its own (Rasmussen & Williams
   2006, §2.2), at most 286 points (the ordered states, decision 21) whatever the budget.
2. **The ascent**: ``ascent_steps`` steps of ``step_size`` along the normalised gradient of
   ``mean + kappa * sd`` (an upper confidence bound, GP-UCB of Srinivas et al. 2010: the sd term
   sends it where it knows least), each projected onto the ordered means
   (:func:`~torchprox.feedback.tuning.order_means`), from several starts at once: the incumbent
   (the observed state of the highest posterior mean), the latest episode's state and
   ``restarts`` uniformly drawn ordered means, each moved by a uniform jitter (multi-start ascent
   of the acquisition, as Bayesian-optimisation libraries do). The gradient is torch's autograd
   through the posterior.
3. **The next episode** runs at the grid state nearest the end of highest ``mean + kappa * sd``
   (rounding keeps the order).

Its answer (:attr:`SurrogateLearner.model`) is the incumbent: the state it believes best on what
it has seen. One iteration is one episode (N interactions, decision 18), as for the RL learners.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any, ClassVar

import numpy as np
import torch

from torchprox.errors import InvalidInputError
from torchprox.feedback import FeedbackSource
from torchprox.feedback.tuning import (
    INITIAL_MEANS,
    N_ORDERED_STATES,
    N_STATES,
    means_of,
    order_means,
    set_relationship_means,
    state_of,
)
from torchprox.social import SocialModel
from torchprox.validate import check_instance
from trainers.learners.config import DEFAULT_ITERATIONS, SurrogateConfig

__all__ = ["RewardSurrogate", "SurrogateConfig", "SurrogateLearner"]


class RewardSurrogate:
    """Gaussian-process regression of a reward on the three means (module docstring, item 1).

    Args:
        x: (M, 3) float64 means of the observed states (M >= 1, distinct).
        y: (M,) float64 mean observed value at each.
        counts: (M,) observations behind each mean (>= 1).
        lengthscale: the kernel's length scale (means units, > 0).
        noise_var: the variance of one observation (>= 0; floored at ``noise_floor`` times the
            prior variance).
        noise_floor: the least noise, as a fraction of the prior variance (> 0).

    The prior mean is the count-weighted mean of ``y``; the prior variance the variance of ``y``
    over the states (1 while there is only one state, or they all agree: with the ascent's
    normalised steps only the surrogate's shape matters, not its scale).
    """

    def __init__(self, x, y, counts, *, lengthscale: float, noise_var: float, noise_floor: float) -> None:
        self.x = torch.as_tensor(x, dtype=torch.float64).reshape(-1, 3)
        y = torch.as_tensor(y, dtype=torch.float64).reshape(-1)
        n = torch.as_tensor(counts, dtype=torch.float64).reshape(-1)
        if not (self.x.shape[0] == y.shape[0] == n.shape[0] >= 1) or bool((n < 1).any()):
            raise InvalidInputError(f"the surrogate needs as many means (got {tuple(self.x.shape)}), values "
                                    f"({tuple(y.shape)}) and counts >= 1 ({tuple(n.shape)}), at least one")
        self.lengthscale = float(lengthscale)
        self.prior_mean = float((y * n).sum() / n.sum())
        var = float(y.var(unbiased=False)) if y.numel() > 1 else 0.0
        self.prior_var = var if var > 1e-12 else 1.0
        self.noise_var = max(float(noise_var), float(noise_floor) * self.prior_var)
        k = self.prior_var * self._kernel(self.x, self.x) + torch.diag(self.noise_var / n)
        self._chol = torch.linalg.cholesky(k)
        self._alpha = torch.cholesky_solve((y - self.prior_mean)[:, None], self._chol)[:, 0]

    def _kernel(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
        return torch.exp(-0.5 * d2 / self.lengthscale ** 2)

    def predict(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior mean and standard deviation at ``q`` (K, 3) means: two (K,) tensors,
        differentiable in ``q``."""
        ks = self.prior_var * self._kernel(q.reshape(-1, 3).to(torch.float64), self.x)  # (K, M)
        mean = self.prior_mean + ks @ self._alpha
        v = torch.cholesky_solve(ks.T, self._chol)  # (M, K)
        var = (self.prior_var - (ks.T * v).sum(0)).clamp_min(1e-12 * self.prior_var)
        return mean, var.sqrt()


def pooled_noise_var(sums: np.ndarray, squares: np.ndarray, counts: np.ndarray) -> float:
    """The variance of one observation pooled over the states observed more than once,
    ``sum_s sum_i (y_si - ybar_s)^2 / sum_s (n_s - 1)``, from each state's sum of values
    ``sums``, sum of squared values ``squares`` and count ``counts`` (three (S,) float64 arrays, in
    the values' units and their square); 0 where no state was repeated."""
    rep = counts >= 2
    dof = float((counts[rep] - 1).sum())
    if dof <= 0:
        return 0.0
    within = squares[rep] - sums[rep] ** 2 / counts[rep]
    return float(max(within.sum(), 0.0) / dof)


class SurrogateLearner:
    """Gradient ascent on a Gaussian-process surrogate of the episode reward (module docstring);
    a :class:`~trainers.learners.base.Learner`.

    Args:
        problem: a feedback source (:class:`~torchprox.feedback.SimulatedFeedback`, live people, or
            :class:`~torchprox.feedback.LogFeedback`, a log replayed): its ``reward`` is all it asks.
        config: a :class:`~trainers.learners.config.SurrogateConfig`.
    """

    Config: ClassVar[type] = SurrogateConfig
    uses_reward_cache: ClassVar[bool] = True
    batch = 1

    def __init__(self, problem: FeedbackSource, config: SurrogateConfig | None = None) -> None:
        check_instance("problem", problem, FeedbackSource,
                       "a feedback source (torchprox.feedback.SimulatedFeedback or LogFeedback)")
        self.config = SurrogateConfig() if config is None else config
        check_instance("config", self.config, SurrogateConfig)
        if self.config.reward_transform == "bound" and not problem.bound > 0:
            raise InvalidInputError(f"the 'bound' reward scale needs a positive bound (k1 N / eps), got "
                                    f"{problem.bound!r}: use reward_transform='log1p' or 'raw'")
        self.problem = problem
        self.rng = np.random.default_rng(self.config.seed)
        self.sums = np.zeros(N_STATES)
        self.squares = np.zeros(N_STATES)
        self.counts = np.zeros(N_STATES, dtype=np.int64)
        self.state = state_of(INITIAL_MEANS)  # the next episode's state
        self.incumbent = self.state
        self._last = self.state  # the latest episode's state (the start before any)
        self.iteration = 0

    @classmethod
    def configure(cls, seed: int, options: Mapping[str, Any]) -> SurrogateConfig:
        """``SurrogateConfig(seed=seed, **options)``."""
        return SurrogateConfig(seed=seed, **options)

    @classmethod
    def online(cls, feedback: Any, *, trials: int, seed: int):
        """Not for the approach study (its participants answer the RL learners +1/-1 per approach;
        this learner is set against eq. 4.4's reward): raises InvalidInputError."""
        raise InvalidInputError("gradient-reward is not for the approach study: use gradient, q, r, dqn or ac")

    @classmethod
    def default_iterations(cls, config: SurrogateConfig) -> int:
        """5,000 episodes, the RL learners' budget (25,000 interactions on the default scenario)."""
        return DEFAULT_ITERATIONS

    @classmethod
    def planned(cls, config: SurrogateConfig, iterations: int | None) -> int:
        """``iterations`` (default :meth:`default_iterations`)."""
        return iterations or cls.default_iterations(config)

    @property
    def done(self) -> bool:
        """Never: it takes the iterations it is given."""
        return False

    @property
    def grid_state(self) -> int:
        """The incumbent: the learner's answer is a grid state."""
        return self.incumbent

    @property
    def walk_state(self) -> int:
        """The state of the latest episode (where it asked; the start before the first)."""
        return self._last

    @property
    def model(self) -> SocialModel:
        """The problem's base model with the incumbent's means."""
        return set_relationship_means(self.problem.base, means_of(self.incumbent))

    @property
    def exploration_rate(self) -> float:
        """The fraction of the 286 ordered states (decision 21) it has asked about at least once
        (states, not the RL learners' state-action pairs: it has no actions)."""
        return float((self.counts > 0).sum()) / N_ORDERED_STATES

    def _transform(self, r: float) -> float:
        t = self.config.reward_transform
        if t == "log1p":
            return math.log1p(max(r, 0.0))
        return r / self.problem.bound if t == "bound" else r

    def surrogate(self) -> RewardSurrogate:
        """The surrogate of everything observed so far (at least one episode)."""
        seen = np.flatnonzero(self.counts)
        if not seen.size:
            raise InvalidInputError("the surrogate needs at least one episode")
        n = self.counts[seen].astype(np.float64)
        x = np.stack([means_of(int(s)) for s in seen])
        c = self.config
        return RewardSurrogate(x, self.sums[seen] / n, n, lengthscale=c.lengthscale,
                               noise_var=pooled_noise_var(self.sums, self.squares, self.counts.astype(np.float64)),
                               noise_floor=c.noise_floor)

    def propose(self, gp: RewardSurrogate) -> tuple[int, float]:
        """The next state (module docstring, items 2-3) and the surrogate's sd there."""
        c = self.config
        starts = [means_of(self.incumbent), means_of(self._last)]
        starts += [np.sort(self.rng.uniform(0.0, 1.0, 3)) for _ in range(c.restarts)]
        x = np.stack([order_means(m + self.rng.uniform(-c.jitter, c.jitter, 3)) for m in starts])
        for _ in range(c.ascent_steps):
            q = torch.tensor(x, dtype=torch.float64, requires_grad=True)
            mean, sd = gp.predict(q)
            (grad,) = torch.autograd.grad((mean + c.kappa * sd).sum(), q)  # row k's gradient is start k's
            g = grad.numpy()
            norm = np.linalg.norm(g, axis=1, keepdims=True)
            moving = norm[:, 0] > 1e-12
            if not moving.any():
                break
            step = np.where(moving[:, None], c.step_size * g / np.where(moving[:, None], norm, 1.0), 0.0)
            x = np.stack([order_means(row) for row in x + step])
        ends = sorted({state_of(np.round(row * 10.0) / 10.0) for row in x})
        with torch.no_grad():
            mean, sd = gp.predict(torch.tensor(np.stack([means_of(e) for e in ends])))
            k = int(torch.argmax(mean + c.kappa * sd))
        return ends[k], float(sd[k])

    def step(self) -> dict[str, float]:
        """One episode at :attr:`state`, the surrogate refitted, the next state proposed. Returns
        the episode's (transformed) reward, the surrogate's mean at the incumbent, its sd at the
        next state, the noise sd it estimates (all in the transformed units) and the fraction of
        states asked about."""
        s = self.state
        y = self._transform(float(self.problem.reward(s)))
        self.sums[s] += y
        self.squares[s] += y * y
        self.counts[s] += 1
        self._last = s
        gp = self.surrogate()
        with torch.no_grad():
            means = gp.predict(gp.x)[0]  # at the observed states, in the order of np.flatnonzero(counts)
        self.incumbent = int(np.flatnonzero(self.counts)[int(torch.argmax(means))])
        self.state, sd_next = self.propose(gp)
        self.iteration += 1
        return {"reward/env": y, "surrogate/incumbent_mean": float(means.max()), "surrogate/next_sd": sd_next,
                "surrogate/noise_sd": math.sqrt(gp.noise_var), "exploration/rate": self.exploration_rate}

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly (numpy arrays and plain data)."""
        return {"config": asdict(self.config), "sums": self.sums.copy(), "squares": self.squares.copy(),
                "counts": self.counts.copy(), "rng": self.rng.bit_generator.state, "iteration": self.iteration,
                "state": self.state, "incumbent": self.incumbent, "last": self._last}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the config must match)."""
        if sd.get("config") != asdict(self.config):
            raise InvalidInputError("checkpoint was written with another SurrogateConfig: "
                                    f"{sd.get('config')} != {asdict(self.config)}")
        self.sums = np.array(sd["sums"], dtype=np.float64).reshape(N_STATES)
        self.squares = np.array(sd["squares"], dtype=np.float64).reshape(N_STATES)
        self.counts = np.array(sd["counts"], dtype=np.int64).reshape(N_STATES)
        self.rng.bit_generator.state = sd["rng"]
        self.iteration = int(sd["iteration"])
        self.state = int(sd["state"])
        self.incumbent = int(sd["incumbent"])
        self._last = int(sd["last"])
