"""The posterior of a fit: the grid posterior of the means against a brute-force sum, its
quantiles and draws, Laplace's Hessian against finite differences, and posterior.json."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.errors import FileFormatError, InvalidInputError
from torchprox.feedback import (
    NOISE_FREE,
    InteractionLog,
    SimulatedPeople,
    answer_log_likelihood,
    fit_answers,
    stop_normalised_distance,
    survey,
)
from torchprox.feedback.posterior import (
    LEVEL,
    LaplacePosterior,
    MeansPosterior,
    laplace_posterior,
    means_posterior,
    parameter_label,
    quantile_model,
    read_posterior,
    write_posterior,
)
from torchprox.feedback.tuning import set_relationship_means


@pytest.fixture(scope="module")
def base():
    return tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)


@pytest.fixture(scope="module")
def log():
    truth = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    return survey(SimulatedPeople(truth, seed=5), n_people=12, trials=6, seed=5)


def _brute_force(base, log, cells):
    """The posterior by the definition: for each ordered cell, a model with the cell centre's
    means, the log-likelihood of every answer summed, times the cell's share of the ordered region."""
    people, heads, codes = log.people(torch.float64), log.heads(torch.float64), log.answer_codes()
    cells_ = [(i, j, k) for i in range(cells) for j in range(cells) for k in range(cells) if i <= j <= k]
    lp = []
    for c in cells_:
        model = set_relationship_means(base, [(v + 0.5) / cells for v in c])
        with torch.no_grad():
            ll = float(answer_log_likelihood(stop_normalised_distance(model, people, heads), codes).sum())
        share = {0: 1.0, 1: 0.5, 2: 1.0 / 6.0}[(c[0] == c[1]) + (c[1] == c[2])]
        lp.append(ll + np.log(share))
    p = np.exp(np.array(lp) - max(lp))
    return np.array(cells_), p / p.sum()


def test_grid_posterior_is_the_brute_force_sum(base, log):
    post = means_posterior(base, log, cells=7)
    index, p = _brute_force(base, log, 7)
    assert np.array_equal(post.index, index)
    np.testing.assert_allclose(post.probability, p, rtol=1e-10, atol=1e-15)
    assert post.answers == len(log) and post.probability.sum() == pytest.approx(1.0)
    # the batched route is one FIS call per block: a tiny block (many calls) gives the same
    import torchprox.feedback.posterior as mod

    old, mod._BLOCK = mod._BLOCK, len(log) * 3
    try:
        np.testing.assert_allclose(means_posterior(base, log, cells=7).probability, post.probability, rtol=1e-12)
    finally:
        mod._BLOCK = old


def test_from_memberships_is_forward_without_the_membership_stage(fis64, inputs64):
    g, d, r = (torch.as_tensor(x) for x in inputs64)
    assert torch.equal(fis64.from_memberships(*fis64.memberships(g, d, r)), fis64(g, d, r))
    mus = fis64.memberships(g[:3], d[:3], r[:3])
    with pytest.raises(InvalidInputError, match="memberships of gender"):
        fis64.from_memberships(mus[0][:, :1], mus[1], mus[2])
    with pytest.raises(InvalidInputError, match=r"<= 1"):
        fis64.from_memberships(mus[0] + 2.0, mus[1], mus[2])
    with pytest.raises(InvalidInputError, match="3 inputs"):
        fis64.from_memberships(mus[0], mus[1])


def test_quantiles_and_draws_of_a_known_grid():
    # all the mass in cell (1, 2, 3) of 5: each mean uniform in its slice
    post = MeansPosterior(cells=5, index=np.array([[1, 2, 3], [0, 0, 0]]), probability=np.array([1.0, 0.0]),
                          answers=1, sd=0.1, lapse=0.05)
    iv = post.interval()
    np.testing.assert_allclose(iv, [[0.2 + 0.01, 0.4 - 0.01], [0.41, 0.59], [0.61, 0.79]], atol=1e-12)
    np.testing.assert_allclose(post.mean(), [0.3, 0.5, 0.7])
    draws = post.sample(2000, np.random.default_rng(0))
    assert ((draws[:, 0] >= 0.2) & (draws[:, 0] < 0.4) & (draws[:, 2] >= 0.6) & (draws[:, 2] < 0.8)).all()
    # half the mass on the diagonal cell (0, 0, 0): draws there are ordered and uniform on its ordered part
    post = MeansPosterior(cells=5, index=np.array([[1, 2, 3], [0, 0, 0]]), probability=np.array([0.5, 0.5]),
                          answers=1, sd=0.1, lapse=0.05)
    draws = post.sample(4000, np.random.default_rng(1))
    assert (np.diff(draws, axis=1) >= 0).all()
    assert post.quantile(0, 0.5) == pytest.approx(0.2)  # half below 0.2 exactly
    low = draws[draws[:, 2] < 0.2]
    assert len(low) == pytest.approx(2000, rel=0.06)
    assert low[:, 0].mean() == pytest.approx(0.05, abs=0.005)  # min of three uniforms on [0, 0.2): 0.2 / 4


