"""How sure a fit is: the posterior of the fuzzy model's parameters given a feedback log.

The likelihood is the answer model every fit here uses (:func:`~torchprox.feedback.answers.answer_log_likelihood`
of :func:`~torchprox.feedback.answers.stop_normalised_distance`: an ordinal probit in ``log z``
with a lapse). Two posteriors, each with its prior written down (decision 23, docs/decisions.md):

The three relationship means, exactly on a grid -- :func:`means_posterior`, :class:`MeansPosterior`
    Prior: uniform on the ordered means, ``0 <= mu_Fam <= mu_Acq <= mu_Str <= 1`` (decision 21;
    density 6 on that region). The unit cube is cut into ``cells`` slices a side; the posterior of
    each cell that meets the ordered region is its share of that region's volume (1, 1/2 or 1/6)
    times the likelihood at the cell's centre, everything else of the model kept. The likelihood
    depends on the means only through each person's relationship memberships, so the grid is one
    batched FIS evaluation (:meth:`~torchprox.fis.MamdaniFIS.from_memberships`): about
    ``C(cells + 2, 3)`` x answers evaluations (22,100 cells for ``cells=50``). Each marginal is
    uniform within a cell, so its quantiles are exact for the piecewise-constant posterior.

Every FIS parameter, approximately -- :func:`laplace_posterior`, :class:`LaplacePosterior`
    Prior: independent Gaussians on the raw (unconstrained) parameters, centred on a given model
    with sd ``prior_sd`` (``fit --parameters all``'s own prior). Laplace's approximation at the
    fitted mode: a Gaussian with the inverse Hessian of the negative log-posterior (autograd,
    exact second derivatives) as its covariance. Intervals are taken in raw units and mapped
    through each parameter's (monotone) parametrisation; a relationship mean's interval is cut to
    [0, 1], its range. Approximate where the posterior is far from Gaussian: at a mean held on its
    order constraint, for example.

Both give a :data:`LEVEL` (90 %) central interval per parameter, draw models from the
posterior (``sample``), and write and read ``posterior.json`` (:func:`write_posterior`,
:func:`read_posterior`; the format is in docs/learning.md, "How sure a fit is").
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from torch.nn.utils import parametrize

from ..errors import FileFormatError, InvalidInputError
from ..io import atomic_write_text
from ..planning.tasks import FRONT_CONE
from ..social import SocialModel
from ..validate import check_instance, check_int, check_number
from .answers import (
    answer_log_likelihood,
    answer_probabilities,
    stop_at_distance,
    stop_geometry,
    stop_normalised_distance,
)
from .log import InteractionLog
from .people import POPULATION
from .tuning import set_relationship_means

__all__ = [
    "LEVEL",
    "MAX_CELLS",
    "MEANS_PRIOR",
    "POSTERIOR_FORMAT",
    "QUANTILE_INPUTS",
    "LaplacePosterior",
    "MeansPosterior",
    "answer_information",
    "laplace_posterior",
    "means_posterior",
    "means_prior",
    "parameter_label",
    "predict_answers",
    "quantile_model",
    "read_posterior",
    "write_posterior",
]

#: The probability of every reported interval: 0.9 (the 5 % and 95 % quantiles).
LEVEL = 0.9
#: ``posterior.json``'s ``format`` field.
POSTERIOR_FORMAT = "torchprox.posterior"
_VERSION = 1
#: The grid posterior's prior, as written into ``posterior.json``.
MEANS_PRIOR = "uniform on the ordered relationship means 0 <= Fam <= Acq <= Str <= 1 (density 6)"
_TERMS = ("Fam", "Acq", "Str")
#: Cells kept in a written grid posterior: the most probable ones holding all but this much mass.
_DROPPED_MASS = 1e-6
#: The finest means grid: 200 slices a side (1.35 M cells).
MAX_CELLS = 200
#: Relationship-grid evaluations per block (block x answers), to bound the temporaries' memory.
_BLOCK = 1 << 17


def _log_data(model: SocialModel, log: InteractionLog) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    check_instance("model", model, SocialModel)
    check_instance("log", log, InteractionLog)
    if not len(log):
        raise InvalidInputError("a posterior needs at least one interaction, the log is empty")
    return (log.people(model.dtype).to(model.device), log.heads(model.dtype).to(model.device),
            log.answer_codes().to(model.device))


def parameter_label(raw_name: str) -> str:
    """The reported name of a FIS parameter from its ``named_parameters`` name:
    ``inputs.relationship.Fam.mean`` -> ``relationship/Fam/mean``,
    ``inputs.gender.M.parametrizations.steepness.original`` -> ``gender/M/steepness``, an output
    set's ``outputs.NPA.parametrizations.sd.original`` -> ``lateral_spread/NPA/sd`` (the names of
    TensorBoard's ``mf/...`` scalars without ``mf/``)."""
    parts = raw_name.split(".")
    if len(parts) >= 5 and parts[-3] == "parametrizations" and parts[-1] == "original":
        parts = [*parts[:-3], parts[-2]]
    if parts[0] == "inputs":
        return "/".join(parts[1:])
    if parts[0] == "outputs":
        return "/".join(["lateral_spread", *parts[1:]])
    return "/".join(parts)


# ---------------------------------------------------------------------------------------------------------------------
# The three means on a grid


