"""Learn a model from a feedback log alone, as ``torchprox fit`` does: :func:`fit_log`.

The fit reads two things and nothing else: the log (docs/feedback_log.md) and the robot's own
starting model (``base``: a model file, or ``thesis-initial``). No hidden model of any person is
read: a log holds none, and the fit never loads ``thesis-truth``. So the figure shows the base
beside the fitted model, with no truth.

The fit is the maximum-likelihood fit of the answers (:func:`torchprox.feedback.fit_answers`,
its defaults for the assumed answer noise, the prior and the learning rate), started from
whichever explains the answers best of the base, the coarse grid search of the three
relationship means (:func:`torchprox.feedback.search_means`) and the most probable cell of their
fine grid posterior (:func:`torchprox.feedback.means_posterior`, ``posterior_cells`` a side:
the coarse search alone left two of five 200-answer fits in a worse optimum than the truth's),
and run in chunks of :data:`CHUNK` Adam steps
(one optimiser throughout, so the chunks are one fit of ``steps`` steps) so that TensorBoard
and the progress bar follow it.

``fit_log`` writes into ``out``:

* ``model.json`` (the fitted :class:`~torchprox.social.SocialModel`), ``model.fll``,
  ``model.fcl``, ``model.onnx`` (:func:`torchprox.export_model`);
* ``memberships.png``: the base's membership functions (dashed) and the fitted ones;
* ``posterior.json``: how sure the fit is (:mod:`torchprox.feedback.posterior`): each free
  parameter by name with its ``estimate`` and 90 % interval (``low``, ``high``), the prior and the
  answer model it assumes, and under ``draw`` what is needed to draw models from it. With
  ``parameters="means"`` the exact grid posterior of the three means (prior: uniform on the
  ordered means); with ``"all"`` Laplace's approximation at the fitted mode (prior: the fit's own
  Gaussian on the raw parameters). ``model.json`` loads as before without it;
* with ``upper_quantile`` Q: ``model_upper.json``, ``.fll``, ``.fcl``, ``.onnx``: the model whose
  lateral spread is about the posterior's Q quantile at every input
  (:func:`torchprox.feedback.posterior.quantile_model`), to plan with while unsure;
* ``tb/``: TensorBoard events: ``loss/nll`` (the mean negative log-likelihood of the answers,
  nats per answer) at step 0 and after each chunk, ``mf/<input>/<term>/<parameter>`` for every MF
  parameter (``mf/relationship/Fam/mean``, ...), the settings as text and the figure
  (``mf/plot``);
* ``summary.json`` last (:data:`SUMMARY_KEYS` and more): a folder without it holds an
  incomplete fit.

Every file but the TensorBoard events (an append-only stream, as in ``torchprox learn``) is
written atomically: a temporary file beside the target, renamed over it.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import torch

from torchprox import export_model
from torchprox.errors import InvalidInputError
from torchprox.feedback import (
    answer_log_likelihood,
    fit_answers,
    free_parameters,
    search_means,
    stop_normalised_distance,
)
from torchprox.feedback.log import ANSWERS, InteractionLog, read_interactions
from torchprox.feedback.posterior import (
    MAX_CELLS,
    MeansPosterior,
    laplace_posterior,
    means_posterior,
    quantile_model,
    write_posterior,
)
from torchprox.feedback.tuning import set_relationship_means
from torchprox.io import atomic_write_text
from torchprox.social import SocialModel
from torchprox.validate import check_choice, check_int, check_number
from trainers.runs.folders import RunFolder
from trainers.runs.learn import load_social_model
from trainers.runs.tensorboard import mf_scalars, summary_writer

__all__ = ["CHUNK", "OUTPUTS", "PARAMETERS", "SUMMARY_KEYS", "fit_log", "load_base"]

#: Adam steps between two TensorBoard points (and progress-bar updates).
CHUNK = 25
#: The parameter sets a fit may free: the three relationship means, or every FIS parameter.
PARAMETERS = ("means", "all")
_SUMMARY = "summary.json"
#: Everything :func:`fit_log` writes into ``out``. A folder holding any of them holds a fit: it is
#: refused unless ``overwrite``, which deletes exactly these first (any other file is kept).
OUTPUTS = (_SUMMARY, "model.json", "model.fll", "model.fcl", "model.onnx", "memberships.png", "posterior.json",
           "model_upper.json", "model_upper.fll", "model_upper.fcl", "model_upper.onnx", "tb")
#: Keys every ``summary.json`` holds.
SUMMARY_KEYS = ("log", "interactions", "episodes", "answers", "parameters", "base", "steps", "nll_initial",
                "nll_final", "means_initial", "means_final", "posterior", "wall_seconds")


def load_base(path: str | os.PathLike | None) -> SocialModel:
    """The robot's starting model: ``thesis-initial`` (float64) for None, else the
    :class:`~torchprox.social.SocialModel` of a model file, in float64
    (:func:`trainers.runs.learn.load_social_model`).

    Raises:
        InvalidInputError: the file holds a SocialFIS alone (a fit needs a whole model).
        FileFormatError: the file is not a valid model file (the message names it).
    """
    return load_social_model(path, preset="thesis-initial", option="--base", role="the starting model")


def _nll(model: SocialModel, log: InteractionLog) -> float:
    """The mean negative log-likelihood (nats per answer) of ``log``'s answers under ``model``, with
    :func:`~torchprox.feedback.fit_answers`' default answer noise."""
    with torch.no_grad():
        z = stop_normalised_distance(model, log.people(model.dtype).to(model.device),
                                     log.heads(model.dtype).to(model.device))
        return float(-answer_log_likelihood(z, log.answer_codes().to(model.device)).mean())