def test_the_truth_lies_in_the_intervals_of_a_large_noise_free_survey(base):
    truth = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    big = survey(SimulatedPeople(truth, noise=NOISE_FREE, seed=2), n_people=40, trials=6, seed=2)
    small = survey(SimulatedPeople(truth, noise=NOISE_FREE, seed=2), n_people=8, trials=6, seed=2)
    wide, narrow = means_posterior(base, small, cells=25), means_posterior(base, big, cells=25)
    for t, mu in enumerate((0.1, 0.3, 0.8)):
        lo, hi = narrow.interval()[t]
        assert lo <= mu <= hi, (t, lo, hi)
    # more answers, narrower intervals
    assert (np.diff(narrow.interval(), axis=1) < np.diff(wide.interval(), axis=1)).all()


def test_grid_posterior_refuses_bad_settings(base, log):
    with pytest.raises(InvalidInputError, match="cells"):
        means_posterior(base, log, cells=1)
    with pytest.raises(InvalidInputError, match="at most 200"):
        means_posterior(base, log, cells=500)
    with pytest.raises(InvalidInputError, match="empty"):
        means_posterior(base, InteractionLog(), cells=5)
    with pytest.raises(InvalidInputError, match="lapse"):
        means_posterior(base, log, cells=5, lapse=0.9)


def test_laplace_hessian_is_the_finite_difference_of_the_gradient(base, log):
    model = copy.deepcopy(base)
    fit_answers(model, log, parameters="all", steps=60)
    post = laplace_posterior(model, log, prior=base, prior_sd=0.1)
    assert post.clipped == 0
    names = list(post.raw_names)
    assert names == [n for n, _ in model.fis.named_parameters()]
    precision = np.linalg.inv(post.covariance)
    people, heads, codes = log.people(torch.float64), log.heads(torch.float64), log.answer_codes()
    centre = {n: p.detach().clone() for n, p in base.fis.named_parameters()}

    def grad_at(shift: int, h: float) -> np.ndarray:
        work = copy.deepcopy(model)
        params = dict(work.fis.named_parameters())
        with torch.no_grad():
            params[names[shift]].add_(h)
        free = [params[n] for n in names]
        for p in free:
            p.requires_grad_(True)
        loss = -answer_log_likelihood(stop_normalised_distance(work, people, heads), codes).sum()
        loss = loss + 0.5 * sum(((params[n] - centre[n]) / 0.1).pow(2) for n in names)
        return np.array([float(g) for g in torch.autograd.grad(loss, free)])

    for i in (0, 8, 10, 14, 19):  # a gender centre, the Fam mean and sd, an output mean, an output sd
        h = 1e-5
        column = (grad_at(i, h) - grad_at(i, -h)) / (2 * h)
        np.testing.assert_allclose(precision[:, i], column, rtol=1e-4, atol=1e-3 * np.abs(column).max())
    # natural units: the sd parameters map through their parametrisation, the intervals hold the mode
    summary = post.summary()
    assert set(summary) == {parameter_label(n) for n in names}
    sd_now = float(model.fis.inputs["relationship"]["Fam"].sd)
    assert summary["relationship/Fam/sd"]["estimate"] == pytest.approx(sd_now)
    for row in summary.values():
        assert row["low"] <= row["estimate"] <= row["high"]


