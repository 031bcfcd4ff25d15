"""The learners' settings: one frozen dataclass per learner, the one source of their defaults.

They live here, apart from the learners, so that reading them (``torchprox learn --help`` builds its
help from their fields and docs) needs neither TorchRL nor the learners' modules. Every field is
checked on construction with :class:`torchprox.validate.FieldChecks`: a bad value raises
:class:`~torchprox.errors.InvalidInputError` naming ``Class.field``.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from dataclasses import dataclass
from typing import Any

from torchprox.feedback.sources import REWARD_SIGNALS
from torchprox.validate import FieldChecks, check_instance, check_int

__all__ = [
    "DEFAULT_ITERATIONS",
    "DESIGNS",
    "ESTIMATES",
    "EXPLORATIONS",
    "PARAMETER_SETS",
    "PROBE_BEARINGS",
    "REWARD_SIGNALS",
    "REWARD_TRANSFORMS",
    "ACConfig",
    "DQNConfig",
    "GradientConfig",
    "OracleConfig",
    "SurrogateConfig",
    "TabularConfig",
    "field_docs",
]

#: The tuning env's reward scales (:mod:`trainers.learners.env`).
REWARD_TRANSFORMS = ("bound", "log1p", "raw")
#: The tabular learners' action selections.
EXPLORATIONS = ("epsilon", "boltzmann")
#: What the gradient learner tunes: the three relationship means, or every FIS parameter.
PARAMETER_SETS = ("means", "all")
#: Where the gradient learner stops around each person (:class:`GradientConfig`).
PROBE_BEARINGS = ("sides", "uniform", "start")
#: How the gradient learner chooses each stop (:class:`GradientConfig`): at its model's interaction
#: boundary, uniformly over the front cone and the head distances, for the expected information
#: about the means among stops predicted safe, or along the survey's staircase.
DESIGNS = ("boundary", "random", "informative", "staircase")
#: What the gradient learner's model holds after each episode: the maximum-likelihood fit, or the
#: relationship means replaced by their posterior mean (:class:`GradientConfig`).
ESTIMATES = ("fit", "posterior-mean")
#: The RL learners' iterations in a run that does not say (the thesis' 5,000).
DEFAULT_ITERATIONS = 5000


class _Episodes:
    """What DQNConfig and ACConfig share beyond their fields: the frames of a collected batch."""

    episode_length: int
    frames_per_batch: int | None

    @property
    def batch_frames(self) -> int:
        """Frames per collected batch: ``frames_per_batch``, else one episode."""
        return self.episode_length if self.frames_per_batch is None else self.frames_per_batch


def _tuple_hidden(cfg: Any) -> None:
    """A list of widths (as JSON and ``--set hidden=[64]`` give it) becomes the frozen tuple."""
    if isinstance(cfg.hidden, list):
        object.__setattr__(cfg, "hidden", tuple(cfg.hidden))


def _signal_checks(c: FieldChecks, cfg: Any) -> None:
    """``signal`` is one of :data:`REWARD_SIGNALS`, and ``"answers"`` (a reward in [-1, 1]) is not
    put through ``log1p``."""
    c.choice("signal", REWARD_SIGNALS)
    if cfg.signal == "answers" and cfg.reward_transform == "log1p":
        raise c.fail("reward_transform", "'bound' or 'raw' with signal='answers' (log1p of its -1 is -inf)")


def _episode_checks(c: FieldChecks, cfg: Any) -> None:
    """The fields DQNConfig and ACConfig share."""
    c.number("gamma", lo=0, hi=1, hi_open=True)
    check_instance(c.prefix + "hidden", cfg.hidden, tuple, "a tuple of positive ints")
    for i, h in enumerate(cfg.hidden):
        check_int(f"{c.prefix}hidden[{i}]", h, at_least=1)
    c.choice("inputs", ("means", "onehot"))
    c.number("eps_init", lo=0, hi=1)
    c.number("eps_end", lo=0, hi=1)
    c.int("eps_steps", at_least=1)
    c.int("episode_length", at_least=1)
    if cfg.frames_per_batch is not None:
        c.int("frames_per_batch", at_least=1, what="None or an int >= 1")
    c.choice("reward_transform", REWARD_TRANSFORMS)
    _signal_checks(c, cfg)
    c.int("seed", at_least=0)


@dataclass(frozen=True)
class TabularConfig:
    """Settings of :class:`~trainers.learners.tabular.TabularLearner` (one source of defaults).

    Attributes:
        algorithm: ``"q"`` (Algorithm 4) or ``"r"`` (Algorithm 5).
        alpha: learning rate ``alpha`` in (0, 1]. Default 1.0, chosen for the thesis' noise-free
            protocol, where rewards and transitions are deterministic and a full step loses
            nothing to noise (docs/learning.md §4.5 gives the sweep behind the defaults; under
            the default noise of decision 17 the defaults have not been swept).
        gamma: discount ``gamma`` in [0, 1) (Q-learning only). Default 0.9.
        beta: average-reward step ``beta`` in (0, 1] (R-learning only). Default 0.01.
        rho_init: the average reward ``rho`` at the start (R-learning only; a finite number).
            Default 0. The continuing approach study starts it at the largest reward, 1 (module
            docstring: with ``epsilon = 0`` a start of 0 let a +1/-1 loop rise above the untried
            actions, and the robot never tried staying at a comfortable stop).
        exploration: ``"epsilon"`` (default) or ``"boltzmann"``.
        epsilon: probability of a random action in [0, 1]. Default 0.7.
        temperature: Boltzmann temperature (> 0, reward units). Default 0.5.
        q_init: initial value of every table entry. Default 0. A start of 1, the largest
            one-step reward on the ``"bound"`` scale (Q itself can reach ``1 / (1 - gamma)``),
            helps where a reward comes near the bound; where they all lie far below it, untried
            pairs stay above every learned value and the greedy rollout follows them
            (docs/learning.md §4.5).
        episode_length: steps after which the means go back to the start state (int >= 1), or
            None for one continuing trajectory. Default 30. The final value is a greedy rollout
            *from the start*, and one continuing trajectory leaves the start region for
            good after a few steps, so its table entries there are barely learned (on a smooth
            single-peak reward, 60,000 continuing steps still rolled out the wrong way).
        reward_transform: the env's reward scale, ``"bound"`` (default), ``"log1p"`` or ``"raw"``
            (:mod:`trainers.learners.env`); the env given to the learner must use it.
        signal: what each step's reward is made of (fixed by the learner's name): ``"reward"``
            (eq. 4.4; ``q``, ``r``, ``dqn``, ``ac``) or ``"answers"`` (the episode's answers alone,
            +1 comfortable, -1 too_close, -0.5 too_far, averaged; ``q-answers``, ``dqn-answers``;
            decision 24).
        seed: the generator's seed (int >= 0). Default 0.
    """

    algorithm: str = "q"
    alpha: float = 1.0
    gamma: float = 0.9
    beta: float = 0.01
    rho_init: float = 0.0
    exploration: str = "epsilon"
    epsilon: float = 0.7
    temperature: float = 0.5
    q_init: float = 0.0
    episode_length: int | None = 30
    reward_transform: str = "bound"
    signal: str = "reward"
    seed: int = 0

    def __post_init__(self) -> None:
        c = FieldChecks(self)
        c.choice("reward_transform", REWARD_TRANSFORMS)
        _signal_checks(c, self)
        c.choice("algorithm", ("q", "r"))
        c.choice("exploration", EXPLORATIONS)
        c.number("alpha", lo=0, hi=1, lo_open=True)
        c.number("gamma", lo=0, hi=1, hi_open=True)
        c.number("beta", lo=0, hi=1, lo_open=True)
        c.number("rho_init")
        c.number("epsilon", lo=0, hi=1)
        c.number("temperature", lo=0, lo_open=True)
        c.number("q_init")
        c.int("seed", at_least=0)
        if self.episode_length is not None:
            c.int("episode_length", at_least=1, what="None or an int >= 1")


@dataclass(frozen=True)
class DQNConfig(_Episodes):
    """Settings of the DQN learner (Algorithm 7).

    Attributes:
        lr: Adam's learning rate (> 0). Default 1e-3.
        gamma: discount in [0, 1). Default 0.9.
        hidden: hidden layer widths of the Q-network. Default (64, 64).
        inputs: ``"onehot"`` (default; the state as a one-hot vector of 1,331, so the network
            can hold a spike at one state) or ``"means"`` (the three means; a smooth function of
            them misses the learning scenario's one-state spike: docs/learning.md §4.6).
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
            (``trainers.runs.approach_study``) collects 1 frame per batch from one long episode, so that every
            answer updates the learner before the next approach. ``torchprox learn`` keeps the
            default, under which a checkpoint falls between episodes and resumes exactly.
        reward_transform: the env's reward scale, ``"bound"`` (default), ``"log1p"`` or ``"raw"``
            (:mod:`trainers.learners.env`).
        signal: what each step's reward is made of (fixed by the learner's name): ``"reward"``
            (eq. 4.4; ``q``, ``r``, ``dqn``, ``ac``) or ``"answers"`` (the episode's answers alone,
            +1 comfortable, -1 too_close, -0.5 too_far, averaged; ``q-answers``, ``dqn-answers``;
            decision 24).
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
    signal: str = "reward"
    seed: int = 0

    def __post_init__(self) -> None:
        _tuple_hidden(self)
        c = FieldChecks(self)
        c.number("lr", lo=0, lo_open=True)
        c.choice("exploration", ("epsilon", "boltzmann"))
        c.number("temperature", lo=0, lo_open=True)
        c.int("buffer_size", at_least=1)
        c.int("batch_size", at_least=1)
        c.int("init_frames", at_least=0)
        c.int("updates_per_batch", at_least=0)
        c.number("target_tau", lo=0, hi=1, lo_open=True)
        _episode_checks(c, self)


