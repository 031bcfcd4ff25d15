"""One learning run, as ``torchprox learn`` runs it: :func:`learn`.

A run tunes the robot's model (``thesis-initial``) on a scenario's people (``thesis-truth``,
their hidden model) with one trainer, and writes to ``out``:

* ``tb/``: TensorBoard events under fixed tag namespaces: ``reward/`` (R of eq. 4.4), ``social_map_error/``,
  ``ID/``, ``UD/``, ``dL/``, ``loss/``, ``exploration/`` and ``mf/<input>/<term>/<parameter>`` for
  every MF parameter; the MF plots as figures (``mf/plot``, first and last iteration); the
  resolved config as text, and as hparams with the final measures;
* ``summary.json`` (:data:`SUMMARY_KEYS` and more), ``config.json``;
* the learned model as ``model.json`` (a :class:`~torchprox.social.SocialModel`), ``model.fll``,
  ``model.fcl``, ``model.onnx``;
* ``memberships.png`` (learned beside the truth), ``maps.png`` (initial, learned and true social
  maps), ``curves.png`` (learning curves);
* ``checkpoint.pt``, written atomically every ``checkpoint_every`` iterations, at the end, and
  when SIGINT or SIGTERM arrives (the run then exits with :class:`Interrupted`). ``resume=True``
  continues from it; the resumed run ends exactly as an uninterrupted one with the same seed
  (the checkpoint holds the trainer's whole state, the curves and the iteration; events after
  the checkpoint are purged from TensorBoard on resume).

Trainers: ``"q"`` and ``"r"`` (:mod:`trainers.tabular`), ``"dqn"`` and ``"ac"``
(:mod:`trainers.deep`, TorchRL; they step in whole episodes, so their iteration count is rounded
up to one), all 5,000 iterations by default; ``"gradient"`` (:mod:`trainers.gradient`, stops by
itself at convergence, at most 100).
"""

from __future__ import annotations

import json
import math
import signal
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchprox import atomic_path, atomic_write_text, export_model
from torchprox.errors import InvalidInputError, TorchproxError
from torchprox.scenarios import load_scenario
from torchprox.social import SocialModel
from torchprox.tuning import FeedbackReward, default_cache_dir, fis_gap, means_of, set_relationship_means, state_of

__all__ = ["SUMMARY_KEYS", "TRAINERS", "Interrupted", "LearnConfig", "learn", "learning_time"]

TRAINERS = ("q", "r", "dqn", "ac", "gradient")
SUMMARY_KEYS = ("trainer", "seed", "iterations", "learning_time", "social_map_error_initial", "social_map_error_final",
                "reward_initial", "reward_final", "exploration_rate", "interaction_degree_initial",
                "interaction_degree_final", "unacceptable_degree_initial", "unacceptable_degree_final", "wall_seconds",
                "fis_gap_initial", "fis_gap_final")
_CHECKPOINT = "checkpoint.pt"
_CHECKPOINT_FORMAT = "torchprox.learn-checkpoint"


class Interrupted(TorchproxError):
    """The run stopped on SIGINT or SIGTERM after writing its checkpoint (``--resume`` continues)."""