@dataclass(frozen=True)
class MeansPosterior:
    """The grid posterior of the relationship means (module docstring): cell ``(i, j, k)`` holds
    ``mu_Fam`` in ``[i, i + 1) / cells``, ``mu_Acq`` in ``[j, j + 1) / cells``, ``mu_Str`` in
    ``[k, k + 1) / cells``, with ``i <= j <= k``.

    Attributes:
        cells: slices per side (int).
        index: (M, 3) int64 cell indices (``i <= j <= k``).
        probability: (M,) float64, summing to 1.
        answers: how many answers it was computed from.
        sd, lapse: the answer model's assumed noise.
        fitted: the fitted model's means (Fam, Acq, Str) reported beside the estimate, if any.
    """

    cells: int
    index: np.ndarray
    probability: np.ndarray
    answers: int
    sd: float
    lapse: float
    fitted: tuple[float, float, float] | None = None
    method: str = field(default="grid", init=False)

    @property
    def names(self) -> tuple[str, ...]:
        """The parameters' reported names: ``relationship/Fam/mean``, ... (:func:`parameter_label`)."""
        return tuple(f"relationship/{t}/mean" for t in _TERMS)

    def marginal(self, term: int) -> np.ndarray:
        """(cells,) the posterior mass of each slice of mean ``term`` (0 Fam, 1 Acq, 2 Str)."""
        return np.bincount(self.index[:, term], weights=self.probability, minlength=self.cells)

    def quantile(self, term: int, q: float) -> float:
        """The ``q`` quantile of mean ``term``'s marginal (uniform within each slice)."""
        q = check_number("q", q, lo=0.0, hi=1.0)
        cdf = np.concatenate([[0.0], np.cumsum(self.marginal(term))])
        cdf /= cdf[-1]
        edges = np.linspace(0.0, 1.0, self.cells + 1)
        i = int(np.clip(np.searchsorted(cdf, q, side="left"), 1, self.cells))
        lo, hi = cdf[i - 1], cdf[i]
        return float(edges[i - 1] + (edges[i] - edges[i - 1]) * ((q - lo) / (hi - lo) if hi > lo else 0.0))

    def mean(self) -> np.ndarray:
        """(3,) the posterior means of (Fam, Acq, Str)."""
        centres = (self.index + 0.5) / self.cells
        return (centres * self.probability[:, None]).sum(0)

    def interval(self, level: float = LEVEL) -> np.ndarray:
        """(3, 2) the central ``level`` interval of each mean: its ``(1 - level) / 2`` and
        ``(1 + level) / 2`` quantiles."""
        level = check_number("level", level, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        return np.array([[self.quantile(t, 0.5 * (1 - level)), self.quantile(t, 0.5 * (1 + level))] for t in range(3)])

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) means drawn from the posterior: a cell by its probability, then uniformly within
        it and sorted (which is uniform on the ordered part of a cell on the diagonal)."""
        n = check_int("n", n, at_least=0)
        rows = rng.choice(len(self.probability), size=n, p=self.probability)
        return np.sort((self.index[rows] + rng.random((n, 3))) / self.cells, axis=1)

    def model_at(self, base: SocialModel, values) -> SocialModel:
        """A copy of ``base`` with the relationship means ``values`` (3,) (one row of :meth:`sample`)."""
        return set_relationship_means(base, values)

    def summary(self) -> dict[str, dict[str, float]]:
        """``{name: {"estimate", "low", "high"[, "fitted"]}}``: the posterior mean and the 90 % interval."""
        est, iv = self.mean(), self.interval()
        out = {}
        for t, name in enumerate(self.names):
            row = {"estimate": float(est[t]), "low": float(iv[t, 0]), "high": float(iv[t, 1])}
            if self.fitted is not None:
                row["fitted"] = float(self.fitted[t])
            out[name] = row
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``posterior.json`` document (module docstring): the summary, the prior and the
        likelihood, and under ``draw`` the cells that hold all but 1e-6 of the mass, each as
        ``(i cells + j) cells + k``, with their probabilities (6 significant digits, renormalised
        on reading)."""
        order = np.argsort(-self.probability, kind="stable")
        keep = order[: int(np.searchsorted(np.cumsum(self.probability[order]), 1.0 - _DROPPED_MASS)) + 1]
        keep = np.sort(keep)
        p = self.probability[keep] / self.probability[keep].sum()
        flat = (self.index[keep, 0] * self.cells + self.index[keep, 1]) * self.cells + self.index[keep, 2]
        return {"format": POSTERIOR_FORMAT, "version": _VERSION, "method": "grid", "level": LEVEL,
                "answers": self.answers, "likelihood": _likelihood_doc(self.sd, self.lapse),
                "prior": {"kind": "uniform-ordered-means", "text": MEANS_PRIOR},
                "estimate": "posterior mean; low, high: the 5 % and 95 % quantiles of each marginal",
                "parameters": self.summary(),
                "draw": {"kind": "grid", "terms": list(_TERMS), "cells": self.cells,
                         "how": "pick a cell by its probability; cell = (i cells + j) cells + k; each mean "
                                "uniform in [i, i + 1) / cells; sort",
                         "cell": flat.tolist(), "probability": [float(f"{v:.6g}") for v in p.tolist()]}}


def _likelihood_doc(sd: float, lapse: float) -> dict[str, Any]:
    return {"model": "ordinal probit in log z at the stop (z = 2 at B_p, 3 at B_i) with a lapse to a neighbouring "
                     "answer", "sd": sd, "lapse": lapse}


