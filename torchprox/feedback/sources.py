"""Feedback sources: all a learner is given (decisions 18 and 19, docs/decisions.md).

A learner is given a :class:`FeedbackSource` and nothing else: the scenario as the robot observes
it, the robot's own starting model, and per episode the answers (and, for RL, the ch. 4 scalar
reward). :class:`SimulatedFeedback` is live simulated people
(:class:`~torchprox.feedback.people.SimulatedPeople`); :class:`LogFeedback` replays a
:class:`~torchprox.feedback.log.InteractionLog` and holds no model of anyone. Only the oracle
learner calls :meth:`SimulatedFeedback.hidden_truth`, and it is labelled so. The unit of
experience is an interaction: one person approached once, with one answer (decision 18).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from ..errors import InvalidInputError
from ..metrics import reward as eq_4_4
from ..scenarios import Scenario
from ..social import SocialModel
from ..validate import check_choice, check_instance
from .answers import answers_reward
from .log import Interaction, InteractionLog, interaction_at_stop
from .people import SimulatedPeople

__all__ = ["REWARD_SIGNALS", "FeedbackSource", "LogFeedback", "SimulatedFeedback", "StopChooser"]

#: What an RL episode's scalar is made of (decision 24): ``"reward"``, the ch. 4 reward (eq. 4.4,
#: the task planned and scored against that episode's people), or ``"answers"``, the episode's
#: answers alone (:func:`~torchprox.feedback.answers.answers_reward`: +1 comfortable, -1
#: too_close, -0.5 too_far, averaged), which needs no plan and nothing but what people said.
REWARD_SIGNALS = ("reward", "answers")


#: ``stops(people (N, 7)) -> [(stop (x, y), yaw, head (x, y)) or None, ...]``: a learner's choice
#: of where to stop at each person of an episode (None: that person is not approached, as where
#: no stop the robot's body fits in is found).
StopChooser = Callable[[torch.Tensor], Sequence[tuple[tuple[float, float], float, tuple[float, float]] | None]]


@runtime_checkable
class FeedbackSource(Protocol):
    """What a learner is given (module docstring; decision 19).

    Attributes:
        scenario: the task as the robot observes it (room, people, start), or None for a log
            without one.
        base: the robot's own starting model (what it tunes), a copy per learner is its business.
        bound: the largest ch. 4 reward of an episode (``k1 N / eps``), for RL scales.
        log: every interaction so far (:class:`~torchprox.feedback.log.InteractionLog`).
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

    def reward(self, state: int, *, signal: str = "reward") -> float:
        """One RL episode: the task planned with the grid state's means; the people answer at its
        approach poses (logged) and the episode's ch. 4 reward is returned, or with
        ``signal="answers"`` the reward of their answers alone (:data:`REWARD_SIGNALS`)."""
        ...