@dataclass(frozen=True)
class ACConfig(_Episodes):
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
            (:mod:`trainers.learners.env`).
        signal: what each step's reward is made of (fixed by the learner's name): ``"reward"``
            (eq. 4.4; ``q``, ``r``, ``dqn``, ``ac``) or ``"answers"`` (the episode's answers alone,
            +1 comfortable, -1 too_close, -0.5 too_far, averaged; ``q-answers``, ``dqn-answers``;
            decision 24).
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
    signal: str = "reward"
    seed: int = 0

    def __post_init__(self) -> None:
        _tuple_hidden(self)
        c = FieldChecks(self)
        c.number("lr_actor", lo=0, lo_open=True)
        c.number("lr_critic", lo=0, lo_open=True)
        c.number("entropy_coeff", lo=0)
        c.choice("exploration", ("policy", "epsilon"))
        _episode_checks(c, self)  # the batch size is checked before updates_per_batch divides it
        n = c.int("updates_per_batch", at_least=1)
        if self.batch_frames % n:
            raise c.fail("updates_per_batch", f"an int >= 1 that divides the frames per batch ({self.batch_frames})")


@dataclass(frozen=True)
class GradientConfig:
    """Settings of :class:`~trainers.learners.gradient.GradientLearner`: the maximum-likelihood fit of the
    people's answers (one source of defaults).

    Attributes:
        max_iterations: episodes (int >= 1); each approaches every person of the scenario once
            (5 interactions on the default scenario). Default 20: 100 interactions.
        parameters: ``"means"`` (default; the three relationship means, the RL learners' state)
            or ``"all"`` (every parameter of the FIS, with a prior toward the initial model).
        probe_z: the normalised distance at which the robot stops, under its current model (> 0).
            Default 3.0: the interaction boundary B_i, where an answer tells most about the spread
            (too_far or comfortable about as often once the model is right) and no stop is meant
            to intrude (2.0 would be the private boundary B_p).
        probe_bearing: where around each person it stops: ``"sides"`` (default; +-75 degrees,
            alternately left and right, the edge of the front cone, where the lateral spread that
            the FIS gives acts most, eq. 3.4), ``"uniform"`` (uniform over the front cone) or
            ``"start"`` (the bearing of the robot's start, clipped to the cone).
        fit_steps: Adam steps of each refit, warm-started from the last (int >= 1). Default 100.
        lr: Adam's learning rate (> 0). Default 0.03.
        answer_sd, lapse: the answer noise the learner assumes (its own model of people, not the
            simulator's settings): sd of the log boundary (> 0; default 0.10) and the probability
            of a neighbouring answer (in [0, 0.5]; default 0.05).
        prior_sd: sd of the Gaussian prior on every raw FIS parameter around the initial model,
            ``parameters="all"`` only (> 0; default 0.1, the best of 0.1, 0.3 and 1.0 for
            ``torchprox fit`` on simulated surveys, docs/learning.md §2).
        design: how each stop is chosen (:data:`DESIGNS`): ``"boundary"`` (default; at ``probe_z``
            along ``probe_bearing`` under the current model), ``"random"`` (bearing uniform over the
            front cone, +-75 degrees, head distance uniform over 0.5-3.5 m,
            :data:`~torchprox.feedback.posterior.DESIGN_DISTANCES_M`), ``"informative"`` (on a grid
            of the same cone and distances, the stop whose answer carries the most expected
            information about the three means under their grid posterior, among those whose
            predicted probability of ``too_close`` is at most ``max_too_close``; docs/learning.md
            §3.9) or ``"staircase"`` (the survey's design, which needs no model: per person one
            bearing 55-75 degrees to a side, and a staircase on the head distance from 3.5 m,
            :func:`torchprox.feedback.survey_step`).
        max_too_close: the safety bound of ``"informative"``: a stop's predicted probability of a
            ``too_close`` answer under the posterior (in (0, 1); default 0.05).
        design_cells: slices a side of the means' grid posterior that ``"informative"`` computes
            before each episode (2-200; default 30: 4,960 cells).
        design_draws: draws of the means from that posterior that predict each candidate stop's
            answers (int >= 2; default 128).
        estimate: the model after each episode (:data:`ESTIMATES`): ``"fit"`` (default; the
            maximum-likelihood fit) or ``"posterior-mean"`` (the fit with its relationship means set
            to their posterior mean on the ``design_cells`` grid: the estimate of least expected
            squared error, which a skewed or flat likelihood moves away from its mode).
        seed: seeds the learner's choice of stops (int >= 0). Default 0.
    """

    max_iterations: int = 20
    parameters: str = "means"
    probe_z: float = 3.0
    probe_bearing: str = "sides"
    fit_steps: int = 100
    lr: float = 0.03
    answer_sd: float = 0.10
    lapse: float = 0.05
    prior_sd: float = 0.1
    design: str = "boundary"
    max_too_close: float = 0.05
    design_cells: int = 30
    design_draws: int = 128
    estimate: str = "fit"
    seed: int = 0

    def __post_init__(self) -> None:
        c = FieldChecks(self)
        c.int("max_iterations", at_least=1)
        c.choice("parameters", PARAMETER_SETS)
        c.number("probe_z", lo=0, lo_open=True)
        c.choice("probe_bearing", PROBE_BEARINGS)
        c.int("fit_steps", at_least=1)
        c.number("lr", lo=0, lo_open=True)
        c.number("answer_sd", lo=0, lo_open=True)
        c.number("lapse", lo=0, hi=0.5)
        c.number("prior_sd", lo=0, lo_open=True)
        c.choice("design", DESIGNS)
        c.number("max_too_close", lo=0, hi=1, lo_open=True, hi_open=True)
        c.int("design_cells", at_least=2, at_most=200)
        c.int("design_draws", at_least=2)
        c.choice("estimate", ESTIMATES)
        c.int("seed", at_least=0)


