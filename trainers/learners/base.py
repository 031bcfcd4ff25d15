"""The learner protocol and the registry of learners: :class:`Learner`, :data:`LEARNERS`.

Every learner is a class built the same way, ``cls(problem, config)``: ``problem`` is what it learns
from, a feedback source (:class:`~torchprox.feedback.FeedbackSource`: live simulated people or a
log replayed, never the people's hidden model, decision 19), or one participant's
:class:`~torchprox.feedback.participants.ApproachFeedback` in the approach study, and ``config`` an instance of
its ``Config`` dataclass (:mod:`trainers.learners.config`). ``torchprox learn``, ``torchprox compare``,
``torchprox approach``, the CLI's choices and the experiments all read :data:`LEARNERS`; adding a
learner is one class and one entry there (docs/learning.md, "Adding a learner").

:data:`LEARNERS` imports a learner's module only when the learner is looked up (``LEARNERS["q"]``),
so that listing the names (``list(LEARNERS)``, ``torchprox --help``) loads no TorchRL;
:func:`config_class` gives a learner's settings without importing it either.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from torchprox.errors import InvalidInputError, MissingExtraError
from torchprox.feedback.tuning import N_ACTIONS, N_STATES, STAY, check_state, step
from torchprox.social import SocialModel
from trainers.learners.config import (
    ACConfig,
    DQNConfig,
    GradientConfig,
    OracleConfig,
    SurrogateConfig,
    TabularConfig,
)

__all__ = ["FIXED_FIELDS", "LEARNERS", "ONLINE_LEARNERS", "READS_HIDDEN_MODEL", "Learner", "StepAbandoned",
           "build_learner", "config_class", "greedy_rollout", "settable_fields"]


class StepAbandoned(BaseException):
    """Raised by :meth:`~trainers.learners.env.TuningEnv.step` when its ``should_stop`` says so,
    before the step asks the people anything: the batch being collected is abandoned (a
    BaseException, so that nothing on the way swallows it). The learner that was collecting is
    left as it was before its ``step()``; the caller puts the feedback source and torch's
    generator back and resumes from a checkpoint (``torchprox learn`` does, on SIGINT or
    SIGTERM)."""


@runtime_checkable
class Learner(Protocol):
    """What every learner implements (one iteration is one reward evaluation or optimiser step).

    Class attributes:
        Config: the settings dataclass, built as ``Config(seed=..., **options)`` by
            :meth:`configure`.
        uses_reward_cache: whether it evaluates the reward at grid states, which the run then
            memoises on disk (the RL learners), or not (the gradient learner).

    Attributes:
        config: its ``Config``.
        iteration: iterations taken so far.
        done: whether it stopped by its own rule (convergence; always False for the RL learners).
        batch: iterations per :meth:`step` (1, or an episode's frames for DQN and actor-critic).
        model: its current answer, a :class:`~torchprox.social.SocialModel`: for the RL learners
            the model at the end of their greedy rollout (final value).
        exploration_rate: the fraction of state-action pairs tried (eq. 4.16), or None.
        grid_state: the state index (:mod:`torchprox.feedback.tuning`) of ``model`` when it lies on the
            grid of relationship means, else None: the run then reads its reward from the memo.
        walk_state: the state the learner's exploring walk stands on (the RL learners; its
            reward is logged as ``*/visited``, and in the approach study it is the approach made),
            else None.
    """

    Config: ClassVar[type]
    uses_reward_cache: ClassVar[bool]
    config: Any
    iteration: int

    def __init__(self, problem: Any, config: Any) -> None: ...

    @classmethod
    def configure(cls, seed: int, options: Mapping[str, Any]) -> Any:
        """The ``Config`` of a run with ``seed`` and the settings ``options`` (field -> value)."""
        ...

    @classmethod
    def online(cls, feedback: Any, *, trials: int, seed: int) -> Learner:
        """This learner set to learn online from one participant's ``feedback``
        (:class:`~torchprox.feedback.participants.ApproachFeedback`; the approach study): one step is one
        approach. A learner whose :attr:`walk_state` is None has an ``approach()`` method giving
        the :class:`~torchprox.feedback.participants.ApproachRecord` of the approach it makes next."""
        ...

    @classmethod
    def default_iterations(cls, config: Any) -> int:
        """The iterations of a run that does not say how many."""
        ...

    @classmethod
    def planned(cls, config: Any, iterations: int | None) -> int:
        """The iterations a run asked for ``iterations`` (None: the learner's default) takes at most."""
        ...

    @property
    def done(self) -> bool: ...

    @property
    def batch(self) -> int: ...

    @property
    def model(self) -> SocialModel: ...

    @property
    def exploration_rate(self) -> float | None: ...

    @property
    def grid_state(self) -> int | None: ...

    @property
    def walk_state(self) -> int | None: ...

    def step(self) -> dict[str, float]:
        """One step (``batch`` iterations); returns what it saw and did, under TensorBoard tags
        (``loss/...``, ``exploration/...``, ``reward/env``)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly (tensors, numpy arrays and plain data)."""
        ...

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the config must match)."""
        ...


#: Fields of a learner's ``Config`` that a run sets itself (``seed``) or that the learner fixes
#: (the tabular ``algorithm``, the RL learners' reward ``signal``): not settable with ``--set``.
FIXED_FIELDS = ("seed", "algorithm", "signal")

# name -> (the class, as "module:attribute", imported on first use; its Config)
_ENTRIES: dict[str, tuple[str, type]] = {
    "q": ("trainers.learners.tabular:QLearner", TabularConfig),
    "r": ("trainers.learners.tabular:RLearner", TabularConfig),
    "dqn": ("trainers.learners.deep:DQNLearner", DQNConfig),
    "ac": ("trainers.learners.deep:ACLearner", ACConfig),
    "gradient": ("trainers.learners.gradient:GradientLearner", GradientConfig),
    # the two cells that set method apart from signal (decision 24): RL paid by the answers,
    # gradient ascent on a surrogate of the episode reward
    "q-answers": ("trainers.learners.tabular:QAnswersLearner", TabularConfig),
    "dqn-answers": ("trainers.learners.deep:DQNAnswersLearner", DQNConfig),
    "gradient-reward": ("trainers.learners.surrogate:SurrogateLearner", SurrogateConfig),
    # reads the hidden model: a white-box upper bound, impossible with real people (decision 19)
    "oracle": ("trainers.learners.oracle:OracleLearner", OracleConfig),
}


class _Registry(Mapping[str, "type[Learner]"]):
    """name -> learner class, importing a learner's module when it is first looked up."""

    def __init__(self, entries: dict[str, tuple[str, type]]) -> None:
        self._entries = entries

    def __getitem__(self, name: str) -> type[Learner]:
        if name not in self._entries:
            raise InvalidInputError(f"unknown learner {name!r}; known learners: {', '.join(self._entries)}")
        module, attribute = self._entries[name][0].split(":")
        try:
            imported = importlib.import_module(module)
        except ImportError as e:  # TorchRL or tensordict missing: say which extra brings them
            missing = (e.name or "").split(".")[0]
            if missing not in ("torchrl", "tensordict"):
                raise
            raise MissingExtraError(f"the {name!r} learner needs the optional package {missing!r}, which is not "
                                    "installed: pip install 'torchprox[learn]' (or 'torchprox[all]')") from e
        cls: type[Learner] = getattr(imported, attribute)
        return cls

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __repr__(self) -> str:
        return f"LEARNERS({', '.join(self._entries)})"


