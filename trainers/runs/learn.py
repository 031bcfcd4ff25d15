"""One learning run, as ``torchprox learn`` runs it: :func:`learn`.

A run tunes the robot's model (``thesis-initial``) on a scenario's simulated people (hidden
model ``thesis-truth`` or ``truth``; noise ``noise`` and ``flip``, decision 17) with one
learner, which is given a :class:`~torchprox.feedback.SimulatedFeedback` source and nothing else
(decision 19), and writes to ``out``:

* ``feedback.csv``: every interaction of the run (:mod:`torchprox.feedback.log`), rewritten
  atomically with each checkpoint, so that the run can be refitted offline (``torchprox fit``);

* ``tb/``: TensorBoard events under fixed tag namespaces: ``reward/`` (R of eq. 4.4), ``social_map_error/``,
  ``ID/``, ``UD/``, ``dL/``, ``fis_gap/`` (the experimenter's measures, made with the hidden model
  that the learner never sees), ``loss/``, ``feedback/`` (answers and interactions so far),
  ``exploration/`` and ``mf/<input>/<term>/<parameter>`` for
  every MF parameter; the MF plots as figures (``mf/plot``, first and last iteration); the
  resolved config as text, and as hparams with the final measures;
* ``config.json`` (the resolved settings) and ``checkpoint.pt``, written before anything else,
  so that a folder holding anything of a run is a valid, resumable run;
* ``summary.json`` (:data:`SUMMARY_KEYS` and more), written last: a folder without it is an
  incomplete run, which ``resume=True`` completes;
* the learned model as ``model.json`` (a :class:`~torchprox.social.SocialModel`), ``model.fll``,
  ``model.fcl``, ``model.onnx``;
* ``memberships.png`` (learned beside the truth), ``maps.png`` (initial, learned and true social
  maps), ``curves.png`` (learning curves);
* ``checkpoint.pt`` is rewritten atomically every ``checkpoint_every`` iterations, at the end,
  and when SIGINT or SIGTERM arrives during training (the run then raises :class:`Interrupted`).
  A signal in any other phase (the initial or final evaluation, the exports, the figures) also
  raises :class:`Interrupted`, leaving every file whole (all writes are atomic) and no
  ``summary.json``. ``resume=True`` continues from the checkpoint; the resumed run ends exactly
  as an uninterrupted one with the same seed (the checkpoint holds the trainer's whole state, the
  curves and the iteration; events after the checkpoint are purged from TensorBoard on resume).
  Resuming a complete run returns its summary; resuming it with more iterations trains on.
  Checkpoints are read with ``torch.load(weights_only=True)``: tensors and plain data only, so
  a foreign ``checkpoint.pt`` cannot run code; anything else is refused with
  :class:`~torchprox.errors.FileFormatError`.

Trainers: ``"q"`` and ``"r"`` (:mod:`trainers.learners.tabular`), ``"dqn"`` and ``"ac"``
(:mod:`trainers.learners.deep`, TorchRL; they step in whole episodes, so their iteration count is rounded
up to a whole number of episodes, 30 steps each by default: 100 asked run 120, and the run says
so), all 5,000 iterations by default (5 interactions each on the default scenario);
``"gradient"`` (:mod:`trainers.learners.gradient`, the maximum-likelihood fit of the answers, 20 episodes
of 5 interactions by default); ``"oracle"`` (:mod:`trainers.learners.oracle`, READS THE HIDDEN MODEL, an
upper bound: stops by itself at convergence, at most 100 steps, and asks nobody).
"""

from __future__ import annotations

import copy
import json
import math
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchprox import export_model
from torchprox.errors import FileFormatError, Interrupted, InvalidInputError
from torchprox.feedback import Noise, SimulatedFeedback, SimulatedPeople
from torchprox.feedback.log import InteractionLog, read_interactions, write_interactions
from torchprox.feedback.tuning import FeedbackReward, default_cache_dir, fis_gap, state_of
from torchprox.io import atomic_path, atomic_write_text, read_json
from torchprox.scenarios import load_scenario
from torchprox.social import SocialModel
from torchprox.validate import FieldChecks, check_choice, check_instance
from trainers.learners.base import LEARNERS, StepAbandoned, build_learner
from trainers.runs.folders import RunFolder, check_writable
from trainers.runs.interrupts import Stop, interrupts_raise, signal_name, signals_to_flag
from trainers.runs.tensorboard import mf_scalars, summary_writer

__all__ = [
    "OUTPUTS",
    "SUMMARY_KEYS",
    "Interrupted",
    "LearnConfig",
    "json_safe",
    "learn",
    "learning_time",
    "load_social_model",
    "load_truth",
    "own_criterion",
    "planned_iterations",
    "quiet_torchrl",
    "read_checkpoint",
    "read_summary",
]

SUMMARY_KEYS = ("trainer", "seed", "iterations", "learning_time", "social_map_error_initial", "social_map_error_final",
                "reward_initial", "reward_final", "exploration_rate", "interaction_degree_initial",
                "interaction_degree_final", "unacceptable_degree_initial", "unacceptable_degree_final", "wall_seconds",
                "fis_gap_initial", "fis_gap_final")