@dataclass(frozen=True)
class OracleConfig:
    """Settings of :class:`~trainers.learners.oracle.OracleLearner`, the white-box upper bound that reads the
    hidden model (impossible with real people).

    Attributes:
        lr: Adam's learning rate (> 0). Default 0.01: a mean moves by about 0.01 per step, so 100
            steps can cross the whole [0, 1] range.
        max_iterations: the most optimiser steps (int >= 1). Default 100.
        tolerance: stop once the surrogate is at most this (>= 0; in squared spreads). Default
            1e-5: every approach pose within about 0.003 spreads of 2.5.
        parameters: ``"means"`` (default; the three relationship means, the RL learners' state)
            or ``"all"`` (every parameter of the FIS).
        seed: seeds torch's generator (the problem itself is deterministic). Default 0.
    """

    lr: float = 0.01
    max_iterations: int = 100
    tolerance: float = 1e-5
    parameters: str = "means"
    seed: int = 0

    def __post_init__(self) -> None:
        c = FieldChecks(self)
        c.number("lr", lo=0, lo_open=True)
        c.number("tolerance", lo=0)
        c.int("max_iterations", at_least=1)
        c.int("seed", at_least=0)
        c.choice("parameters", PARAMETER_SETS)


@dataclass(frozen=True)
class SurrogateConfig:
    """Settings of :class:`~trainers.learners.surrogate.SurrogateLearner` (``gradient-reward``):
    gradient ascent on a Gaussian-process surrogate of the episode reward, fitted to the
    (means, reward) pairs the learner has observed.

    Attributes:
        lengthscale: the squared-exponential kernel's length scale over the three means (> 0).
            Default 0.2: two grid steps, so that neighbouring states inform each other and a
            state three steps away barely does.
        kappa: the weight of the surrogate's standard deviation in the ascended objective,
            ``mean + kappa * sd`` (an upper confidence bound; >= 0). Default 2.0; 0 ascends the
            mean alone and explores only by ``restarts`` and ``jitter``.
        ascent_steps: gradient steps per proposal (int >= 1). Default 10.
        restarts: uniformly drawn starts of the ascent beside the incumbent and the latest
            state (int >= 0). Default 4. From the incumbent alone the ascent settles on the first
            local optimum of the surrogate (noise-free, 7 of 286 states in 300 episodes).
        step_size: how far one ascent step moves the means, along the normalised gradient
            (> 0, means units). Default 0.02: ten steps go at most 0.2, two grid steps.
        jitter: every start of the ascent is moved by a uniform draw of at most this much per
            mean (>= 0). Default 0.05.
        reward_transform: what the surrogate models: ``"log1p"`` (default; log(1 + R), which
            keeps the noise-free spike at the truth, 2,942 against a median 4.5, from flattening
            the rest of the landscape), ``"bound"`` (``R / bound``) or ``"raw"``.
        noise_floor: the least observation variance, as a fraction of the rewards' variance
            (> 0). Default 1e-3. The noise itself is estimated from repeated states (the pooled
            variance within them), so it is honest under noise and near the floor without it.
        seed: the jitter's generator (int >= 0). Default 0.
    """

    lengthscale: float = 0.2
    kappa: float = 2.0
    ascent_steps: int = 10
    restarts: int = 4
    step_size: float = 0.02
    jitter: float = 0.05
    reward_transform: str = "log1p"
    noise_floor: float = 1e-3
    seed: int = 0

    def __post_init__(self) -> None:
        c = FieldChecks(self)
        c.number("lengthscale", lo=0, lo_open=True)
        c.number("kappa", lo=0)
        c.int("ascent_steps", at_least=1)
        c.int("restarts", at_least=0)
        c.number("step_size", lo=0, lo_open=True)
        c.number("jitter", lo=0)
        c.choice("reward_transform", REWARD_TRANSFORMS)
        c.number("noise_floor", lo=0, lo_open=True)
        c.int("seed", at_least=0)


def field_docs(cls: type) -> dict[str, str]:
    """``{field: its description}`` from the ``Attributes:`` section of a config's docstring
    (a field documented together with others, ``eps_init, eps_end, eps_steps: ...``, gets the
    shared text); the one source of the CLI's help for ``--set``."""
    doc = inspect.getdoc(cls) or ""
    body = doc.split("Attributes:", 1)[1] if "Attributes:" in doc else ""
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, str] = {}
    current: list[str] = []
    for line in body.splitlines():
        m = re.match(r"    (\w+(?:, \w+)*): (.*)", line)
        if m and set(m.group(1).split(", ")) <= names:
            current = m.group(1).split(", ")
            for n in current:
                out[n] = m.group(2).strip()
        elif current and line.startswith("        "):
            for n in current:
                out[n] += " " + line.strip()
    # plain text for a terminal: :func:`~a.b` -> b, ``x`` -> x
    return {k: re.sub(r":\w+:`~?(?:[\w.]+\.)?([^`]+)`", r"\1", v).replace("``", "") for k, v in out.items()}
