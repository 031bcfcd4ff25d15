"""Tabular Q-learning (thesis Algorithm 4) and R-learning (Algorithm 5), written plainly.

Both learn a (1331, 27) table ``Q`` over the states and actions of :mod:`torchprox.feedback.tuning`,
stepping one :class:`~trainers.learners.env.TuningEnv` (batch size ``()``) from the start state, back to
it every ``episode_length`` steps (the task itself has no terminal state, §4.2.2; see
:class:`TabularConfig`). One *iteration* is one environment step (one reward evaluation).

Q-learning (Algorithm 4, eq. 4.6, with decision 12's corrections)
    ``Q(s, a) += alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))``: the thesis omits ``gamma``
    in Algorithm 4 and writes ``s_t`` for ``s_{t+1}`` in eq. 4.6; ``r`` is the reward of the new
    means ``s'``.

R-learning (Algorithm 5, eqs. 4.7-4.8; Schwartz 1993, decision 12)
    ``delta = r - rho + max_a' Q(s', a') - Q(s, a)``, ``Q(s, a) += alpha * delta``, and
    ``rho += beta * delta`` only when ``a`` was a greedy action in ``s`` (one of the maxima of
    ``Q(s, .)`` before the update; Algorithm 5's line 5 compares with ``s_{t+1}``, a typo). With
    ``a`` greedy, ``Q(s, a) = max_a Q(s, a)``, so this is Sutton & Barto's
    ``rho += beta (r - rho + max Q(s') - max Q(s))``. ``rho`` starts at ``rho_init`` (default 0,
    as in ``torchprox learn``). Differential values have no fixed zero: while ``rho`` lies below
    the average reward of a loop the greedy policy runs, every value on the loop grows by the
    difference each time round, above the untried actions' ``q_init``, and with ``epsilon = 0``
    those are never tried. Starting ``rho`` at the largest reward (an upper bound on the optimal
    average reward: optimism for the average-reward task, as an optimistic ``q_init`` is for a
    discounted one) makes every ``r - rho <= 0`` at first, so that tried values fall below the
    untried ones until ``rho`` has come down to what the learner actually gets; the approach
    study (``trainers.runs.approach_study``) does this.

Action selection
    ``"epsilon"`` (the thesis): a uniformly random action with probability ``epsilon``, else a
    greedy one; ``"boltzmann"`` (§6.2's fourth point): ``P(a) ∝ exp(Q(s, a) / temperature)``.
    Ties among greedy actions are broken uniformly at random (the table starts at ``q_init``
    everywhere; breaking ties by index would always pick action 0).

Measures: the exploration rate is the fraction of the 7,722 reachable state-action pairs (from the
286 ordered states, decision 21) taken at least once; the final value is
:func:`~trainers.learners.base.greedy_rollout` of ``Q`` from the start.
:meth:`TabularLearner.state_dict` holds everything needed to resume bit-for-bit (the table,
``rho``, the visit counts, the generator's state, the current state and iteration).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from typing import Any, ClassVar

import numpy as np
import torch
from tensordict import TensorDict

from torchprox.errors import InvalidInputError
from torchprox.feedback import FeedbackSource
from torchprox.feedback.participants import ApproachFeedback
from torchprox.feedback.tuning import N_ACTIONS, N_ORDERED_STATES, N_STATES, means_of, set_relationship_means
from torchprox.social import SocialModel
from torchprox.validate import check_instance
from trainers.learners.base import greedy_rollout
from trainers.learners.config import DEFAULT_ITERATIONS, EXPLORATIONS, TabularConfig
from trainers.learners.env import TuningEnv

__all__ = ["EXPLORATIONS", "QAnswersLearner", "QLearner", "RLearner", "TabularConfig", "TabularLearner"]


class TabularLearner:
    """Q- or R-learning (module docstring), as ``config.algorithm`` says; a :class:`~trainers.learners.base.Learner`.

    Args:
        problem: a feedback source (:class:`~torchprox.feedback.SimulatedFeedback`, live people, or
            :class:`~torchprox.feedback.LogFeedback`, a log replayed), or a
            participant's :class:`~torchprox.feedback.participants.ApproachFeedback`; the learner steps a
            :class:`~trainers.learners.env.TuningEnv` over it with the config's ``reward_transform``.
        config: a :class:`~trainers.learners.config.TabularConfig`.
    """

    Config: ClassVar[type] = TabularConfig
    uses_reward_cache: ClassVar[bool] = True
    #: The algorithm a subclass fixes (None: the config's).
    algorithm: ClassVar[str | None] = None
    #: The reward signal a subclass fixes (None: the config's; decision 24).
    signal: ClassVar[str | None] = None

    def __init__(self, problem: FeedbackSource | ApproachFeedback, config: TabularConfig | None = None) -> None:
        self.config = TabularConfig(algorithm=self.algorithm or "q") if config is None else config
        check_instance("config", self.config, TabularConfig)
        if self.algorithm is not None and self.config.algorithm != self.algorithm:
            raise InvalidInputError(f"{type(self).__name__} runs algorithm {self.algorithm!r}, but the config "
                                    f"says {self.config.algorithm!r}")
        self.problem = problem
        if self.signal is not None and self.config.signal != self.signal:
            raise InvalidInputError(f"{type(self).__name__} learns from signal {self.signal!r}, but the config says "
                                    f"{self.config.signal!r}")
        self.env = TuningEnv(problem, reward_transform=self.config.reward_transform, signal=self.config.signal)
        self.q = np.full((N_STATES, N_ACTIONS), float(self.config.q_init))
        self.visits = np.zeros((N_STATES, N_ACTIONS), dtype=np.int64)
        self.rho = float(self.config.rho_init)
        self.rng = np.random.default_rng(self.config.seed)
        self.iteration = 0
        self._td = self.env.reset()

    @classmethod
    def configure(cls, seed: int, options: Mapping[str, Any]) -> TabularConfig:
        """``TabularConfig(algorithm=<this class's>, signal=<this class's>, seed=seed, **options)``."""
        return TabularConfig(algorithm=cls.algorithm or "q", signal=cls.signal or "reward", seed=seed, **options)

    @classmethod
    def online(cls, feedback: ApproachFeedback, *, trials: int, seed: int) -> TabularLearner:
        """This learner set to learn online from one participant (``trainers.runs.approach_study``): one
        continuing walk (``episode_length=None``), no random approaches (``epsilon = 0``), the
        raw +1/-1 reward, and R-learning's ``rho`` from the largest reward (Q-learning ignores it),
        so that tried moves start below the untried ones."""
        if cls.signal == "answers":
            raise InvalidInputError(f"{cls.__name__} is not for the approach study: a "
                                    "participant's RL reward already is their answer (+1/-1); use q or r")
        return cls(feedback, TabularConfig(algorithm=cls.algorithm or "q", epsilon=0.0, episode_length=None,
                                           reward_transform="raw", rho_init=feedback.bound, seed=seed))

    @classmethod
    def default_iterations(cls, config: TabularConfig) -> int:
        """5,000 (the thesis' runs)."""
        return DEFAULT_ITERATIONS

    @classmethod
    def planned(cls, config: TabularConfig, iterations: int | None) -> int:
        """``iterations`` (default :meth:`default_iterations`)."""
        return iterations or cls.default_iterations(config)

    @property
    def done(self) -> bool:
        """Never: a tabular run takes the iterations it is given."""
        return False

    @property
    def batch(self) -> int:
        """One iteration per :meth:`step`."""
        return 1

    @property
    def grid_state(self) -> int:
        """:meth:`final_state`: the learner's answer is a grid state."""
        return self.final_state()

    @property
    def walk_state(self) -> int:
        """:attr:`state`, where the exploring walk stands."""
        return self.state

    @property
    def model(self) -> SocialModel:
        """The problem's base model with the means of :meth:`final_state` (the learner's answer)."""
        return set_relationship_means(self.problem.base, means_of(self.final_state()))

    @property
    def state(self) -> int:
        """The current state index."""
        return int(self._td["state"])

    def _greedy(self, s: int) -> np.ndarray:
        row = self.q[s]
        return np.flatnonzero(row == row.max())

    def select(self, s: int) -> int:
        """An action in ``s`` by the configured exploration (ties broken at random)."""
        c = self.config
        if c.exploration == "epsilon":
            if self.rng.random() < c.epsilon:
                return int(self.rng.integers(N_ACTIONS))
            best = self._greedy(s)
            return int(best[self.rng.integers(len(best))])
        z = (self.q[s] - self.q[s].max()) / c.temperature
        p = np.exp(z)
        return int(self.rng.choice(N_ACTIONS, p=p / p.sum()))

    def step(self) -> dict[str, float]:
        """One iteration: select, step the env, update. Returns the env's (transformed) reward,
        the TD error, the exploration rate and, for R-learning, ``rho``."""
        c = self.config
        s = self.state
        a = self.select(s)
        greedy = bool(self.q[s, a] == self.q[s].max())
        self._td.set("action", torch.tensor(a, dtype=torch.int64))
        out = self.env.step(self._td)["next"]
        r = float(out["reward"])
        s2 = int(out["state"])
        target = self.q[s2].max()
        if c.algorithm == "q":
            delta = r + c.gamma * target - self.q[s, a]
        else:
            delta = r - self.rho + target - self.q[s, a]
        self.q[s, a] += c.alpha * delta
        if c.algorithm == "r" and greedy:
            self.rho += c.beta * delta
        self.visits[s, a] += 1
        self.iteration += 1
        if c.episode_length is not None and self.iteration % c.episode_length == 0:
            self._td = self.env.reset()
        else:
            self._td = TensorDict({k: out[k] for k in ("state", "observation", "raw_reward", "done", "terminated")},
                                  batch_size=())
        return {"reward/env": r, "loss/td_error": float(delta), "exploration/rate": self.exploration_rate,
                **({"loss/rho": self.rho} if c.algorithm == "r" else {})}

    @property
    def exploration_rate(self) -> float:
        """Fraction of the 7,722 state-action pairs a learner can take (the ordered states',
        decision 21) taken at least once (eq. 4.16)."""
        return float((self.visits > 0).sum()) / (N_ORDERED_STATES * N_ACTIONS)

    def final_state(self) -> int:
        """The greedy rollout's last state from the env's start (final value)."""
        return greedy_rollout(self.q, self.env.start)[-1]

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly (numpy arrays and plain data)."""
        return {"config": asdict(self.config), "q": self.q.copy(), "visits": self.visits.copy(), "rho": self.rho,
                "rng": self.rng.bit_generator.state, "iteration": self.iteration, "state": self.state}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the config must match)."""
        saved = sd.get("config")
        if isinstance(saved, dict):  # written before these fields existed, at what they then were
            saved = {"rho_init": 0.0, "signal": "reward", **saved}
        if saved != asdict(self.config):
            raise InvalidInputError("checkpoint was written with another TabularConfig: "
                                    f"{sd.get('config')} != {asdict(self.config)}")
        self.q = np.array(sd["q"], dtype=np.float64).reshape(N_STATES, N_ACTIONS)
        self.visits = np.array(sd["visits"], dtype=np.int64).reshape(N_STATES, N_ACTIONS)
        self.rho = float(sd["rho"])
        self.rng.bit_generator.state = sd["rng"]
        self.iteration = int(sd["iteration"])
        s = int(sd["state"])
        raw = self.env.rewards(torch.tensor(s))[1] if self.env.memoised else torch.zeros((), dtype=torch.float64)
        self._td = self.env.observe(torch.tensor(s), raw)
        self._td.set("done", torch.zeros(1, dtype=torch.bool))
        self._td.set("terminated", torch.zeros(1, dtype=torch.bool))



class QLearner(TabularLearner):
    """Tabular Q-learning (Algorithm 4): :class:`TabularLearner` with ``algorithm="q"``."""

    algorithm = "q"


class RLearner(TabularLearner):
    """Tabular R-learning (Algorithm 5): :class:`TabularLearner` with ``algorithm="r"``."""

    algorithm = "r"


class QAnswersLearner(QLearner):
    """Tabular Q-learning paid by the episode's answers alone (``q-answers``, decision 24):
    :class:`QLearner` with ``signal="answers"``, each step's reward
    :func:`torchprox.feedback.answers_reward` of the people's answers at the approach poses (+1
    comfortable, -1 too_close, -0.5 too_far, averaged) instead of eq. 4.4. No plan is made: it
    hears what the gradient learner hears, one answer per person per episode, but only as one
    scalar per episode."""

    signal = "answers"