@dataclass(frozen=True)
class LearnConfig:
    """One learning run (``torchprox learn``'s options).

    Attributes:
        trainer: one of :data:`TRAINERS`.
        scenario: built-in name or scenario file (default ``learning``, SPEC's learning scenario).
        iterations: iterations in total, across resumes (None: the trainer's default; the
            gradient trainer may stop earlier, at convergence).
        seed: the trainer's seed.
        out: output folder.
        resume: continue from ``out``'s checkpoint (an error without one).
        overwrite: start afresh in an ``out`` that holds a run: its checkpoint and TensorBoard
            events are deleted first (otherwise that is an error, so that no run is lost by accident).
        checkpoint_every: iterations between checkpoints (>= 1).
        cache_dir: the reward cache's folder (default :func:`torchprox.tuning.default_cache_dir`).
        options: trainer settings (fields of ``TabularConfig`` or ``GradientConfig``).
    """

    trainer: str = "gradient"
    scenario: str = "learning"
    iterations: int | None = None
    seed: int = 0
    out: str = "runs/learn"
    resume: bool = False
    overwrite: bool = False
    checkpoint_every: int = 500
    cache_dir: str | None = None
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.resume and self.overwrite:
            raise InvalidInputError("resume and overwrite exclude each other")
        if self.trainer not in TRAINERS:
            raise InvalidInputError(f"trainer must be one of {TRAINERS}, got {self.trainer!r}")
        for name, low in (("seed", 0), ("checkpoint_every", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise InvalidInputError(f"{name} must be an int >= {low}, got {v!r}")
        if self.iterations is not None and (isinstance(self.iterations, bool) or not isinstance(self.iterations, int)
                                            or self.iterations < 1):
            raise InvalidInputError(f"iterations must be None or an int >= 1, got {self.iterations!r}")


def learning_time(curve, final: float | None = None, iterations=None) -> int:
    """SPEC's learning time: the first iteration after which ``curve`` stays within 5 % of
    ``|initial - final|`` of its final value. ``curve[k]`` is the value after iteration
    ``iterations[k]`` (default ``k``; ``curve[0]`` the initial one, at iteration 0), so a curve
    recorded once per episode gives its answer in iterations, not episodes. ``final`` defaults
    to ``curve[-1]``; when even the last point lies outside the band, the answer is the last
    point's iteration. 0 when the curve never leaves the band (flat, or empty)."""
    c = np.asarray(curve, dtype=np.float64)
    if c.size == 0:
        return 0
    its = np.arange(c.size) if iterations is None else np.asarray(iterations, dtype=np.int64)
    if its.shape != c.shape:
        raise InvalidInputError(f"iterations must match the curve's length {c.size}, got shape {its.shape}")
    end = float(c[-1]) if final is None else float(final)
    band = 0.05 * abs(float(c[0]) - end)
    outside = np.flatnonzero(np.abs(c - end) > band)
    if not outside.size:
        return 0
    k = int(outside[-1]) + 1
    return int(its[k]) if k < c.size else int(its[-1])


@contextmanager
def _signals_to_flag(flag: dict[str, int]):
    """The first SIGINT/SIGTERM sets ``flag["signal"]`` instead of killing the run; the loop then
    checkpoints and stops after the current iteration. The previous handlers come back on that
    first signal and on exit. (Signals can only be handled on the main thread: elsewhere the run
    has no handler, and an interrupted run loses what came after its last checkpoint.)"""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    def handler(signum, _frame):
        flag["signal"] = signum
        for s, h in old.items():  # a second signal acts as usual: Ctrl-C twice aborts at once
            signal.signal(s, h)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _mf_scalars(model: SocialModel) -> dict[str, float]:
    out = {}
    spec = model.fis.spec()
    for var in spec["inputs"]:
        for term, s in var["terms"].items():
            for k, v in s.items():
                if k != "type":
                    out[f"mf/{var['name']}/{term}/{k}"] = float(v)
    for term, s in spec["output"]["terms"].items():
        for k, v in s.items():
            if k != "type":
                out[f"mf/lateral_spread/{term}/{k}"] = float(v)
    return out


class _Tabular:
    """Adapter: a tabular learner behind the run loop's interface."""

    default_iterations = 5000

    def __init__(self, algorithm: str, reward: FeedbackReward, base: SocialModel, options: dict[str, Any], seed: int):
        from .env import TuningEnv
        from .tabular import TabularConfig, TabularLearner

        self.reward, self.base = reward, base
        config = TabularConfig(algorithm=algorithm, seed=seed, **options)
        self.learner = TabularLearner(TuningEnv(reward, reward_transform=config.reward_transform), config)
        self.config = asdict(self.learner.config)

    def done(self, iterations: int) -> bool:
        return self.learner.iteration >= iterations

    def step(self) -> dict[str, float]:
        out = self.learner.step()
        rec = self.reward(out["state"])
        # the learner's current answer is its greedy rollout's end (SPEC's final value): its curve
        # is the one the learning time is read from; "visited" is where the exploring walk stands
        greedy = self.reward(self.learner.final_state())
        return {"reward/R": greedy.reward, "reward/env": out["reward"], "reward/visited": rec.reward,
                "social_map_error/E": greedy.social_map_error, "social_map_error/visited": rec.social_map_error,
                "ID/value": greedy.interaction_degree, "UD/value": greedy.unacceptable_degree, "dL/m": greedy.dl,
                "loss/td_error": out["td_error"], "exploration/rate": self.learner.exploration_rate,
                **({"loss/rho": out["rho"]} if self.learner.config.algorithm == "r" else {})}

    def current_model(self) -> SocialModel:
        return set_relationship_means(self.base, means_of(self.learner.state))

    def final_model(self) -> SocialModel:
        return set_relationship_means(self.base, means_of(self.learner.final_state()))

    def exploration_rate(self) -> float | None:
        return self.learner.exploration_rate

    @property
    def iteration(self) -> int:
        return self.learner.iteration

    def state_dict(self) -> dict[str, Any]:
        return self.learner.state_dict()

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        self.learner.load_state_dict(sd)


class _Deep(_Tabular):
    """Adapter: DQN or actor-critic (:mod:`trainers.deep`) behind the run loop's interface."""

    def __init__(self, kind: str, reward: FeedbackReward, base: SocialModel, options: dict[str, Any], seed: int):
        from .deep import ACConfig, DeepLearner, DQNConfig

        self.reward, self.base = reward, base
        if "frames_per_batch" in options:
            raise InvalidInputError("frames_per_batch is for online learning (the approach study): torchprox learn "
                                    "collects whole episodes, so that a checkpoint falls between them and resumes exactly")
        cfg = (DQNConfig if kind == "dqn" else ACConfig)(seed=seed, **options)
        self.learner = DeepLearner(reward, cfg)
        self.config = asdict(cfg)

    def step(self) -> dict[str, float]:
        out = self.learner.step()
        greedy = self.reward(self.learner.final_state())
        return {"reward/R": greedy.reward, "social_map_error/E": greedy.social_map_error,
                "ID/value": greedy.interaction_degree, "UD/value": greedy.unacceptable_degree, "dL/m": greedy.dl, **out}

    def current_model(self) -> SocialModel:
        return self.final_model()


class _Gradient:
    """Adapter: the gradient trainer behind the run loop's interface."""

    def __init__(self, reward: FeedbackReward, base: SocialModel, options: dict[str, Any], seed: int):
        from .gradient import GradientConfig, GradientTrainer

        self.reward = reward
        self.trainer = GradientTrainer(base, reward.truth, reward.scenario, GradientConfig(seed=seed, **options))
        self.config = asdict(self.trainer.config)
        # --iterations caps the run; the trainer's own limit (max_iterations, 100) caps it too
        self.default_iterations = self.trainer.config.max_iterations

    def done(self, iterations: int) -> bool:
        return self.trainer.done or self.trainer.iteration >= iterations

    def step(self) -> dict[str, float]:
        out = self.trainer.step()
        scalars = {"loss/surrogate": out["loss"], "loss/grad_norm": out["grad_norm"],
                   "social_map_error/E": self.reward.social_map_error(self.trainer.model)}
        if self.trainer.iteration % 10 == 0 or self.trainer.done:  # a full task plan: every 10 steps
            rec = self.reward.evaluate_model(self.trainer.model)
            scalars.update({"reward/R": rec.reward, "ID/value": rec.interaction_degree,
                            "UD/value": rec.unacceptable_degree, "dL/m": rec.dl})
        return scalars

    def current_model(self) -> SocialModel:
        return self.trainer.model

    def final_model(self) -> SocialModel:
        return self.trainer.model

    def exploration_rate(self) -> float | None:
        return None

    @property
    def iteration(self) -> int:
        return self.trainer.iteration

    def state_dict(self) -> dict[str, Any]:
        return self.trainer.state_dict()

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        self.trainer.load_state_dict(sd)


def _save_checkpoint(out: Path, config: LearnConfig, learner, history: list[dict[str, float]], wall: float,
                     reward: FeedbackReward) -> None:
    reward.save()  # keep the rewards evaluated so far for later runs of the same problem
    doc = {"format": _CHECKPOINT_FORMAT, "config": asdict(config) | {"resume": False, "overwrite": False}, "learner": learner.state_dict(),
           "history": history, "wall_seconds": wall}
    with atomic_path(out / _CHECKPOINT) as tmp:
        torch.save(doc, tmp)


def _load_checkpoint(out: Path, config: LearnConfig) -> dict[str, Any]:
    path = out / _CHECKPOINT
    if not path.exists():
        raise InvalidInputError(f"--resume: {out} holds no checkpoint ({_CHECKPOINT}); start the run without --resume")
    try:
        doc = torch.load(path, weights_only=False)
    except Exception as exc:  # torch raises several types for a damaged file
        raise InvalidInputError(f"{path}: unreadable checkpoint ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != _CHECKPOINT_FORMAT:
        raise InvalidInputError(f"{path}: not a torchprox learn checkpoint")
    mine = asdict(config) | {"resume": False, "overwrite": False}
    theirs = dict(doc["config"])
    free = ("iterations", "out", "checkpoint_every")  # how far, where and how often: not what the run is
    if {k: v for k, v in theirs.items() if k not in free} != {k: v for k, v in mine.items() if k not in free}:
        raise InvalidInputError(f"{path} was written by another run configuration: {theirs} (this run: {mine})")
    return doc


def learn(config: LearnConfig, *, progress: bool = True) -> dict[str, Any]:
    """Run ``config`` (module docstring); returns the summary (also written as summary.json).

    Raises:
        Interrupted: SIGINT or SIGTERM arrived; the checkpoint holds the run so far.
        InvalidInputError: bad options, ``resume`` without a checkpoint, or a checkpoint of
            another configuration.
    """
    from torch.utils.tensorboard import SummaryWriter

    from torchprox.plotting import plot_memberships, save_figure

    if not isinstance(config, LearnConfig):
        raise InvalidInputError(f"config must be a LearnConfig, got {type(config).__name__}")
    out = Path(config.out)
    if not config.resume and (out / _CHECKPOINT).exists():
        if not config.overwrite:
            raise InvalidInputError(f"{out} already holds a run ({_CHECKPOINT}): pass --resume to continue it, "
                                    "--overwrite to start it afresh, or choose another --out")
        import shutil

        (out / _CHECKPOINT).unlink()
        shutil.rmtree(out / "tb", ignore_errors=True)
    scenario = load_scenario(config.scenario)
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    base = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    reward = FeedbackReward(scenario, truth=truth, base=base,
                            cache_dir=default_cache_dir() if config.cache_dir is None else config.cache_dir)
    try:
        if config.trainer == "gradient":
            learner = _Gradient(reward, base, config.options, config.seed)
        elif config.trainer in ("dqn", "ac"):
            learner = _Deep(config.trainer, reward, base, config.options, config.seed)
        else:
            learner = _Tabular(config.trainer, reward, base, config.options, config.seed)
    except TypeError as exc:  # an option the trainer's config has no field for
        raise InvalidInputError(f"bad trainer option for {config.trainer!r}: {exc}") from None
    iterations = config.iterations or learner.default_iterations
    history: list[dict[str, float]] = []
    wall_before = 0.0
    if config.resume:
        doc = _load_checkpoint(out, config)
        learner.load_state_dict(doc["learner"])
        history = list(doc["history"])
        wall_before = float(doc["wall_seconds"])
    start_iteration = learner.iteration
    t0 = time.perf_counter()
    initial = reward.evaluate_model(base)
    # the checkpoint at iteration T holds step T's events: purge only what came after it
    writer = SummaryWriter(str(out / "tb"), purge_step=start_iteration + 1 if config.resume else None)
    resolved = {"learn": asdict(config), "trainer": learner.config, "iterations": iterations,
                "reward_cache": str(reward.cache_path), "scenario": scenario.to_dict()}
    atomic_write_text(out / "config.json", json.dumps(resolved, indent=1, default=str) + "\n")
    if start_iteration == 0:
        writer.add_text("config", "```\n" + json.dumps(resolved, indent=1, default=str) + "\n```", 0)
        writer.add_figure("mf/plot", plot_memberships(base.fis, compare=truth.fis,
                                                      labels=("initial", "thesis-truth")), 0)
        for k, v in _mf_scalars(base).items():
            writer.add_scalar(k, v, 0)
    flag: dict[str, int] = {}
    last_checkpoint = start_iteration
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=iterations, initial=start_iteration, desc=f"learn {config.trainer}", unit="it", leave=False)
    try:
        with _signals_to_flag(flag):
            while not learner.done(iterations):
                before = learner.iteration
                scalars = learner.step()
                it = learner.iteration
                history.append({"iteration": it, **scalars})
                for k, v in scalars.items():
                    if math.isfinite(v):
                        writer.add_scalar(k, v, it)
                if config.trainer == "gradient":
                    for k, v in _mf_scalars(learner.current_model()).items():
                        writer.add_scalar(k, v, it)
                if bar is not None:
                    bar.update(it - before)
                if "signal" in flag:
                    _save_checkpoint(out, config, learner, history, wall_before + time.perf_counter() - t0, reward)
                    writer.flush()
                    name = signal.Signals(flag["signal"]).name
                    raise Interrupted(f"{name} at iteration {it}: checkpoint written to {out / _CHECKPOINT}; "
                                      "rerun with --resume to continue")
                if it // config.checkpoint_every > last_checkpoint // config.checkpoint_every:
                    last_checkpoint = it
                    _save_checkpoint(out, config, learner, history, wall_before + time.perf_counter() - t0, reward)
    finally:
        if bar is not None:
            bar.close()
    wall = wall_before + time.perf_counter() - t0
    _save_checkpoint(out, config, learner, history, wall, reward)

    final_model = learner.final_model()
    final = reward.evaluate_model(final_model)
    for k, v in _mf_scalars(final_model).items():
        writer.add_scalar(k, v, learner.iteration)
    writer.add_figure("mf/plot", plot_memberships(final_model.fis, compare=truth.fis,
                                                  labels=("learned", "thesis-truth")), learner.iteration)
    curve = [initial.social_map_error] + [h["social_map_error/E"] for h in history]
    at = [0] + [h["iteration"] for h in history]
    summary = {
        "trainer": config.trainer, "seed": config.seed, "scenario": scenario.name, "iterations": learner.iteration,
        "learning_time": learning_time(curve, final.social_map_error, at),
        "social_map_error_initial": initial.social_map_error, "social_map_error_final": final.social_map_error,
        "reward_initial": initial.reward, "reward_final": final.reward,
        "exploration_rate": learner.exploration_rate(),
        "interaction_degree_initial": initial.interaction_degree, "interaction_degree_final": final.interaction_degree,
        "unacceptable_degree_initial": initial.unacceptable_degree,
        "unacceptable_degree_final": final.unacceptable_degree, "dl_initial": initial.dl, "dl_final": final.dl,
        "means_initial": list(initial.means), "means_final": list(final.means), "means_true": [0.1, 0.3, 0.8],
        "fis_gap_initial": fis_gap(base, truth), "fis_gap_final": fis_gap(final_model, truth),
        "wall_seconds": wall, "reward_cache": str(reward.cache_path),
    }
    if config.trainer != "gradient":
        summary["final_state"] = state_of(final.means)
    writer.add_hparams({"trainer": config.trainer, "seed": config.seed, **{k: v for k, v in learner.config.items()
                                                                          if isinstance(v, (int, float, str))}},
                       {"hparam/social_map_error_final": final.social_map_error, "hparam/reward_final": final.reward},
                       run_name=".")
    writer.close()
    written = [atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")]
    for suffix in (".json", ".fll", ".fcl", ".onnx"):
        written.append(export_model(final_model, out / f"model{suffix}"))
    written += _figures(out, reward, base, final_model, truth, history, save_figure)
    summary["written"] = [str(p) for p in written]
    return summary


def _figures(out: Path, reward: FeedbackReward, initial: SocialModel, final: SocialModel, truth: SocialModel,
             history: list[dict[str, float]], save_figure) -> list[Path]:
    import matplotlib.pyplot as plt

    from torchprox.costmap import social_cost_map
    from torchprox.plotting import plot_memberships

    s = reward.scenario
    grid, people = s.grid(), s.people.to(torch.float64)
    robot = torch.tensor(s.start, dtype=torch.float64)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    with torch.no_grad():
        maps = [social_cost_map(m, people, robot, grid) for m in (initial, final, truth)]
    for ax, c, title in zip(axes, maps, ("initial (thesis-initial)", "learned", "true (thesis-truth)")):
        im = ax.imshow(c.numpy(), origin="lower", extent=grid.extent, cmap="magma_r", vmin=0, vmax=1)
        ax.plot(people[:, 0], people[:, 1], "c.", ms=8)
        ax.set_title(f"social map, {title}")
    fig.colorbar(im, ax=axes, shrink=0.8, label="cost")
    paths = [save_figure(fig, out / "maps.png")]
    paths.append(save_figure(plot_memberships(final.fis, compare=truth.fis, labels=("learned", "thesis-truth")),
                             out / "memberships.png"))
    keys = [k for k in ("social_map_error/E", "reward/R", "loss/surrogate", "exploration/rate")
            if any(k in h for h in history)]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.5 * len(keys), 3.6), squeeze=False)
    for ax, k in zip(axes[0], keys):
        pts = [(h["iteration"], h[k]) for h in history if k in h]
        ax.plot([p[0] for p in pts], [p[1] for p in pts], lw=1)
        ax.set_title(k)
        ax.set_xlabel("iteration")
        if k in ("social_map_error/E", "loss/surrogate"):
            ax.set_yscale("log")
    fig.tight_layout()
    paths.append(save_figure(fig, out / "curves.png"))
    return paths
