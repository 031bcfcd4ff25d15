"""DQN and actor-critic on TorchRL (trainers.deep): mechanics, measures, exact resume, settings."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.tuning import N_ACTIONS, N_STATES
from trainers.deep import ACConfig, DeepLearner, DQNConfig

from test_trainers_tabular import Peaked  # a known-answer reward, no planning


@pytest.fixture(scope="module")
def peaked():
    return Peaked()


SMALL = {"dqn": DQNConfig(init_frames=30, updates_per_batch=4, batch_size=16, episode_length=10, hidden=(16,)),
         "ac": ACConfig(episode_length=10, hidden=(16,))}


@pytest.mark.parametrize("kind", ["dqn", "ac"])
def test_one_episode_per_step_and_the_measures(peaked, kind):
    learner = DeepLearner(peaked, SMALL[kind])
    outs = [learner.step() for _ in range(4)]
    assert learner.iteration == 40 and learner.visits.sum() == 40
    assert 0 < learner.exploration_rate <= 40 / (N_STATES * N_ACTIONS)
    keys = {"dqn": "loss/dqn", "ac": "loss/critic"}[kind]
    assert any(keys in o for o in outs) and all(np.isfinite(o["reward/env"]) for o in outs)
    q = learner.action_values()
    assert q.shape == (N_STATES, N_ACTIONS) and np.isfinite(q).all()
    assert 0 <= learner.final_state() < N_STATES


@pytest.mark.parametrize("kind", ["dqn", "ac"])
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
                                             (ACConfig, "episode_length", 0)])
def test_bad_settings(cls, field, value):
    with pytest.raises(tp.InvalidInputError, match=f"{cls.__name__}.{field}"):
        cls(**{field: value})
    with pytest.raises(tp.InvalidInputError, match="config must be"):
        DeepLearner(None, {"lr": 1})


def test_torch_generator_is_seeded_per_learner(peaked):
    a, b = DeepLearner(peaked, SMALL["ac"]), DeepLearner(peaked, SMALL["ac"])
    np.testing.assert_array_equal(a.action_values(), b.action_values())
    torch.manual_seed(123)  # whatever came before, the learner seeds itself
    c = DeepLearner(peaked, SMALL["ac"])
    np.testing.assert_array_equal(a.action_values(), c.action_values())