def _means(model: SocialModel) -> list[float]:
    """``[Fam, Acq, Str]``: the relationship means."""
    return [float(v) for v in model.fis.relationship_means.detach().cpu()]


def _posterior_files(model: SocialModel, records: InteractionLog, out: Path, grid_posterior: MeansPosterior, *,
                     parameters: str, prior: SocialModel, prior_sd: float, upper_quantile: float | None, say,
                     written: list) -> tuple:
    """Write ``posterior.json`` (and with ``upper_quantile`` the ``model_upper.*`` files), appending
    the paths to ``written``; returns ``(posterior, upper fit report or None)``. With the means
    free the posterior is ``grid_posterior`` (the base's other parameters are the fit's)."""
    if parameters == "means":
        m = _means(model)
        posterior: Any = dataclasses.replace(grid_posterior, fitted=(m[0], m[1], m[2]))
    else:
        say("the posterior of every parameter (Laplace's approximation at the fit) ...")
        posterior = laplace_posterior(model, records, prior=prior, prior_sd=prior_sd)
    written.append(write_posterior(posterior, out / "posterior.json"))
    if upper_quantile is None:
        return posterior, None
    say(f"the model at the posterior's {upper_quantile:g} quantile of the spread ...")
    upper_model, upper = quantile_model(posterior, model, q=upper_quantile)
    written += [export_model(upper_model, out / f"model_upper{ext}") for ext in (".json", ".fll", ".fcl", ".onnx")]
    return posterior, upper