class SimulatedFeedback:
    """Live simulated people on a scenario (a :class:`FeedbackSource`).

    Args:
        scenario: a ``visit`` or ``approach`` scenario (its people are what the robot observes).
        people: the :class:`SimulatedPeople` (their hidden model, noise and seed).
        base: the robot's starting model (default ``thesis-initial``, float64).
        cache_dir: the noise-free reward cache's folder (:class:`~torchprox.feedback.tuning.FeedbackReward`;
            None: in memory).

    The RL reward of a state is eq. 4.4 on the task planned with the state's means (the grid
    planner, as :class:`~torchprox.feedback.tuning.FeedbackReward`), scored against the people of that
    episode: noise-free, the cached deterministic value (the thesis' protocol); with noise, the
    same plan scored against the trial's scaled boundaries (:func:`~torchprox.planning.tasks.score_plan`).
    With ``signal="answers"`` nothing is planned: the episode's scalar is its answers' reward
    (:func:`~torchprox.feedback.answers.answers_reward`), and the people draw the same trials as
    they would for eq. 4.4, so both signals of one seed meet the same people.
    """

    def __init__(self, scenario: Scenario | None = None, people: SimulatedPeople | None = None, *,
                 base: SocialModel | None = None, cache_dir=None) -> None:
        from ..scenarios import builtin_scenario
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

    # the experimenter's side (the learn loop), never a learner's ---------------------------
    @property
    def experimenter(self):
        """The noise-free :class:`~torchprox.feedback.tuning.FeedbackReward` of the same people: the
        experimenter's measurements with the hidden model (learning curves, tables), not a
        learner's input."""
        return self._reward

    def hidden_truth(self) -> SocialModel:
        """The people's hidden model. Only the ``oracle`` learner calls this: a white-box upper
        bound, impossible with real people (decision 19)."""
        return self._reward.truth

    # what a learner may ask ---------------------------------------------------------------
    @property
    def bound(self) -> float:
        return self._reward.bound

    @property
    def interactions(self) -> int:
        """Interactions so far (decision 18)."""
        return len(self.log)

    def episode(self, stops: StopChooser) -> list[Interaction]:
        """Everyone approached once at ``stops``' choice (None leaves a person out); a stop where
        the robot's body does not fit (a lethal cell of :func:`~torchprox.planning.tasks.lethal_cells`:
        an obstacle or a wall within the footprint's radius, or outside the room) is refused with an
        :class:`~torchprox.errors.InvalidInputError` naming it (decision 16)."""
        from ..planning.objective import cell_of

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
                    f"{'' if not bool(inside) else ' the footprint radius'}; decision 16)")
        kept = [i for i, c in enumerate(chosen) if c is not None]
        if not kept:
            self._commit([])
            return []
        heads = torch.tensor([chosen[i][2] for i in kept], dtype=torch.float64)  # type: ignore[index]
        answers = self.people.answer(people[kept], heads)
        rows = [interaction_at_stop(self._episode, f"person{i}", people[i], chosen[i][0], chosen[i][1],  # type: ignore[index]
                             chosen[i][2], a) for i, a in zip(kept, answers, strict=False)]  # type: ignore[index]
        self._commit(rows)
        return rows

    def lethal(self) -> np.ndarray:
        """(H, W) bool cells of the scenario's grid where the robot's base cannot stand (walls and
        obstacles inflated by its footprint: what the robot's own map tells it, not feedback)."""
        from ..planning.tasks import lethal_cells

        return lethal_cells(self.scenario, self.robot)

    def reward(self, state: int, *, signal: str = "reward") -> float:
        from ..planning.tasks import approach_stops, score_reward_terms
        from .tuning import check_state, means_of

        s = check_state(state)
        check_choice("signal", signal, REWARD_SIGNALS)
        people = self.scenario.people.to(torch.float64)
        if s not in self._stops:  # the approach poses depend on the state only
            self._stops[s] = approach_stops(self.scenario, self._reward.model_with(means_of(s)), robot=self.robot)
        stops = self._stops[s]
        if signal == "answers":  # no plan: the answers at the approach poses are the whole signal
            scales = np.ones(people.shape[0]) if self.people.noise.free else self.people.trial_scales(people.shape[0])
            r = None
        elif self.people.noise.free:
            r = self._reward(s).reward
            scales = np.ones(people.shape[0])
        else:
            outcome, legs = self._reward.plan(s)
            scales = self.people.trial_scales(people.shape[0])
            r = 0.0
            if outcome.success:  # the plan scored against the day's boundaries (score_plan's ID, UD, dL)
                day = self._reward.truth.with_spread_scale(scales, share_parameters=True)
                id_, ud, dl = score_reward_terms(outcome, legs, self.scenario, day, robot=self.robot,
                                                 cost_weight=self._reward.cost_weight)
                r = float(eq_4_4(id_, ud, dl, **self._reward.weights))
        rows = []
        if stops:
            idx = [p for p, _, _, _ in stops]
            heads = torch.tensor(np.stack([h for _, _, _, h in stops]), dtype=torch.float64)
            answers = self.people.answer(people[idx], heads, scales[idx])
            rows = [interaction_at_stop(self._episode, f"person{p}", people[p], xy, yaw, h, a, reward=r, robot_state=s)
                    for (p, xy, yaw, h), a in zip(stops, answers, strict=False)]
        self._commit(rows)
        return answers_reward([row.answer for row in rows]) if r is None else r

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
    """A recorded :class:`~torchprox.feedback.log.InteractionLog` replayed as a source: it holds
    no model of anyone (a :class:`FeedbackSource`).

    :meth:`episode` returns the log's episodes in order, whatever stops the learner would choose
    (the robot stopped where the log says); :meth:`reward` returns, for a state, the next unread
    episode recorded at that ``robot_state`` (an RL run replayed): its recorded reward, or with
    ``signal="answers"`` the reward of its answers; it refuses a state the log has no further
    episode of.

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
        from ..metrics import REWARD_EPS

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

    def reward(self, state: int, *, signal: str = "reward") -> float:
        from .tuning import check_state

        s = check_state(state)
        check_choice("signal", signal, REWARD_SIGNALS)
        k = self._used.get(s, 0)
        eps = self._by_state.get(s, [])
        if k >= len(eps):
            raise InvalidInputError(f"the log holds no further episode at robot_state {s} ({len(eps)} recorded)")
        self._used[s] = k + 1
        self.log.extend(eps[k])
        if signal == "answers":
            return answers_reward([row.answer for row in eps[k]])
        reward = eps[k][0].reward
        if reward is None:
            raise InvalidInputError(f"the log's episode {eps[k][0].episode} at robot_state {s} has no reward")
        return float(reward)