def test_parameter_labels():
    assert parameter_label("inputs.relationship.Fam.mean") == "relationship/Fam/mean"
    assert parameter_label("inputs.gender.M.parametrizations.steepness.original") == "gender/M/steepness"
    assert parameter_label("outputs.NPA.parametrizations.sd.original") == "lateral_spread/NPA/sd"


def test_posterior_json_round_trips_and_draws(tmp_path, base, log):
    grid = means_posterior(base, log, cells=12, fitted=(0.1, 0.3, 0.8))
    path = write_posterior(grid, tmp_path / "posterior.json")
    doc = json.loads(path.read_text())
    assert doc["format"] == "torchprox.posterior" and doc["level"] == LEVEL and doc["method"] == "grid"
    assert "uniform" in doc["prior"]["text"] and doc["likelihood"]["sd"] == 0.1
    for name, row in doc["parameters"].items():
        assert name.startswith("relationship/") and {"estimate", "low", "high", "fitted"} <= set(row)
    back = read_posterior(path)
    assert isinstance(back, MeansPosterior)
    np.testing.assert_allclose(back.interval(), grid.interval(), atol=1e-4)
    draws = back.sample(5, np.random.default_rng(0))
    model = back.model_at(base, draws[0])
    assert model.fis.relationship_means.tolist() == pytest.approx(draws[0].tolist())

    model = copy.deepcopy(base)
    fit_answers(model, log, parameters="all", steps=20)
    lap = laplace_posterior(model, log, prior=base)
    back = read_posterior(write_posterior(lap, tmp_path / "laplace.json"))
    assert isinstance(back, LaplacePosterior)
    np.testing.assert_allclose(back.covariance, lap.covariance)
    raw = back.sample(3, np.random.default_rng(0))
    drawn = back.model_at(base, raw[1])
    assert float(dict(drawn.fis.named_parameters())[back.raw_names[0]].detach()) == pytest.approx(raw[1, 0])

    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    with pytest.raises(FileFormatError, match="bad.json"):
        read_posterior(tmp_path / "bad.json")
    broken = json.loads(path.read_text())
    broken["draw"]["probability"] = broken["draw"]["probability"][:-1]
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    with pytest.raises(FileFormatError, match="draw"):
        read_posterior(tmp_path / "broken.json")
    with pytest.raises(FileFormatError, match="missing"):
        read_posterior(tmp_path / "missing.json")


def test_quantile_model_of_a_point_posterior_is_that_model_and_widens_with_doubt(base, log):
    # all the mass in one small cell: every draw is (almost) the same model, so is its quantile
    point = MeansPosterior(cells=200, index=np.array([[20, 60, 160]]), probability=np.array([1.0]), answers=1,
                           sd=0.1, lapse=0.05)
    model, report = quantile_model(point, base, q=0.9, draws=20, steps=50)
    centre = point.model_at(base, point.mean())
    g, d, r = torch.rand(500, dtype=torch.float64).round(), 8 * torch.rand(500, dtype=torch.float64), \
        torch.rand(500, dtype=torch.float64)
    with torch.no_grad():
        assert float((model.fis(g, d, r) - centre.fis(g, d, r)).abs().max()) < 0.01
    assert report["rms_m"] < 2e-3 and report["q"] == 0.9
    # a posterior with doubt: the 0.9 quantile model lies above the posterior mean's spread nearly
    # everywhere, the 0.1 one below
    post = means_posterior(base, log, cells=20)
    upper, rep_u = quantile_model(post, base, q=0.9, draws=100, steps=200)
    lower, _ = quantile_model(post, base, q=0.1, draws=100, steps=200)
    mean_model = post.model_at(base, post.mean())
    with torch.no_grad():
        su, sl, sm = upper.fis(g, d, r), lower.fis(g, d, r), mean_model.fis(g, d, r)
    assert float((su >= sm - 0.01).double().mean()) > 0.95 and float((sl <= sm + 0.01).double().mean()) > 0.95
    assert float((su - sl).mean()) > 0.02
    assert rep_u["rms_m"] < 0.02  # a FIS follows the quantile closely
    m = upper.fis.relationship_means.tolist()
    assert m == sorted(m) and 0 <= m[0] and m[2] <= 1  # the fit keeps the terms ordered
    with pytest.raises(InvalidInputError, match="q"):
        quantile_model(post, base, q=1.0)
