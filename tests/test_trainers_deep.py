"""DQN and actor-critic on TorchRL (trainers.learners.deep): mechanics, measures, exact resume, settings."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_trainers_tabular import Peaked  # a known-answer reward, no planning

import torchprox as tp
from torchprox.feedback.tuning import N_ACTIONS, N_ORDERED_STATES, N_STATES
from trainers.learners.deep import ACConfig, DeepLearner, DQNConfig


@pytest.fixture(scope="module")
def peaked():
    return Peaked()


SMALL = {"dqn": DQNConfig(init_frames=30, updates_per_batch=4, batch_size=16, episode_length=10, hidden=(16,)),
         "dqn-means": DQNConfig(init_frames=30, updates_per_batch=4, batch_size=16, episode_length=10, hidden=(16,),
                                inputs="means"),
         "ac": ACConfig(episode_length=10, hidden=(16,)),
         "ac-epsilon": ACConfig(episode_length=10, hidden=(16,), exploration="epsilon", eps_steps=40,
                                updates_per_batch=5)}


@pytest.mark.parametrize("kind", ["dqn", "dqn-means", "ac"])
def test_one_episode_per_step_and_the_measures(peaked, kind):
    learner = DeepLearner(peaked, SMALL[kind])
    outs = [learner.step() for _ in range(4)]
    assert learner.iteration == 40 and learner.visits.sum() == 40
    assert 0 < learner.exploration_rate <= 40 / (N_ORDERED_STATES * N_ACTIONS)
    keys = {"dqn": "loss/dqn", "dqn-means": "loss/dqn", "ac": "loss/critic"}[kind]
    assert any(keys in o for o in outs) and all(np.isfinite(o["reward/env"]) for o in outs)
    q = learner.action_values()
    assert q.shape == (N_STATES, N_ACTIONS) and np.isfinite(q).all()
    assert 0 <= learner.final_state() < N_STATES


@pytest.mark.parametrize("kind", ["dqn", "ac", "ac-epsilon"])
def test_resume_is_exact(peaked, kind):
    whole = DeepLearner(peaked, SMALL[kind])
    for _ in range(6):
        whole.step()
    first = DeepLearner(peaked, SMALL[kind])
    for _ in range(3):
        first.step()
    sd = first.state_dict()
    resumed = DeepLearner(peaked, SMALL[kind])
    resumed.load_state_dict(sd)
    for _ in range(3):
        resumed.step()
    np.testing.assert_array_equal(resumed.action_values(), whole.action_values())
    np.testing.assert_array_equal(resumed.visits, whole.visits)
    assert resumed.iteration == whole.iteration == 60
    other = DeepLearner(peaked, DQNConfig(seed=1) if kind == "dqn" else ACConfig(seed=1))
    if kind == "ac-epsilon":  # the epsilon schedule went on with the run
        assert resumed.explore.eps == whole.explore.eps < 1
    with pytest.raises(tp.InvalidInputError, match="another"):
        other.load_state_dict(sd)


def test_dqn_with_boltzmann_and_one_hot_inputs(peaked):
    learner = DeepLearner(peaked, DQNConfig(exploration="boltzmann", inputs="onehot", init_frames=10,
                                            updates_per_batch=2, batch_size=8, episode_length=10, hidden=(8,)))
    out = [learner.step() for _ in range(2)][-1]
    assert "loss/dqn" in out and "exploration/epsilon" not in out


@pytest.mark.parametrize("cls,field,value", [(DQNConfig, "gamma", 1.0), (DQNConfig, "exploration", "ucb"),
                                             (DQNConfig, "hidden", (0,)), (DQNConfig, "target_tau", 0.0),
                                             (ACConfig, "lr_actor", 0.0), (ACConfig, "inputs", "pixels"),
                                             (ACConfig, "episode_length", 0), (ACConfig, "exploration", "ucb"),
                                             (ACConfig, "updates_per_batch", 7),
                                             (DQNConfig, "reward_transform", "sqrt")])
def test_bad_settings(cls, field, value):
    with pytest.raises(tp.InvalidInputError, match=f"{cls.__name__}.{field}"):
        cls(**{field: value})
    with pytest.raises(tp.InvalidInputError, match="config must be"):
        DeepLearner(None, {"lr": 1})


def test_actor_critic_updates_per_piece_and_explores_epsilon_greedily(peaked):
    """updates_per_batch pieces of an episode are that many optimiser steps; with ε = 1 every
    action is the EGreedyModule's uniform draw, whatever the actor prefers."""
    cfg = ACConfig(episode_length=10, hidden=(16,), exploration="epsilon", eps_init=1.0, eps_end=1.0,
                   updates_per_batch=10)
    learner = DeepLearner(peaked, cfg)
    learner.step()
    assert learner.optimizers[0].state_dict()["state"][0]["step"] == 10
    with torch.no_grad():  # make the actor all but certain of action 0
        learner.actor.module[0].module[-1].module[-1].bias.fill_(0.0)
        learner.actor.module[0].module[-1].module[-1].bias[0] = 1e3
    for _ in range(5):
        learner.step()
    assert (learner.visits[:, 1:].sum()) > 0.8 * 50


def test_torch_generator_is_seeded_per_learner(peaked):
    a, b = DeepLearner(peaked, SMALL["ac"]), DeepLearner(peaked, SMALL["ac"])
    np.testing.assert_array_equal(a.action_values(), b.action_values())
    torch.manual_seed(123)  # whatever came before, the learner seeds itself
    c = DeepLearner(peaked, SMALL["ac"])
    np.testing.assert_array_equal(a.action_values(), c.action_values())
