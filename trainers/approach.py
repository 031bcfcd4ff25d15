"""Learners of the approach study (thesis §5.2; :mod:`torchprox.approach`) and ``torchprox approach``.

Every learner starts each participant from ``thesis-initial``'s relationship means (0, 0.5, 1),
approaches, hears the answer, updates the means of its model of that person, and approaches
again, for a fixed number of trials (one trial = one approach = one answer). The run is
deterministic given the seed.

``gradient`` (default): signed gradient steps through the differentiable model
    The stop lies at ``d(theta) = 2.5 s(phi; sigma_f, sigma_s(theta))`` from the person along the
    chosen bearing ``phi`` (eqs. 3.3-3.4 and the FIS, eqs. 2.3-2.4; the same expression as
    :func:`torchprox.tuning.approach_errors`), differentiable in the means ``theta``. "Too far"
    asks for a smaller ``d``, "too close" for a larger one, "comfortable" for no change. The
    learner takes the step that changes ``d`` by ``-/+ eta`` metres to first order,
    ``theta <- clip(theta -/+ eta g / |g|^2, 0, 1)`` with ``g = dd/dtheta`` (each mean moving at
    most 0.25; a mean at 0 or 1 that the step would push past it is left out of ``g``, a
    projected gradient), and adapts ``eta`` as Rprop does (Riedmiller & Braun 1993): times 1.2
    after an answer in the same direction as the last (at most 0.5 m), times 0.5 after a
    reversal, from 0.2 m. The answer gives only a direction, so the step size has to be searched
    for; halving on a reversal brackets the band like a bisection. The robot knows where it
    stopped, though not where the person's boundaries are: when a step moved the stop the wrong
    way (the linear step overshot a curved stretch), it goes back to where that step started
    and tries half of it (a backtracking line search), and halves ``eta``.

``q``, ``r``: tabular Q- and R-learning of ``trainers.tabular`` on the relationship-means grid
    The env is :class:`~trainers.env.TuningEnv` on the participant's
    :class:`~torchprox.approach.ApproachFeedback` (reward +1 "comfortable", -1 otherwise,
    ``reward_transform="raw"``), continuing (``episode_length=None``): every answer moves the
    next approach. ``epsilon = 0``: the robot does not try random distances on a person. An
    untried action (Q = 0) ranks above a tried one that drew a -1 unless the state it led to
    already leads on to learned +1s, so the greedy policy with random tie-breaking mostly
    explores the untried moves first; once an approach is comfortable, ``Q(s, stay)`` grows and
    the robot stays there. R-learning starts its average reward ``rho`` at the largest reward, 1
    (``TabularConfig.rho_init``): with ``rho = 0`` a loop between a too-close and a comfortable
    stop gained value every round, above the untried STAY, and the robot never stayed
    (docs/approach.md). It then takes the same approaches as Q-learning in all 25 documented runs.

``dqn``, ``ac``: DQN and actor-critic of ``trainers.deep`` (TorchRL) on the same env
    One episode as long as the run and one frame per collected batch (``frames_per_batch=1``),
    so that every answer updates the learner before the next approach, one-hot state inputs and
    the raw +1/-1 reward. DQN: one replay update per answer once 8 are stored (batches of 32),
    ε annealed from 0.5 to 0 over the first half of the trials, soft target updates with
    ``tau = 0.05``. Actor-critic: a softmax policy and a critic that are tables (one-hot input,
    no hidden layer: the best setting of ``experiments/deep_sweep.py``), one A2C update per
    answer, actions sampled from the policy. These settings were chosen before the study was
    run and not tuned on it.

Each learner's model of each person is the one it used for its last approach.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchprox._io import atomic_write_text
from torchprox.approach import (
    ANSWERS,
    PARTICIPANTS,
    ApproachFeedback,
    Participant,
    answer,
    approach_scenario,
    head_distance,
    settled_trial,
    stop_pose,
)
from torchprox.errors import InvalidInputError
from torchprox.export import export_model
from torchprox.planning.tasks import APPROACH_RADIUS
from torchprox.social import SocialModel
from torchprox.tuning import RELATIONSHIP_TERMS, means_of, set_relationship_means

__all__ = ["APPROACH_LEARNERS", "ApproachRun", "approach_deep", "approach_gradient", "approach_tabular", "run_approach_study",
           "settle_table"]

#: Learners of the approach study (module docstring).
APPROACH_LEARNERS = ("gradient", "q", "r", "dqn", "ac")
_INITIAL_MEANS = (0.0, 0.5, 1.0)
_ETA0, _ETA_MAX, _GROW, _SHRINK, _MAX_MOVE = 0.2, 0.5, 1.2, 0.5, 0.25


@dataclass
class ApproachRun:
    """One learner on one participant.

    Attributes:
        learner: one of :data:`APPROACH_LEARNERS`.
        distances: stopping distance (m) of every trial; ``distances[0]`` is the initial model's.
        answers: the participant's answer to each.
        means: (trials, 3) the relationship means of each trial's model.
        settled_trial: :func:`torchprox.approach.settled_trial`, or None.
        model: the learner's model of the person (its last approach's).
        seconds: wall time.
    """

    learner: str
    distances: list[float]
    answers: list[str]
    means: list[list[float]]
    settled_trial: int | None
    model: SocialModel
    seconds: float

    def to_json(self) -> dict[str, Any]:
        return {"distances": self.distances, "answers": self.answers, "means": self.means,
                "settled_trial": self.settled_trial, "seconds": self.seconds}


def _base() -> SocialModel:
    return SocialModel.from_preset("thesis-initial", dtype=torch.float64)


def _distance_gradient(model: SocialModel, participant: Participant, robot, pose) -> np.ndarray:
    """``dd/dtheta``: the gradient in the means of the pose-level stop distance ``2.5 s(phi)``
    along the bearing of ``pose`` (:func:`torchprox.approach.stop_pose`; module docstring)."""
    scenario = approach_scenario(participant)
    x, y, _ = pose
    people = scenario.people.to(torch.float64)
    head = robot.head_floor_position(torch.tensor([*scenario.start, scenario.yaw], dtype=torch.float64))
    params = [model.fis.inputs["relationship"][t].mean for t in RELATIONSHIP_TERMS]
    terms = model.person_terms(people, head.detach())
    phi = math.atan2(y - float(people[0, 1]), x - float(people[0, 0])) - float(people[0, 4])
    c2, s2 = math.cos(phi) ** 2, math.sin(phi) ** 2
    d = APPROACH_RADIUS * (c2 / terms["sigma_front"][0] ** 2 + s2 / terms["sigma_s"][0] ** 2).rsqrt()
    grads = torch.autograd.grad(d, params, allow_unused=True)
    return np.array([0.0 if v is None else float(v) for v in grads])


def approach_gradient(participant: Participant, *, trials: int = 30, robot=None) -> ApproachRun:
    """The ``gradient`` learner (module docstring) on one participant for ``trials`` approaches."""
    from torchprox.robot import RobotModel

    _check_trials(trials)
    robot = RobotModel(dtype=torch.float64) if robot is None else robot
    t0 = time.perf_counter()
    theta = np.array(_INITIAL_MEANS, dtype=np.float64)
    eta, last = _ETA0, 0
    # the best stop so far under the current answer: (means, stop m, the step taken from there)
    anchor: tuple[np.ndarray, float, np.ndarray] | None = None
    distances, answers, means = [], [], []
    base = _base()
    for _ in range(trials):
        model = set_relationship_means(base, theta)
        pose = stop_pose(model, participant, robot)
        d = head_distance(pose, robot)
        a = answer(participant, d)
        distances.append(d)
        answers.append(a)
        means.append(theta.tolist())
        sign = {"too far": 1, "too close": -1, "comfortable": 0}[a]
        if sign == 0:
            last, anchor = 0, None
            continue
        if sign == last and anchor is not None and sign * (d - anchor[1]) >= 0:
            # the last step did not move the stop the way asked (the linear step overshot):
            # back to where it started, half as far along the same direction
            move = 0.5 * anchor[2]
            eta *= _SHRINK
            anchor = (anchor[0], anchor[1], move)
            theta = np.clip(anchor[0] + move, 0.0, 1.0)
            continue
        if last:
            eta = min(eta * _GROW, _ETA_MAX) if sign == last else eta * _SHRINK
        last = sign
        g = _distance_gradient(model, participant, robot, pose)
        # projected gradient: a mean at a bound that the step would push past it cannot move, so
        # leave it out of the step (else the normalised step is spent on it and nothing moves)
        ahead = -sign * g
        g = np.where(((theta <= 0.0) & (ahead < 0)) | ((theta >= 1.0) & (ahead > 0)), 0.0, g)
        norm2 = float(g @ g)
        if norm2 < 1e-12:  # the means no longer move the stop: nothing to step along
            continue
        move = np.clip(-sign * eta * g / norm2, -_MAX_MOVE, _MAX_MOVE)
        anchor = (theta.copy(), d, move)
        theta = np.clip(theta + move, 0.0, 1.0)
    return ApproachRun("gradient", distances, answers, means,
                       settled_trial(distances, participant.b_p, participant.b_i), model,
                       time.perf_counter() - t0)


def approach_tabular(participant: Participant, algorithm: str = "q", *, trials: int = 30, seed: int = 0,
                     robot=None) -> ApproachRun:
    """Tabular Q- (``"q"``) or R-learning (``"r"``) on one participant (module docstring)."""
    from .env import TuningEnv
    from .tabular import TabularConfig, TabularLearner

    _check_trials(trials)
    if algorithm not in ("q", "r"):
        raise InvalidInputError(f"algorithm must be 'q' or 'r', got {algorithm!r}")
    t0 = time.perf_counter()
    feedback = ApproachFeedback(participant, base=_base(), robot=robot)
    # rho from the largest reward (R-learning; Q ignores it): tried moves start below the untried ones
    config = TabularConfig(algorithm=algorithm, epsilon=0.0, episode_length=None, reward_transform="raw",
                           rho_init=feedback.bound, seed=seed)
    learner = TabularLearner(TuningEnv(feedback, start=_INITIAL_MEANS, reward_transform="raw"), config)
    states = [learner.state]
    while len(states) < trials:
        states.append(int(learner.step()["state"]))
    return _grid_run(algorithm, feedback, states, t0)


def approach_deep(participant: Participant, kind: str = "dqn", *, trials: int = 30, seed: int = 0,
                  robot=None) -> ApproachRun:
    """DQN (``"dqn"``) or actor-critic (``"ac"``) of ``trainers.deep`` on one participant
    (module docstring): one long episode, one frame per batch, an update after every answer."""
    from .deep import ACConfig, DeepLearner, DQNConfig

    _check_trials(trials)
    if kind not in ("dqn", "ac"):
        raise InvalidInputError(f"kind must be 'dqn' or 'ac', got {kind!r}")
    t0 = time.perf_counter()
    feedback = ApproachFeedback(participant, base=_base(), robot=robot)
    online = dict(episode_length=trials, frames_per_batch=1, reward_transform="raw", seed=seed, inputs="onehot")
    config = (DQNConfig(eps_init=0.5, eps_end=0.0, eps_steps=max(trials // 2, 1), init_frames=8, batch_size=32,
                        updates_per_batch=1, target_tau=0.05, **online) if kind == "dqn"
              else ACConfig(hidden=(), exploration="policy", updates_per_batch=1, **online))
    torchrl_log = logging.getLogger("torchrl")
    level = torchrl_log.level
    torchrl_log.setLevel(logging.WARNING)  # not one "Initialized LazyTensorStorage" line per participant
    try:
        learner = DeepLearner(feedback, config)
        states = [learner.start]
        while len(states) < trials:
            learner.step()
            states.append(int(learner.last_batch["next", "state"].reshape(-1)[-1]))
    finally:
        torchrl_log.setLevel(level)
    return _grid_run(kind, feedback, states, t0)


def _grid_run(learner: str, feedback: ApproachFeedback, states: list[int], t0: float) -> ApproachRun:
    """The :class:`ApproachRun` of an RL learner that approached with the grid ``states`` in turn
    (the answers are the memoised ones of ``feedback``); its model is the last state's."""
    records = [feedback(s) for s in states]
    distances = [r.distance for r in records]
    p = feedback.participant
    return ApproachRun(learner, distances, [r.answer for r in records], [list(r.means) for r in records],
                       settled_trial(distances, p.b_p, p.b_i), set_relationship_means(feedback.base, means_of(states[-1])),
                       time.perf_counter() - t0)


