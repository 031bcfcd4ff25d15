"""Membership functions: values against scikit-fuzzy, constraints, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import skfuzzy as fuzz
import torch
from torch.func import functional_call

import torchprox as tp
from torchprox.membership import mf_from_spec

X = np.linspace(-1.0, 6.0, 701)


@pytest.mark.parametrize("center,slope", [(0.5, 10.0), (0.5, -10.0), (3.0, 35.0), (3.0, -35.0)])
def test_sigmoid_matches_skfuzzy(center, slope):
    mf = tp.SigmoidMF(center, slope, dtype=torch.float64)
    ours = mf(torch.tensor(X)).detach().numpy()
    np.testing.assert_allclose(ours, fuzz.sigmf(X, center, slope), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("mean,sd", [(0.1, 0.15), (0.8, 0.15), (0.23, 0.06)])
def test_gaussian_matches_skfuzzy(mean, sd):
    mf = tp.GaussianMF(mean, sd, dtype=torch.float64)
    ours = mf(torch.tensor(X)).detach().numpy()
    np.testing.assert_allclose(ours, fuzz.gaussmf(X, mean, sd), rtol=1e-12, atol=1e-300)


def test_sd_stays_positive_under_any_step():
    mf = tp.GaussianMF(0.5, 0.15)
    raw = mf.parametrizations.sd.original
    with torch.no_grad():
        raw -= 1e4  # an absurd optimiser step
    assert mf.sd.detach() > 0
    assert torch.isfinite(mf(torch.linspace(0, 1, 11))).all()


def test_sigmoid_direction_is_fixed():
    mf = tp.SigmoidMF(0.5, -10.0)
    with torch.no_grad():
        mf.parametrizations.steepness.original += 50.0
    assert mf.slope.detach() < 0, "a falling set must stay falling whatever the learner does"


@pytest.mark.parametrize("bad", [{"mean": 0.5, "sd": 0.0}, {"mean": 0.5, "sd": -1.0},
                                 {"mean": float("nan"), "sd": 0.1}])
def test_gaussian_rejects_bad_parameters(bad):
    with pytest.raises(ValueError):
        tp.GaussianMF(**bad)


def test_sigmoid_rejects_flat_slope():
    with pytest.raises(tp.InvalidInputError, match="slope"):
        tp.SigmoidMF(0.5, 0.0)


def test_spec_round_trip():
    for mf in (tp.SigmoidMF(3.0, -35.0), tp.GaussianMF(0.3, 0.15)):
        again = mf_from_spec(mf.spec())
        assert again.spec() == mf.spec()
    with pytest.raises(tp.ModelFormatError):
        mf_from_spec({"type": "triangle", "a": 0})


@pytest.mark.parametrize("mf", [tp.SigmoidMF(0.5, 10.0), tp.SigmoidMF(3.0, -35.0), tp.GaussianMF(0.3, 0.15)])
def test_gradcheck_every_parameter(mf):
    mf = mf.double()
    x = torch.linspace(0.0, 4.0, 23, dtype=torch.float64)
    names = [n for n, _ in mf.named_parameters()]
    params = tuple(p.detach().clone().requires_grad_() for _, p in mf.named_parameters())

    def f(*ps):
        return functional_call(mf, dict(zip(names, ps, strict=False)), (x,))

    assert torch.autograd.gradcheck(f, params)
