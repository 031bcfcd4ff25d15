"""The TorchRL tuning env (trainers.learners.env) and tabular Q- and R-learning (trainers.learners.tabular)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs

import torchprox as tp
from torchprox.feedback.log import InteractionLog
from torchprox.feedback.tuning import N_ACTIONS, N_STATES, STAY, FeedbackReward, means_of, state_of, step
from torchprox.scenarios import visit_group
from trainers.learners.env import TuningEnv, transition_table
from trainers.learners.tabular import QLearner, TabularConfig, TabularLearner

TARGET = np.array([0.1, 0.3, 0.8])


class Peaked:
    """A known-answer feedback source (torchprox.feedback.FeedbackSource), no planning and no
    people: R = 10 at TARGET, 1 elsewhere; ``bound`` as eq. 4.4's on two people unless given."""

    def __init__(self, bound: float = 2000.0):
        self.scenario = visit_group(2)
        self.base = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
        self.log = InteractionLog()
        self._bound = bound
        self.calls = 0

    @property
    def bound(self) -> float:
        return self._bound

    def episode(self, stops):
        raise AssertionError("the RL learners ask for rewards, not episodes")

    def reward(self, state, *, signal: str = "reward") -> float:
        self.calls += 1
        if signal == "answers":  # everyone comfortable at TARGET, half of them too close elsewhere
            return 1.0 if np.allclose(means_of(state), TARGET) else 0.0
        return 10.0 if np.allclose(means_of(state), TARGET) else 1.0


@pytest.fixture(scope="module")
def peaked():
    return Peaked()


def test_env_specs_and_transitions(peaked):
    for bs in ((), (3,)):
        check_env_specs(TuningEnv(peaked, batch_size=bs))
    table = transition_table()
    assert table.shape == (N_STATES, N_ACTIONS)
    assert all(table[s, a] == step(s, a) for s in (0, 162, 1330) for a in range(N_ACTIONS))
    env = TuningEnv(peaked, batch_size=(2,))
    td = env.reset()
    assert td["state"].tolist() == [state_of((0.0, 0.5, 1.0))] * 2
    td["action"] = torch.tensor([STAY, 26])
    nxt = env.step(td)["next"]
    assert nxt["state"].tolist() == [state_of((0.0, 0.5, 1.0)), state_of((0.1, 0.6, 1.0))]
    raw = nxt["raw_reward"].squeeze(-1)
    torch.testing.assert_close(nxt["reward"].squeeze(-1), (raw / peaked.bound).float())  # the default scale
    assert peaked.bound == 2 / 1e-3  # k1 * N people / eps
    td = TuningEnv(peaked, reward_transform="log1p", batch_size=(2,)).reset()
    td["action"] = torch.tensor([STAY, 26])
    nxt = TuningEnv(peaked, reward_transform="log1p", batch_size=(2,)).step(td)["next"]
    torch.testing.assert_close(nxt["reward"].squeeze(-1), torch.log1p(nxt["raw_reward"].squeeze(-1)).float())
    torch.testing.assert_close(nxt["observation"][1], torch.tensor([0.1, 0.6, 1.0]))
    assert not nxt["done"].any() and not nxt["terminated"].any()


def test_env_raw_rewards_episodes_and_bad_input(peaked):
    env = TuningEnv(peaked, reward_transform="raw", start=(0.1, 0.3, 0.8))
    td = env.reset()
    td["action"] = torch.tensor(STAY)
    assert float(env.step(td)["next", "reward"]) == 10.0
    roll = TransformedEnv(TuningEnv(peaked), StepCounter(4)).rollout(10, break_when_any_done=False)
    assert roll["next", "truncated"].squeeze(-1).nonzero().flatten().tolist() == [3, 7]
    with pytest.raises(tp.InvalidInputError, match="reward_transform"):
        TuningEnv(peaked, reward_transform="clip")
    with pytest.raises(tp.InvalidInputError, match="QLearner runs algorithm 'q'"):
        QLearner(peaked, TabularConfig(algorithm="r"))
    assert QLearner(peaked, TabularConfig(reward_transform="log1p")).env.reward_transform == "log1p"
    free = Peaked(bound=0.0)  # no bound to divide by
    with pytest.raises(tp.InvalidInputError, match="'bound' reward scale needs a positive"):
        TuningEnv(free)
    assert TuningEnv(free, reward_transform="raw").reward_transform == "raw"
    with pytest.raises(tp.InvalidInputError, match="feedback source"):
        TuningEnv(lambda s: 0.0)
    with pytest.raises(tp.InvalidInputError, match="holds the people's hidden model"):
        TuningEnv(FeedbackReward(visit_group(2)))  # the thesis' reward object itself: it holds the truth
    with pytest.raises(tp.InvalidInputError, match="batch_size"):
        TuningEnv(peaked, batch_size=(2, 2))
    td["action"] = torch.tensor(27)
    with pytest.raises(tp.InvalidInputError, match="action"):
        env.step(td)


@pytest.mark.parametrize("cfg", [TabularConfig(algorithm="q", epsilon=1.0, alpha=0.5, q_init=0.0, seed=1),
                                 TabularConfig(algorithm="r", epsilon=1.0, alpha=0.5, q_init=0.0, seed=1),
                                 TabularConfig(seed=1),  # the defaults
                                 TabularConfig(algorithm="r", exploration="boltzmann", temperature=1.0, alpha=0.5,
                                               reward_transform="log1p", seed=1)])
