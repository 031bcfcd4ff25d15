"""The gradient learner: the FIS fitted to people's answers by maximum likelihood, plain torch.

It sees only what a robot with real people would (decision 19): the people as it observes
them, where it stopped, and their answers. One *iteration* is one episode: the robot approaches
every person of the scenario once (N interactions, decision 18), stopping where its current
model puts the normalised distance :attr:`~trainers.learners.config.GradientConfig.probe_z` (default 3, the
interaction boundary B_i) at the configured bearing (default the sides of the front cone, where
the lateral spread acts); the people answer; the learner then refits its model to every answer so
far (:func:`torchprox.feedback.fit_answers`: an ordinal probit model of the answer given the
predicted normalised distance, differentiated through :class:`~torchprox.social.SocialModel`), from
the better of its last fit and the best point of a coarse grid of means
(:func:`torchprox.feedback.search_means`, after the first episode and every fifth). With
``parameters="all"`` every FIS parameter is fitted, with a Gaussian prior toward the initial model.

Where it stops is its *design* (:attr:`~trainers.learners.config.GradientConfig.design`):
``"boundary"`` (above), ``"random"`` (uniform over the front cone and
:data:`~torchprox.feedback.posterior.DESIGN_DISTANCES_M`)
or ``"informative"``: before each episode the grid posterior of the three means given every answer
so far (:func:`torchprox.feedback.means_posterior`; the prior before the first), and at each
person, of the stops on a grid of :data:`~torchprox.feedback.posterior.DESIGN_BEARINGS` x
:data:`~torchprox.feedback.posterior.DESIGN_DISTANCES` where the
robot's body fits, the one whose answer has the largest mutual information with the means
(:func:`torchprox.feedback.posterior.rank_stops`, over draws of the posterior) among
those whose predicted probability of ``too_close`` is at most ``max_too_close``; where no stop
is predicted safe, the one predicted safest. ``"staircase"`` is the survey's design
(:func:`torchprox.feedback.survey`): each person keeps one bearing and a staircase on the head
distance across the episodes.

It counts what learning cost people: :attr:`GradientLearner.too_close` answers it caused. On a
:class:`~torchprox.feedback.LogFeedback` it refits to the log's episodes in order (it cannot choose
where a recorded robot stopped): the same learner, offline.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any, ClassVar

import numpy as np
import torch

from torchprox.errors import InvalidInputError
from torchprox.feedback import (
    POPULATION,
    FeedbackSource,
    LogFeedback,
    SimulatedFeedback,
    fit_answers,
    search_means,
    stop_for,
    survey_bearing,
    survey_step,
)
from torchprox.feedback.answers import stop_at_distance
from torchprox.feedback.log import Interaction, InteractionLog
from torchprox.feedback.participants import ApproachFeedback
from torchprox.feedback.posterior import (
    DESIGN_BEARINGS,
    DESIGN_DISTANCES,
    DESIGN_DISTANCES_M,
    means_posterior,
    means_prior,
    rank_stops,
)
from torchprox.feedback.tuning import RELATIONSHIP_TERMS
from torchprox.planning.objective import cell_of
from torchprox.planning.tasks import FRONT_CONE, lethal_cells
from torchprox.social import SocialModel
from torchprox.validate import check_instance
from trainers.learners.config import PARAMETER_SETS, GradientConfig

__all__ = ["PARAMETER_SETS", "GradientConfig", "GradientLearner"]

#: Episodes between two global searches of the means (the first refit searches too).
SEARCH_EVERY = 5


class GradientLearner:
    """Maximum likelihood of the answers (module docstring); a :class:`~trainers.learners.base.Learner`.

    Args:
        problem: a feedback source (:class:`~torchprox.feedback.SimulatedFeedback`, live simulated
            people, or :class:`~torchprox.feedback.LogFeedback`, a log replayed): its ``base``
            model is copied and tuned; its ``scenario`` gives the people and the robot's start.
        config: a :class:`~trainers.learners.config.GradientConfig`.
    """

    Config: ClassVar[type] = GradientConfig
    uses_reward_cache: ClassVar[bool] = False
    grid_state = None  # the means move continuously
    walk_state = None
    exploration_rate = None
    batch = 1

    def __init__(self, problem: FeedbackSource, config: GradientConfig | None = None) -> None:
        check_instance("problem", problem, (SimulatedFeedback, LogFeedback),
                       "a feedback source (torchprox.feedback.SimulatedFeedback or LogFeedback)")
        self.config = GradientConfig() if config is None else config
        check_instance("config", self.config, GradientConfig)
        self.problem = problem
        self.initial = copy.deepcopy(problem.base)
        self.model = copy.deepcopy(problem.base)
        self.rng = np.random.default_rng(self.config.seed)
        self.data = InteractionLog()
        self.iteration = 0
        self.nll = math.nan
        self._robot = getattr(problem, "robot", None)
        head = (0.0, 0.0) if self._robot is None else \
            self._robot.head_floor_position(torch.zeros(3, dtype=torch.float64)).tolist()
        self._head_offset = (float(head[0]), float(head[1]))
        self._side = 1.0
        self._stairs: dict[int, list[float]] = {}  # staircase: person -> [bearing rad, head distance m, step m, last]
        self._asked: list[int] = []  # the people given a stop in the episode under way
        #: ``informative``: per person of the last episode's stops, the candidates (``candidates``,
        #: ``safe``: how many were predicted within the bound) and the chosen stop's predicted
        #: ``p_too_close`` and ``information`` (nats), beside the best safe and the best of all.
        self.design_record: list[dict[str, float]] = []

    @classmethod
    def configure(cls, seed: int, options: Mapping[str, Any]) -> GradientConfig:
        """``GradientConfig(seed=seed, **options)``."""
        return GradientConfig(seed=seed, **options)

    @classmethod
    def default_iterations(cls, config: GradientConfig) -> int:
        """``max_iterations`` episodes (20: 100 interactions on the five-person default scenario)."""
        return config.max_iterations

    @classmethod
    def planned(cls, config: GradientConfig, iterations: int | None) -> int:
        """At most ``iterations`` and ``max_iterations`` episodes."""
        return min(iterations or config.max_iterations, config.max_iterations)

    @classmethod
    def online(cls, feedback: ApproachFeedback, *, trials: int, seed: int):
        """The gradient learner of the approach study, on one participant's answers
        (:class:`trainers.learners.approach.ApproachGradient`)."""
        from trainers.learners.approach import ApproachGradient

        return ApproachGradient(feedback)

    @property
    def done(self) -> bool:
        """Whether it has run its ``max_iterations`` episodes."""
        return self.iteration >= self.config.max_iterations

    @property
    def too_close(self) -> int:
        """``too_close`` answers in the episodes it ran: the discomfort learning cost."""
        return self.data.count("too_close")

    @property
    def interactions(self) -> int:
        """Interactions (answers) it has learned from."""
        return len(self.data)

    # ------------------------------------------------------------------------------ stops
    def _bearing(self, person: torch.Tensor) -> float:
        mode = self.config.probe_bearing
        if mode == "sides":
            self._side = -self._side
            return self._side * FRONT_CONE
        if mode == "uniform":
            return float(self.rng.uniform(-FRONT_CONE, FRONT_CONE))
        scenario = self.problem.scenario
        start = (0.0, 0.0) if scenario is None else scenario.start
        phi = math.atan2(start[1] - float(person[1]), start[0] - float(person[0])) - float(person[4])
        phi = math.remainder(phi, 2 * math.pi)
        return max(-FRONT_CONE, min(FRONT_CONE, phi))

    def stops(self, people: torch.Tensor):
        """One stop per person of ``people`` (N, 7) by the configured design (module docstring);
        ``[(stop xy m, yaw rad, head xy m) or None, ...]``, None where no stop fits. ``boundary``:
        at normalised distance ``probe_z`` under the current model, along :meth:`_bearing`'s
        bearing where the robot's body fits there, else the first bearing of
        :meth:`_fitting_stop`'s order where it does."""
        design = self.config.design
        if design == "random":
            chosen = [self._random_stop(people[i]) for i in range(people.shape[0])]
        elif design == "informative":
            chosen = self._informative_stops(people)
        elif design == "staircase":
            chosen = [self._staircase_stop(i, people[i]) for i in range(people.shape[0])]
        else:
            chosen = [self._fitting_stop(people[i], self._bearing(people[i])) for i in range(people.shape[0])]
        self._asked = [i for i, c in enumerate(chosen) if c is not None]
        return chosen

    def _staircase_stop(self, i: int, person: torch.Tensor):
        """Person ``i``'s next stop on their staircase (its bearing drawn at the first, the survey's
        start and step), the mirror bearing where the body does not fit there, else None."""
        if i not in self._stairs:
            self._stairs[i] = [survey_bearing(self.rng), POPULATION["survey_start_m"], POPULATION["survey_step_m"], 0.0]
        bearing, d = self._stairs[i][0], self._stairs[i][1]
        for b in (bearing, -bearing):
            stop = stop_at_distance(person, b, d, head_offset=self._head_offset)
            if self._fits(stop):
                return stop
        return None

    def _fits(self, stop) -> bool:
        """Whether the base of ``stop`` stands in a free cell of the scenario's map (always, without one)."""
        lethal = self._lethal_map()
        if lethal is None:
            return True
        grid = self.problem.scenario.grid()  # type: ignore[union-attr]
        row, col, inside = cell_of(np.asarray(stop[0], dtype=np.float64), grid)
        return bool(inside) and not lethal[row, col]

    def _random_stop(self, person: torch.Tensor, tries: int = 50):
        """A stop at a bearing uniform over the front cone and a head distance uniform over
        :data:`~torchprox.feedback.posterior.DESIGN_DISTANCES_M`, drawn again (up to ``tries``
        times) where the body does not fit."""
        lo, hi = DESIGN_DISTANCES_M
        for _ in range(tries):
            b, d = float(self.rng.uniform(-FRONT_CONE, FRONT_CONE)), float(self.rng.uniform(lo, hi))
            stop = stop_at_distance(person, b, d, head_offset=self._head_offset)
            if self._fits(stop):
                return stop
        return None

    def design_posterior(self):
        """The grid posterior of the means given every answer so far (the prior before the first),
        ``design_cells`` a side: what the ``informative`` design chooses by."""
        c = self.config
        if not len(self.data):
            return means_prior(c.design_cells)
        return means_posterior(self.model, self.data, cells=c.design_cells, sd=c.answer_sd, lapse=c.lapse)

    def _informative_stops(self, people: torch.Tensor):
        c = self.config
        draws = self.design_posterior().sample(c.design_draws, self.rng)
        candidates: list[list[tuple]] = []
        for i in range(people.shape[0]):
            candidates.append([stop for b in DESIGN_BEARINGS for d in DESIGN_DISTANCES
                               if self._fits(stop := stop_at_distance(people[i], b, d, head_offset=self._head_offset))])
        flat = [(i, stop) for i, cands in enumerate(candidates) for stop in cands]
        if not flat:
            return [None] * people.shape[0]
        who = torch.tensor([i for i, _ in flat])
        heads = torch.tensor([stop[2] for _, stop in flat], dtype=torch.float64)
        close, gain, order = rank_stops(self.model, people.to(self.model.dtype)[who], heads, draws,
                                        max_too_close=c.max_too_close, sd=c.answer_sd, lapse=c.lapse)
        chosen: list = []
        self.design_record = []
        at = 0
        for cands in candidates:
            n = len(cands)
            if not n:
                chosen.append(None)
                self.design_record.append({"candidates": 0})
                continue
            p, g = close[at:at + n], gain[at:at + n]
            safe = p <= c.max_too_close
            k = int(order[(order >= at) & (order < at + n)][0]) - at  # this person's first choice
            chosen.append(cands[k])
            self.design_record.append({"candidates": n, "safe": int(safe.sum()), "p_too_close": float(p[k]),
                                       "information": float(g[k]), "best_safe_information": float(g[safe].max())
                                       if safe.any() else float("nan"), "max_information": float(g.max())})
            at += n
        return chosen

    def _fitting_stop(self, person: torch.Tensor, bearing: float):
        """The stop at ``bearing``, or where the base would stand in a lethal cell (a wall or an
        obstacle within the footprint's radius: the robot's own map, decision 16), the first
        that fits of the mirror bearing and then bearings closer to the person's front (5/6, 4/6,
        ... 0 of it, either side); None if none fits. Without a scenario the design bearing as it is."""
        z, offset = self.config.probe_z, self._head_offset
        if self._lethal_map() is None:
            return stop_for(self.model, person, bearing, z, head_offset=offset)
        tried: list[float] = []
        for b in [bearing, -bearing] + [s * bearing * k / 6 for k in (5, 4, 3, 2, 1, 0) for s in (1.0, -1.0)]:
            if any(abs(b - t) < 1e-12 for t in tried):
                continue
            tried.append(b)
            stop = stop_for(self.model, person, b, z, head_offset=offset)
            if self._fits(stop):
                return stop
        return None

    def _lethal_map(self) -> np.ndarray | None:
        """The scenario's cells where the base cannot stand (the robot's map; None without a scenario)."""
        scenario = self.problem.scenario
        if scenario is None:
            return None
        return lethal_cells(scenario, self._robot)

    # ------------------------------------------------------------------------------ learning
    def step(self) -> dict[str, float]:
        """One episode: stop at everyone, take their answers, refit. Returns the fit's mean
        negative log-likelihood (``loss/nll``) and the episode's answers (``feedback/*``)."""
        rows: list[Interaction] = self.problem.episode(self.stops)
        if not rows:
            raise InvalidInputError(f"episode {self.iteration} brought no answers (no stop the robot's body "
                                    "fits in was found at anyone)")
        self.data.extend(rows)
        if self.config.design == "staircase" and self._asked:  # a replayed log calls no stops: nothing to step
            for i, row in zip(self._asked, rows, strict=True):
                st = self._stairs[i]
                st[1], st[2], last = survey_step(st[1], st[2], int(st[3]), row.answer)
                st[3] = float(last)
        self._asked = []
        c = self.config
        if self.iteration % SEARCH_EVERY == 0:
            triple, nll = search_means(self.model, self.data, sd=c.answer_sd, lapse=c.lapse)
            if nll < self._nll():
                with torch.no_grad():
                    for term, v in zip(RELATIONSHIP_TERMS, triple, strict=False):
                        self.model.fis.inputs["relationship"][term].mean.fill_(v)
        fit = fit_answers(self.model, self.data, parameters=c.parameters, prior=self.initial, prior_sd=c.prior_sd,
                          sd=c.answer_sd, lapse=c.lapse, steps=c.fit_steps, lr=c.lr)
        self.nll = fit["nll"]
        if c.estimate == "posterior-mean":
            mean = means_posterior(self.model, self.data, cells=c.design_cells, sd=c.answer_sd, lapse=c.lapse).mean()
            with torch.no_grad():
                for term, v in zip(RELATIONSHIP_TERMS, mean.tolist(), strict=True):
                    self.model.fis.inputs["relationship"][term].mean.fill_(v)
            self.nll = self._nll()
        self.iteration += 1
        codes = [r.answer for r in rows]
        return {"loss/nll": self.nll, "feedback/too_close": float(codes.count("too_close")),
                "feedback/comfortable": float(codes.count("comfortable")),
                "feedback/too_far": float(codes.count("too_far"))}

    def _nll(self) -> float:
        return self.criterion(self.model)

    #: What :meth:`criterion` measures (lower is better).
    criterion_name: ClassVar[str] = "mean negative log-likelihood of the answers heard"

    def criterion(self, model: SocialModel) -> float:
        """The learner's own criterion for ``model``: the mean negative log-likelihood (nats per
        answer) of every answer heard so far under the learner's answer model (``answer_sd``,
        ``lapse``); lower is better. NaN before the first answer."""
        from torchprox.feedback import answer_log_likelihood, stop_normalised_distance

        if not len(self.data):
            return math.nan
        with torch.no_grad():
            dtype = model.dtype
            z = stop_normalised_distance(model, self.data.people(dtype), self.data.heads(dtype))
            return float(-answer_log_likelihood(z, self.data.answer_codes(), sd=self.config.answer_sd,
                                                lapse=self.config.lapse).mean())

    def means(self) -> tuple[float, float, float]:
        """The current relationship means (Fam, Acq, Str)."""
        fam, acq, stranger = (float(v) for v in self.model.fis.relationship_means.detach())
        return fam, acq, stranger

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly: the model's raw parameters, the answers so far (as
        CSV text), the stop generator, the iteration and the config."""
        return {"config": asdict(self.config), "model": copy.deepcopy(self.model.state_dict()),
                "data": self.data.to_csv(), "rng": copy.deepcopy(self.rng.bit_generator.state),
                "iteration": self.iteration, "nll": self.nll, "side": self._side,
                "stairs": {str(k): list(v) for k, v in self._stairs.items()}}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the config must match)."""
        from torchprox.feedback.log import parse_interactions

        if sd.get("config") != asdict(self.config):
            raise InvalidInputError("checkpoint was written with another GradientConfig: "
                                    f"{sd.get('config')} != {asdict(self.config)}")
        with torch.no_grad():
            self.model.load_state_dict(sd["model"])
        self.data = parse_interactions(sd["data"], "checkpoint's answers")
        self.rng.bit_generator.state = sd["rng"]
        self.iteration = int(sd["iteration"])
        self.nll = float(sd["nll"])
        self._side = float(sd["side"])
        self._stairs = {int(k): [float(x) for x in v] for k, v in sd.get("stairs", {}).items()}