#: Every learner by name: ``q``, ``r`` (tabular Q- and R-learning, Algorithms 4-5), ``dqn``,
#: ``ac`` (TorchRL's DQN and actor-critic, Algorithms 7, 6), ``gradient`` (the answers' likelihood
#: descended through the differentiable model), ``q-answers``, ``dqn-answers`` (Q-learning and DQN
#: paid by the answers instead of eq. 4.4), ``gradient-reward`` (gradient ascent on a surrogate of
#: the episode reward) and ``oracle`` (reads the hidden model).
LEARNERS: Mapping[str, type[Learner]] = _Registry(_ENTRIES)
#: The learners that read the people's hidden model (white-box upper bounds, impossible with real
#: people; decision 19): labelled so in every table, help text and doc, and left out where
#: only the people's answers exist (a log, the approach study).
READS_HIDDEN_MODEL = ("oracle",)
#: The learners with an approach-study form (``online``, thesis §5.2: one participant, one approach
#: per step): all but the oracle (it asks nobody) and the two that set method apart from signal
#: (a participant's RL reward already is their answer; the surrogate is set against eq. 4.4).
ONLINE_LEARNERS = ("q", "r", "dqn", "ac", "gradient")


def config_class(name: str) -> type:
    """The ``Config`` dataclass of learner ``name`` (without importing the learner)."""
    if name not in _ENTRIES:
        raise InvalidInputError(f"unknown learner {name!r}; known learners: {', '.join(_ENTRIES)}")
    return _ENTRIES[name][1]


def settable_fields(name: str) -> list[str]:
    """The ``Config`` fields of learner ``name`` that ``options`` (``--set``) may set."""
    import dataclasses

    return [f.name for f in dataclasses.fields(config_class(name)) if f.name not in FIXED_FIELDS]


def build_learner(name: str, problem: Any, *, seed: int = 0, options: Mapping[str, Any] | None = None) -> Learner:
    """Learner ``name`` on ``problem`` with ``seed`` and the settings ``options`` (field -> value).

    Raises:
        InvalidInputError: an unknown learner, an unknown setting (the message lists the valid
            ones) or a bad value.
    """
    options = dict(options or {})
    valid = settable_fields(name)
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise InvalidInputError(f"unknown setting{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} for "
                                f"--trainer {name} ({config_class(name).__name__}); valid: {', '.join(valid)}")
    cls = LEARNERS[name]
    return cls(problem, cls.configure(seed, options))


def greedy_rollout(q_values: np.ndarray, start: int, *, max_steps: int = 50) -> list[int]:
    """States visited by the greedy policy of ``q_values`` (1331, 27) from ``start``: at most
    ``max_steps`` steps, stopping when the greedy action is :data:`STAY` or a state repeats
    (the "final value" of a tabular run). Returns the states, ``start`` first; the last is the final value.
    Where :data:`STAY` ties with the best action (an unvisited row of a table that starts flat)
    the rollout stops: staying is the choice that claims nothing (``argmax`` alone would pick
    action 0, all three means down, on every flat row); other ties go to the lowest index."""
    q = np.asarray(q_values, dtype=np.float64)
    if q.shape != (N_STATES, N_ACTIONS):
        raise InvalidInputError(f"q_values must have shape ({N_STATES}, {N_ACTIONS}), got {q.shape}")
    states = [check_state(start)]
    for _ in range(max_steps):
        row = q[states[-1]]
        a = int(np.argmax(row))
        if a == STAY or row[STAY] == row[a]:
            break
        nxt = step(states[-1], a)
        if nxt in states:
            break
        states.append(nxt)
    return states
