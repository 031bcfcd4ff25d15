"""DQN (thesis Algorithm 7) and actor-critic (Algorithm 6) on the tuning problem, built from TorchRL.

Both act in a :class:`~trainers.learners.env.TuningEnv` cut into episodes of ``episode_length`` steps from
the start state (:class:`torchrl.envs.StepCounter`), collected by a :class:`torchrl.collectors.Collector`
one whole episode per batch (``frames_per_batch = episode_length``, unless the config's
``frames_per_batch`` asks for fewer). One *iteration* is one
environment step, so a learner advances by one batch (``episode_length`` iterations by
default) per :meth:`DeepLearner.step`; a run's iteration count is rounded up to whole batches. The networks
see a one-hot state (``inputs="onehot"``, DQN's default) or the means (``"means"``, 3 floats,
actor-critic's default).

DQN (Algorithm 7, eq. 4.15)
    TorchRL's :class:`~torchrl.modules.QValueActor` over an :class:`~torchrl.modules.MLP`,
    ε-greedy exploration by :class:`~torchrl.modules.EGreedyModule` (annealed linearly from
    ``eps_init`` to ``eps_end`` over ``eps_steps`` frames) or Boltzmann selection
    (:class:`BoltzmannModule`, §6.2), experience replay in a
    :class:`~torchrl.data.ReplayBuffer` over a :class:`~torchrl.data.LazyTensorStorage`,
    :class:`~torchrl.objectives.DQNLoss` with a delayed target network, updated by
    :class:`~torchrl.objectives.SoftUpdate`. ``updates_per_batch`` gradient steps per collected
    episode once the buffer holds ``init_frames``.

Actor-critic (Algorithm 6, TD(0) critic of eq. 4.10)
    :class:`~torchrl.modules.ProbabilisticActor` (a categorical policy over the 27 actions from
    an MLP's logits) and :class:`~torchrl.modules.ValueOperator` (the critic ``V(s)``),
    :class:`~torchrl.objectives.A2CLoss` with the TD(0) value estimator, so the advantage is the
    TD error ``delta = r + gamma V(s') - V(s)`` of eq. 4.10; ``updates_per_batch`` updates per
    collected episode (default one; as many as its steps gives a per-step update, close to
    Algorithm 6's) with separate learning rates ``lr_actor`` (``alpha_theta``) and ``lr_critic``
    (``alpha_w``). Actions come from the actor, or through an ε-greedy behaviour policy
    (``exploration="epsilon"``, Algorithm 6's line 1).

Measures: the exploration rate counts distinct (state, action) pairs in the collected data; the
final value is :func:`~trainers.learners.base.greedy_rollout` of the learned action values (DQN's
Q-values, or the actor's logits) at all 1,331 states. :meth:`DeepLearner.state_dict` holds the
networks, target network, optimisers, exploration schedule, replay buffer, visit counts,
iteration and torch's generator state. Batches are whole episodes that start with a reset, so a
collector made afresh on resume continues exactly where the old one was: a resumed run ends as
an uninterrupted one (tested).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict
from typing import Any, ClassVar

import numpy as np
import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn

from torchprox.errors import InvalidInputError
from torchprox.feedback import FeedbackSource
from torchprox.feedback.participants import ApproachFeedback
from torchprox.feedback.tuning import N_ACTIONS, N_ORDERED_STATES, N_STATES, means_of, set_relationship_means
from torchprox.social import SocialModel
from torchprox.validate import check_instance
from trainers.learners.base import StepAbandoned, greedy_rollout
from trainers.learners.config import DEFAULT_ITERATIONS, ACConfig, DQNConfig
from trainers.learners.env import STATE_MEANS, TuningEnv

__all__ = ["ACConfig", "ACLearner", "BoltzmannModule", "DQNAnswersLearner", "DQNConfig", "DQNLearner",
           "DeepLearner"]


class BoltzmannModule(TensorDictModule):
    """Boltzmann (softmax) action selection over ``action_value``: samples ``action`` with
    ``P(a) ∝ exp(Q(s, a) / temperature)`` (§6.2, fourth point), replacing the greedy one."""

    def __init__(self, temperature: float):
        super().__init__(module=_Softmax(temperature), in_keys=["action_value"], out_keys=["action"])


class _Softmax(nn.Module):
    def __init__(self, temperature: float):
        super().__init__()
        self.temperature = float(temperature)

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        return torch.distributions.Categorical(logits=q / self.temperature).sample()


class _Encode(nn.Module):
    """State index -> network input: the means (3,) or a one-hot (1331,)."""

    means: torch.Tensor

    def __init__(self, inputs: str):
        super().__init__()
        self.inputs = inputs
        self.register_buffer("means", STATE_MEANS.clone(), persistent=False)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        if self.inputs == "onehot":
            return nn.functional.one_hot(state.long(), N_STATES).to(torch.float32)
        return self.means[state.long()]

    @property
    def width(self) -> int:
        return N_STATES if self.inputs == "onehot" else 3


class DeepLearner:
    """DQN or actor-critic on a :class:`~torchrl.envs.TransformedEnv` of the tuning env (module
    docstring), as the config's type says; a :class:`~trainers.learners.base.Learner`.

    Args:
        problem: a feedback source (:class:`~torchprox.feedback.SimulatedFeedback` or
            :class:`~torchprox.feedback.LogFeedback`), or a participant's
            :class:`~torchprox.feedback.participants.ApproachFeedback` (the approach study).
        config: a :class:`~trainers.learners.config.DQNConfig` or an :class:`~trainers.learners.config.ACConfig`.

    :attr:`last_batch` is the batch the latest :meth:`step` collected (a TensorDict of its
    transitions, ``("next", "state")`` among them).
    """

    Config: ClassVar[type] = DQNConfig
    uses_reward_cache: ClassVar[bool] = True
    #: The reward signal a subclass fixes (None: the config's; decision 24).
    signal: ClassVar[str | None] = None

    def __init__(self, problem: FeedbackSource | ApproachFeedback, config: DQNConfig | ACConfig):
        from torchrl.envs import StepCounter, TransformedEnv

        check_instance("config", config, (DQNConfig, ACConfig))
        if type(self) is not DeepLearner and not isinstance(config, self.Config):
            raise InvalidInputError(f"{type(self).__name__} takes a {self.Config.__name__}, "
                                    f"got {type(config).__name__}")
        self.config = config
        self.problem = problem
        self.kind = "dqn" if isinstance(config, DQNConfig) else "ac"
        torch.manual_seed(config.seed)
        if self.signal is not None and config.signal != self.signal:
            raise InvalidInputError(f"{type(self).__name__} learns from signal {self.signal!r}, but the config says "
                                    f"{config.signal!r}")
        self.env = TransformedEnv(TuningEnv(problem, reward_transform=config.reward_transform, signal=config.signal),
                                  StepCounter(config.episode_length))
        self.start = self.env.base_env.start
        self.encode = TensorDictModule(_Encode(config.inputs), in_keys=["state"], out_keys=["net_in"])
        width = self.encode.module.width
        self.visits = np.zeros((N_STATES, N_ACTIONS), dtype=np.int64)
        self.iteration = 0
        if self.kind == "dqn":
            self._build_dqn(width)
        else:
            self._build_ac(width)
        self._collector = None
        self.last_batch = None

    @classmethod
    def configure(cls, seed: int, options: Mapping[str, Any]) -> DQNConfig | ACConfig:
        """``Config(signal=<this class's>, seed=seed, **options)``; ``frames_per_batch`` is refused:
        a run collects whole episodes, so that a checkpoint falls between them and resumes exactly."""
        if "frames_per_batch" in options:
            raise InvalidInputError("frames_per_batch is for online learning (the approach study): torchprox learn "
                                    "collects whole episodes, so that a checkpoint falls between them and resumes "
                                    "exactly")
        return cls.Config(signal=cls.signal or "reward", seed=seed, **options)

    @classmethod
    def default_iterations(cls, config: DQNConfig | ACConfig) -> int:
        """5,000 (the thesis' runs), before rounding up to whole batches."""
        return DEFAULT_ITERATIONS

    @classmethod
    def planned(cls, config: DQNConfig | ACConfig, iterations: int | None) -> int:
        """``iterations`` (default :meth:`default_iterations`) rounded up to whole batches."""
        n = iterations or cls.default_iterations(config)
        return -(-n // config.batch_frames) * config.batch_frames

    @property
    def done(self) -> bool:
        """Never: a run takes the iterations it is given."""
        return False

    @property
    def batch(self) -> int:
        """Iterations per :meth:`step`: the frames of one collected batch."""
        return self.config.batch_frames

    @property
    def grid_state(self) -> int:
        """:meth:`final_state`: the learner's answer is a grid state."""
        return self.final_state()

    @property
    def walk_state(self) -> int:
        """The state the last collected frame moved to (the start before the first step)."""
        if self.last_batch is None:
            return int(self.start)
        return int(self.last_batch["next", "state"].reshape(-1)[-1])

    @property
    def model(self) -> SocialModel:
        """The problem's base model with the means of :meth:`final_state` (the learner's answer)."""
        return set_relationship_means(self.problem.base, means_of(self.final_state()))

    # ------------------------------------------------------------------ construction
    def _build_dqn(self, width: int) -> None:
        from torchrl.data import LazyTensorStorage, ReplayBuffer
        from torchrl.modules import MLP, EGreedyModule, QValueActor
        from torchrl.objectives import DQNLoss, SoftUpdate

        c = self.config
        assert isinstance(c, DQNConfig)  # built only for a DQNConfig
        net = MLP(in_features=width, out_features=N_ACTIONS, num_cells=list(c.hidden))
        self.qnet = TensorDictSequential(self.encode, QValueActor(net, in_keys=["net_in"], spec=self.env.action_spec))
        if c.exploration == "epsilon":
            self.explore = EGreedyModule(self.env.action_spec, eps_init=c.eps_init, eps_end=c.eps_end,
                                         annealing_num_steps=c.eps_steps)
        else:
            self.explore = BoltzmannModule(c.temperature)
        self.policy = TensorDictSequential(self.qnet, self.explore)
        self.loss = DQNLoss(self.qnet, action_space=self.env.action_spec, delay_value=True)
        self.loss.make_value_estimator(gamma=c.gamma)
        self.target = SoftUpdate(self.loss, tau=c.target_tau)
        self.optimizers = [torch.optim.Adam(self.loss.parameters(), lr=c.lr)]
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(c.buffer_size), batch_size=c.batch_size)

    def _build_ac(self, width: int) -> None:
        from torchrl.modules import MLP, ProbabilisticActor, ValueOperator
        from torchrl.objectives import A2CLoss
        from torchrl.objectives.value import TD0Estimator

        c = self.config
        assert isinstance(c, ACConfig)  # built only for an ACConfig
        logits = TensorDictModule(MLP(in_features=width, out_features=N_ACTIONS, num_cells=list(c.hidden)),
                                  in_keys=["net_in"], out_keys=["logits"])
        self.actor = ProbabilisticActor(TensorDictSequential(self.encode, logits), in_keys=["logits"],
                                        distribution_class=torch.distributions.Categorical, return_log_prob=True,
                                        spec=self.env.action_spec)
        self.critic = TensorDictSequential(self.encode, ValueOperator(
            MLP(in_features=width, out_features=1, num_cells=list(c.hidden)), in_keys=["net_in"]))
        if c.exploration == "epsilon":
            from torchrl.modules import EGreedyModule

            self.explore = EGreedyModule(self.env.action_spec, eps_init=c.eps_init, eps_end=c.eps_end,
                                         annealing_num_steps=c.eps_steps)
            self.policy = TensorDictSequential(self.actor, self.explore)
        else:
            self.policy = self.actor
        self.loss = A2CLoss(self.actor, self.critic, entropy_coeff=c.entropy_coeff, loss_critic_type="l2")
        self.loss.set_keys(value="state_value")
        self.estimator = TD0Estimator(gamma=c.gamma, value_network=self.critic)
        self.optimizers = [torch.optim.Adam(self.actor.parameters(), lr=c.lr_actor),
                           torch.optim.Adam(self.critic.parameters(), lr=c.lr_critic)]
        self.buffer = None

    def _collect_iter(self):
        if self._collector is None:
            from torchrl.collectors import Collector

            # whole episodes from a reset: a collector made afresh continues exactly (module docstring)
            self._collector = iter(Collector(self.env, self.policy, frames_per_batch=self.config.batch_frames,
                                             total_frames=-1, auto_register_policy_transforms=False))
        return self._collector

    def _collect(self):
        try:
            return next(self._collect_iter())
        except StepAbandoned:
            self._collector = None  # it stopped inside an episode: never continue it
            raise

    def stop_when(self, check: Callable[[], bool] | None) -> None:
        """Ask ``check`` before every environment step of a batch: when it returns True,
        :meth:`step` raises :class:`~trainers.learners.env.StepAbandoned` before the next episode
        with the people, leaving this learner as it was before the step (its networks, buffer,
        exploration schedule, visits and iteration change only once a batch is whole). A batch
        is 30 episodes with the people by default, minutes under noise: this is how a signal
        stops a run within one of them. ``None`` removes the check."""
        self.env.base_env.should_stop = check

    # ------------------------------------------------------------------ one episode
    def step(self) -> dict[str, float]:
        """Collect one episode, update, and return what the logs record."""
        data = self._collect()
        self.last_batch = data
        states = data["state"].reshape(-1).numpy()
        actions = data["action"].reshape(-1).numpy()
        np.add.at(self.visits, (states, actions), 1)
        self.iteration += data.numel()
        out: dict[str, float] = {"reward/env": float(data["next", "reward"].mean())}
        if self.config.exploration == "epsilon":  # anneal the EGreedyModule's epsilon
            self.explore.step(data.numel())
            out["exploration/epsilon"] = float(self.explore.eps)
        if isinstance(self.config, DQNConfig):
            self.buffer.extend(data.reshape(-1))
            losses = []
            if len(self.buffer) >= self.config.init_frames:
                for _ in range(self.config.updates_per_batch):
                    loss = self.loss(self.buffer.sample())["loss"]
                    self.optimizers[0].zero_grad()
                    loss.backward()
                    self.optimizers[0].step()
                    self.target.step()
                    losses.append(float(loss.detach()))
            if losses:
                out["loss/dqn"] = float(np.mean(losses))
        else:
            logs: dict[str, list[float]] = {"loss/actor": [], "loss/critic": [], "loss/entropy": []}
            for piece in data.reshape(-1).chunk(self.config.updates_per_batch):
                with torch.no_grad():
                    self.estimator(piece)  # advantage = TD(0) error, value_target = r + gamma V(s')
                terms = self.loss(piece)
                entropy = terms.get("loss_entropy", torch.zeros(()))
                total = terms["loss_objective"] + terms["loss_critic"] + entropy
                for opt in self.optimizers:
                    opt.zero_grad()
                total.backward()
                for opt in self.optimizers:
                    opt.step()
                for key, v in (("loss/actor", terms["loss_objective"]), ("loss/critic", terms["loss_critic"]),
                               ("loss/entropy", entropy)):
                    logs[key].append(float(v.detach()))
            out.update({k: float(np.mean(v)) for k, v in logs.items()})
        out["exploration/rate"] = self.exploration_rate
        return out

    # ------------------------------------------------------------------ measures
    def action_values(self) -> np.ndarray:
        """(1331, 27): DQN's Q-values, or the actor's logits, at every state."""
        from tensordict import TensorDict

        td = TensorDict({"state": torch.arange(N_STATES)}, batch_size=[N_STATES])
        with torch.no_grad():
            if self.kind == "dqn":
                return self.qnet(td)["action_value"].double().numpy()
            return self.actor.module[0](td)["logits"].double().numpy()

    def final_state(self) -> int:
        """The greedy rollout's last state from the start (final value)."""
        return greedy_rollout(self.action_values(), self.start)[-1]

    @property
    def exploration_rate(self) -> float:
        """Fraction of the 7,722 reachable state-action pairs (the ordered states', decision 21)
        in the collected data."""
        return float((self.visits > 0).sum()) / (N_ORDERED_STATES * N_ACTIONS)

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly (taken between episodes)."""
        sd = {"config": asdict(self.config), "kind": self.kind, "loss": self.loss.state_dict(),
              "optimizers": [o.state_dict() for o in self.optimizers], "visits": self.visits.copy(),
              "iteration": self.iteration, "rng": torch.get_rng_state()}
        if self.config.exploration == "epsilon":
            sd["explore"] = self.explore.state_dict()
        if self.kind == "dqn":
            sd["buffer"] = self.buffer.state_dict()
        return sd

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (the config must match)."""
        saved = sd.get("config")
        if isinstance(saved, dict):  # written before signals existed, when every reward was eq. 4.4
            saved = {"signal": "reward", **saved}
        if saved != asdict(self.config) or sd.get("kind") != self.kind:
            raise InvalidInputError(f"checkpoint was written with another {type(self.config).__name__}: "
                                    f"{sd.get('config')} != {asdict(self.config)}")
        self.loss.load_state_dict(sd["loss"])
        for o, s in zip(self.optimizers, sd["optimizers"], strict=False):
            o.load_state_dict(s)
        self.visits = np.array(sd["visits"], dtype=np.int64)
        self.iteration = int(sd["iteration"])
        if self.config.exploration == "epsilon":
            self.explore.load_state_dict(sd["explore"])
        if self.kind == "dqn":
            self.buffer.load_state_dict(sd["buffer"])
        # make the fresh collector now, then put torch's generator back where the checkpoint had
        # it: whatever building a collector draws, the uninterrupted run drew before its first episode
        self._collector = None
        self._collect_iter()
        torch.set_rng_state(sd["rng"])


class DQNLearner(DeepLearner):
    """DQN (Algorithm 7): :class:`DeepLearner` with a :class:`~trainers.learners.config.DQNConfig`."""

    Config = DQNConfig

    @classmethod
    def online(cls, feedback: ApproachFeedback, *, trials: int, seed: int) -> DQNLearner:
        """DQN set to learn online from one participant (``trainers.runs.approach_study``): one episode as
        long as the run, one frame per batch (every answer updates it before the next approach),
        one-hot states, the raw +1/-1 reward, one replay update per answer once 8 are stored
        (batches of 32), ε from 0.5 to 0 over the first half of the trials, ``tau = 0.05``."""
        return cls(feedback, DQNConfig(eps_init=0.5, eps_end=0.0, eps_steps=max(trials // 2, 1), init_frames=8,
                                       batch_size=32, updates_per_batch=1, target_tau=0.05,
                                       **_online(trials, seed)))


class DQNAnswersLearner(DQNLearner):
    """DQN paid by the episode's answers alone (``dqn-answers``, decision 24): :class:`DQNLearner`
    with ``signal="answers"`` (:class:`~trainers.learners.tabular.QAnswersLearner` says what that is)."""

    signal = "answers"


class ACLearner(DeepLearner):
    """Actor-critic (Algorithm 6): :class:`DeepLearner` with an :class:`~trainers.learners.config.ACConfig`."""

    Config = ACConfig

    @classmethod
    def online(cls, feedback: ApproachFeedback, *, trials: int, seed: int) -> ACLearner:
        """Actor-critic set to learn online from one participant: as :meth:`DQNLearner.online`'s
        episode, with a softmax policy and a critic that are tables (one-hot input, no hidden
        layer: the best setting of ``experiments/deep_sweep.py``), one A2C update per answer,
        actions sampled from the policy."""
        return cls(feedback, ACConfig(hidden=(), exploration="policy", updates_per_batch=1, **_online(trials, seed)))


def _online(trials: int, seed: int) -> dict[str, Any]:
    return {"episode_length": trials, "frames_per_batch": 1, "reward_transform": "raw", "seed": seed,
            "inputs": "onehot"}
