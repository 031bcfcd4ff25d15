"""Learners of the approach study (thesis §5.2; :mod:`torchprox.participants`) and ``torchprox approach``.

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
    :class:`~torchprox.participants.ApproachFeedback` (reward +1 "comfortable", -1 otherwise,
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
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchprox import atomic_write_text
from torchprox.errors import InvalidInputError
from torchprox.export import export_model
from torchprox.interactions import Interaction, InteractionLog, write_interactions
from torchprox.participants import (
    ANSWERS,
    PARTICIPANTS,
    ApproachFeedback,
    ApproachRecord,
    Participant,
    approach_scenario,
    settled_trial,
)
from torchprox.planning.tasks import APPROACH_RADIUS
from torchprox.social import SocialModel
from torchprox.tuning import INITIAL_MEANS, RELATIONSHIP_TERMS, set_relationship_means
from torchprox.validate import check_choice, check_int, check_names

__all__ = ["ApproachGradient", "ApproachRun", "approach_run", "run_approach_study", "settle_table"]

_ETA0, _ETA_MAX, _GROW, _SHRINK, _MAX_MOVE = 0.2, 0.5, 1.2, 0.5, 0.25


@dataclass
class ApproachRun:
    """One learner on one participant.

    Attributes:
        learner: a name of :data:`~trainers.learner.LEARNERS`.
        distances: stopping distance (m) of every trial; ``distances[0]`` is the initial model's.
        answers: the participant's answer to each.
        means: (trials, 3) the relationship means of each trial's model.
        settled_trial: :func:`torchprox.participants.settled_trial`, or None.
        model: the learner's model of the person (its last approach's).
        seconds: wall time.
        poses: (trials, 3) ``(x m, y m, yaw rad)`` of the robot's base at each stop.
    """

    learner: str
    distances: list[float]
    answers: list[str]
    means: list[list[float]]
    settled_trial: int | None
    model: SocialModel
    seconds: float
    poses: list[list[float]]

    def to_json(self) -> dict[str, Any]:
        return {"distances": self.distances, "answers": self.answers, "means": self.means,
                "settled_trial": self.settled_trial, "seconds": self.seconds, "poses": self.poses}


def _base() -> SocialModel:
    return SocialModel.from_preset("thesis-initial", dtype=torch.float64)


class ApproachGradient:
    """The ``gradient`` learner of the study (module docstring) on one participant's
    :class:`~torchprox.participants.ApproachFeedback`: signed, Rprop-sized steps of the relationship
    means along the gradient of the stop distance. One :meth:`step` is one approach, its answer
    and the update after it.

    Args:
        feedback: the participant's feedback (its ``base``, ``participant`` and ``robot``).
    """

    grid_state = None  # the means move continuously
    walk_state = None
    exploration_rate = None
    done = False
    batch = 1

    def __init__(self, feedback: ApproachFeedback) -> None:
        self.feedback = feedback
        self.theta = np.array(INITIAL_MEANS, dtype=np.float64)
        self.eta, self.last = _ETA0, 0
        # the best stop so far under the current answer: (means, stop m, the step taken from there)
        self.anchor: tuple[np.ndarray, float, np.ndarray] | None = None
        self.iteration = 0
        self._made: tuple[SocialModel, tuple[float, float, float], ApproachRecord] | None = None

    @property
    def model(self) -> SocialModel:
        """The base model with the current means (the model of the next approach)."""
        return set_relationship_means(self.feedback.base, self.theta)

    def approach(self) -> ApproachRecord:
        """The approach the current model makes: its means, stop distance (m) and the answer."""
        return self._approach()[2]

    def _approach(self) -> tuple[SocialModel, tuple[float, float, float], ApproachRecord]:
        if self._made is None:
            model = self.model
            pose, rec = self.feedback.approach_with(model)
            self._made = model, pose, ApproachRecord(means=tuple(self.theta.tolist()), distance=rec.distance,
                                                     answer=rec.answer, reward=rec.reward, pose=rec.pose)
        return self._made

    def step(self) -> dict[str, float]:
        """Approach with the current model, hear the answer, and update the means."""
        model, pose, rec = self._approach()
        self._made = None
        self.iteration += 1
        sign = {"too far": 1, "too close": -1, "comfortable": 0}[rec.answer]
        d = rec.distance
        theta, anchor = self.theta, self.anchor
        if sign == 0:
            self.last, self.anchor = 0, None
        elif sign == self.last and anchor is not None and sign * (d - anchor[1]) >= 0:
            # the last step did not move the stop the way asked (the linear step overshot):
            # back to where it started, half as far along the same direction
            move = 0.5 * anchor[2]
            self.eta *= _SHRINK
            self.anchor = (anchor[0], anchor[1], move)
            self.theta = np.clip(anchor[0] + move, 0.0, 1.0)
        else:
            if self.last:
                self.eta = min(self.eta * _GROW, _ETA_MAX) if sign == self.last else self.eta * _SHRINK
            self.last = sign
            g = _distance_gradient(model, self.feedback, pose)
            # projected gradient: a mean at a bound that the step would push past it cannot move,
            # so leave it out of the step (else the normalised step is spent on it and nothing moves)
            ahead = -sign * g
            g = np.where(((theta <= 0.0) & (ahead < 0)) | ((theta >= 1.0) & (ahead > 0)), 0.0, g)
            norm2 = float(g @ g)
            if norm2 >= 1e-12:  # else the means no longer move the stop: nothing to step along
                move = np.clip(-sign * self.eta * g / norm2, -_MAX_MOVE, _MAX_MOVE)
                self.anchor = (theta.copy(), d, move)
                self.theta = np.clip(theta + move, 0.0, 1.0)
        return {"distance/m": d, "reward/env": rec.reward}

    def state_dict(self) -> dict[str, Any]:
        """The means, the step size and the search's memory (plain data and numpy arrays)."""
        return {"theta": self.theta.copy(), "eta": self.eta, "last": self.last, "iteration": self.iteration,
                "anchor": None if self.anchor is None else [self.anchor[0].copy(), self.anchor[1],
                                                             self.anchor[2].copy()]}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output."""
        self.theta = np.array(sd["theta"], dtype=np.float64)
        self.eta, self.last, self.iteration = float(sd["eta"]), int(sd["last"]), int(sd["iteration"])
        a = sd["anchor"]
        self.anchor = None if a is None else (np.array(a[0], dtype=np.float64), float(a[1]),
                                              np.array(a[2], dtype=np.float64))
        self._made = None


def _distance_gradient(model: SocialModel, feedback: ApproachFeedback, pose) -> np.ndarray:
    """``dd/dtheta``: the gradient in the means of the pose-level stop distance ``2.5 s(phi)``
    along the bearing of ``pose`` (:func:`torchprox.participants.stop_pose`; module docstring)."""
    scenario = feedback.scenario
    x, y, _ = pose
    people = scenario.people.to(torch.float64)
    head = feedback.robot.start_head_position(scenario)
    params = [model.fis.inputs["relationship"][t].mean for t in RELATIONSHIP_TERMS]
    terms = model.person_terms(people, head.detach())
    phi = math.atan2(y - float(people[0, 1]), x - float(people[0, 0])) - float(people[0, 4])
    d = APPROACH_RADIUS * terms.spread_along(phi)[0]
    grads = torch.autograd.grad(d, params, allow_unused=True)
    return np.array([0.0 if v is None else float(v) for v in grads])


def approach_run(participant: Participant, learner: str = "gradient", *, trials: int = 100, seed: int = 0,
                 robot=None) -> ApproachRun:
    """Learner ``learner`` (a name of :data:`~trainers.learner.LEARNERS`) on one participant for
    ``trials`` approaches (module docstring): the learner's ``online`` form, one approach per step.
    The first approach is the initial model's; each learner's model of the person is the one of its
    last approach."""
    import logging

    from .learner import LEARNERS

    check_int("trials", trials, at_least=1)
    check_choice("learner", learner, tuple(LEARNERS))
    t0 = time.perf_counter()
    feedback = ApproachFeedback(participant, base=_base(), robot=robot)
    cls = LEARNERS[learner]  # imports TorchRL for the RL learners, which sets its logger's level
    torchrl_log = logging.getLogger("torchrl")
    level = torchrl_log.level
    torchrl_log.setLevel(logging.WARNING)  # not one "Initialized LazyTensorStorage" line per participant
    try:
        agent: Any = cls.online(feedback, trials=trials, seed=seed)  # with approach() if it walks no grid

        def made() -> ApproachRecord:  # a grid walker's approach is its walk's state; others say theirs
            return feedback(agent.walk_state) if agent.walk_state is not None else agent.approach()

        records = [made()]
        while len(records) < trials:
            agent.step()
            records.append(made())
    finally:
        torchrl_log.setLevel(level)
    distances = [r.distance for r in records]
    return ApproachRun(learner, distances, [r.answer for r in records], [list(r.means) for r in records],
                       settled_trial(distances, participant.b_p, participant.b_i),
                       set_relationship_means(feedback.base, records[-1].means), time.perf_counter() - t0,
                       [list(r.pose) if r.pose is not None else [] for r in records])


def run_approach_study(out: str | Path, *, participants=PARTICIPANTS, learners=("gradient",), trials: int = 100,
                       seed: int = 0, figures: bool = True, overwrite: bool = False, resume: bool = False,
                       progress: bool = False) -> dict[str, Any]:
    """Run ``learners`` on every participant and write, in ``out``:

    * ``models/<learner>/<name>.json``: each learner's model of each person
      (``torchprox.load_model``; ``torchprox export`` turns it into any other format);
    * ``partial/<learner>/<name>.json``: each (learner, participant) run as it finishes, so that
      an interrupted study resumes where it stopped (``resume=True``);
    * ``<name>.png`` per participant (Figs. 5.11-5.15, every learner's distances);
    * ``feedback.csv``: every approach as a feedback log (:func:`study_log`), to refit offline;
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
    from .learner import LEARNERS

    out = Path(out)
    learners = check_names("learners", learners, LEARNERS)
    participants = tuple(participants)
    if not participants or not all(isinstance(p, Participant) for p in participants):
        raise InvalidInputError("participants must be a non-empty sequence of torchprox.participants.Participant")
    if len({p.name for p in participants}) != len(participants):
        raise InvalidInputError(f"participant names must be unique, got {[p.name for p in participants]}")
    check_int("trials", trials, at_least=1)
    check_int("seed", seed, at_least=0)
    if overwrite and resume:
        raise InvalidInputError("resume and overwrite exclude each other")
    held = [n for n in ("approach.json", "partial", "models", "feedback.csv") if (out / n).exists()]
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
              and isinstance(run.get("seconds"), numbers)
              and isinstance(run.get("poses"), list) and len(run["poses"]) == trials
              and all(isinstance(q, list) and len(q) == 3 and all(isinstance(v, numbers) and not isinstance(v, bool)
                                                                  for v in q) for q in run["poses"]))
        if not ok:
            raise FileFormatError(f"{path}: field 'run': must hold {trials} distances, answers, means and poses, "
                                  "the settled trial and the seconds; delete the file to rerun that learner")
        assert isinstance(run, dict)  # checked above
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
                    run = approach_run(p, k, trials=trials, seed=seed, robot=robot)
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
            current = "writing feedback.csv"
            write_interactions(study_log(participants, learners, done, robot), out / "feedback.csv")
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


