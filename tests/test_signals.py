"""Method apart from signal: the RL learners paid by the answers (``q-answers``, ``dqn-answers``) and
gradient ascent on a surrogate of the episode reward (``gradient-reward``), decision 24."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.feedback import (
    ANSWER_REWARDS,
    InteractionLog,
    LogFeedback,
    SimulatedFeedback,
    SimulatedPeople,
    answers_reward,
)
from torchprox.feedback.tuning import is_ordered, means_of, state_of
from torchprox.scenarios import visit_group
from trainers.learners.base import build_learner
from trainers.learners.config import SurrogateConfig, TabularConfig
from trainers.learners.surrogate import RewardSurrogate, SurrogateLearner, pooled_noise_var


def test_the_answers_reward_is_the_mean_of_its_answers_values():
    assert answers_reward([]) == 0.0
    assert answers_reward(["comfortable", "too_close"]) == 0.0
    assert answers_reward(["too_far", "comfortable", "comfortable"]) == pytest.approx(1.5 / 3)
    assert ANSWER_REWARDS["too_close"] < ANSWER_REWARDS["too_far"] < 0 < ANSWER_REWARDS["comfortable"]
    with pytest.raises(tp.InvalidInputError, match="unknown answer 'fine'"):
        answers_reward(["fine"])


def test_both_signals_of_one_seed_meet_the_same_people_and_the_log_replays_either():
    """Under noise, the answers signal draws the same trials as eq. 4.4 (so a seed's people are the
    same whatever the learner is paid by), its value is the answers' reward of what was logged,
    and a log recorded with eq. 4.4 replays as the answers' reward too."""
    scenario = visit_group(2)
    paid_by_r = SimulatedFeedback(scenario, SimulatedPeople(seed=4))
    paid_by_a = SimulatedFeedback(scenario, SimulatedPeople(seed=4))
    states = [state_of(m) for m in ((0.0, 0.5, 1.0), (0.1, 0.3, 0.8), (0.3, 0.3, 0.9))]
    for s in states:
        r = paid_by_r.reward(s)
        a = paid_by_a.reward(s, signal="answers")
        assert r >= 0
        assert a == answers_reward([row.answer for row in paid_by_a.log.episodes()[-1]])
    assert [row.answer for row in paid_by_a.log] == [row.answer for row in paid_by_r.log]
    assert all(row.reward is None for row in paid_by_a.log)  # no eq. 4.4 was computed
    replay = LogFeedback(paid_by_r.log, scenario=scenario)
    for k, s in enumerate(states):
        assert replay.reward(s, signal="answers") == answers_reward([row.answer for row in paid_by_r.log.episodes()[k]])
    with pytest.raises(tp.InvalidInputError, match="signal"):
        paid_by_r.reward(states[0], signal="comfort")


def test_signals_are_fixed_by_the_learners_name_and_checked():
    problem = SimulatedFeedback(visit_group(2), SimulatedPeople(seed=1))
    assert build_learner("q-answers", problem).config.signal == "answers"
    assert build_learner("q", problem).config.signal == "reward"
    with pytest.raises(tp.InvalidInputError, match="unknown setting signal"):
        build_learner("q", problem, options={"signal": "answers"})
    with pytest.raises(tp.InvalidInputError, match="reward_transform"):
        TabularConfig(signal="answers", reward_transform="log1p")
    from trainers.learners.tabular import QAnswersLearner

    with pytest.raises(tp.InvalidInputError, match="learns from signal 'answers'"):
        QAnswersLearner(problem, TabularConfig())
    with pytest.raises(tp.InvalidInputError, match="not for the approach study"):
        QAnswersLearner.online(None, trials=3, seed=0)


def _gp_on_every_point(x, y, q, lengthscale, prior_mean, prior_var, noise):
    """The textbook GP posterior (Rasmussen & Williams eq. 2.25-2.26) on every observation,
    in numpy: the reference for the surrogate's grouped one."""
    def k(a, b):
        return prior_var * np.exp(-0.5 * ((a[:, None] - b[None]) ** 2).sum(-1) / lengthscale ** 2)

    kxx = k(x, x) + noise * np.eye(len(x))
    ks = k(q, x)
    mean = prior_mean + ks @ np.linalg.solve(kxx, y - prior_mean)
    var = prior_var - np.einsum("ij,ji->i", ks, np.linalg.solve(kxx, ks.T))
    return mean, np.sqrt(var)