def fit_log(log: str | os.PathLike, out: str | os.PathLike, *, parameters: str = "means",
            base: str | os.PathLike | None = None,
            steps: int = 500, overwrite: bool = False, progress: bool = True,
            prior_sd: float = 0.1, posterior_cells: int = 50, upper_quantile: float | None = None) -> dict[str, Any]:
    """Fit the robot's model to the answers of a feedback log and write it to ``out`` (module docstring).

    Args:
        log: the feedback log file (docs/feedback_log.md; at least one interaction).
        out: the output folder (created if needed).
        parameters: ``"means"`` (the three relationship means) or ``"all"`` (every FIS parameter,
            with :func:`~torchprox.feedback.fit_answers`' Gaussian prior centred on the start).
        base: the starting model's file (a SocialModel ``.json``), or None for ``thesis-initial``.
        steps: Adam steps in all (int >= 0; 0: the start alone), run in chunks of :data:`CHUNK`.
        overwrite: replace the files of an earlier fit in ``out`` (:data:`OUTPUTS`; nothing else is
            touched); without it such a folder is refused.
        progress: a progress bar and one line per phase on stderr.
        prior_sd: the prior's sd (raw parameter units, > 0), ``"all"`` only.
        posterior_cells: slices a side of the means' grid posterior (2-200; the time grows as its
            cube: 50, the default, takes about 5 s for 400 answers here). Its most probable cell is
            a start for either fit; with ``"means"`` it is the posterior written.
        upper_quantile: also write ``model_upper.*``, the model at this quantile of the
            posterior's spread (in (0, 1), e.g. 0.9), or None (default) for none.

    Returns:
        The summary (as written to ``summary.json``): :data:`SUMMARY_KEYS` -- ``log`` (the path),
        ``interactions``, ``episodes``, ``answers`` (count per answer), ``parameters``, ``base``
        (the file or ``"thesis-initial"``), ``steps``, ``nll_initial`` (the base's mean negative
        log-likelihood, nats per answer), ``nll_final``, ``means_initial`` (the base's relationship
        means, Fam, Acq, Str), ``means_final``, ``posterior`` (``posterior.json``'s ``parameters``:
        name -> ``estimate``, ``low``, ``high``, ``fitted``), ``wall_seconds`` (s) -- and
        ``posterior_method`` (``"grid"`` or ``"laplace"``), ``start`` (``"search"``,
        ``"posterior-mode"`` or ``"base"``), ``search_means``, ``nll_search``, ``posterior_mode``
        (the means of the grid posterior's most probable cell), ``nll_posterior_mode``,
        ``means_start``, ``nll_start``, ``prior_sd``, ``chunk``; the returned dict also holds
        ``written`` (the paths).

    Raises:
        FileFormatError: the log or the base file is unreadable or wrong (the message names the
            file, and for a log the row and the field).
        InvalidInputError: an empty log, a bad setting, or an ``out`` that is a file or cannot be written.
        OutputExistsError: ``out`` holds an earlier fit's files and ``overwrite`` is False.
    """
    from torchprox.plotting import plot_model_memberships, save_figure

    def say(msg: str) -> None:
        if progress:
            print(msg, file=sys.stderr, flush=True)

    check_choice("parameters", parameters, PARAMETERS)
    steps = check_int("steps", steps, at_least=0)
    prior_sd = check_number("prior_sd", prior_sd, lo=0.0, lo_open=True)
    posterior_cells = check_int("posterior_cells", posterior_cells, at_least=2)
    if posterior_cells > MAX_CELLS:
        raise InvalidInputError(f"posterior_cells must be at most {MAX_CELLS}, got {posterior_cells}")
    if upper_quantile is not None:
        upper_quantile = check_number("upper_quantile", upper_quantile, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    t0 = time.perf_counter()
    log_path = Path(os.fspath(log))
    out = Path(os.fspath(out))
    records = read_interactions(log_path)
    if not len(records):
        raise InvalidInputError(f"{log_path}: the feedback log holds no interactions (a header alone): nothing to fit")
    base_model = load_base(base)
    # only after the inputs are known to be good: a bad log deletes nothing
    RunFolder(out, "a fit", OUTPUTS, summary=_SUMMARY).claim(overwrite=overwrite)

    nll_initial = _nll(base_model, records)
    say(f"searching the relationship means on a grid for a start ({len(records)} answers) ...")
    found, nll_search = search_means(base_model, records)
    say(f"the posterior of the means on a {posterior_cells}-a-side grid ...")
    grid_posterior = means_posterior(base_model, records, cells=posterior_cells)
    mode = ((grid_posterior.index[int(grid_posterior.probability.argmax())] + 0.5) / posterior_cells).tolist()
    nll_mode = _nll(set_relationship_means(base_model, mode), records)
    # the start: whichever of the base, the coarse search and the fine grid's mode explains the answers best
    best = min([(nll_initial, 0, "base", None), (nll_search, 1, "search", found),
                (nll_mode, 2, "posterior-mode", mode)])
    start = best[2]
    model = copy.deepcopy(base_model) if best[3] is None else set_relationship_means(base_model, best[3])
    centre = copy.deepcopy(model)  # the prior's centre ("all"): the start, as one fit_answers call would take it
    nll_start = _nll(model, records)
    means_start = _means(model)
    settings = {"log": str(log_path), "parameters": parameters,
                "base": "thesis-initial" if base is None else os.fspath(base), "steps": steps,
                "prior_sd": prior_sd, "chunk": CHUNK}
    out.mkdir(parents=True, exist_ok=True)
    writer = summary_writer(out / "tb")
    bar = None
    nll_final = nll_start
    try:
        writer.add_text("settings", "```\n" + json.dumps(settings, indent=1) + "\n```", 0)
        writer.add_scalar("loss/nll", nll_start, 0)
        for k, v in mf_scalars(model).items():
            writer.add_scalar(k, v, 0)
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=steps, desc=f"fit {parameters}", unit="step", leave=False, file=sys.stderr)
        opt = torch.optim.Adam(free_parameters(model, parameters), lr=0.03)  # fit_answers' default rate
        done = 0
        while done < steps:
            n = min(CHUNK, steps - done)
            result = fit_answers(model, records, parameters=parameters, prior=centre, prior_sd=prior_sd, steps=n,
                                 lr=0.03, optimizer=opt)
            done += n
            nll_final = float(result["nll"])
            writer.add_scalar("loss/nll", nll_final, done)
            for k, v in mf_scalars(model).items():
                writer.add_scalar(k, v, done)
            if bar is not None:
                bar.update(n)
                bar.set_postfix_str(f"nll {nll_final:.4f}", refresh=False)
        if bar is not None:
            bar.close()
            bar = None
        figure = plot_model_memberships(base_model.fis, model.fis, None,
                                        labels=(f"base ({settings['base']})", "fitted", ""),
                                        title=f"Membership functions: base and fitted to {len(records)} answers")
        writer.add_figure("mf/plot", figure, steps, close=False)
    finally:
        if bar is not None:
            bar.close()
        writer.close()
    say("writing the fitted model (.json, .fll, .fcl, .onnx) and memberships.png ...")
    written = [export_model(model, out / f"model{suffix}") for suffix in (".json", ".fll", ".fcl", ".onnx")]
    written.append(save_figure(figure, out / "memberships.png"))
    posterior, upper = _posterior_files(model, records, out, grid_posterior, parameters=parameters, prior=centre,
                                        prior_sd=prior_sd, upper_quantile=upper_quantile, say=say, written=written)
    summary: dict[str, Any] = {
        "log": str(log_path), "interactions": len(records), "episodes": len(records.episodes()),
        "answers": {a: records.count(a) for a in ANSWERS}, "parameters": parameters, "base": settings["base"],
        "steps": steps, "nll_initial": nll_initial, "nll_final": nll_final, "means_initial": _means(base_model),
        "means_final": _means(model), "posterior": posterior.summary(), "posterior_method": posterior.method,
        "wall_seconds": time.perf_counter() - t0, "start": start,
        "search_means": list(found), "posterior_mode": mode, "nll_posterior_mode": nll_mode,
        "nll_search": nll_search, "means_start": means_start, "nll_start": nll_start, "prior_sd": prior_sd,
        "chunk": CHUNK, "posterior_cells": posterior_cells, "upper_quantile": upper_quantile, "upper_fit": upper,
        "nll_unit": "nats per answer (mean negative log-likelihood)",
    }
    # summary.json last: its presence says the fit is complete
    written.insert(0, atomic_write_text(out / _SUMMARY, json.dumps(summary, indent=1, allow_nan=False) + "\n"))
    return {**summary, "written": [str(p) for p in written]}
