"""DQN (thesis Algorithm 7) and actor-critic (Algorithm 6) on the tuning problem, built from TorchRL.

Both act in a :class:`~trainers.env.TuningEnv` cut into episodes of ``episode_length`` steps from
the start state (:class:`torchrl.envs.StepCounter`), collected by a :class:`torchrl.collectors.Collector`
one whole episode per batch (``frames_per_batch = episode_length``, unless the config's
``frames_per_batch`` asks for fewer). One *iteration* is one
environment step (SPEC), so a learner advances by one batch (``episode_length`` iterations by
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
final value is :func:`torchprox.tuning.greedy_rollout` of the learned action values (DQN's
Q-values, or the actor's logits) at all 1,331 states. :meth:`DeepLearner.state_dict` holds the
networks, target network, optimisers, exploration schedule, replay buffer, visit counts,
iteration and torch's generator state. Batches are whole episodes that start with a reset, so a
collector made afresh on resume continues exactly where the old one was: a resumed run ends as
an uninterrupted one (tested).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn

from torchprox.approach import ApproachFeedback
from torchprox.errors import InvalidInputError
from torchprox.tuning import N_ACTIONS, N_STATES, FeedbackReward, greedy_rollout

from ._config import NUMBER, check_fields
from .env import _MEANS, REWARD_TRANSFORMS, TuningEnv

__all__ = ["ACConfig", "BoltzmannModule", "DQNConfig", "DeepLearner"]


#: Checks of the fields DQNConfig and ACConfig share (:func:`trainers._config.check_fields` specs).
_SHARED_CHECKS = [
    ("gamma", NUMBER, lambda v: 0 <= v < 1, "in [0, 1)"),
    ("hidden", tuple, lambda v: all(isinstance(h, int) and h > 0 for h in v), "positive ints"),
    ("inputs", str, lambda v: v in ("means", "onehot"), "'means' or 'onehot'"),
    ("eps_init", NUMBER, lambda v: 0 <= v <= 1, "in [0, 1]"),
    ("eps_end", NUMBER, lambda v: 0 <= v <= 1, "in [0, 1]"),
    ("eps_steps", int, lambda v: v >= 1, "an int >= 1"),
    ("episode_length", int, lambda v: v >= 1, "an int >= 1"),
    ("frames_per_batch", (int, type(None)), lambda v: v is None or v >= 1, "None or an int >= 1"),
    ("reward_transform", str, lambda v: v in REWARD_TRANSFORMS, f"one of {REWARD_TRANSFORMS}"),
    ("seed", int, lambda v: v >= 0, "an int >= 0"),
]


@dataclass(frozen=True)
class DQNConfig:
    """Settings of the DQN learner (Algorithm 7).

    Attributes:
        lr: Adam's learning rate (> 0). Default 1e-3.
        gamma: discount in [0, 1). Default 0.9.
        hidden: hidden layer widths of the Q-network. Default (64, 64).
        inputs: ``"onehot"`` (default; the state as a one-hot vector of 1,331, so the network
            can hold a spike at one state) or ``"means"`` (the three means; a smooth function of
            them misses the learning scenario's one-state spike: docs/learning.md §8).
        exploration: ``"epsilon"`` (default) or ``"boltzmann"``.
        eps_init, eps_end, eps_steps: ε annealed linearly over ``eps_steps`` frames. Defaults 1.0,
            0.05, 3000.
        temperature: Boltzmann temperature (> 0). Default 0.5.
        buffer_size: replay capacity in frames. Default 10,000.
        batch_size: replay sample size. Default 64.
        init_frames: frames collected before the first update. Default 300.
        updates_per_batch: gradient steps per collected episode. Default 30 (one per frame).
        target_tau: the soft target update's weight of the online network (in (0, 1]). Default 0.01.
        episode_length: steps per episode, from the start state. Default 30.
        frames_per_batch: frames collected between updates; None (default): one whole episode,
            ``episode_length``. Fewer lets updates come within an episode: the approach study
            (``trainers.approach``) collects 1 frame per batch from one long episode, so that every
            answer updates the learner before the next approach. ``torchprox learn`` keeps the
            default, under which a checkpoint falls between episodes and resumes exactly.
        reward_transform: the env's reward scale, ``"bound"`` (default), ``"log1p"`` or ``"raw"``
            (:mod:`trainers.env`).
        seed: torch's seed. Default 0.
    """

    lr: float = 1e-3
    gamma: float = 0.9
    hidden: tuple[int, ...] = (64, 64)
    inputs: str = "onehot"
    exploration: str = "epsilon"
    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_steps: int = 3000
    temperature: float = 0.5
    buffer_size: int = 10_000
    batch_size: int = 64
    init_frames: int = 300
    updates_per_batch: int = 30
    target_tau: float = 0.01
    episode_length: int = 30
    frames_per_batch: int | None = None
    reward_transform: str = "bound"
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(self.hidden))
        check_fields(self, [
            ("lr", NUMBER, lambda v: 0 < v < math.inf, "a finite number > 0"),
            ("exploration", str, lambda v: v in ("epsilon", "boltzmann"), "'epsilon' or 'boltzmann'"),
            ("temperature", NUMBER, lambda v: 0 < v < math.inf, "a finite number > 0"),
            ("buffer_size", int, lambda v: v >= 1, "an int >= 1"),
            ("batch_size", int, lambda v: v >= 1, "an int >= 1"),
            ("init_frames", int, lambda v: v >= 0, "an int >= 0"),
            ("updates_per_batch", int, lambda v: v >= 0, "an int >= 0"),
            ("target_tau", NUMBER, lambda v: 0 < v <= 1, "in (0, 1]"),
            *_SHARED_CHECKS,
        ])

    @property
    def batch_frames(self) -> int:
        """Frames per collected batch: ``frames_per_batch``, else one episode."""
        return self.episode_length if self.frames_per_batch is None else self.frames_per_batch


@dataclass(frozen=True)
class ACConfig:
    """Settings of the actor-critic learner (Algorithm 6).

    Attributes:
        lr_actor: ``alpha_theta``, the actor's learning rate (> 0). Default 3e-3.
        lr_critic: ``alpha_w``, the critic's learning rate (> 0). Default 1e-2.
        gamma: discount in [0, 1). Default 0.9.
        hidden: hidden layer widths of both networks. Default (64, 64).
        inputs: ``"means"`` (default) or ``"onehot"``.
        entropy_coeff: weight of the entropy bonus (>= 0; keeps the policy exploring). Default 0.01.
        exploration: ``"policy"`` (default): actions are sampled from the actor, which explores by
            its own spread and the entropy bonus; ``"epsilon"``: Algorithm 6's line 1, "choose
            a_t from pi using behaviour policy (e.g. ε-greedy)": an
            :class:`~torchrl.modules.EGreedyModule` replaces the sampled action by a uniform one
            with probability ε, annealed as DQN's. As in the thesis the update takes the taken
            action's ``log pi`` without an importance weight, so it is biased while ε is large.
        eps_init, eps_end, eps_steps: the ε schedule with ``exploration="epsilon"``. Defaults
            1.0, 0.05, 3000.
        updates_per_batch: the collected episode is cut into this many consecutive pieces, each
            one update in time order, its TD(0) errors taken with the critic as it then is. With
            ``episode_length`` pieces (one transition each) there is an update per step, as in
            Algorithm 6, but the episode was collected before any of them, so it only comes close
            to Algorithm 6's online updates; with 1, one update per episode. Must divide the
            frames per batch (``frames_per_batch``, else ``episode_length``). Default 1.
        episode_length: steps per episode, from the start state. Default 30.
        frames_per_batch: frames collected between updates, as :class:`DQNConfig`'s. Default None
            (one episode).
        reward_transform: the env's reward scale, ``"bound"`` (default), ``"log1p"`` or ``"raw"``
            (:mod:`trainers.env`).
        seed: torch's seed. Default 0.
    """

    lr_actor: float = 3e-3
    lr_critic: float = 1e-2
    gamma: float = 0.9
    hidden: tuple[int, ...] = (64, 64)
    inputs: str = "means"
    entropy_coeff: float = 0.01
    exploration: str = "policy"
    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_steps: int = 3000
    updates_per_batch: int = 1
    episode_length: int = 30
    frames_per_batch: int | None = None
    reward_transform: str = "bound"
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(self.hidden))
        check_fields(self, [
            ("lr_actor", NUMBER, lambda v: 0 < v < math.inf, "a finite number > 0"),
            ("lr_critic", NUMBER, lambda v: 0 < v < math.inf, "a finite number > 0"),
            ("entropy_coeff", NUMBER, lambda v: 0 <= v < math.inf, "a finite number >= 0"),
            ("exploration", str, lambda v: v in ("policy", "epsilon"), "'policy' or 'epsilon'"),
            *_SHARED_CHECKS,  # the batch size is checked before updates_per_batch divides it
            ("updates_per_batch", int, lambda v: v >= 1 and self.batch_frames % v == 0,
             f"an int >= 1 that divides the frames per batch ({self.batch_frames})"),
        ])

    @property
    def batch_frames(self) -> int:
        """Frames per collected batch: ``frames_per_batch``, else one episode."""
        return self.episode_length if self.frames_per_batch is None else self.frames_per_batch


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

    def __init__(self, inputs: str):
        super().__init__()
        self.inputs = inputs
        self.register_buffer("means", _MEANS.clone(), persistent=False)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        if self.inputs == "onehot":
            return nn.functional.one_hot(state.long(), N_STATES).to(torch.float32)
        return self.means[state.long()]

    @property
    def width(self) -> int:
        return N_STATES if self.inputs == "onehot" else 3


class DeepLearner:
    """DQN or actor-critic on a :class:`~torchrl.envs.TransformedEnv` of the tuning env (module docstring).

    Args:
        reward: the :class:`~torchprox.tuning.FeedbackReward` (shared memo), or a participant's
            :class:`~torchprox.approach.ApproachFeedback` (the approach study).
        config: a :class:`DQNConfig` or an :class:`ACConfig`.

    :attr:`last_batch` is the batch the latest :meth:`step` collected (a TensorDict of its
    transitions, ``("next", "state")`` among them).
    """

    def __init__(self, reward: FeedbackReward | ApproachFeedback, config: DQNConfig | ACConfig):
        from torchrl.envs import StepCounter, TransformedEnv

        if not isinstance(config, (DQNConfig, ACConfig)):
            raise InvalidInputError(f"config must be a DQNConfig or ACConfig, got {type(config).__name__}")
        self.config = config
        self.kind = "dqn" if isinstance(config, DQNConfig) else "ac"
        torch.manual_seed(config.seed)
        self.env = TransformedEnv(TuningEnv(reward, reward_transform=config.reward_transform),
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

    # ------------------------------------------------------------------ construction
    def _build_dqn(self, width: int) -> None:
        from torchrl.data import LazyTensorStorage, ReplayBuffer
        from torchrl.modules import MLP, EGreedyModule, QValueActor
        from torchrl.objectives import DQNLoss, SoftUpdate

        c = self.config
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
        return next(self._collect_iter())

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
        if self.kind == "dqn":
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
            logs = {"loss/actor": [], "loss/critic": [], "loss/entropy": []}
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
        """The greedy rollout's last state from the start (SPEC's final value)."""
        return greedy_rollout(self.action_values(), self.start)[-1]

    @property
    def exploration_rate(self) -> float:
        """Fraction of the 35,937 state-action pairs in the collected data."""
        return float((self.visits > 0).sum()) / (N_STATES * N_ACTIONS)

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
        if sd.get("config") != asdict(self.config) or sd.get("kind") != self.kind:
            raise InvalidInputError(f"checkpoint was written with another {type(self.config).__name__}: "
                                    f"{sd.get('config')} != {asdict(self.config)}")
        self.loss.load_state_dict(sd["loss"])
        for o, s in zip(self.optimizers, sd["optimizers"]):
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