def test_tabular_learners_find_a_known_optimum(peaked, cfg):
    """One rewarding state two steps from the start: the greedy rollout must end there (random
    exploration for Q, which learns off-policy; R-learning also with Boltzmann selection; and
    the defaults). With ε = 1 the table starts at 0: an optimistic start would leave untried
    pairs above every learned value, and the greedy rollout would follow them."""
    learner = TabularLearner(peaked, cfg)
    for _ in range(10000):
        learner.step()
    np.testing.assert_allclose(means_of(learner.final_state()), TARGET, atol=1e-9)
    assert 0 < learner.exploration_rate < 1 and learner.iteration == 10000
    assert learner.visits.sum() == 10000


def test_q_update_by_hand(peaked):
    learner = TabularLearner(peaked, TabularConfig(alpha=0.5, gamma=0.9, epsilon=0.0, q_init=0.0, seed=0))
    s = learner.state
    learner.q[s, 26] = 1.0  # make action 26 the greedy one
    s2 = step(s, 26)
    learner.q[s2, 3] = 2.0
    out = learner.step()
    r = peaked.reward(s2) / peaked.bound
    assert learner.walk_state == s2 and out["reward/env"] == pytest.approx(r)
    assert learner.q[s, 26] == pytest.approx(1.0 + 0.5 * (r + 0.9 * 2.0 - 1.0))


def test_r_update_by_hand(peaked):
    """Algorithm 5 with decision 12: Q moves by alpha * delta, rho by beta * delta only when the
    action was greedy in s."""
    learner = TabularLearner(peaked, TabularConfig(algorithm="r", alpha=0.5, beta=0.25, epsilon=0.0,
                                                              q_init=0.0, seed=0))
    s0 = learner.state
    learner.q[s0, 26] = 1.0  # the greedy action
    s1 = step(s0, 26)
    learner.q[s1, 3] = 2.0
    learner.rho = 0.5
    learner.step()
    r = peaked.reward(s1) / peaked.bound
    delta = r - 0.5 + 2.0 - 1.0
    assert learner.q[s0, 26] == pytest.approx(1.0 + 0.5 * delta)
    assert learner.rho == pytest.approx(0.5 + 0.25 * delta)
    # an exploratory action leaves rho alone
    explorer = TabularLearner(peaked, TabularConfig(algorithm="r", epsilon=1.0, beta=0.25, seed=0))
    s0 = explorer.state
    explorer.q[s0, :] = -1.0
    explorer.q[s0, STAY] = 5.0  # STAY is the only greedy action
    explorer.rho = 0.5
    while True:  # find a seed whose first draw explores to a non-STAY action (deterministic)
        saved = explorer.rng.bit_generator.state
        a = explorer.select(s0)
        explorer.rng.bit_generator.state = saved
        if a != STAY:
            break
        explorer.rng.random()
    explorer.step()
    assert explorer.rho == 0.5 and explorer.q[s0, a] != -1.0


def test_rho_init(peaked):
    """rho starts at rho_init (default 0, as before the field existed); a checkpoint without the
    field is one written with rho starting at 0."""
    assert TabularLearner(peaked, TabularConfig(algorithm="r")).rho == 0.0
    learner = TabularLearner(peaked, TabularConfig(algorithm="r", rho_init=1.0, epsilon=0.0, seed=0))
    assert learner.rho == 1.0
    s0 = learner.state
    out = learner.step()  # greedy (epsilon = 0), so rho moves by beta * delta from 1
    assert out["loss/td_error"] == pytest.approx(out["reward/env"] - 1.0)  # the table was flat at 0
    assert learner.rho == out["loss/rho"] == pytest.approx(1.0 + 0.01 * out["loss/td_error"])
    assert learner.visits[s0].sum() == 1
    sd = TabularLearner(peaked, TabularConfig(algorithm="r")).state_dict()
    del sd["config"]["rho_init"]
    TabularLearner(peaked, TabularConfig(algorithm="r")).load_state_dict(sd)
    with pytest.raises(tp.InvalidInputError, match="another TabularConfig"):
        TabularLearner(peaked, TabularConfig(algorithm="r", rho_init=1.0)).load_state_dict(sd)


def test_resume_is_exact(peaked):
    cfg = TabularConfig(algorithm="r", exploration="boltzmann", seed=5)
    whole = TabularLearner(peaked, cfg)
    for _ in range(300):
        whole.step()
    first = TabularLearner(peaked, cfg)
    for _ in range(120):
        first.step()
    sd = first.state_dict()
    resumed = TabularLearner(peaked, cfg)
    resumed.load_state_dict(sd)
    for _ in range(180):
        resumed.step()
    np.testing.assert_array_equal(resumed.q, whole.q)
    np.testing.assert_array_equal(resumed.visits, whole.visits)
    assert resumed.rho == whole.rho and resumed.state == whole.state and resumed.iteration == 300
    with pytest.raises(tp.InvalidInputError, match="another TabularConfig"):
        TabularLearner(peaked, TabularConfig(seed=6)).load_state_dict(sd)


@pytest.mark.parametrize("field,value", [("algorithm", "sarsa"), ("alpha", 0.0), ("gamma", 1.0), ("epsilon", 1.5),
                                         ("exploration", "ucb"), ("temperature", 0.0), ("seed", -1), ("beta", True),
                                         ("episode_length", 0), ("reward_transform", "sqrt"),
                                         ("rho_init", float("nan"))])
def test_bad_config(field, value):
    with pytest.raises(tp.InvalidInputError, match=f"TabularConfig.{field}"):
        TabularConfig(**{field: value})
