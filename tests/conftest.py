"""Shared fixtures and reference builders for the torchprox tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import torchprox as tp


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
    """The same Mamdani system built with scikit-fuzzy from ``fis.spec()``; output universe is
    the FIS's own midpoint grid."""
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    spec = fis.spec()
    universes = {"gender": np.linspace(0, 1, 2001), "distance": np.linspace(0, 20, 40001),
                 "relationship": np.linspace(0, 1, 2001)}

    def mf(x, s):
        if s["type"] == "sigmoid":
            return fuzz.sigmf(x, s["center"], s["slope"])
        return fuzz.gaussmf(x, s["mean"], s["sd"])

    ants = {}
    for v in spec["inputs"]:
        a = ctrl.Antecedent(universes[v["name"]], v["name"])
        for t, s in v["terms"].items():
            a[t] = mf(a.universe, s)
        ants[v["name"]] = a
    out = ctrl.Consequent(fis.grid().detach().double().numpy(), spec["output"]["name"], defuzzify_method="centroid")
    for t, s in spec["output"]["terms"].items():
        out[t] = mf(out.universe, s)
    rules = []
    for r in spec["rules"]:
        g, d, rel = r["if"]
        rules.append(ctrl.Rule(ants["gender"][g] & ants["distance"][d] & ants["relationship"][rel], out[r["then"]]))
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))
