"""Learners of the approach study (thesis §5.2; :mod:`torchprox.feedback.participants`) and ``torchprox approach``.

Every learner starts each participant from ``thesis-initial``'s relationship means (0, 0.5, 1),
approaches, hears the answer, updates the means of its model of that person, and approaches
again, for a fixed number of trials (one trial = one approach = one answer). The run is
deterministic given the seed.

``gradient`` (default): :class:`~trainers.learners.approach.ApproachGradient`, signed gradient steps
    through the differentiable model (its module docstring says how).
``q``, ``r``: tabular Q- and R-learning of ``trainers.learners.tabular`` on the relationship-means grid
    The env is :class:`~trainers.learners.env.TuningEnv` on the participant's
    :class:`~torchprox.feedback.participants.ApproachFeedback` (reward +1 "comfortable", -1 otherwise,
    ``reward_transform="raw"``), continuing (``episode_length=None``): every answer moves the
    next approach. ``epsilon = 0``: the robot does not try random distances on a person. An
    untried action (Q = 0) ranks above a tried one that drew a -1 unless the state it led to
    already leads on to learned +1s, so the greedy policy with random tie-breaking mostly
    explores the untried moves first; once an approach is comfortable, ``Q(s, stay)`` grows and
    the robot stays there. R-learning starts its average reward ``rho`` at the largest reward, 1
    (``TabularConfig.rho_init``): with ``rho = 0`` a loop between a too-close and a comfortable
    stop gained value every round, above the untried STAY, and the robot never stayed
    (docs/approach.md). It then takes the same approaches as Q-learning in all 25 documented runs.

``dqn``, ``ac``: DQN and actor-critic of ``trainers.learners.deep`` (TorchRL) on the same env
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
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from torchprox.errors import InvalidInputError
from torchprox.export import export_model
from torchprox.feedback.log import Interaction, InteractionLog, write_interactions
from torchprox.feedback.participants import (
    ANSWERS,
    PARTICIPANTS,
    ApproachFeedback,
    ApproachRecord,
    Participant,
    approach_scenario,
    settled_trial,
)
from torchprox.feedback.tuning import set_relationship_means
from torchprox.io import atomic_write_text
from torchprox.robot import default_robot
from torchprox.social import SocialModel
from torchprox.validate import check_choice, check_int, check_names

__all__ = ["ApproachRun", "approach_run", "run_approach_study", "settle_table"]



@dataclass
class ApproachRun:
    """One learner on one participant.

    Attributes:
        learner: a name of :data:`~trainers.learners.base.ONLINE_LEARNERS`.
        distances: stopping distance (m) of every trial; ``distances[0]`` is the initial model's.
        answers: the participant's answer to each.
        means: (trials, 3) the relationship means of each trial's model.
        settled_trial: :func:`torchprox.feedback.participants.settled_trial`, or None.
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


def approach_run(participant: Participant, learner: str = "gradient", *, trials: int = 100, seed: int = 0,
                 robot=None) -> ApproachRun:
    """Learner ``learner`` (a name of :data:`~trainers.learners.base.LEARNERS`) on one participant for
    ``trials`` approaches (module docstring): the learner's ``online`` form, one approach per step.
    The first approach is the initial model's; each learner's model of the person is the one of its
    last approach."""
    import logging

    from trainers.learners.base import LEARNERS, ONLINE_LEARNERS

    check_int("trials", trials, at_least=1)
    check_choice("learner", learner, ONLINE_LEARNERS)
    t0 = time.perf_counter()
    feedback = ApproachFeedback(participant, robot=robot)  # its default base: thesis-initial, float64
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
    import sys

    from torchprox.errors import Interrupted
    from trainers.learners.base import ONLINE_LEARNERS
    from trainers.runs.folders import RunFolder
    from trainers.runs.interrupts import Stop, interrupts_raise, signal_name

    out = Path(out)
    learners = check_names("learners", learners, ONLINE_LEARNERS)
    participants = tuple(participants)
    if not participants or not all(isinstance(p, Participant) for p in participants):
        raise InvalidInputError("participants must be a non-empty sequence of Participant "
                                "(torchprox.feedback.participants)")
    if len({p.name for p in participants}) != len(participants):
        raise InvalidInputError(f"participant names must be unique, got {[p.name for p in participants]}")
    check_int("trials", trials, at_least=1)
    check_int("seed", seed, at_least=0)
    folder = RunFolder(out, "an approach study", ("approach.json", "partial", "models", "feedback.csv"),
                       summary="approach.json", resumable=True)
    folder.claim(overwrite=overwrite, resume=resume)
    units = [(p, k) for p in participants for k in learners]

    def partial_path(p: Participant, k: str) -> Path:
        return out / "partial" / k / f"{p.name}.json"

    done: dict[tuple[str, str], dict[str, Any]] = {}
    if resume:  # check every finished run before touching anything
        for p, k in units:
            if partial_path(p, k).exists():
                done[(p.name, k)] = _read_partial(partial_path(p, k), p, k, trials, seed)
    folder.mark_incomplete()  # resuming: incomplete until the end
    robot = default_robot()
    bar = None
    if progress:
        from tqdm import tqdm

        print(f"approach study: {len(units) - len(done)} learner runs to go ({', '.join(learners)} x "
              f"{len(participants)} participants, {trials} trials each{f'; {len(done)} kept' if done else ''}), "
              "seconds to a minute each (the bar shows the time left)", file=sys.stderr, flush=True)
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


def _read_partial(path: Path, p: Participant, k: str, trials: int, seed: int) -> dict[str, Any]:
    """The finished run of learner ``k`` on ``p`` that an interrupted study kept at ``path``, checked
    to be of this study (participant, trials, seed, learner) and whole."""
    from torchprox.errors import FileFormatError
    from torchprox.io import read_json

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


def study_log(participants, learners, runs: dict[tuple[str, str], dict[str, Any]], robot) -> InteractionLog:
    """Every approach of a study as a feedback log (``feedback.csv``): learner by learner,
    participant by participant, one episode per trial, the participant as the robot observes them
    (:func:`~torchprox.feedback.participants.approach_scenario`), the stop and its head floor point, and
    the answer (the log's answers). The log does not
    say which learner made an approach: any of them is an interaction with the person."""
    log = InteractionLog()
    episode = 0
    for k in learners:
        for p in participants:
            run = runs[(p.name, k)]
            person = [float(v) for v in approach_scenario(p).people[0].tolist()]
            rows = []
            for (x, y, yaw), a in zip(run["poses"], run["answers"], strict=False):
                head = robot.head_floor_position(torch.tensor([x, y, yaw], dtype=torch.float64)).tolist()
                px, py, vx, vy, heading, gender, rel = person
                rows.append(Interaction(episode=episode, person=p.name, x=px, y=py, vx=vx, vy=vy, heading=heading,
                                        gender=gender, relationship=rel, stop_x=x, stop_y=y, stop_yaw=yaw,
                                        head_x=head[0], head_y=head[1], answer=a))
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
