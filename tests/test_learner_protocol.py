"""The learner protocol and the registry (trainers/learners/base.py): every learner is built one way and
answers the same questions; the registry's names need no TorchRL."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest
import torch
from test_trainers_tabular import Peaked  # a known-answer reward, no planning

import torchprox as tp
from torchprox.feedback.tuning import means_of
from trainers import LEARNERS, Learner
from trainers.learners.base import FIXED_FIELDS, build_learner, config_class, settable_fields

_TINY = {"q": {}, "r": {}, "dqn": {"episode_length": 2, "hidden": [8], "init_frames": 2, "batch_size": 2},
         "ac": {"episode_length": 2, "hidden": [8]}, "gradient": {"max_iterations": 3, "fit_steps": 5},
         "oracle": {"max_iterations": 3}, "q-answers": {},
         "dqn-answers": {"episode_length": 2, "hidden": [8], "init_frames": 2, "batch_size": 2},
         "gradient-reward": {"restarts": 1}}


@pytest.fixture(scope="module")
def people():
    """Live simulated people on two people (the gradient learner and the oracle ask them)."""
    from torchprox.feedback import SimulatedFeedback, SimulatedPeople
    from torchprox.scenarios import visit_group

    return SimulatedFeedback(visit_group(2), SimulatedPeople(seed=3))


def test_every_registered_learner_implements_the_protocol(people):
    assert list(LEARNERS) == ["q", "r", "dqn", "ac", "gradient", "q-answers", "dqn-answers", "gradient-reward",
                              "oracle"]
    for name in LEARNERS:
        cls = LEARNERS[name]
        problem = Peaked() if cls.uses_reward_cache else people
        assert cls.Config is config_class(name), name
        assert all(callable(getattr(cls, m)) for m in ("configure", "online", "default_iterations", "planned"))
        assert set(settable_fields(name)) == {f.name for f in dataclasses.fields(cls.Config)} - set(FIXED_FIELDS)
        learner = build_learner(name, problem, seed=1, options=_TINY[name])
        assert isinstance(learner, Learner), name
        assert learner.config.seed == 1 and learner.iteration == 0 and not learner.done
        planned = cls.planned(learner.config, None)
        assert planned >= 1 and planned == cls.planned(learner.config, cls.default_iterations(learner.config))
        scalars = learner.step()
        assert learner.iteration == learner.batch, name
        assert scalars and all(isinstance(k, str) and "/" in k and isinstance(v, float) for k, v in scalars.items())
        assert isinstance(learner.model, tp.SocialModel)
        grid = learner.grid_state is not None
        assert grid == cls.uses_reward_cache == (learner.walk_state is not None), name
        assert (learner.exploration_rate is None) == (not grid)
        # the state round-trips into a fresh learner of the same config, which then steps alike
        twin = build_learner(name, problem, seed=1, options=_TINY[name])
        twin.load_state_dict(learner.state_dict())
        assert twin.iteration == learner.iteration
        assert twin.step().keys() == learner.step().keys()


def test_unknown_names_and_settings_are_refused_naming_the_valid_ones():
    with pytest.raises(tp.InvalidInputError, match="unknown learner 'ppo'; known learners: q, r, dqn, ac, gradient, "
                                                   "q-answers, dqn-answers, gradient-reward, oracle"):
        LEARNERS["ppo"]
    with pytest.raises(tp.InvalidInputError, match="unknown learner"):
        config_class("ppo")
    with pytest.raises(tp.InvalidInputError, match=r"unknown setting epsilo for --trainer q \(TabularConfig\); "
                                                   r"valid: alpha, gamma"):
        build_learner("q", Peaked(), options={"epsilo": 0.1})
    with pytest.raises(tp.InvalidInputError, match="QLearner runs algorithm 'q'"):
        LEARNERS["q"](Peaked(), config_class("q")(algorithm="r"))


def test_the_registry_names_and_configs_load_no_torchrl():
    code = ("import sys; from trainers import LEARNERS; from trainers.learners.base import config_class; "
            "names = list(LEARNERS); [config_class(n)() for n in names]; "
            "sys.exit(1 if 'torchrl' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


class _WantsCrossed(Peaked):
    """A reward that grows as the family term passes the stranger term: a learner free to cross
    the terms would."""

    def reward(self, state, *, signal: str = "reward") -> float:
        fam, _, stranger = means_of(state)
        return 1.0 + 10.0 * max(0.0, fam - stranger)


def test_no_learner_and_no_fit_returns_crossed_terms_even_when_the_people_want_them():
    """Decision 21: whatever the feedback says, family <= acquaintance <= stranger in every model
    a learner or fit returns. Here the people's hidden model has the relationship axis reversed
    (family 0.9, stranger 0.1), and the RL learners are paid for crossing."""
    from torchprox.feedback import SimulatedFeedback, SimulatedPeople, fit_answers, search_means
    from torchprox.feedback.tuning import is_ordered, set_relationship_means
    from torchprox.scenarios import visit_group

    reversed_truth = set_relationship_means(tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64),
                                            (0.9, 0.5, 0.1))
    people = SimulatedFeedback(visit_group(2), SimulatedPeople(reversed_truth, seed=5))
    steps = {"q": 60, "r": 60, "dqn": 10, "ac": 10, "gradient": 3, "oracle": 10, "q-answers": 60, "dqn-answers": 10,
             "gradient-reward": 30}
    for name in LEARNERS:
        problem = _WantsCrossed() if LEARNERS[name].uses_reward_cache else people
        learner = build_learner(name, problem, seed=2, options=_TINY[name])
        for _ in range(steps[name]):
            learner.step()
            means = learner.model.fis.relationship_means.tolist()
            assert is_ordered(means), (name, learner.iteration, means)
    assert len(people.log) >= 6
    model = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    (fam, acq, stranger), _ = search_means(model, people.log)
    assert fam <= acq <= stranger
    fit_answers(model, people.log, steps=100, lr=0.1)
    assert is_ordered(model.fis.relationship_means.tolist())
    fit_answers(model, people.log, parameters="all", steps=50, lr=0.1)
    assert is_ordered(model.fis.relationship_means.tolist())