_CHECKPOINT = "checkpoint.pt"
_CHECKPOINT_FORMAT = "torchprox.learn-checkpoint"
_SUMMARY = "summary.json"
#: Everything a run writes into its folder. A folder holding any of them holds a run: a new run
#: refuses it (``overwrite`` deletes exactly these first), ``resume`` continues it.
_FEEDBACK = "feedback.csv"
OUTPUTS = (_CHECKPOINT, "config.json", _SUMMARY, _FEEDBACK, "model.json", "model.fll", "model.fcl", "model.onnx",
           "maps.png", "memberships.png", "curves.png", "tb")


@dataclass(frozen=True)
class LearnConfig:
    """One learning run (``torchprox learn``'s options).

    Attributes:
        trainer: a name of :data:`~trainers.learners.base.LEARNERS`.
        scenario: a built-in scenario's name or a scenario file (a visit or approach task).
        iterations: iterations in total, across resumes; None: the learner's default (the
            gradient learner may stop earlier, at convergence; dqn and ac round up to whole
            episodes).
        seed: the learner's seed.
        out: the output folder.
        resume: continue the run in ``out`` from its checkpoint (an error without one).
        overwrite: start afresh in an ``out`` that holds a run: that run's files (:data:`OUTPUTS`:
            checkpoint, TensorBoard events, summary, models, figures) are deleted first; without
            it that is an error, so that no run is lost by accident.
        checkpoint_every: iterations between checkpoints (>= 1).
        cache_dir: the reward cache's folder (None: :func:`torchprox.feedback.tuning.default_cache_dir`,
            ``$TORCHPROX_CACHE`` else ``~/.cache/torchprox``); the RL learners must be able to
            write there.
        options: the learner's settings: fields of its ``Config`` (:mod:`trainers.learners.config`;
            :func:`~trainers.learners.base.settable_fields`).
        truth: the simulated people's hidden model: a model file (``.json``, a SocialModel), or
            None for ``thesis-truth``. No learner but ``oracle`` reads it (decision 19).
        noise: sd of the log of each trial's factor on the people's boundaries (decision 17;
            default 0.10; 0 with ``flip`` 0 is noise-free).
        flip: probability that a person's answer is replaced by a neighbouring one (default 0.05).
        figures: draw ``maps.png``, ``memberships.png``, ``curves.png`` and the ``mf/plot``
            TensorBoard figures (default True). False for batch runs nobody looks at one by one:
            matplotlib's layout is about 8 s of a short run. Not part of what the run is: a run
            may be resumed with another value.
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
    truth: str | None = None
    noise: float = 0.10
    flip: float = 0.05
    figures: bool = True

    def __post_init__(self) -> None:
        if self.resume and self.overwrite:
            raise InvalidInputError("resume and overwrite exclude each other")
        c = FieldChecks(self)
        c.choice("trainer", tuple(LEARNERS))
        # numpy integers are taken, as Python ints: the config is saved as plain data
        object.__setattr__(self, "seed", c.int("seed", at_least=0))
        object.__setattr__(self, "checkpoint_every", c.int("checkpoint_every", at_least=1))
        if self.iterations is not None:
            object.__setattr__(self, "iterations", c.int("iterations", at_least=1,
                                                         what="an int >= 1 (or left out for the learner's default)"))
        c.text("scenario")
        c.text("out")
        c.bool("figures")
        if self.cache_dir is not None:
            c.text("cache_dir")
        if self.truth is not None:
            c.text("truth")
        object.__setattr__(self, "noise", c.number("noise", lo=0.0, hi=1.0))
        object.__setattr__(self, "flip", c.number("flip", lo=0.0, hi=0.5))
        if not isinstance(self.options, dict) or not all(isinstance(k, str) for k in self.options):
            raise c.fail("options", "a dict of setting name -> value")


def load_social_model(path, *, preset: str, option: str, role: str) -> SocialModel:
    """A :class:`~torchprox.social.SocialModel` in float64: the ``preset``'s for ``path`` None,
    else a model file's (``torchprox.load_model``). ``option`` and ``role`` name the command-line
    option and what the model is for, in the message when the file holds a SocialFIS alone.

    Raises:
        InvalidInputError: the file holds a SocialFIS alone (a whole model is needed).
        FileFormatError: the file is not a valid model file (the message names it).
    """
    from torchprox import load_model

    if path is None:
        return SocialModel.from_preset(preset, dtype=torch.float64)
    model = load_model(path)
    if not isinstance(model, SocialModel):
        raise InvalidInputError(f"{option} {os.fspath(path)}: holds a {type(model).__name__}; {role} must be a "
                                "SocialModel (export_model(model, 'model.json') of a SocialModel)")
    return model.to(torch.float64)


def load_truth(path: str | None) -> SocialModel:
    """The simulated people's hidden model: ``thesis-truth`` (float64) for None, else the
    :class:`~torchprox.social.SocialModel` of a model file (:func:`load_social_model`)."""
    return load_social_model(path, preset="thesis-truth", option="--truth", role="the people's hidden model")


def learning_time(curve, final: float | None = None, iterations=None) -> int:
    """learning time, in iterations: the first iteration after which ``curve`` stays within
    5 % of ``|initial - final|`` of its final value. ``curve[k]`` is the value after iteration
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