def _check_trials(trials: int) -> None:
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise InvalidInputError(f"trials must be an int >= 1, got {trials!r}")


def run_approach_study(out: str | Path, *, participants=PARTICIPANTS, learners=("gradient",), trials: int = 30,
                       seed: int = 0, figures: bool = True, overwrite: bool = False, resume: bool = False,
                       progress: bool = False) -> dict[str, Any]:
    """Run ``learners`` on every participant and write, in ``out``:

    * ``models/<learner>/<name>.json``: each learner's model of each person
      (``torchprox.load_model``; ``torchprox export`` turns it into any other format);
    * ``partial/<learner>/<name>.json``: each (learner, participant) run as it finishes, so that
      an interrupted study resumes where it stopped (``resume=True``);
    * ``<name>.png`` per participant (Figs. 5.11-5.15, every learner's distances);
    * ``approach.json``, last (a folder without it is an incomplete study):
      ``{"learners", "trials", "seed", "participants": [...]}``, each participant with ``name``,
      ``gender``, ``relationship``, ``B_p``, ``B_i`` (m), the first learner's ``distances`` (m,
      every trial, the first from the initial model), ``answers`` and ``settled_trial``, and under
      ``"learners"`` the same for every learner.

    Returns the ``approach.json`` document. A folder that holds a study (complete or not) is
    refused unless ``overwrite`` (start afresh) or ``resume`` (keep the finished runs, which must
    be of the same participants, trials and seed, and run the rest). With ``progress``, a bar on
    stderr counts the (learner, participant) runs.

    Raises:
        OutputExistsError: ``out`` holds a study and neither flag was given.
        Interrupted: SIGINT or SIGTERM arrived; the finished runs are kept for ``resume``.
    """
    import shutil
    import sys

    from torchprox import read_json
    from torchprox.errors import FileFormatError, Interrupted, OutputExistsError

    from .interrupts import Stop, interrupts_raise, signal_name

    out = Path(out)
    learners = tuple(learners)
    if not learners or any(k not in APPROACH_LEARNERS for k in learners) or len(set(learners)) != len(learners):
        raise InvalidInputError(f"learners must be distinct names from {APPROACH_LEARNERS}, got {list(learners)}")
    participants = tuple(participants)
    if not participants or not all(isinstance(p, Participant) for p in participants):
        raise InvalidInputError("participants must be a non-empty sequence of torchprox.approach.Participant")
    if len({p.name for p in participants}) != len(participants):
        raise InvalidInputError(f"participant names must be unique, got {[p.name for p in participants]}")
    _check_trials(trials)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InvalidInputError(f"seed must be an int >= 0, got {seed!r}")
    if overwrite and resume:
        raise InvalidInputError("resume and overwrite exclude each other")
    held = [n for n in ("approach.json", "partial", "models") if (out / n).exists()]
    if held and not (overwrite or resume):
        raise OutputExistsError(f"{out} already holds an approach study ({', '.join(held)}): pass --resume to "
                                "complete it, --overwrite to start it afresh, or choose another --out")
    units = [(p, k) for p in participants for k in learners]

    def partial_path(p: Participant, k: str) -> Path:
        return out / "partial" / k / f"{p.name}.json"

    def read_partial(p: Participant, k: str) -> dict[str, Any]:
        path = partial_path(p, k)
        doc = read_json(path, "approach study partial run")
        mine = {"participant": p.to_dict(), "trials": trials, "seed": seed, "learner": k}
        if not isinstance(doc, dict) or {key: doc.get(key) for key in mine} != mine:
            raise FileFormatError(f"{path}: a run of another study (participant, trials, seed or learner differ "
                                  f"from {mine}); --overwrite starts afresh")
        run = doc.get("run")
        numbers = (int, float)
        ok = (isinstance(run, dict) and isinstance(run.get("distances"), list) and len(run["distances"]) == trials
              and all(isinstance(d, numbers) and not isinstance(d, bool) for d in run["distances"])
              and isinstance(run.get("answers"), list) and len(run["answers"]) == trials
              and all(a in ANSWERS for a in run["answers"])
              and isinstance(run.get("means"), list) and len(run["means"]) == trials
              and all(isinstance(m, list) and len(m) == 3 for m in run["means"])
              and (run.get("settled_trial") is None or (isinstance(run.get("settled_trial"), int)
                                                        and not isinstance(run["settled_trial"], bool)))
              and isinstance(run.get("seconds"), numbers))
        if not ok:
            raise FileFormatError(f"{path}: field 'run': must hold {trials} distances, answers and means, the "
                                  "settled trial and the seconds; delete the file to rerun that learner")
        return run

    done: dict[tuple[str, str], dict[str, Any]] = {}
    if resume:  # check every finished run before touching anything
        for p, k in units:
            if partial_path(p, k).exists():
                done[(p.name, k)] = read_partial(p, k)
    if overwrite:
        for n in held:
            shutil.rmtree(out / n) if (out / n).is_dir() else (out / n).unlink()
    (out / "approach.json").unlink(missing_ok=True)  # resuming: incomplete until the end
    from torchprox.robot import RobotModel

    robot = RobotModel(dtype=torch.float64)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(units), desc="approach study", unit="run", file=sys.stderr, leave=False)
    current = "the set-up"
    try:
        with interrupts_raise():
            for p, k in units:
                current = f"{k} on {p.name}"
                partial = partial_path(p, k)
                if (p.name, k) not in done:
                    if k == "gradient":
                        run = approach_gradient(p, trials=trials, robot=robot)
                    elif k in ("q", "r"):
                        run = approach_tabular(p, k, trials=trials, seed=seed, robot=robot)
                    else:
                        run = approach_deep(p, k, trials=trials, seed=seed, robot=robot)
                    export_model(run.model, out / "models" / k / f"{p.name}.json")
                    done[(p.name, k)] = run.to_json()
                    atomic_write_text(partial, json.dumps({"participant": p.to_dict(), "trials": trials, "seed": seed,
                                                           "learner": k, "run": done[(p.name, k)]},
                                                          allow_nan=False) + "\n")
                if bar is not None:
                    bar.update(1)
            rows = []
            for p in participants:
                runs = {k: done[(p.name, k)] for k in learners}
                first = runs[learners[0]]
                rows.append({**p.to_dict(), "distances": first["distances"], "answers": first["answers"],
                             "settled_trial": first["settled_trial"], "learners": runs})
                if figures:
                    from torchprox.plotting import plot_approach, save_figure

                    current = f"drawing {p.name}'s figure"
                    save_figure(plot_approach(p.name, p.b_p, p.b_i, {k: r["distances"] for k, r in runs.items()}),
                                out / f"{p.name}.png")
            doc = {"learners": list(learners), "trials": trials, "seed": seed, "participants": rows}
            atomic_write_text(out / "approach.json", json.dumps(doc, indent=1, allow_nan=False))
    except (Stop, KeyboardInterrupt) as exc:
        signum = getattr(exc, "signum", 2)
        raise Interrupted(f"{signal_name(signum)} during {current}: {len(done)} of {len(units)} learner runs are "
                          f"kept in {out / 'partial'} and no approach.json yet (incomplete): rerun with --resume "
                          "to finish", signum) from None
    finally:
        if bar is not None:
            bar.close()
    return doc


def settle_table(doc: dict[str, Any]) -> str:
    """A Markdown table of trials to settle (participant x learner) from an ``approach.json``
    document; "never" where a learner's last stop was outside the band."""
    learners = doc["learners"]
    lines = ["| participant | B_p m | B_i m | initial stop m | " + " | ".join(learners) + " |",
             "|---" * (4 + len(learners)) + "|"]
    for p in doc["participants"]:
        cells = []
        for k in learners:
            s = p["learners"][k]["settled_trial"]
            cells.append("never" if s is None else str(s))
        lines.append(f"| {p['name']} | {p['B_p']:.2f} | {p['B_i']:.2f} | {p['distances'][0]:.2f} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)
