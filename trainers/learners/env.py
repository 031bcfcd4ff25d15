"""The tuning problem of thesis §4.1 as a TorchRL environment: :class:`TuningEnv`.

State, actions and reward are :mod:`torchprox.feedback.tuning`'s: the three relationship means on the
grid of decision 8 (1,331 states), 27 actions moving each mean by -0.1, 0 or +0.1 (a mean
pushed past a bound stays there, decision 13), and the reward of eq. 4.4 / decision 9 of one
episode with the people on the new means, ``R(s_{t+1})``, from a feedback source
(:class:`~torchprox.feedback.SimulatedFeedback`: the people answer at the task's approach poses and
the episode is scored against that episode's noisy boundaries, decision 17; noise-free, the
thesis' deterministic value, memoised per state in the source's
:class:`~torchprox.feedback.tuning.FeedbackReward`, which the env never sees). Each step is one episode,
N interactions on an N-person task (decision 18).

The task has no terminal state (the thesis calls it continuing, §4.2.2): ``done`` and
``terminated`` are always False; wrap the env in :class:`torchrl.envs.StepCounter` to cut it
into episodes. ``reset`` puts the means back to the start state (default ``thesis-initial``'s
(0, 0.5, 1), :data:`torchprox.feedback.tuning.INITIAL_MEANS`).

Reward scale (decision 9 lets RL learners normalise the reward; say how)
    R ranges over 0 .. ``k1 N / eps`` for N people (the source's ``bound``): on the default
    learning scenario, noise-free, a median of 4.5 over all states, a few hundred at the
    runners-up and 2,942 at the truth, where the deterministic grid planner makes ``dL`` exactly 0
    (``experiments/reward_landscape.py``; an artefact that the default noise removes,
    docs/learning.md), with a bound of 5,000. The env's
    ``reward`` is, by ``reward_transform``:

    - ``"bound"`` (default): ``R / bound``, in [0, 1]. A linear scale: the value of reaching the
      truth keeps its true weight against the floor around it (docs/learning.md §4.4-§4.5 measure
      the alternatives; the scale matters most for R-learning and small learning rates).
    - ``"log1p"``: ``log1p(R)``, in [0, 8] here. Increasing, so the best state stays the best, but
      it flattens the spike to 3x its neighbours, and discounted values then favour nearer, lower
      states.
    - ``"raw"``: R itself.

    ``R = 0`` (a failed plan) maps to 0 under each. The untransformed value is in the
    ``"raw_reward"`` entry.

Signal (decision 24)
    ``signal="reward"`` (default) is the above; ``signal="answers"`` pays each step the reward of
    the episode's answers alone (:func:`torchprox.feedback.answers_reward`: +1 comfortable, -1
    too_close, -0.5 too_far, averaged over the people; no plan is made), whose bound is 1, so
    ``"bound"`` leaves it as it is; ``"log1p"`` is refused (the value reaches -1).

Keys of a step: ``"state"`` (int64, the state index, for tabular learners and one-hot
networks), ``"observation"`` (float32 (3,), the means, for the networks), ``"action"`` (int64
in [0, 27)), ``"reward"`` (float32 (1,)), ``"raw_reward"`` (float64 (1,)), ``"done"``,
``"terminated"``. Batched: ``batch_size=(B,)`` gives B independent copies stepping together.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from torchprox.errors import InvalidInputError
from torchprox.feedback import REWARD_SIGNALS, FeedbackSource
from torchprox.feedback.participants import ApproachFeedback
from torchprox.feedback.tuning import (
    INITIAL_MEANS,
    N_ACTIONS,
    N_STATES,
    FeedbackReward,
    is_ordered,
    means_of,
    state_of,
    step,
)
from torchprox.validate import check_choice, is_int
from trainers.learners.base import StepAbandoned
from trainers.learners.config import REWARD_TRANSFORMS

__all__ = ["REWARD_TRANSFORMS", "STATE_MEANS", "StepAbandoned", "TuningEnv", "transition_table"]


def transition_table() -> torch.Tensor:
    """(1331, 27) int64: ``step(s, a)`` for every state and action."""
    return torch.tensor([[step(s, a) for a in range(N_ACTIONS)] for s in range(N_STATES)], dtype=torch.int64)


#: (1331, 3) float32: the relationship means of every state (the networks' ``"means"`` input).
STATE_MEANS = torch.tensor(np.stack([means_of(s) for s in range(N_STATES)]), dtype=torch.float32)


class TuningEnv(EnvBase):
    """Thesis §4.1's MF-tuning problem (module docstring).

    Args:
        reward: a feedback source (:class:`~torchprox.feedback.FeedbackSource`:
            :class:`~torchprox.feedback.SimulatedFeedback`, live simulated people, each reward one
            episode with them and its answers logged, noise-free the thesis' deterministic
            protocol; or :class:`~torchprox.feedback.LogFeedback`, a log replayed), or a
            participant's :class:`~torchprox.feedback.participants.ApproachFeedback` (the approach study,
            §5.2, memoised per state). A :class:`~torchprox.feedback.tuning.FeedbackReward` is refused: it
            holds the hidden model (decision 19). A source's reset costs no episode: its
            ``raw_reward`` is 0.
        start: start state index, or means on the grid (default (0, 0.5, 1),
            :data:`torchprox.feedback.tuning.INITIAL_MEANS`).
        reward_transform: ``"bound"`` (default), ``"log1p"`` or ``"raw"`` (module docstring).
        signal: ``"reward"`` (default; eq. 4.4) or ``"answers"`` (the episode's answers; module
            docstring). A participant's :class:`~torchprox.feedback.participants.ApproachFeedback`
            takes ``"reward"`` only (its reward already is its answer's, +1/-1).
        batch_size: ``()`` or ``(B,)``.
        device: where the tensordicts live (the reward itself is computed on the CPU).

    The env itself draws nothing: :meth:`set_seed` has nothing to seed (the people's noise is
    seeded in their :class:`~torchprox.feedback.SimulatedPeople`).

    :attr:`should_stop` (default None) is a callable asked before every step: when it returns
    True the step raises :class:`~trainers.learners.base.StepAbandoned` instead of asking the people, so that a signal
    stops a long batch within one episode with them rather than at the end of the batch.
    """

    should_stop: Any = None

    def __init__(self, reward: FeedbackSource | ApproachFeedback, *, start=INITIAL_MEANS,
                 reward_transform: str = "bound", signal: str = "reward", batch_size=(), device=None) -> None:
        if isinstance(reward, FeedbackReward):
            raise InvalidInputError("a FeedbackReward holds the people's hidden model, which no learner may see "
                                    "(decision 19): give the env a feedback source, "
                                    "torchprox.feedback.SimulatedFeedback (noise=NOISE_FREE for the thesis' "
                                    "deterministic protocol) or LogFeedback")
        if not isinstance(reward, (FeedbackSource, ApproachFeedback)):
            raise InvalidInputError(f"reward must be a feedback source (torchprox.feedback.SimulatedFeedback or "
                                    f"LogFeedback) or a torchprox.feedback.participants.ApproachFeedback, got "
                                    f"{type(reward).__name__}")
        #: whether rewards are a function of the state (memoised), or a new episode per call
        self.memoised = isinstance(reward, ApproachFeedback)
        check_choice("reward_transform", reward_transform, REWARD_TRANSFORMS)
        check_choice("signal", signal, REWARD_SIGNALS)
        if signal == "answers" and self.memoised:
            raise InvalidInputError("a participant's ApproachFeedback already rewards the answer (+1/-1): give it "
                                    "signal='reward'")
        if signal == "answers" and reward_transform == "log1p":
            raise InvalidInputError("the 'log1p' reward scale is undefined for signal='answers' (its reward "
                                    "reaches -1): use reward_transform='bound' or 'raw'")
        self.signal = signal
        batch_size = torch.Size(batch_size)
        if len(batch_size) > 1:
            raise InvalidInputError(f"batch_size must be () or (B,), got {tuple(batch_size)}")
        super().__init__(device=device, batch_size=batch_size)
        self.reward_fn = reward
        self.start = int(start) if is_int(start) else state_of(start)
        if not 0 <= self.start < N_STATES:
            raise InvalidInputError(f"start must be a state in [0, {N_STATES}), got {start!r}")
        if not is_ordered(self.start):
            raise InvalidInputError(f"start means {means_of(self.start).tolist()} are crossed: the learners move "
                                    "only among ordered means, mu_Fam <= mu_Acq <= mu_Str (decision 21)")
        if reward_transform == "bound" and signal == "reward" and not reward.bound > 0:
            raise InvalidInputError(f"the 'bound' reward scale needs a positive FeedbackReward.bound (k1 N / eps), "
                                    f"got {reward.bound!r}: use reward_transform='raw' or 'log1p'")
        self.reward_transform = reward_transform
        self._next = transition_table()
        shape = batch_size
        self.observation_spec = Composite(
            state=Categorical(N_STATES, shape=shape, dtype=torch.int64),
            observation=Unbounded(shape=(*shape, 3), dtype=torch.float32),
            raw_reward=Unbounded(shape=(*shape, 1), dtype=torch.float64),
            shape=shape,
        )
        self.action_spec = Categorical(N_ACTIONS, shape=shape, dtype=torch.int64)
        self.reward_spec = Unbounded(shape=(*shape, 1), dtype=torch.float32)

    def rewards(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(transformed, raw) rewards of a tensor of states (any shape), from the shared memo."""
        flat = states.reshape(-1).tolist()
        fn: Any = self.reward_fn
        if self.memoised:
            values = [fn(int(s)).reward for s in flat]
        else:  # a feedback source: each call is one episode with the people
            kwargs = {} if self.signal == "reward" else {"signal": self.signal}  # sources written before signals
            values = [fn.reward(int(s), **kwargs) for s in flat]
        raw = torch.tensor(values, dtype=torch.float64).reshape(states.shape)
        if self.reward_transform == "bound":
            shaped = raw / (1.0 if self.signal == "answers" else self.reward_fn.bound)
        elif self.reward_transform == "log1p":
            shaped = torch.log1p(raw)
        else:
            shaped = raw
        return shaped.to(torch.float32), raw

    def observe(self, states: torch.Tensor, raw: torch.Tensor) -> TensorDict:
        """The observation of ``states`` (int64, the env's batch shape) with raw rewards ``raw``:
        ``"state"``, ``"observation"`` (the means) and ``"raw_reward"``."""
        return TensorDict({"state": states.to(self.device), "observation": STATE_MEANS[states].to(self.device),
                           "raw_reward": raw[..., None].to(self.device)}, batch_size=self.batch_size,
                          device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        states = torch.full(self.batch_size, self.start, dtype=torch.int64)
        if tensordict is not None and "_reset" in tensordict and "state" in tensordict:
            keep = ~tensordict["_reset"].reshape(self.batch_size).cpu()
            states = torch.where(keep, tensordict["state"].reshape(self.batch_size).cpu(), states)
        raw = self.rewards(states)[1] if self.memoised else torch.zeros(states.shape, dtype=torch.float64)
        out = self.observe(states, raw)
        out.set("done", torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device))
        out.set("terminated", torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device))
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.should_stop is not None and self.should_stop():
            raise StepAbandoned()
        states = tensordict["state"].reshape(self.batch_size).cpu()
        action = tensordict["action"].reshape(self.batch_size).cpu().long()
        if bool(((action < 0) | (action >= N_ACTIONS)).any()):
            raise InvalidInputError(f"action must lie in [0, {N_ACTIONS}), got {action.tolist()}")
        nxt = self._next[states, action]
        shaped, raw = self.rewards(nxt)
        out = self.observe(nxt, raw)
        out.set("reward", shaped[..., None].to(self.device))
        out.set("done", torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device))
        out.set("terminated", torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device))
        return out

    def _set_seed(self, seed: int | None) -> None:  # deterministic: nothing to seed
        return None