def _measures(reward: FeedbackReward, learner, gaps: dict[int, float], last: bool = False) -> dict[str, float]:
    """The task's measures of the learner's current model (the experimenter's view: they use the
    people's hidden model, and no learner sees them): from the reward memo when the model is a
    grid state (every iteration), else the social-map error every iteration and a full task plan
    every 10 iterations and at the run's ``last`` one; the FIS gap (``fis_gap/value``, memoised per grid state
    in ``gaps``); and the ``*/visited`` reward of where an exploring walk stands."""
    out: dict[str, float] = {}
    state = learner.grid_state
    if state is None:
        out["fis_gap/value"] = fis_gap(learner.model, reward.truth)
    else:
        if state not in gaps:
            gaps[state] = fis_gap(learner.model, reward.truth)
        out["fis_gap/value"] = gaps[state]
    walk = learner.walk_state
    if walk is not None:
        rec = reward(walk)
        out.update({"reward/visited": rec.reward, "social_map_error/visited": rec.social_map_error})
    if state is not None:
        rec = reward(state)
    else:
        out["social_map_error/E"] = reward.social_map_error(learner.model)
        if learner.iteration % 10 and not (learner.done or last):
            return out
        rec = reward.evaluate_model(learner.model)
    out.update({"reward/R": rec.reward, "social_map_error/E": rec.social_map_error, "ID/value": rec.interaction_degree,
                "UD/value": rec.unacceptable_degree, "dL/m": rec.dl})
    return out


def quiet_torchrl() -> None:
    """Keep torchrl's colour-coded INFO lines (its replay buffer's storage, ...) off the user's
    terminal: its warnings and errors only. torchrl sets its logger's level from
    ``$RL_LOGGING_LEVEL`` when imported, so this sets both (child processes inherit the variable)."""
    import logging

    os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")
    logging.getLogger("torchrl").setLevel(os.environ["RL_LOGGING_LEVEL"])
    for handler in logging.getLogger("torchrl").handlers:
        handler.setLevel(os.environ["RL_LOGGING_LEVEL"])


def planned_iterations(trainer: str, iterations: int | None = None, options: dict[str, Any] | None = None) -> int:
    """How many iterations a run of ``trainer`` asked for ``iterations`` (None: the default) takes
    at most (the learner's ``planned``): dqn and ac round up to whole batches (episodes of
    ``episode_length`` steps, 30 by default); the gradient learner runs its ``max_iterations``
    episodes (20); the oracle stops at its ``max_iterations`` (100) or earlier, at convergence."""
    check_choice("trainer", trainer, tuple(LEARNERS))
    cls = LEARNERS[trainer]
    return cls.planned(cls.configure(0, options or {}), iterations)


def _finished(learner, iterations: int) -> bool:
    """Whether a run of ``iterations`` is over: the learner stopped by itself or used them."""
    return learner.done or learner.iteration >= iterations


# ---------------------------------------------------------------------- checkpoints

_NDARRAY = "__ndarray__"
#: The largest checkpoint :func:`read_checkpoint` reads (a q/r run's is about 0.6 MB, a DQN run's
#: with its replay buffer some MB).
MAX_CHECKPOINT_BYTES = 2 * 2**30


