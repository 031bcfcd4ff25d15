"""A simulated data collection, as ``torchprox survey`` runs it: :func:`run_survey`.

Simulated people (:class:`torchprox.feedback.SimulatedPeople`: a hidden model, ``thesis-truth``
unless ``truth`` names a model file, and their answer noise) are drawn from the documented
population and each approached ``trials`` times at the survey design's stops
(:func:`torchprox.feedback.survey`; one episode per trial), or, with ``design="informative"``,
approached ``people * trials`` times in all, each time the person and stop whose answer the
robot's posterior expects to tell most among stops predicted safe
(:func:`torchprox.feedback.posterior.informative_survey`). ``run_survey`` writes into ``out``:

* ``feedback.csv``: the interactions, a feedback log (docs/feedback_log.md), which
  ``torchprox fit`` reads; it holds what a robot observes and what the people say, never their
  hidden model;
* ``survey.json`` last: the settings (people, trials, seed, truth, noise, flip), the number of
  rows and of answers per kind, and the population and design
  (:data:`torchprox.feedback.POPULATION`). A folder with ``feedback.csv`` and no ``survey.json``
  holds an incomplete survey.

Both files are written atomically. The same settings and seed give the same files, byte for byte.
"""

from __future__ import annotations

import inspect
import json
import os
from pathlib import Path
from typing import Any

from torchprox.feedback import POPULATION, Noise, SimulatedPeople, survey
from torchprox.feedback.log import ANSWERS, COLUMNS, LOG_VERSION, write_interactions
from torchprox.feedback.posterior import DESIGN_BEARINGS, DESIGN_DISTANCES, MEANS_PRIOR, informative_survey
from torchprox.io import atomic_write_text
from torchprox.validate import check_choice, check_int
from trainers.runs.folders import RunFolder
from trainers.runs.learn import load_truth

__all__ = ["DESIGNS", "FEEDBACK", "OUTPUTS", "SURVEY", "SURVEY_FORMAT", "run_survey"]

#: How a survey chooses its stops (:func:`run_survey`).
DESIGNS = ("staircase", "informative")

#: The log's file name in ``out``.
FEEDBACK = "feedback.csv"
#: The settings' file name in ``out`` (written last).
SURVEY = "survey.json"
#: Everything :func:`run_survey` writes into ``out``; either present is refused unless ``overwrite``.
OUTPUTS = (FEEDBACK, SURVEY)
#: ``survey.json``'s ``format`` field.
SURVEY_FORMAT = "torchprox.survey"


def _design_doc(design: str) -> dict[str, Any]:
    """``survey.json``'s ``design``: its name and settings."""
    if design == "informative":
        settings = {k: v.default for k, v in inspect.signature(informative_survey).parameters.items()
                    if k in ("max_too_close", "cells", "draws", "batch", "sd", "lapse")}
        return {"name": "informative", "episodes": "one per approach", "person_ids": "p0001, p0002, ...",
                "bearings_rad": [round(b, 9) for b in DESIGN_BEARINGS],
                "head_distances_m": [round(d, 9) for d in DESIGN_DISTANCES], **settings,
                "prior": MEANS_PRIOR, "robot_model": "thesis-initial"}
    return {"name": "staircase", "episodes": "one per trial", "person_ids": "p0001, p0002, ...",
            **{k.removeprefix("survey_"): _plain(v) for k, v in POPULATION.items() if k.startswith("survey_")}}


def _plain(value: Any) -> Any:
    """JSON-ready: tuples become lists."""
    return list(value) if isinstance(value, tuple) else value


def run_survey(out: str | os.PathLike, *, people: int, trials: int, seed: int = 0, truth: str | None = None,
               noise: float = 0.10, flip: float = 0.05, overwrite: bool = False,
               design: str = "staircase") -> dict[str, Any]:
    """Simulate a survey and write ``out/feedback.csv`` and ``out/survey.json`` (module docstring).

    Args:
        out: the output folder (created if needed).
        people: how many people are drawn from the population (int >= 1).
        trials: approaches per person (int >= 1): ``people * trials`` interactions in all.
        seed: seeds both the population and design and the people's answers (int >= 0).
        truth: the people's hidden model: a model file (a SocialModel ``.json``), or None for
            ``thesis-truth``.
        noise: sd of the log of each trial's factor on the people's boundaries (in [0, 1]; 0.10:
            about 10 %).
        flip: probability that an answer is replaced by a neighbouring one (in [0, 0.5]).
        overwrite: replace an earlier survey's ``feedback.csv`` and ``survey.json`` in ``out``.
        design: :data:`DESIGNS`: ``"staircase"`` (default; every person ``trials`` times along
            the staircase, :func:`torchprox.feedback.survey`) or ``"informative"`` (``people *
            trials`` approaches in all, each to the person, bearing and distance of most expected
            information about the means among those predicted safe,
            :func:`torchprox.feedback.posterior.informative_survey`; the robot's model is
            ``thesis-initial``).

    Returns:
        The ``survey.json`` document: ``format``, ``version``, ``people``, ``trials``, ``seed``,
        ``truth`` (the file or ``"thesis-truth"``), ``noise`` (the sd), ``flip`` (a probability),
        ``noise_free``, ``feedback`` (the log's file name), ``log_version``, ``columns``, ``rows``,
        ``episodes``, ``answers`` (count per answer), ``population`` and ``design`` (the entries
        of :data:`~torchprox.feedback.POPULATION`, ranges as ``[low, high]`` lists: m, m/s, rad).

    Raises:
        InvalidInputError: a bad setting, or ``out`` cannot be written.
        FileFormatError: ``truth`` is not a valid model file.
        OutputExistsError: ``out`` holds a survey's file and ``overwrite`` is False.
    """
    people = check_int("people", people, at_least=1)
    trials = check_int("trials", trials, at_least=1)
    seed = check_int("seed", seed, at_least=0)
    settings = Noise(noise, flip)  # checks both
    check_choice("design", design, DESIGNS)
    hidden = load_truth(truth)
    target = Path(os.fspath(out))
    RunFolder(target, "a survey", OUTPUTS, summary=SURVEY).claim(overwrite=overwrite)
    asked = SimulatedPeople(hidden, noise=settings, seed=seed)
    if design == "informative":
        log = informative_survey(asked, n_people=people, answers=people * trials, seed=seed)
    else:
        log = survey(asked, n_people=people, trials=trials, seed=seed)
    write_interactions(log, target / FEEDBACK)
    doc: dict[str, Any] = {
        "format": SURVEY_FORMAT, "version": 1, "people": people, "trials": trials, "seed": seed,
        "truth": "thesis-truth" if truth is None else os.fspath(truth), "noise": settings.boundary_sd,
        "flip": settings.flip, "noise_free": settings.free, "feedback": FEEDBACK, "log_version": LOG_VERSION,
        "columns": list(COLUMNS), "rows": len(log), "episodes": len(log.episodes()),
        "answers": {a: log.count(a) for a in ANSWERS},
        "population": {k: _plain(v) for k, v in POPULATION.items() if not k.startswith("survey_")},
        "design": _design_doc(design),
    }
    atomic_write_text(target / SURVEY, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return doc