def _ordered_cells(cells: int) -> tuple[np.ndarray, np.ndarray]:
    """(M, 3) the cells ``i <= j <= k`` and (M,) log of each one's share of the ordered region."""
    index = np.array(list(itertools.combinations_with_replacement(range(cells), 3)), dtype=np.int64)
    ties = (index[:, 0] == index[:, 1]).astype(int) + (index[:, 1] == index[:, 2]).astype(int)
    share = np.where(ties == 0, 1.0, np.where(ties == 1, 0.5, 1.0 / 6.0))
    return index, np.log(share)


class _StopsUnderMeans:
    """``z`` at K stops as a function of the relationship means alone, everything else of
    ``model`` kept: the geometry (:func:`~torchprox.feedback.answers.stop_geometry`) and the
    gender and distance memberships are computed once; a setting of the means changes only the
    relationship memberships, and the FIS output follows from them
    (:meth:`~torchprox.fis.MamdaniFIS.from_memberships`)."""

    def __init__(self, model: SocialModel, people: torch.Tensor, heads: torch.Tensor) -> None:
        fis = model.fis
        names = tuple(fis.input_names)
        if "relationship" not in names or tuple(fis.inputs["relationship"]) != _TERMS:
            raise InvalidInputError(f"the model's FIS needs a relationship input with the terms {_TERMS}")
        self.fis = fis
        self.terms = fis.inputs["relationship"]
        if not all(hasattr(self.terms[t], "mean") for t in _TERMS):
            raise InvalidInputError("the relationship terms must be Gaussian (a mean each) for a posterior of the "
                                    "means")
        with torch.no_grad():
            _, self.front_term, side = stop_geometry(model, people, heads)
            self.side2 = side * side
            dist = torch.linalg.vector_norm(people[:, 0:2] - heads, dim=-1)  # perception range (decision 14)
            self.r = people[:, 6]  # checked in [0, 1] with the people
            self.others = [m[None] for m in fis.memberships(people[:, 5], dist, self.r)]
        self.j = names.index("relationship")
        self.scale = model.spread_scale
        self.dtype, self.device = model.dtype, model.device

    def memberships(self, term: int, means: torch.Tensor) -> torch.Tensor:
        """(S, K) the membership of each stop's person in term ``term`` (0 Fam, 1 Acq, 2 Str) with
        its mean at each of ``means`` (S,)."""
        from torch.func import functional_call

        mf = self.terms[_TERMS[term]]
        m = torch.as_tensor(means, dtype=self.dtype, device=self.device).reshape(-1, 1)
        with torch.no_grad():
            return functional_call(mf, {"mean": m}, (self.r[None, :],))

    def z(self, rel: torch.Tensor) -> torch.Tensor:
        """(B, K) ``z`` at each stop given (B, K, 3) relationship memberships (Fam, Acq, Str)."""
        inputs = [*self.others]
        inputs[self.j] = rel
        with torch.no_grad():
            sigma = self.fis.from_memberships(*inputs)  # (B, K) m
            if self.scale is not None:
                sigma = sigma * self.scale
            return torch.sqrt(2.0 * (self.front_term + 0.5 / sigma**2 * self.side2))


def means_prior(cells: int = 50) -> MeansPosterior:
    """The grid posterior's prior itself (:data:`MEANS_PRIOR`), on ``cells`` slices a side: what
    a learner knows of the means before its first answer (``answers`` 0)."""
    cells = _check_cells(cells)
    index, log_share = _ordered_cells(cells)
    p = np.exp(log_share)
    return MeansPosterior(cells=cells, index=index, probability=p / p.sum(), answers=0, sd=0.10, lapse=0.05)


def _check_cells(cells: int) -> int:
    cells = check_int("cells", cells, at_least=2)
    if cells > MAX_CELLS:
        raise InvalidInputError(f"cells must be at most {MAX_CELLS} (1.35 M cells), got {cells}")
    return cells


