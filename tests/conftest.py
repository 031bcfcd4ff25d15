"""Shared fixtures and reference builders for the torchprox tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import torchprox as tp

DATA = Path(__file__).parent / "data"


@pytest.fixture
def cache(tmp_path):
    """A private copy of the full reward cache of the learning scenario (tests/data)."""
    d = tmp_path / "cache"
    shutil.copytree(DATA, d)
    return d


@pytest.fixture
def fis64() -> tp.SocialFIS:
    """thesis-truth FIS built in float64 from the start (parameters exactly as written)."""
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        return tp.SocialFIS.from_preset("thesis-truth")
    finally:
        torch.set_default_dtype(old)


@pytest.fixture
def inputs64():
    """200 seeded input triples (gender, distance m, relationship) covering Near and Far."""
    rng = np.random.default_rng(1234)
    g = rng.random(200)
    d = np.concatenate([rng.random(150) * 8.0, 3.0 + rng.normal(0, 0.05, 50)])  # many near the Near/Far border
    r = rng.random(200)
    return g, np.abs(d), r


@pytest.fixture
def skfuzzy_system():
    """Factory: the scikit-fuzzy ControlSystemSimulation of a SocialFIS."""
    return build_skfuzzy_system


def build_skfuzzy_system(fis: tp.SocialFIS):
    """The same Mamdani system as a scikit-fuzzy simulation (``torchprox.export.to_skfuzzy``)."""
    from skfuzzy import control as ctrl

    from torchprox.export import to_skfuzzy

    return ctrl.ControlSystemSimulation(to_skfuzzy(fis))
