"""Fitting the fuzzy model to what people said: maximum likelihood over a feedback log.

:func:`fit_answers` maximises :func:`~torchprox.feedback.answers.answer_log_likelihood` of a
log's answers through :class:`~torchprox.social.SocialModel` (autograd), over the parameters
:func:`free_parameters` names; :func:`search_means` is its grid-search counterpart over the three
relationship means. These are library functions a user calls on their own log
(:func:`~torchprox.feedback.log.read_interactions`); ``torchprox fit`` and the gradient learner
call them too.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import torch

from ..errors import InvalidInputError
from ..social import SocialModel
from ..validate import check_choice, check_instance, check_int, check_number
from .answers import answer_log_likelihood, stop_normalised_distance
from .log import InteractionLog
from .tuning import order_means_

__all__ = ["fit_answers", "free_parameters", "search_means"]


def free_parameters(model: SocialModel, parameters: str) -> list[torch.Tensor]:
    """The tensors :func:`fit_answers` frees for ``parameters``: ``"means"``, the three
    relationship means (Fam, Acq, Str), or ``"all"``, every FIS parameter. The model's own
    objects, so that one optimizer over them carries on from call to call."""
    check_choice("parameters", parameters, ("means", "all"))
    if parameters == "means":
        return [model.fis.inputs["relationship"][t].mean for t in ("Fam", "Acq", "Str")]
    return list(model.fis.parameters())


def fit_answers(model: SocialModel, log: InteractionLog, *, parameters: str = "means", prior: SocialModel | None = None,
                prior_sd: float = 0.1, sd: float = 0.10, lapse: float = 0.05, steps: int = 200, lr: float = 0.03,
                optimizer: torch.optim.Optimizer | None = None) -> dict[str, float]:
    """Maximum-likelihood fit of ``model``'s FIS to the answers of ``log`` (in place).

    The loss is the mean negative log-likelihood of the answers (:func:`answer_log_likelihood` of
    :func:`stop_normalised_distance`), plus, with ``parameters="all"``, a Gaussian prior pulling
    every raw FIS parameter toward ``prior``'s (default: ``model`` as it is on entry), ``0.5 sum
    ((p - p0) / prior_sd)^2 / K`` for K answers. Adam, ``steps`` steps at rate ``lr``; the
    relationship means are projected back onto ``0 <= mu_Fam <= mu_Acq <= mu_Str <= 1`` after each
    step (:func:`~torchprox.feedback.tuning.order_means`: the input's range, and the terms' order,
    decision 21), so the fit never returns crossed terms.

    Args:
        model: the robot's model, changed in place.
        log: the interactions to fit (at least one).
        parameters: ``"means"`` (the three relationship means) or ``"all"`` (every FIS parameter).
        prior, prior_sd: the prior's centre and sd (raw parameter units), ``"all"`` only.
        sd, lapse: the learner's assumed answer noise (:func:`answer_probabilities`).
        steps, lr: Adam's steps and learning rate.
        optimizer: an Adam over :func:`free_parameters` to continue (warm start), else a new one.

    Returns:
        ``{"nll": mean negative log-likelihood at the end, "steps": steps}``.

    Raises:
        InvalidInputError: an empty log or a bad setting.
    """
    check_instance("log", log, InteractionLog)
    if not len(log):
        raise InvalidInputError("fit_answers needs at least one interaction, the log is empty")
    steps = check_int("steps", steps, at_least=0)
    prior_sd = check_number("prior_sd", prior_sd, lo=0.0, lo_open=True)
    people, heads = log.people(model.dtype).to(model.device), log.heads(model.dtype).to(model.device)
    codes = log.answer_codes().to(model.device)
    free = free_parameters(model, parameters)
    for p in model.parameters():
        p.requires_grad_(False)
    for q in free:
        q.requires_grad_(True)
    centre = None
    if parameters == "all":
        ref = model if prior is None else prior
        centre = [p.detach().clone() for p in free_parameters(ref, "all")]
    opt = torch.optim.Adam(free, lr=lr) if optimizer is None else optimizer
    means = free_parameters(model, "means")
    k = len(log)

    def loss_fn() -> torch.Tensor:
        loss = -answer_log_likelihood(stop_normalised_distance(model, people, heads), codes, sd=sd, lapse=lapse).mean()
        if centre is not None:
            loss = loss + 0.5 * sum(((p - c) / prior_sd).pow(2).sum() for p, c in zip(free, centre, strict=False)) / k
        return loss

    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        loss = loss_fn()
        loss.backward()
        opt.step()
        order_means_(means)  # projected onto the ordered means in [0, 1] (decision 21)
    with torch.no_grad():
        nll = float(-answer_log_likelihood(stop_normalised_distance(model, people, heads), codes, sd=sd,
                                           lapse=lapse).mean())
    for p in model.parameters():
        p.requires_grad_(False)
    return {"nll": nll, "steps": float(steps)}


def search_means(model: SocialModel, log: InteractionLog, *, values: Sequence[float] = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0),
                 sd: float = 0.10, lapse: float = 0.05) -> tuple[tuple[float, float, float], float]:
    """The ordered relationship means on the grid ``values**3`` (``mu_Fam <= mu_Acq <= mu_Str``,
    decision 21: 56 of the 216 triples by default) whose model (``model``
    with those means, everything else kept) gives the answers of ``log`` the smallest mean negative
    log-likelihood: a global start for :func:`fit_answers`, whose likelihood in the means has more
    than one local optimum (a mean that drifts past its people leaves them in no term's range).
    ``model`` is not changed. Returns ``((Fam, Acq, Str), nll)``. About 17 ms per triple for 100
    answers on this machine (a FIS evaluation per answer)."""
    import itertools

    check_instance("log", log, InteractionLog)
    if not len(log):
        raise InvalidInputError("search_means needs at least one interaction, the log is empty")
    probe = copy.deepcopy(model)
    means = free_parameters(probe, "means")
    people, heads = log.people(probe.dtype).to(probe.device), log.heads(probe.dtype).to(probe.device)
    codes = log.answer_codes().to(probe.device)
    best: tuple[tuple[float, float, float], float] | None = None
    with torch.no_grad():
        grid = [float(check_number("values", v, lo=0.0, hi=1.0)) for v in values]
        for triple in itertools.product(grid, repeat=3):
            if not triple[0] <= triple[1] <= triple[2]:
                continue
            for p, v in zip(means, triple, strict=False):
                p.fill_(v)
            nll = float(-answer_log_likelihood(stop_normalised_distance(probe, people, heads), codes, sd=sd,
                                               lapse=lapse).mean())
            if best is None or nll < best[1]:
                best = ((triple[0], triple[1], triple[2]), nll)
    assert best is not None
    return best