def _encode(obj: Any) -> Any:
    """Plain data and tensors only (what ``torch.load(weights_only=True)`` reads): numpy arrays
    become ``{"__ndarray__": tensor}``, numpy scalars Python numbers."""
    if isinstance(obj, np.ndarray):
        return {_NDARRAY: torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):  # dict or OrderedDict (module state dicts), kept as it is
        return _with_metadata(obj, type(obj)((k, _encode(v)) for k, v in obj.items()))
    if isinstance(obj, list):
        return [_encode(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_encode(v) for v in obj)
    return obj


def _with_metadata(old: dict, new: dict) -> dict:
    """``new`` with ``old``'s ``_metadata`` attribute, where it has one: the state dicts of torch
    modules and of TensorDicts keep their versions and batch sizes there, not among the keys
    (without it a replay buffer's storage comes back with no batch size and the next write fails)."""
    if hasattr(old, "_metadata"):
        new._metadata = old._metadata  # type: ignore[attr-defined]
    return new


def _decode(obj: Any) -> Any:
    """The inverse of :func:`_encode`."""
    if isinstance(obj, dict):
        if set(obj) == {_NDARRAY} and isinstance(obj[_NDARRAY], torch.Tensor):
            return obj[_NDARRAY].numpy().copy()
        return _with_metadata(obj, type(obj)((k, _decode(v)) for k, v in obj.items()))
    if isinstance(obj, list):
        return [_decode(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_decode(v) for v in obj)
    return obj


def _save_checkpoint(out: Path, config: LearnConfig, learner, history: list[dict[str, float]], wall: float,
                     source: SimulatedFeedback) -> None:
    if learner.uses_reward_cache:
        source.experimenter.save()  # keep the rewards evaluated so far for later runs of the same problem
    # the log first: a checkpoint never counts more interactions than feedback.csv holds
    write_interactions(source.log, out / _FEEDBACK)
    doc = {"format": _CHECKPOINT_FORMAT, "config": asdict(config) | {"resume": False, "overwrite": False},
           "learner": _encode(learner.state_dict()), "history": _encode(history), "wall_seconds": float(wall),
           "source": _encode(source.state_dict()), "interactions": len(source.log)}
    with atomic_path(out / _CHECKPOINT) as tmp:
        torch.save(doc, tmp)


def read_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Read a ``checkpoint.pt`` that :func:`learn` wrote: ``{"format", "config", "learner",
    "history", "wall_seconds"}``, with its structure checked (the learner's own state is checked
    when a learner loads it).

    It is read with ``torch.load(weights_only=True)``, which unpickles only tensors and plain
    containers, so a foreign file cannot execute code.

    Raises:
        FileFormatError: the file is unreadable, not a torchprox learn checkpoint, or malformed;
            the message names the file and the field.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise FileFormatError(f"{path}: cannot read the checkpoint: {exc.strerror or exc}") from None
    if size > MAX_CHECKPOINT_BYTES:
        raise FileFormatError(f"{path}: {size / 2**30:.1f} GiB, larger than any learn checkpoint (the limit is "
                              f"{MAX_CHECKPOINT_BYTES // 2**30} GiB)")
    try:
        doc = torch.load(path, weights_only=True, map_location="cpu")
    except FileNotFoundError:
        raise FileFormatError(f"{path}: no such checkpoint") from None
    except Exception as exc:  # noqa: BLE001 (torch raises many types for damaged or foreign files: pickle, zip, EOF)
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        reason = next((ln for ln in lines if "Unpickler error" in ln), lines[0] if lines else type(exc).__name__)
        raise FileFormatError(f"{path}: unreadable checkpoint (a damaged file, or one that holds more than "
                              f"tensors and plain data, which is refused): {reason[:300]}") from None
    if not isinstance(doc, dict) or doc.get("format") != _CHECKPOINT_FORMAT:
        raise FileFormatError(f"{path}: not a torchprox learn checkpoint (format {_CHECKPOINT_FORMAT!r} expected)")
    for key, kind in (("config", dict), ("learner", dict), ("history", list), ("wall_seconds", (int, float)),
                      ("source", dict), ("interactions", int)):
        if not isinstance(doc.get(key), kind) or isinstance(doc.get(key), bool):
            raise FileFormatError(f"{path}: field {key!r} missing or of the wrong type")
    if doc["interactions"] < 0:
        raise FileFormatError(f"{path}: field 'interactions' must be an int >= 0")
    if not math.isfinite(doc["wall_seconds"]) or doc["wall_seconds"] < 0:
        raise FileFormatError(f"{path}: field 'wall_seconds' must be a finite number >= 0")
    for i, h in enumerate(doc["history"]):
        if not isinstance(h, dict) or not isinstance(h.get("iteration"), int) or isinstance(h.get("iteration"), bool) \
                or not all(isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool)
                           for k, v in h.items()):
            raise FileFormatError(f"{path}: history[{i}] must map names to numbers, with an int 'iteration'")
    if not _plain(doc["config"]):
        raise FileFormatError(f"{path}: field 'config' must hold plain data (numbers, strings, lists, objects)")
    try:
        LearnConfig(**doc["config"])
    except (TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: field 'config': {exc}") from None
    try:
        doc["source"] = _decode(doc["source"])
        doc["learner"] = _decode(doc["learner"])
    except (TypeError, ValueError, RuntimeError, RecursionError) as exc:  # a tensor numpy cannot hold, ...
        raise FileFormatError(f"{path}: field 'learner': {type(exc).__name__}: {str(exc)[:200]}") from None
    return doc


def _plain(obj: Any, depth: int = 0) -> bool:
    """Whether ``obj`` is JSON-like plain data (what a LearnConfig holds), at most 32 levels deep."""
    if depth > 32:
        return False
    if obj is None or isinstance(obj, (bool, int, str)):
        return True
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, (list, tuple)):
        return all(_plain(v, depth + 1) for v in obj)
    if isinstance(obj, dict):
        return all(isinstance(k, str) and _plain(v, depth + 1) for k, v in obj.items())
    return False


def _load_checkpoint(out: Path, config: LearnConfig, learner, source: SimulatedFeedback) -> dict[str, Any]:
    path = out / _CHECKPOINT
    if not path.exists():
        raise InvalidInputError(f"--resume: {out} holds no checkpoint ({_CHECKPOINT}); start the run without --resume")
    doc = read_checkpoint(path)
    mine = asdict(config) | {"resume": False, "overwrite": False}
    theirs = dict(doc["config"])
    # how far, where, how often and whether it draws: not what the run is
    free = ("iterations", "out", "checkpoint_every", "figures")
    if {k: v for k, v in theirs.items() if k not in free} != {k: v for k, v in mine.items() if k not in free}:
        diff = sorted(k for k in set(theirs) | set(mine) if k not in free and theirs.get(k) != mine.get(k))
        raise InvalidInputError(f"{path} was written by another run configuration (differs in "
                                f"{', '.join(diff)}: {', '.join(f'{k}={theirs.get(k)!r}' for k in diff)}; this run: "
                                f"{', '.join(f'{k}={mine.get(k)!r}' for k in diff)})")
    try:
        learner.load_state_dict(doc["learner"])
    except InvalidInputError as exc:
        raise FileFormatError(f"{path}: field 'learner': {exc}") from None
    except Exception as exc:  # noqa: BLE001 (a malformed state: KeyError, TypeError, ValueError, RuntimeError, ...)
        raise FileFormatError(f"{path}: field 'learner': malformed learner state ({type(exc).__name__}: "
                              f"{str(exc)[:300]})") from None
    if learner.iteration != (doc["history"][-1]["iteration"] if doc["history"] else 0):
        raise FileFormatError(f"{path}: field 'history' does not end at the learner's iteration {learner.iteration}")
    n = doc["interactions"]
    log = read_interactions(out / _FEEDBACK) if (out / _FEEDBACK).exists() else InteractionLog()
    if len(log) < n:
        raise FileFormatError(f"{path}: field 'interactions': the checkpoint counts {n}, but {out / _FEEDBACK} "
                              f"holds {len(log)}: the run's feedback log was changed or lost; rerun with --overwrite")
    try:
        source.load_state_dict(doc["source"], log[:n])  # rows after the checkpoint are the resumed run's to redo
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: field 'source': malformed ({type(exc).__name__}: {str(exc)[:200]})") from None
    return doc


_SUMMARY_NUMBERS = ("learning_time", "social_map_error_initial", "social_map_error_final", "reward_initial",
                    "reward_final", "interaction_degree_initial", "interaction_degree_final",
                    "unacceptable_degree_initial", "unacceptable_degree_final", "wall_seconds", "fis_gap_initial",
                    "fis_gap_final", "dl_initial", "dl_final")


def read_summary(path: str | os.PathLike, config: LearnConfig | None = None) -> dict[str, Any] | None:
    """A complete run's ``summary.json``, checked field by field (and against ``config``: the
    same trainer and seed), or None where there is none (an incomplete run).

    Raises:
        FileFormatError: the file is not a learn summary (unreadable, not standard JSON, a
            field missing or of the wrong type); the message names the file and the field.
    """
    path = Path(path)
    if not path.exists():
        return None
    doc = read_json(path, "run summary")

    def bad(field: str, what: str):
        return FileFormatError(f"{path}: {field}: {what} (delete the file, and --resume redoes the run's last "
                               "phases)")

    if not isinstance(doc, dict):
        raise bad("the top level", "must be an object")

    def number(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    for key in ("trainer", "scenario"):
        if not isinstance(doc.get(key), str):
            raise bad(key, "must be a string")
    for key in ("seed", "iterations"):
        if not isinstance(doc.get(key), int) or isinstance(doc.get(key), bool) or doc[key] < 0:
            raise bad(key, "must be an int >= 0")
    nullable = ("exploration_rate", "dl_initial", "dl_final", "unacceptable_degree_initial",
                "unacceptable_degree_final")  # null: no exploration (gradient), or a failed plan's inf
    for key in _SUMMARY_NUMBERS + ("exploration_rate",):
        if key not in doc or not (number(doc[key]) or (doc[key] is None and key in nullable)):
            raise bad(key, "must be a number" + (" or null" if key in nullable else ""))
    for key in ("means_initial", "means_final"):
        v = doc.get(key)
        if not isinstance(v, list) or len(v) != 3 or not all(number(x) for x in v):
            raise bad(key, "must be a list of three numbers")
    if config is not None and (doc["trainer"], doc["seed"]) != (config.trainer, config.seed):
        raise bad("trainer, seed", f"describe another run ({doc['trainer']}, seed {doc['seed']})")
    return doc


def run_folder(out: str | os.PathLike) -> RunFolder:
    """The output folder of a learning run (:mod:`trainers.runs.folders`): :data:`OUTPUTS`,
    ``summary.json`` written last, resumable from ``checkpoint.pt``."""
    return RunFolder(Path(out), "a run", OUTPUTS, summary=_SUMMARY, resumable=True, marker=_CHECKPOINT)


def learn(config: LearnConfig, *, progress: bool = True) -> dict[str, Any]:
    """Run ``config`` (module docstring); returns the summary (also written as summary.json).

    With ``progress``, a progress bar and one line per phase go to stderr.

    Raises:
        Interrupted: SIGINT or SIGTERM arrived; the message says which, in which phase, and
            what the folder holds (``resume=True`` completes it).
        OutputExistsError: ``out`` holds a run and neither ``resume`` nor ``overwrite`` was given.
        InvalidInputError: bad options, an unwritable cache folder, ``resume`` without a
            checkpoint, or a checkpoint of another configuration.
        FileFormatError: a damaged or foreign checkpoint or summary.
    """
    check_instance("config", config, LearnConfig)
    state = {"phase": "set-up", "saved": None}
    try:
        with interrupts_raise():
            return _learn(config, progress, state)
    except (Stop, KeyboardInterrupt) as exc:
        signum = exc.signum if isinstance(exc, Stop) else signal.SIGINT
        out = Path(config.out)
        if state["saved"] is None:
            if (out / _CHECKPOINT).exists():
                kept = f"{out} holds the checkpoint it had: rerun with --resume"
            elif any((out / n).exists() for n in OUTPUTS):
                kept = f"{out} holds part of an old run and no checkpoint: rerun with --overwrite"
            else:
                kept = "nothing was written"
        else:
            kept = (f"{out} holds the checkpoint at iteration {state['saved']} and no {_SUMMARY} yet "
                    "(incomplete): rerun with --resume to finish it")
        raise Interrupted(f"{signal_name(signum)} during {state['phase']}: {kept}", signum) from None


def _learn(config: LearnConfig, progress: bool, state: dict[str, Any]) -> dict[str, Any]:
    def say(msg: str) -> None:
        if progress:
            print(msg, file=sys.stderr, flush=True)

    out = Path(config.out)
    scenario = load_scenario(config.scenario)
    truth = load_truth(config.truth)
    base = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    cache_dir = Path(default_cache_dir() if config.cache_dir is None else config.cache_dir)
    uses_cache = LEARNERS[config.trainer].uses_reward_cache
    if uses_cache:
        check_writable(cache_dir, "the reward cache folder (--cache-dir)")
    people = SimulatedPeople(truth, noise=Noise(config.noise, config.flip), seed=config.seed)
    source = SimulatedFeedback(scenario, people, base=base, cache_dir=cache_dir if uses_cache else None)
    reward = source.experimenter  # the experimenter's measurements; the learner gets the source only
    learner = build_learner(config.trainer, source, seed=config.seed, options=config.options)
    asked = config.iterations or learner.default_iterations(learner.config)
    iterations = learner.planned(learner.config, asked)
    run_folder(out).claim(overwrite=config.overwrite, resume=config.resume)

    history: list[dict[str, float]] = []
    wall_before = 0.0
    if config.resume:
        doc = _load_checkpoint(out, config, learner, source)
        history = list(doc["history"])
        wall_before = float(doc["wall_seconds"])
        state["saved"] = learner.iteration
        done = read_summary(out / _SUMMARY, config)
        if done is not None and _finished(learner, iterations) and done["iterations"] == learner.iteration:
            say(f"{out} holds a complete run of {learner.iteration} iterations: nothing to do")
            done["written"] = [str(out / n) for n in OUTPUTS if n != "tb" and (out / n).exists()]
            return done
        (out / _SUMMARY).unlink(missing_ok=True)  # training on: the folder is incomplete again until the end
    start_iteration = learner.iteration
    resolved = {"learn": asdict(config), "trainer": asdict(learner.config), "iterations": iterations,
                "reward_cache": str(reward.cache_path) if uses_cache else None, "scenario": scenario.to_dict()}
    t0 = time.perf_counter()
    if not config.resume:  # from here on the folder is a valid run, resumable from iteration 0
        _save_checkpoint(out, config, learner, history, 0.0, source)
        state["saved"] = 0
    atomic_write_text(out / "config.json", json.dumps(resolved, indent=1, default=str) + "\n")
    if iterations != asked:
        say(f"{config.trainer} steps in whole episodes of {learner.batch} iterations: {asked} asked, "
            f"{iterations} run")
    say(_plan(config, scenario, iterations, start_iteration))
    if uses_cache:
        say(f"reward cache {reward.cache_path}: {len(reward)} of 1331 states known; the rest are planned as the "
            "learner first reaches them (a fraction of a second each)")

    state["phase"] = "the initial evaluation"
    say("evaluating the initial model (thesis-initial) on the task ...")
    initial = reward.evaluate_model(base)
    # the checkpoint at iteration T holds step T's events: purge only what came after it (all of
    # them when it is the set-up checkpoint at 0, whose step-0 events are rewritten below)
    purge = (start_iteration + 1 if start_iteration else 0) if config.resume else None
    writer = summary_writer(out / "tb", purge_step=purge)
    try:
        if start_iteration == 0:
            writer.add_text("config", "```\n" + json.dumps(resolved, indent=1, default=str) + "\n```", 0)
            _log_model(writer, base, truth, 0, figure=config.figures, learned=None)
        state["phase"] = "training"
        _train(config, learner, source, reward, writer, history, state, iterations=iterations,
               start_iteration=start_iteration, wall_before=wall_before, t0=t0, progress=progress)
        wall = wall_before + time.perf_counter() - t0
        _save_checkpoint(out, config, learner, history, wall, source)
        state["saved"] = learner.iteration
        if learner.iteration == 0:
            say(f"{config.trainer}: nothing to learn, the initial model already meets the stopping rule")

        state["phase"] = "the final evaluation"
        say("evaluating the learned model on the task ...")
        final_model = learner.model
        final = reward.evaluate_model(final_model)
        _log_model(writer, base, truth, learner.iteration, figure=config.figures, learned=final_model)
        summary = _summary(config, scenario, learner, truth, base, initial, final, history, asked=asked, wall=wall,
                           cache=str(reward.cache_path) if uses_cache else None, log=source.log,
                           experimenter=reward)
        writer.add_hparams({"trainer": config.trainer, "seed": config.seed,
                            **{k: v for k, v in asdict(learner.config).items() if isinstance(v, (int, float, str))}},
                           {"hparam/social_map_error_final": final.social_map_error,
                            "hparam/reward_final": final.reward}, run_name=".")
    finally:
        writer.close()
    state["phase"] = "writing the model exports"
    say("writing the learned model (.json, .fll, .fcl, .onnx) ...")
    written = [export_model(final_model, out / f"model{suffix}") for suffix in (".json", ".fll", ".fcl", ".onnx")]
    if config.figures:
        state["phase"] = "drawing the figures"
        say("drawing the figures ...")
        written += _figures(out, scenario, base, final_model, truth, history, initial)
    state["phase"] = f"writing {_SUMMARY}"
    # summary.json last: its presence says the run is complete
    text = json.dumps(json_safe(summary), indent=1, allow_nan=False)
    written.insert(0, atomic_write_text(out / _SUMMARY, text + "\n"))
    summary["written"] = [str(p) for p in written]
    return summary


def _plan(config: LearnConfig, scenario, iterations: int, start: int) -> str:
    """What the run will do and about how long it takes (:mod:`trainers.runs.estimate`)."""
    from trainers.runs.estimate import describe, run_seconds

    n = int(scenario.people.shape[0])
    noisy = config.noise > 0 or config.flip > 0
    left = iterations - start
    seconds = run_seconds(config.trainer, left, people=n, noisy=noisy)
    people = f"{n} {'noisy' if noisy else 'noise-free'} {'person' if n == 1 else 'people'}"
    done = f" ({start} done before)" if start else ""
    return (f"{config.trainer} on {scenario.name} with {people}: {left} iterations to run{done}, "
            f"{describe(seconds)} on a quiet machine, longer on a busy one (the bar shows the time left)")


def _train(config: LearnConfig, learner, source: SimulatedFeedback, reward: FeedbackReward, writer,
           history: list[dict[str, float]], state: dict[str, Any], *, iterations: int, start_iteration: int,
           wall_before: float, t0: float, progress: bool) -> None:
    """Step ``learner`` until it has run ``iterations``: every step's scalars into ``history`` and
    TensorBoard, a checkpoint every ``checkpoint_every`` iterations, and on SIGINT or SIGTERM a
    checkpoint and :class:`~torchprox.errors.Interrupted` (``--resume`` goes on from it)."""
    out = Path(config.out)
    uses_cache = LEARNERS[config.trainer].uses_reward_cache
    flag: dict[str, int] = {}
    last_checkpoint = start_iteration
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=iterations, initial=start_iteration, desc=f"learn {config.trainer}", unit="it",
                   leave=False, file=sys.stderr)
    known0 = len(reward)
    gaps: dict[int, float] = {}
    continuous = learner.grid_state is None  # a learner's kind: its MFs move off the grid, logged every step
    if hasattr(learner, "stop_when"):  # a learner whose step is a whole batch of episodes: stop inside it
        learner.stop_when(lambda: "signal" in flag)
    try:
        with signals_to_flag(flag):
            while not _finished(learner, iterations):
                before = learner.iteration
                undo = (copy.deepcopy(source.state_dict()), len(source.log), torch.get_rng_state())
                try:
                    stepped = learner.step()
                except StepAbandoned:
                    # the signal came inside a batch: forget its episodes (the people, their answers,
                    # torch's generator go back to where the batch began) and checkpoint the last
                    # whole step, which --resume repeats exactly
                    source.load_state_dict(undo[0], source.log[:undo[1]])
                    torch.set_rng_state(undo[2])
                    _save_checkpoint(out, config, learner, history, wall_before + time.perf_counter() - t0,
                                     source)
                    state["saved"] = learner.iteration
                    writer.flush()
                    raise Interrupted(f"{signal_name(flag['signal'])} at iteration {learner.iteration} (the "
                                      f"episodes of the batch under way are dropped): checkpoint written to "
                                      f"{out / _CHECKPOINT}; rerun with --resume to continue", flag["signal"]) from None
                scalars = {**stepped, **_measures(reward, learner, gaps, _finished(learner, iterations)),
                           "feedback/interactions": float(len(source.log)),
                           "feedback/too_close_total": float(source.log.count("too_close"))}
                it = learner.iteration
                history.append({"iteration": it, **scalars})
                for k, v in scalars.items():
                    if math.isfinite(v):
                        writer.add_scalar(k, v, it)
                if continuous:
                    for k, v in mf_scalars(learner.model).items():
                        writer.add_scalar(k, v, it)
                if bar is not None:
                    bar.update(it - before)
                    if uses_cache:
                        bar.set_postfix_str(f"{len(reward) - known0} new rewards planned", refresh=False)
                if "signal" in flag:
                    _save_checkpoint(out, config, learner, history, wall_before + time.perf_counter() - t0,
                                     source)
                    state["saved"] = it
                    writer.flush()
                    raise Interrupted(f"{signal_name(flag['signal'])} at iteration {it}: checkpoint written to "
                                      f"{out / _CHECKPOINT}; rerun with --resume to continue", flag["signal"])
                if it // config.checkpoint_every > last_checkpoint // config.checkpoint_every:
                    last_checkpoint = it
                    _save_checkpoint(out, config, learner, history, wall_before + time.perf_counter() - t0,
                                     source)
                    state["saved"] = it
    finally:
        if bar is not None:
            bar.close()


def _summary(config: LearnConfig, scenario, learner, truth: SocialModel, base: SocialModel, initial, final,
             history: list[dict[str, float]], *, asked: int, wall: float, cache: str | None,
             log: InteractionLog, experimenter: FeedbackReward | None = None) -> dict[str, Any]:
    """``summary.json``'s content (:data:`SUMMARY_KEYS` and the rest): the experimenter's measures
    of the initial and the learned model (``initial``, ``final``:
    :class:`~torchprox.feedback.tuning.RewardRecord`)."""
    curve = [initial.social_map_error] + [h["social_map_error/E"] for h in history]
    at = [0] + [h["iteration"] for h in history]
    summary = {
        "trainer": config.trainer, "seed": config.seed, "scenario": scenario.name, "iterations": learner.iteration,
        "iterations_asked": asked, "learning_time": learning_time(curve, final.social_map_error, at),
        "learning_time_unit": "iterations",
        "social_map_error_initial": initial.social_map_error, "social_map_error_final": final.social_map_error,
        "reward_initial": initial.reward, "reward_final": final.reward,
        "exploration_rate": learner.exploration_rate,
        "interaction_degree_initial": initial.interaction_degree,
        "interaction_degree_final": final.interaction_degree,
        "unacceptable_degree_initial": initial.unacceptable_degree,
        "unacceptable_degree_final": final.unacceptable_degree, "dl_initial": initial.dl, "dl_final": final.dl,
        "means_initial": list(initial.means), "means_final": list(final.means), 
        "means_true": truth.fis.relationship_means.tolist(),
        "fis_gap_initial": fis_gap(base, truth), "fis_gap_final": fis_gap(learner.model, truth),
        "wall_seconds": wall, "reward_cache": cache,
        "interactions": len(log), "too_close_answers": log.count("too_close"),
        "noise": {"boundary_sd": config.noise, "flip": config.flip}, "truth": config.truth or "thesis-truth",
        "reads_hidden_model": bool(getattr(LEARNERS[config.trainer], "reads_hidden_model", False)),
        **own_criterion(learner, base, initial, final, experimenter),
    }
    if learner.grid_state is not None:
        summary["final_state"] = state_of(final.means)
    return summary


def own_criterion(learner, base: SocialModel, initial, final, experimenter: FeedbackReward | None = None,
                  ) -> dict[str, Any]:
    """The learner's own criterion at the model it started from (``base``) and at the one it
    learned (``learner.model``), and whether the learned one is worse by it (a run then says so
    at its end). The gradient learner and the oracle have a ``criterion(model)`` (lower is better:
    the answers' mean negative log-likelihood, the surrogate); the RL learners maximise eq. 4.4's
    reward, here the experimenter's noise-free value of it at each model (``initial``, ``final``:
    :class:`~torchprox.feedback.tuning.RewardRecord`), or, paid by the answers (``signal="answers"``),
    the experimenter's noise-free answers' reward
    (:meth:`~torchprox.feedback.tuning.FeedbackReward.answers_reward` of ``experimenter``). Keys
    ``criterion`` (its name), ``criterion_initial``, ``criterion_final``,
    ``criterion_lower_is_better``, ``worse_than_initial``."""
    if hasattr(learner, "criterion"):
        name, before, after, lower = (learner.criterion_name, learner.criterion(base),
                                      learner.criterion(learner.model), True)
    elif getattr(getattr(learner, "config", None), "signal", "reward") == "answers" and experimenter is not None:
        name, lower = "the answers' reward (+1 comfortable, -1 too_close, -0.5 too_far; noise-free)", False
        before, after = experimenter.answers_reward(base), experimenter.answers_reward(learner.model)
    else:
        name, before, after, lower = "reward R (eq. 4.4, noise-free)", initial.reward, final.reward, False
    worse = after > before if lower else after < before  # False when either is NaN
    return {"criterion": name, "criterion_initial": before, "criterion_final": after,
            "criterion_lower_is_better": lower, "worse_than_initial": bool(worse)}


def _log_model(writer, base: SocialModel, truth: SocialModel, step: int, *, figure: bool,
               learned: SocialModel | None) -> None:
    """TensorBoard at ``step``: every MF parameter of ``learned`` (of ``base`` when None) and,
    with ``figure``, the membership functions of base, learned and truth."""
    from torchprox.plotting import plot_model_memberships

    for k, v in mf_scalars(base if learned is None else learned).items():
        writer.add_scalar(k, v, step)
    if figure:
        writer.add_figure("mf/plot", plot_model_memberships(base.fis, None if learned is None else learned.fis,
                                                            truth.fis), step)


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (standard JSON has no Infinity: a
    failed plan's dL is infinite)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def _figures(out: Path, scenario, initial: SocialModel, final: SocialModel, truth: SocialModel,
             history: list[dict[str, float]], before) -> list[Path]:
    """maps.png, memberships.png and curves.png; ``before`` is the experimenter's
    :class:`~torchprox.feedback.tuning.RewardRecord` of ``initial``, the curves' iteration 0."""
    from torchprox.plotting import plot_learning_curves, plot_learning_maps, plot_model_memberships, save_figure

    start = {"social_map_error/E": before.social_map_error, "reward/R": before.reward,
             "fis_gap/value": fis_gap(initial, truth)}
    return [save_figure(plot_learning_maps(scenario, initial, final, truth), out / "maps.png"),
            save_figure(plot_model_memberships(initial.fis, final.fis, truth.fis), out / "memberships.png"),
            save_figure(plot_learning_curves(history, initial=start), out / "curves.png")]