def study_log(participants, learners, runs: dict[tuple[str, str], dict[str, Any]], robot) -> InteractionLog:
    """Every approach of a study as a feedback log (``feedback.csv``): learner by learner,
    participant by participant, one episode per trial, the participant as the robot observes them
    (:func:`~torchprox.participants.approach_scenario`), the stop and its head floor point, and
    the answer (§5.2.2's words as the log's codes: ``too close`` is ``too_close``). The log does not
    say which learner made an approach: any of them is an interaction with the person."""
    log = InteractionLog()
    episode = 0
    for k in learners:
        for p in participants:
            run = runs[(p.name, k)]
            person = [float(v) for v in approach_scenario(p).people[0].tolist()]
            rows = []
            for (x, y, yaw), a in zip(run["poses"], run["answers"]):
                head = robot.head_floor_position(torch.tensor([x, y, yaw], dtype=torch.float64)).tolist()
                px, py, vx, vy, heading, gender, rel = person
                rows.append(Interaction(episode=episode, person=p.name, x=px, y=py, vx=vx, vy=vy, heading=heading,
                                        gender=gender, relationship=rel, stop_x=x, stop_y=y, stop_yaw=yaw,
                                        head_x=head[0], head_y=head[1], answer=a.replace(" ", "_")))
                episode += 1
            log.extend(rows)
    return log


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