def means_posterior(model: SocialModel, log: InteractionLog, *, cells: int = 50, sd: float = 0.10,
                    lapse: float = 0.05, fitted=None) -> MeansPosterior:
    """The posterior of the three relationship means given ``log``'s answers, on a grid
    (module docstring; prior :data:`MEANS_PRIOR`), every other parameter as in ``model``.

    Args:
        model: the robot's model (its relationship terms Gaussian: ``Fam``, ``Acq``, ``Str``); not changed.
        log: the interactions (at least one).
        cells: slices per side (int, 2 to :data:`MAX_CELLS`); the cost grows as ``cells^3 / 6``.
        sd, lapse: the answer model's assumed noise (:func:`~torchprox.feedback.answer_probabilities`).
        fitted: optional (3,) means of a fitted model, reported beside the estimate.

    Returns:
        A :class:`MeansPosterior`.

    Raises:
        InvalidInputError: an empty log, a bad setting, or a model without the three Gaussian terms.
    """
    cells = _check_cells(cells)
    sd = check_number("sd", sd, lo=0.0, lo_open=True)
    lapse = check_number("lapse", lapse, lo=0.0, hi=0.5)
    people, heads, codes = _log_data(model, log)
    stops = _StopsUnderMeans(model, people, heads)
    centres = torch.tensor([(i + 0.5) / cells for i in range(cells)], dtype=model.dtype, device=model.device)
    grid_mu = [stops.memberships(t, centres) for t in range(3)]  # per term, (cells, K)
    index, log_share = _ordered_cells(cells)
    idx = torch.as_tensor(index, device=model.device)
    k = people.shape[0]
    block = max(1, _BLOCK // k)
    ll = []
    with torch.no_grad():
        for b in range(0, len(index), block):
            ib = idx[b:b + block]
            z = stops.z(torch.stack([grid_mu[t][ib[:, t]] for t in range(3)], -1))  # (B, K)
            ll.append(answer_log_likelihood(z, codes.expand_as(z), sd=sd, lapse=lapse).sum(-1))
    log_post = torch.cat(ll).double().cpu().numpy() + log_share
    log_post -= log_post.max()
    p = np.exp(log_post)
    p /= p.sum()
    fit = None
    if fitted is not None:
        f = np.asarray(fitted, dtype=np.float64).reshape(3)
        fit = (float(f[0]), float(f[1]), float(f[2]))
    return MeansPosterior(cells=cells, index=index, probability=p, answers=k, sd=sd, lapse=lapse, fitted=fit)


def predict_answers(model: SocialModel, people, heads, means, *, sd: float = 0.10, lapse: float = 0.05) -> torch.Tensor:
    """(S, K, 3) the answer probabilities (``too_close``, ``comfortable``, ``too_far``;
    :func:`~torchprox.feedback.answer_probabilities`) at K stops under S settings of the means.

    Args:
        model: the robot's model: every parameter but the means is kept.
        people: (K, 7) one person per stop; heads: (K, 2) m, the head floor point at each stop.
        means: (S, 3) settings of (Fam, Acq, Str), e.g. draws of :meth:`MeansPosterior.sample`.
        sd, lapse: the answer model's assumed noise.
    """
    check_instance("model", model, SocialModel)
    people = model.check_people(people)
    heads = torch.as_tensor(heads, dtype=model.dtype, device=model.device)
    m = torch.as_tensor(np.asarray(means, dtype=np.float64), dtype=model.dtype, device=model.device)
    if m.dim() != 2 or m.shape[1] != 3 or not bool(torch.isfinite(m).all()):
        raise InvalidInputError(f"means must be (S, 3) finite values (Fam, Acq, Str), got {tuple(m.shape)}")
    stops = _StopsUnderMeans(model, people, heads)
    rel = torch.stack([stops.memberships(t, m[:, t]) for t in range(3)], -1)  # (S, K, 3)
    return answer_probabilities(stops.z(rel), sd=sd, lapse=lapse)


def rank_stops(model: SocialModel, people, heads, means, *, max_too_close: float, sd: float = 0.10,
               lapse: float = 0.05) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How the informative designs rank K candidate stops (the gradient learner's
    ``design="informative"`` and :func:`informative_survey`): each stop's answer predicted under S
    settings of the means (:func:`predict_answers`; ``people`` (K, 7), ``heads`` (K, 2) m,
    ``means`` (S, 3) posterior draws) and what it is expected to tell (:func:`answer_information`).

    Returns:
        ``(p_too_close, information, order)``, each (K,): the predictive probability of
        ``too_close``, the mutual information with the means (nats), and the stops' order of
        preference: those with ``p_too_close <= max_too_close`` by information, most first, then
        the others by ``p_too_close``, safest first (ties in order of index).
    """
    predictive, info = answer_information(predict_answers(model, people, heads, means, sd=sd, lapse=lapse))
    close = predictive[:, 0].double().cpu().numpy()
    gain = info.double().cpu().numpy()
    score = np.where(close <= max_too_close, gain, -np.inf)
    return close, gain, np.lexsort((close, -score))


def answer_information(probabilities: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """What an answer is expected to tell: from (S, K, 3) answer probabilities at K stops under S
    equally weighted draws of the parameters (:func:`predict_answers`), the (K, 3) predictive
    probabilities (their mean over the draws) and the (K,) mutual information between the answer
    and the parameters, nats: ``H(mean_s p_s) - mean_s H(p_s)`` (the expected fall in the
    posterior's entropy, estimated from the draws)."""
    p = torch.as_tensor(probabilities)
    if p.dim() != 3 or p.shape[-1] != 3:
        raise InvalidInputError(f"probabilities must be (S, K, 3), got {tuple(p.shape)}")

    def entropy(q: torch.Tensor) -> torch.Tensor:
        return -torch.special.xlogy(q, q).sum(-1)  # 0 log 0 = 0

    predictive = p.mean(0)
    return predictive, entropy(predictive) - entropy(p).mean(0)


# ---------------------------------------------------------------------------------------------------------------------
# Every parameter, by Laplace's approximation


@dataclass(frozen=True)
class LaplacePosterior:
    """A Gaussian posterior on the raw FIS parameters (module docstring).

    Attributes:
        raw_names: (P,) the parameters' ``named_parameters`` names, in order.
        mode: (P,) float64 the raw values at the fitted mode.
        covariance: (P, P) float64, the inverse Hessian of the negative log-posterior there.
        answers, sd, lapse: as :class:`MeansPosterior`'s.
        prior_sd: the Gaussian prior's sd (raw units), centred on ``prior_centre`` (P,).
        clipped: how many of the Hessian's eigenvalues were raised to stay positive (0 at a true mode).
        natural: (P, 3) each parameter's mode, low and high in natural units (through its parametrisation).
    """

    raw_names: tuple[str, ...]
    mode: np.ndarray
    covariance: np.ndarray
    answers: int
    sd: float
    lapse: float
    prior_sd: float
    prior_centre: np.ndarray
    clipped: int
    natural: np.ndarray
    method: str = field(default="laplace", init=False)

    @property
    def names(self) -> tuple[str, ...]:
        """The reported names (:func:`parameter_label`)."""
        return tuple(parameter_label(n) for n in self.raw_names)

    def interval(self, level: float = LEVEL) -> np.ndarray:
        """(P, 2) the central ``level`` interval of each parameter in natural units."""
        level = check_number("level", level, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        if level == LEVEL:
            return self.natural[:, 1:].copy()
        raise InvalidInputError(f"a Laplace posterior keeps its {LEVEL:g} intervals only; got level {level}")

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, P) raw parameter vectors drawn from the Gaussian."""
        n = check_int("n", n, at_least=0)
        return rng.multivariate_normal(self.mode, self.covariance, size=n, method="eigh")

    def model_at(self, base: SocialModel, values) -> SocialModel:
        """A copy of ``base`` with the raw FIS parameters ``values`` (P,) (one row of :meth:`sample`)."""
        out = copy.deepcopy(base)
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        params = dict(out.fis.named_parameters())
        if v.shape != (len(self.raw_names),) or any(n not in params for n in self.raw_names):
            raise InvalidInputError(f"values must be the {len(self.raw_names)} raw parameters of this posterior")
        with torch.no_grad():
            for name, x in zip(self.raw_names, v.tolist(), strict=True):
                params[name].fill_(x)
        return out

    def summary(self) -> dict[str, dict[str, float]]:
        """``{name: {"estimate", "low", "high", "fitted"}}`` in natural units (estimate = the mode)."""
        return {name: {"estimate": float(row[0]), "low": float(row[1]), "high": float(row[2]), "fitted": float(row[0])}
                for name, row in zip(self.names, self.natural, strict=True)}

    def to_dict(self) -> dict[str, Any]:
        """The ``posterior.json`` document: the summary, the prior, the likelihood and under
        ``draw`` the Gaussian on the raw parameters (names, mode, covariance)."""
        return {"format": POSTERIOR_FORMAT, "version": _VERSION, "method": "laplace", "level": LEVEL,
                "answers": self.answers, "likelihood": _likelihood_doc(self.sd, self.lapse),
                "prior": {"kind": "gaussian-raw", "sd": self.prior_sd, "centre": self.prior_centre.tolist(),
                          "text": f"independent Gaussians on the raw FIS parameters, sd {self.prior_sd:g}, centred "
                                  "on the fit's starting model"},
                "estimate": "the fitted mode; low, high: the 5 % and 95 % quantiles of the Gaussian in raw units, "
                            "mapped through each parameter's parametrisation",
                "hessian_eigenvalues_clipped": self.clipped,
                "parameters": self.summary(),
                "draw": {"kind": "gaussian", "space": "raw", "names": list(self.raw_names),
                         "how": "draw the raw vector from N(mode, covariance); set each named parameter",
                         "mode": self.mode.tolist(), "covariance": self.covariance.tolist()}}


def _natural(module: torch.nn.Module, raw_name: str, values: list[float]) -> list[float]:
    """Raw values of parameter ``raw_name`` mapped to natural units through its parametrisation."""
    parts = raw_name.split(".")
    if len(parts) >= 5 and parts[-3] == "parametrizations" and parts[-1] == "original":
        owner = module.get_submodule(".".join(parts[:-3]))
        chain = cast(parametrize.ParametrizationList, cast(torch.nn.ModuleDict, owner.parametrizations)[parts[-2]])
        ref = chain.original
        with torch.no_grad():
            out = []
            for v in values:
                x = torch.full_like(ref, v)
                for f in chain:
                    x = f(x)
                out.append(float(x))
        return out
    return list(values)


def laplace_posterior(model: SocialModel, log: InteractionLog, *, prior: SocialModel | None = None,
                      prior_sd: float = 0.1, sd: float = 0.10, lapse: float = 0.05) -> LaplacePosterior:
    """Laplace's approximation to the posterior of every FIS parameter at ``model`` (module docstring).

    ``model`` should be the mode: the maximum of the log-likelihood of ``log``'s answers plus the
    Gaussian prior ``N(prior's raw parameters, prior_sd^2)`` (``fit --parameters all``, or
    :func:`~torchprox.feedback.fit_answers` with ``parameters="all"``). The covariance is the
    inverse Hessian of ``-(sum of log-likelihoods) + 0.5 sum ((p - p0) / prior_sd)^2`` (exact
    second derivatives by autograd); eigenvalues that are not positive (``model`` not at a mode)
    are raised to 1e-9 of the largest and counted in ``clipped``.

    Args:
        model: the fitted model (float64 advised); not changed.
        log: the interactions (at least one).
        prior: the prior's centre (default ``model`` itself); prior_sd: its sd (> 0, raw units).
        sd, lapse: the answer model's assumed noise.

    Returns:
        A :class:`LaplacePosterior`.
    """
    prior_sd = check_number("prior_sd", prior_sd, lo=0.0, lo_open=True)
    sd = check_number("sd", sd, lo=0.0, lo_open=True)
    lapse = check_number("lapse", lapse, lo=0.0, hi=0.5)
    people, heads, codes = _log_data(model, log)
    work = copy.deepcopy(model)
    named = list(work.fis.named_parameters())
    raw_names = tuple(n for n, _ in named)
    free = [p for _, p in named]
    ref = work if prior is None else check_instance("prior", prior, SocialModel)
    ref_named = dict(ref.fis.named_parameters())
    if any(n not in ref_named for n in raw_names):
        raise InvalidInputError("the prior's model has other FIS parameters than the fitted model")
    centre = [ref_named[n].detach().clone().to(p) for n, p in named]
    for p in work.parameters():
        p.requires_grad_(False)
    for p in free:
        p.requires_grad_(True)
    z = stop_normalised_distance(work, people, heads)
    loss = -answer_log_likelihood(z, codes, sd=sd, lapse=lapse).sum()
    loss = loss + 0.5 * sum(((p - c) / prior_sd).pow(2).sum() for p, c in zip(free, centre, strict=True))
    grads = torch.autograd.grad(loss, free, create_graph=True)
    g = torch.stack([x.reshape(()) for x in grads])
    rows = []
    for i in range(len(free)):
        h = torch.autograd.grad(g[i], free, retain_graph=i + 1 < len(free), allow_unused=True)
        rows.append([0.0 if x is None else float(x) for x in h])
    hess = np.array(rows, dtype=np.float64)
    hess = 0.5 * (hess + hess.T)
    w, v = np.linalg.eigh(hess)
    floor = 1e-9 * max(float(np.abs(w).max()), 1.0)
    clipped = int((w < floor).sum())
    cov = (v / np.maximum(w, floor)) @ v.T
    cov = 0.5 * (cov + cov.T)
    mode = np.array([float(p.detach()) for p in free])
    half = _z_quantile(0.5 * (1 + LEVEL)) * np.sqrt(np.diag(cov))
    natural = []
    for name, m, h in zip(raw_names, mode.tolist(), half.tolist(), strict=True):
        a, lo, hi = _natural(work.fis, name, [m, m - h, m + h])
        lo, hi = min(lo, hi), max(lo, hi)
        if name.startswith("inputs.relationship.") and name.endswith(".mean"):  # the means' range (decision 21)
            lo, hi = max(lo, 0.0), min(hi, 1.0)
        natural.append([a, lo, hi])
    return LaplacePosterior(raw_names=raw_names, mode=mode, covariance=cov, answers=int(codes.numel()), sd=sd,
                            lapse=lapse, prior_sd=prior_sd, prior_centre=np.array([float(c) for c in centre]),
                            clipped=clipped, natural=np.array(natural))


def _z_quantile(q: float) -> float:
    """The standard normal's ``q`` quantile (about 1.645 for 0.95)."""
    return float(torch.special.ndtri(torch.tensor(q, dtype=torch.float64)))


# ---------------------------------------------------------------------------------------------------------------------
# A survey that chooses whom to ask, where: for the expected information, among stops predicted safe

#: The head distances (m) of the ``random`` and ``informative`` designs (the gradient learner's and
#: the survey's): the survey staircase's range, 0.5-3.5 m (:data:`torchprox.feedback.POPULATION`).
DESIGN_DISTANCES_M: tuple[float, float] = POPULATION["survey_head_distance_m"]
#: The informative designs' candidate bearings (rad, relative to a person's heading): 7 evenly
#: over the front cone, its edges (+-75 degrees, :data:`~torchprox.planning.tasks.FRONT_CONE`)
#: and the front included.
DESIGN_BEARINGS = tuple(float(b) for b in np.linspace(-FRONT_CONE, FRONT_CONE, 7))
#: Their candidate head distances (m): every 10 cm over :data:`DESIGN_DISTANCES_M`.
DESIGN_DISTANCES = tuple(float(d) for d in np.linspace(DESIGN_DISTANCES_M[0], DESIGN_DISTANCES_M[1], 31))


def informative_survey(people, *, n_people: int, answers: int, seed: int = 0, base: SocialModel | None = None,
                       robot=None, max_too_close: float = 0.05, cells: int = 30, draws: int = 64, batch: int = 5,
                       sd: float = 0.10, lapse: float = 0.05) -> InteractionLog:
    """A simulated data collection that chooses whom to approach and where, for what the answer
    will tell: :func:`~torchprox.feedback.survey`'s population (``n_people`` people drawn from it
    with ``seed``, standing), and ``answers`` approaches in all, any person any number of times.

    Before each ``batch`` of approaches, the grid posterior of the three means given every answer
    so far (:func:`means_posterior` on ``base``, ``cells`` a side; the prior first) and ``draws``
    draws from it predict the answer at every candidate stop: each person x
    :data:`DESIGN_BEARINGS` x :data:`DESIGN_DISTANCES`. Of the stops whose predicted probability
    of ``too_close`` is at most ``max_too_close``, the ``batch`` with the largest mutual
    information between the answer and the means (:func:`rank_stops`), each at another
    person, are approached (where fewer are safe, the rest are the safest left). Each approach is
    an episode of its own, person ids ``p0001``, ... as in ``survey``.

    Args:
        people: the :class:`~torchprox.feedback.SimulatedPeople` who answer (their hidden model is
            read only by their answers).
        n_people: the people present (int >= 1); answers: approaches in all (int >= 1).
        seed: seeds the population and the draws (the people's answers have their own generator).
        base: the robot's model (default ``thesis-initial``, float64): every parameter but the means.
        robot: the :class:`~torchprox.robot.RobotModel` (its head offset places the base).
        max_too_close, cells, draws, batch: the design's settings (the bound in (0, 1); ints).
        sd, lapse: the answer model the robot assumes.

    Returns:
        The :class:`~torchprox.feedback.log.InteractionLog` (``answers`` rows).
    """
    from ..robot import default_robot
    from .answers import head_offset
    from .log import interaction_at_stop
    from .people import SimulatedPeople, draw_people

    check_instance("people", people, SimulatedPeople)
    n_people = check_int("n_people", n_people, at_least=1)
    answers = check_int("answers", answers, at_least=1)
    max_too_close = check_number("max_too_close", max_too_close, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    draws = check_int("draws", draws, at_least=2)
    batch = check_int("batch", batch, at_least=1)
    cells = _check_cells(cells)
    base = SocialModel.from_preset("thesis-initial", dtype=torch.float64) if base is None else base
    check_instance("base", base, SocialModel)
    rng = np.random.default_rng(check_int("seed", seed, at_least=0))
    offset = head_offset(default_robot() if robot is None else robot)
    crowd = draw_people(n_people, rng)
    stops = [(i, stop_at_distance(crowd[i], b, d, head_offset=offset)) for i in range(n_people)
             for b in DESIGN_BEARINGS for d in DESIGN_DISTANCES]
    who = np.array([i for i, _ in stops])
    heads = torch.tensor([s[2] for _, s in stops], dtype=base.dtype, device=base.device)
    on = crowd.to(base.dtype).to(base.device)[torch.as_tensor(who)]
    log = InteractionLog()
    while len(log) < answers:
        post = means_prior(cells) if not len(log) else means_posterior(base, log, cells=cells, sd=sd, lapse=lapse)
        _, _, order = rank_stops(base, on, heads, post.sample(draws, rng), max_too_close=max_too_close, sd=sd,
                                 lapse=lapse)
        taken: set[int] = set()
        for k in order.tolist():
            if len(log) >= answers or len(taken) >= batch:
                break
            i = int(who[k])
            if i in taken:
                continue
            taken.add(i)
            (bx, by), yaw, (hx, hy) = stops[k][1]
            said = people.answer(crowd[i][None, :], torch.tensor([[hx, hy]], dtype=torch.float64))[0]
            log.append(interaction_at_stop(len(log), f"p{i + 1:04d}", crowd[i], (bx, by), yaw, (hx, hy), said))
    return log


# ---------------------------------------------------------------------------------------------------------------------
# A model for planning while unsure: the posterior's upper quantile of the spread

#: The inputs on which :func:`quantile_model` matches the quantile: gender 0 and 1, distance every
#: 0.25 m over [0, 8] m, relationship every 0.02 over [0, 1] (3,366 inputs).
QUANTILE_INPUTS: dict[str, tuple[float, ...]] = {"gender": (0.0, 1.0), "distance_m": (0.0, 8.0, 33),
                                                  "relationship": (0.0, 1.0, 51)}


def _quantile_inputs(dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.tensor(QUANTILE_INPUTS["gender"], dtype=dtype)
    d_lo, d_hi, d_n = QUANTILE_INPUTS["distance_m"]
    r_lo, r_hi, r_n = QUANTILE_INPUTS["relationship"]
    d = torch.linspace(d_lo, d_hi, int(d_n), dtype=dtype)
    r = torch.linspace(r_lo, r_hi, int(r_n), dtype=dtype)
    gg, dd, rr = torch.meshgrid(g, d, r, indexing="ij")
    return gg.reshape(-1), dd.reshape(-1), rr.reshape(-1)


def quantile_model(posterior: MeansPosterior | LaplacePosterior, base: SocialModel, *, q: float = 0.9,
                   draws: int = 200, seed: int = 0, steps: int = 400, lr: float = 0.01
                   ) -> tuple[SocialModel, dict[str, float]]:
    """A model whose lateral spread is, at every input, about the ``q`` quantile of the spread
    over the posterior: the wider personal space a robot that is unsure of a person plans with.

    ``draws`` models are drawn from ``posterior`` (built on ``base``), and the ``q`` quantile of
    their lateral spreads is taken at each of :data:`QUANTILE_INPUTS`. A quantile of spreads is no
    single fuzzy system's output, so a FIS is fitted to it: every FIS parameter of the posterior's
    estimate (the posterior mean of the means, or the Laplace mode) is freed, and Adam (``steps``
    steps at ``lr``) minimises the squared difference, with the relationship means kept ordered
    (decision 21). The result is an ordinary :class:`~torchprox.social.SocialModel`: ``plan``,
    ``crowd`` and every export take its file as they take any model's.

    Args:
        posterior: a :class:`MeansPosterior` or :class:`LaplacePosterior`.
        base: the model the draws are built on (every parameter the posterior leaves alone).
        q: the quantile (in (0, 1); 0.9 by default: a spread the posterior puts 90 % of its mass below).
        draws: models drawn (int >= 2); seed: their generator's seed.
        steps, lr: the fit's Adam steps and rate.

    Returns:
        ``(model, report)``: the model (``base``'s dtype) and ``{"q", "draws", "rms_m", "max_m",
        "below"}``: the fit's root-mean-square and largest difference from the quantile (m) and
        the share of inputs where its spread is more than 1 cm below the quantile.
    """
    if not isinstance(posterior, MeansPosterior | LaplacePosterior):
        raise InvalidInputError(f"expected a MeansPosterior or LaplacePosterior, got {type(posterior).__name__}")
    check_instance("base", base, SocialModel)
    q = check_number("q", q, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    draws = check_int("draws", draws, at_least=2)
    steps = check_int("steps", steps, at_least=0)
    lr = check_number("lr", lr, lo=0.0, lo_open=True)
    from .likelihood import free_parameters
    from .tuning import order_means_

    rng = np.random.default_rng(check_int("seed", seed, at_least=0))
    g, d, r = (x.to(base.device) for x in _quantile_inputs(base.dtype))
    with torch.no_grad():
        spreads = torch.stack([posterior.model_at(base, v).fis(g, d, r) for v in posterior.sample(draws, rng)])
        target = torch.quantile(spreads, q, dim=0)
    centre = posterior.mean() if isinstance(posterior, MeansPosterior) else posterior.mode
    model = posterior.model_at(base, centre)
    free = list(model.fis.parameters())
    for p in model.parameters():
        p.requires_grad_(False)
    for p in free:
        p.requires_grad_(True)
    opt = torch.optim.Adam(free, lr=lr)
    means = free_parameters(model, "means")
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        loss = (model.fis(g, d, r) - target).pow(2).mean()
        loss.backward()
        opt.step()
        order_means_(means)
    for p in model.parameters():
        p.requires_grad_(False)
    with torch.no_grad():
        diff = (model.fis(g, d, r) - target).double()
    report = {"q": q, "draws": float(draws), "rms_m": float(diff.pow(2).mean().sqrt()),
              "max_m": float(diff.abs().max()), "below": float((diff < -0.01).double().mean())}
    return model, report


# ---------------------------------------------------------------------------------------------------------------------
# posterior.json


def write_posterior(posterior: MeansPosterior | LaplacePosterior, path: str | os.PathLike) -> Path:
    """Write ``posterior.to_dict()`` to ``path`` as JSON, atomically; returns the path."""
    if not isinstance(posterior, MeansPosterior | LaplacePosterior):
        raise InvalidInputError(f"expected a MeansPosterior or LaplacePosterior, got {type(posterior).__name__}")
    doc = posterior.to_dict()
    # the summary indented for people to read; the long arrays of ``draw`` on one line
    text = json.dumps({**doc, "draw": "@draw@"}, indent=1, allow_nan=False)
    text = text.replace('"@draw@"', json.dumps(doc["draw"], separators=(",", ":"), allow_nan=False))
    return atomic_write_text(path, text + "\n")


def read_posterior(path: str | os.PathLike) -> MeansPosterior | LaplacePosterior:
    """The posterior a ``posterior.json`` describes (:func:`write_posterior`), able to draw
    (``sample``) and to build models (``model_at``). A grid posterior comes back with the cells
    that were written (all but 1e-6 of the mass).

    Raises:
        FileFormatError: the file is missing, not JSON or not a posterior of this format (names the file and field).
    """
    p = Path(os.fspath(path))
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError) as e:
        raise FileFormatError(f"{p}: cannot read a posterior: {e}") from e
    try:
        if doc.get("format") != POSTERIOR_FORMAT or doc.get("version") != _VERSION:
            raise FileFormatError(f"{p}: not a {POSTERIOR_FORMAT} version {_VERSION} file "
                                  f"(format {doc.get('format')!r}, version {doc.get('version')!r})")
        like, draw = doc["likelihood"], doc["draw"]
        if doc["method"] == "grid":
            fitted = [doc["parameters"][f"relationship/{t}/mean"].get("fitted") for t in _TERMS]
            prob = np.asarray(draw["probability"], dtype=np.float64)
            cells = int(draw["cells"])
            flat = np.asarray(draw["cell"], dtype=np.int64).reshape(-1)
            index = np.stack([flat // (cells * cells), flat // cells % cells, flat % cells], 1)
            if len(prob) != len(index) or not len(prob) or (prob < 0).any() or (flat < 0).any() \
                    or (flat >= cells**3).any() or (index[:, 0] > index[:, 1]).any() \
                    or (index[:, 1] > index[:, 2]).any() or not math.isclose(prob.sum(), 1.0, rel_tol=1e-4):
                raise FileFormatError(f"{p}: draw: cell and probability must be matching, non-empty, ordered cells "
                                      "in range, summing to 1")
            return MeansPosterior(cells=cells, index=index, probability=prob / prob.sum(), answers=int(doc["answers"]),
                                  sd=float(like["sd"]), lapse=float(like["lapse"]),
                                  fitted=None if None in fitted else (fitted[0], fitted[1], fitted[2]))
        if doc["method"] == "laplace":
            names = tuple(str(n) for n in draw["names"])
            mode = np.asarray(draw["mode"], dtype=np.float64)
            cov = np.asarray(draw["covariance"], dtype=np.float64)
            if mode.shape != (len(names),) or cov.shape != (len(names), len(names)):
                raise FileFormatError(f"{p}: draw: mode and covariance do not match the {len(names)} names")
            rows = [doc["parameters"][parameter_label(n)] for n in names]
            natural = np.array([[r["estimate"], r["low"], r["high"]] for r in rows], dtype=np.float64)
            return LaplacePosterior(raw_names=names, mode=mode, covariance=cov, answers=int(doc["answers"]),
                                    sd=float(like["sd"]), lapse=float(like["lapse"]),
                                    prior_sd=float(doc["prior"]["sd"]),
                                    prior_centre=np.asarray(doc["prior"]["centre"], dtype=np.float64),
                                    clipped=int(doc["hessian_eigenvalues_clipped"]), natural=natural)
        raise FileFormatError(f"{p}: method must be 'grid' or 'laplace', got {doc['method']!r}")
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        if isinstance(e, FileFormatError):
            raise
        raise FileFormatError(f"{p}: not a valid posterior ({type(e).__name__}: {e})") from e
