"""Tabular Q-learning (thesis Algorithm 4) and R-learning (Algorithm 5), written plainly.

Both learn a (1331, 27) table ``Q`` over the states and actions of :mod:`torchprox.tuning`,
stepping one :class:`~trainers.env.TuningEnv` (batch size ``()``) from the start state, back to
it every ``episode_length`` steps (the task itself has no terminal state, §4.2.2; see
:class:`TabularConfig`). One *iteration* is one environment step (one reward evaluation, SPEC).

Q-learning (Algorithm 4, eq. 4.6, with SPEC decision 12's corrections)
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
    study (``trainers.approach``) does this.

Action selection
    ``"epsilon"`` (the thesis): a uniformly random action with probability ``epsilon``, else a
    greedy one; ``"boltzmann"`` (§6.2's fourth point): ``P(a) ∝ exp(Q(s, a) / temperature)``.
    Ties among greedy actions are broken uniformly at random (the table starts at ``q_init``
    everywhere; breaking ties by index would always pick action 0).

Measures (SPEC): the exploration rate is the fraction of the 35,937 state-action pairs taken at
least once; the final value is :func:`torchprox.tuning.greedy_rollout` of ``Q`` from the start.
:meth:`TabularLearner.state_dict` holds everything needed to resume bit-for-bit (the table,
``rho``, the visit counts, the generator's state, the current state and iteration).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from torchprox.errors import InvalidInputError
from torchprox.tuning import N_ACTIONS, N_STATES, greedy_rollout

from ._config import NUMBER, check_fields
from .env import REWARD_TRANSFORMS, TuningEnv

__all__ = ["EXPLORATIONS", "TabularConfig", "TabularLearner"]

EXPLORATIONS = ("epsilon", "boltzmann")


@dataclass(frozen=True)
class TabularConfig:
    """Settings of :class:`TabularLearner` (one source of defaults).

    Attributes:
        algorithm: ``"q"`` (Algorithm 4) or ``"r"`` (Algorithm 5).
        alpha: learning rate ``alpha`` in (0, 1]. Default 1.0: rewards and transitions are
            deterministic (the reward is memoised per state), where a full step loses nothing to
            noise (docs/learning.md §5 gives the sweep behind the defaults).
        gamma: discount ``gamma`` in [0, 1) (Q-learning only). Default 0.9.
        beta: average-reward step ``beta`` in (0, 1] (R-learning only). Default 0.01.
        rho_init: the average reward ``rho`` at the start (R-learning only; a finite number).
            Default 0. The continuing approach study starts it at the largest reward, 1 (module
            docstring: with ``epsilon = 0`` a start of 0 let a +1/-1 loop rise above the untried
            actions, and the robot never tried staying at a comfortable stop).
        exploration: ``"epsilon"`` (default) or ``"boltzmann"``.
        epsilon: probability of a random action in [0, 1]. Default 0.7.
        temperature: Boltzmann temperature (> 0, reward units). Default 0.5.
        q_init: initial value of every table entry. Default 0. A start of 1, the largest
            one-step reward on the ``"bound"`` scale (Q itself can reach ``1 / (1 - gamma)``),
            helps where a reward comes near the bound; where they all lie far below it, untried
            pairs stay above every learned value and the greedy rollout follows them
            (docs/learning.md §5).
        episode_length: steps after which the means go back to the start state (int >= 1), or
            None for one continuing trajectory. Default 30. The final value is a greedy rollout
            *from the start* (SPEC), and one continuing trajectory leaves the start region for
            good after a few steps, so its table entries there are barely learned (on a smooth
            single-peak reward, 60,000 continuing steps still rolled out the wrong way).
        reward_transform: the env's reward scale, ``"bound"`` (default), ``"log1p"`` or ``"raw"``
            (:mod:`trainers.env`); the env given to the learner must use it.
        seed: the generator's seed (int >= 0). Default 0.
    """

    algorithm: str = "q"
    alpha: float = 1.0
    gamma: float = 0.9
    beta: float = 0.01
    rho_init: float = 0.0
    exploration: str = "epsilon"
    epsilon: float = 0.7
    temperature: float = 0.5
    q_init: float = 0.0
    episode_length: int | None = 30
    reward_transform: str = "bound"
    seed: int = 0

    def __post_init__(self) -> None:
        check_fields(self, [
            ("reward_transform", str, lambda v: v in REWARD_TRANSFORMS, f"one of {REWARD_TRANSFORMS}"),
            ("algorithm", str, lambda v: v in ("q", "r"), "'q' or 'r'"),
            ("exploration", str, lambda v: v in EXPLORATIONS, f"one of {EXPLORATIONS}"),
            ("alpha", NUMBER, lambda v: 0 < v <= 1, "in (0, 1]"),
            ("gamma", NUMBER, lambda v: 0 <= v < 1, "in [0, 1)"),
            ("beta", NUMBER, lambda v: 0 < v <= 1, "in (0, 1]"),
            ("rho_init", NUMBER, math.isfinite, "a finite number"),
            ("epsilon", NUMBER, lambda v: 0 <= v <= 1, "in [0, 1]"),
            ("temperature", NUMBER, lambda v: 0 < v < math.inf, "a finite number > 0"),
            ("q_init", NUMBER, math.isfinite, "a finite number"),
            ("seed", int, lambda v: v >= 0, "an int >= 0"),
            ("episode_length", (int, type(None)), lambda v: v is None or v >= 1, "None or an int >= 1"),
        ])


class TabularLearner:
    """Q- or R-learning on a :class:`~trainers.env.TuningEnv` (module docstring).

    Args:
        env: a ``TuningEnv`` with ``batch_size=()``.
        config: a :class:`TabularConfig`.
    """

    def __init__(self, env: TuningEnv, config: TabularConfig | None = None) -> None:
        if not isinstance(env, TuningEnv) or tuple(env.batch_size) != ():
            raise InvalidInputError("env must be a TuningEnv with batch_size=()")
        self.env = env
        self.config = TabularConfig() if config is None else config
        if not isinstance(self.config, TabularConfig):
            raise InvalidInputError(f"config must be a TabularConfig, got {type(self.config).__name__}")
        if env.reward_transform != self.config.reward_transform:
            raise InvalidInputError(f"the env's reward_transform {env.reward_transform!r} differs from the "
                                    f"config's {self.config.reward_transform!r}")
        self.q = np.full((N_STATES, N_ACTIONS), float(self.config.q_init))
        self.visits = np.zeros((N_STATES, N_ACTIONS), dtype=np.int64)
        self.rho = float(self.config.rho_init)
        self.rng = np.random.default_rng(self.config.seed)
        self.iteration = 0
        self._td = env.reset()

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
        """One iteration: select, step the env, update. Returns what the logs record."""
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
        return {"reward": r, "raw_reward": float(out["raw_reward"]), "state": s2, "td_error": float(delta),
                "rho": self.rho}

    @property
    def exploration_rate(self) -> float:
        """Fraction of the 35,937 state-action pairs taken at least once (eq. 4.16, decision 8)."""
        return float((self.visits > 0).sum()) / (N_STATES * N_ACTIONS)

    def final_state(self) -> int:
        """The greedy rollout's last state from the env's start (SPEC's final value)."""
        return greedy_rollout(self.q, self.env.start)[-1]

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly (numpy arrays and plain data)."""
        return {"config": asdict(self.config), "q": self.q.copy(), "visits": self.visits.copy(), "rho": self.rho,
                "rng": self.rng.bit_generator.state, "iteration": self.iteration, "state": self.state}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the config must match)."""
        saved = sd.get("config")
        if isinstance(saved, dict) and "rho_init" not in saved:
            saved = {**saved, "rho_init": 0.0}  # written before rho_init existed, when rho started at 0
        if saved != asdict(self.config):
            raise InvalidInputError("checkpoint was written with another TabularConfig: "
                                    f"{sd.get('config')} != {asdict(self.config)}")
        self.q = np.array(sd["q"], dtype=np.float64).reshape(N_STATES, N_ACTIONS)
        self.visits = np.array(sd["visits"], dtype=np.int64).reshape(N_STATES, N_ACTIONS)
        self.rho = float(sd["rho"])
        self.rng.bit_generator.state = sd["rng"]
        self.iteration = int(sd["iteration"])
        s = int(sd["state"])
        _, raw = self.env.rewards(torch.tensor(s))
        self._td = self.env._observe(torch.tensor(s), raw)
        self._td.set("done", torch.zeros(1, dtype=torch.bool))
        self._td.set("terminated", torch.zeros(1, dtype=torch.bool))