def test_the_surrogate_on_grouped_repeats_is_the_posterior_of_every_repeat():
    rng = np.random.default_rng(0)
    states = [state_of(m) for m in ((0.0, 0.5, 1.0), (0.1, 0.3, 0.8), (0.2, 0.2, 0.4), (0.5, 0.6, 0.9))]
    counts = np.array([1, 4, 2, 3])
    raw_x = np.concatenate([np.repeat(means_of(s)[None], n, 0) for s, n in zip(states, counts, strict=True)])
    raw_y = rng.normal(2.0, 1.0, len(raw_x))
    groups = np.repeat(np.arange(4), counts)
    ybar = np.array([raw_y[groups == g].mean() for g in range(4)])
    sums = np.zeros(1331)
    squares = np.zeros(1331)
    n = np.zeros(1331)
    for s, y in zip(np.repeat(states, counts), raw_y, strict=True):
        sums[s] += y
        squares[s] += y * y
        n[s] += 1
    noise = pooled_noise_var(sums, squares, n)
    within = sum(((raw_y[groups == g] - ybar[g]) ** 2).sum() for g in range(4)) / (counts - 1).sum()
    assert noise == pytest.approx(within, rel=1e-12)
    gp = RewardSurrogate(np.stack([means_of(s) for s in states]), ybar, counts, lengthscale=0.25,
                         noise_var=noise, noise_floor=1e-6)
    assert gp.prior_mean == pytest.approx(raw_y.mean(), rel=1e-12)
    q = rng.uniform(0, 1, (7, 3))
    mean, sd = gp.predict(torch.tensor(q))
    ref_mean, ref_sd = _gp_on_every_point(raw_x, raw_y, q, 0.25, gp.prior_mean, gp.prior_var, gp.noise_var)
    np.testing.assert_allclose(mean.numpy(), ref_mean, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sd.numpy(), ref_sd, rtol=1e-8, atol=1e-12)
    # the ascent's gradient is autograd's through the posterior: checked in float64
    point = torch.tensor([[0.2, 0.45, 0.7]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p: torch.stack(gp.predict(p)), (point,))


class _Bowl:
    """A feedback source whose reward is a smooth bowl peaked at PEAK plus Gaussian noise (no
    planning, no people): where gradient ascent on a surrogate should end."""

    PEAK = (0.2, 0.4, 0.7)

    def __init__(self, sd: float = 0.3, seed: int = 0):
        self.scenario = visit_group(2)
        self.base = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
        self.log = InteractionLog()
        self.sd = sd
        self.rng = np.random.default_rng(seed)
        self.asked: list[int] = []

    bound = 10.0

    def episode(self, stops):
        raise AssertionError("gradient-reward asks for rewards, not episodes")

    def reward(self, state, *, signal: str = "reward") -> float:
        self.asked.append(int(state))
        d2 = float(((means_of(state) - np.array(self.PEAK)) ** 2).sum())
        return max(0.0, 5.0 - 20.0 * d2 + self.rng.normal(0.0, self.sd))


def test_gradient_ascent_on_the_surrogate_finds_a_noisy_bowls_peak_and_resumes_exactly():
    bowl = _Bowl()
    learner = SurrogateLearner(bowl, SurrogateConfig(reward_transform="raw", seed=3))
    for _ in range(120):
        learner.step()
    assert all(is_ordered(means_of(s)) for s in bowl.asked)  # decision 21
    assert np.abs(means_of(learner.grid_state) - np.array(_Bowl.PEAK)).max() <= 0.1 + 1e-9
    assert learner.exploration_rate < 0.5  # it went to the peak, not everywhere
    twin = SurrogateLearner(_Bowl(), SurrogateConfig(reward_transform="raw", seed=3))
    twin.problem.rng = np.random.default_rng(99)  # the rewards it will see from here: the same draws
    learner.problem.rng = np.random.default_rng(99)
    twin.load_state_dict(learner.state_dict())
    assert [twin.step() for _ in range(5)] == [learner.step() for _ in range(5)]
    with pytest.raises(tp.InvalidInputError, match="another SurrogateConfig"):
        SurrogateLearner(_Bowl(), SurrogateConfig(kappa=0.5)).load_state_dict(learner.state_dict())


def test_the_experimenters_answers_reward_is_the_noise_free_peoples(tmp_path):
    """What `learn` reports as the answers learners' own criterion (the experimenter's, with the
    hidden model) is the reward noise-free people give at the same state, by another route."""
    from torchprox.feedback import NOISE_FREE
    from torchprox.feedback.tuning import set_relationship_means
    from trainers.runs.learn import own_criterion

    scenario = visit_group(3)
    source = SimulatedFeedback(scenario, SimulatedPeople(noise=NOISE_FREE, seed=0))
    for means in ((0.0, 0.5, 1.0), (0.1, 0.3, 0.8), (0.4, 0.4, 0.4)):
        model = set_relationship_means(source.base, means)
        assert source.experimenter.answers_reward(model) == source.reward(state_of(means), signal="answers")
    learner = build_learner("q-answers", source)
    got = own_criterion(learner, source.base, None, None, source.experimenter)
    assert got["criterion"].startswith("the answers' reward") and not got["criterion_lower_is_better"]
    assert got["criterion_initial"] == source.experimenter.answers_reward(source.base)
