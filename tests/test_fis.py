"""SocialFIS: Table 3.1 as data, agreement with scikit-fuzzy and between centroid routes,
the no-rule default, dtypes, validation, gradients, and the orderings of Table 3.1."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch.func import functional_call

import torchprox as tp
from torchprox.fis import discrete_centroid, midpoint_grid


def test_rules_are_table_3_1():
    fis = tp.SocialFIS()
    assert len(fis.rules) == 12
    assert fis.rules[5] == tp.Rule(("M", "Far", "Str"), "PA")
    assert fis.rules[6] == tp.Rule(("Fe", "Near", "Fam"), "FPA")
    # every combination of input terms appears exactly once
    assert len({r.antecedents for r in fis.rules}) == 12


def test_presets_differ_only_in_relationship_means():
    a, b = tp.SocialFIS.from_preset("thesis-initial").spec(), tp.SocialFIS.from_preset("thesis-truth").spec()
    means = lambda s: [t["mean"] for t in s["inputs"][2]["terms"].values()]
    np.testing.assert_allclose(means(a), [0.0, 0.5, 1.0], atol=1e-7)
    np.testing.assert_allclose(means(b), [0.1, 0.3, 0.8], atol=1e-7)
    a["inputs"][2]["terms"], b["inputs"][2]["terms"] = None, None
    assert a == b
    with pytest.raises(tp.InvalidInputError, match="preset"):
        tp.SocialFIS.from_preset("thesis-final")


def test_output_sets_follow_hall_zones():
    spec = tp.SocialFIS().spec()["output"]["terms"]
    means = [spec[k]["mean"] for k in ("NPA", "FPA", "SA", "PA")]
    assert means == sorted(means)
    assert tp.private_boundary(means[0]) == pytest.approx(tp.HALL_INTIMATE, abs=1e-6)
    assert tp.private_boundary(means[2]) == pytest.approx(tp.HALL_PERSONAL, abs=1e-6)
    assert tp.HALL_INTIMATE < tp.private_boundary(means[1]) < tp.HALL_PERSONAL
    assert tp.HALL_PERSONAL < tp.private_boundary(means[3]) < tp.HALL_SOCIAL


def test_matches_scikit_fuzzy(fis64, inputs64, skfuzzy_system):
    sim = skfuzzy_system(fis64)
    g, d, r = (x[:60] for x in inputs64)
    ours = fis64(torch.tensor(g), torch.tensor(d), torch.tensor(r)).detach().numpy()
    ref = []
    for gi, di, ri in zip(g, d, r, strict=False):
        sim.input["gender"], sim.input["distance"], sim.input["relationship"] = gi, di, ri
        sim.compute()
        ref.append(sim.output["lateral_spread"])
    # skfuzzy integrates the centroid by trapezoids over the same samples, we by midpoint sums
    # (fuzzylite's rule): the two differ by O(dy^2) = O(1e-6) m, far below the 1e-4 m asked here
    np.testing.assert_allclose(ours, np.array(ref), atol=1e-4)


def test_matches_scikit_fuzzy_inference_step_by_step(fis64, inputs64):
    """The aggregate B*(y) itself (eq. 2.3) equals skfuzzy's fuzzy operators on the same grid."""
    import skfuzzy as fuzz

    g, d, r = (torch.tensor(x[:20]) for x in inputs64)
    y = fis64.grid().detach().numpy()
    sets = fis64.output_sets().detach().numpy()
    w = fis64.levels(fis64.firing_strengths(g, d, r)).detach().numpy()
    for i in range(20):
        agg = np.zeros_like(y)
        for k in range(4):
            agg = np.fmax(agg, np.fmin(w[i, k], sets[k]))
        num = float((agg * y).sum())
        ref_mid = num / agg.sum()
        ours = fis64(g[i], d[i], r[i]).item()
        assert ours == pytest.approx(ref_mid, abs=1e-12)
        assert ours == pytest.approx(fuzz.defuzz(y, agg, "centroid"), abs=1e-4)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_sorted_and_dense_routes_agree(dtype, inputs64):
    fis = tp.SocialFIS.from_preset("thesis-initial", dtype=dtype)
    g, d, r = (torch.tensor(x, dtype=dtype) for x in inputs64)
    a = fis(g, d, r)
    fis.method = "dense"
    b = fis(g, d, r)
    tol = 1e-12 if dtype == torch.float64 else 2e-6
    torch.testing.assert_close(a, b, atol=tol, rtol=0)


def test_compiled_route_agrees():
    fis = tp.SocialFIS.from_preset("thesis-initial", method="compiled")
    g, d, r = torch.rand(500), torch.rand(500) * 8, torch.rand(500)
    with torch.no_grad():
        a = fis(g, d, r)
    fis.method = "sorted"
    torch.testing.assert_close(a, fis(g, d, r).detach(), atol=2e-6, rtol=0)


def test_blocked_evaluation_matches_one_block(monkeypatch):
    import torchprox.fis as fis_mod

    fis = tp.SocialFIS.from_preset("thesis-truth", dtype=torch.float64)
    f64 = torch.float64
    g, d, r = torch.rand(3000, dtype=f64), torch.rand(3000, dtype=f64) * 8, torch.rand(3000, dtype=f64)
    whole = fis(g, d, r)
    monkeypatch.setattr(fis_mod, "_CHUNK", 256)
    torch.testing.assert_close(fis(g, d, r), whole, atol=1e-13, rtol=0)


@given(st.lists(st.floats(0, 1), min_size=4, max_size=4), st.integers(2, 400))
@settings(max_examples=60, deadline=None)
def test_discrete_centroid_routes_agree_on_random_levels(levels, resolution):
    grid = midpoint_grid(0.0, 1.5, resolution, torch.float64, None)
    fis = tp.SocialFIS(dtype=torch.float64)
    sets = torch.stack([mf(grid) for mf in fis.outputs.values()]).detach()
    w = torch.tensor(levels, dtype=torch.float64)
    a = discrete_centroid(w, sets, grid, default=-1.0, method="sorted")
    b = discrete_centroid(w, sets, grid, default=-1.0, method="dense")
    assert float(a) == pytest.approx(float(b), abs=1e-9)


def test_nan_levels_are_not_masked_as_not_fired():
    grid = midpoint_grid(0.0, 1.5, 10, torch.float64, None)
    sets = torch.stack([mf(grid) for mf in tp.SocialFIS(dtype=torch.float64).outputs.values()]).detach()
    for method in ("sorted", "dense"):
        w = torch.tensor([0.0, float("nan"), 0.3, 0.0], dtype=torch.float64)
        assert torch.isnan(discrete_centroid(w, sets, grid, default=-1.0, method=method))


def test_subnormal_levels_count_as_not_fired():
    """Found by the property test above: a level of 5e-324 (one bit of precision) gave 0.5 on the
    sorted route and 1.0 on the dense one; such a rule has not fired on either."""
    grid = midpoint_grid(0.0, 1.5, 2, torch.float64, None)
    sets = torch.stack([mf(grid) for mf in tp.SocialFIS(dtype=torch.float64).outputs.values()]).detach()
    for method in ("sorted", "dense"):
        w = torch.tensor([0.0, 0.0, 0.0, 5e-324], dtype=torch.float64)
        assert float(discrete_centroid(w, sets, grid, default=-1.0, method=method)) == -1.0
        w = torch.tensor([0.0, 0.0, 0.0, 1e-300], dtype=torch.float64)
        assert float(discrete_centroid(w, sets, grid, default=-1.0, method=method)) == pytest.approx(0.75, abs=1e-9)


def test_default_when_no_rule_fires():
    grid = midpoint_grid(0.0, 1.5, 100, torch.float32, None)
    sets = torch.rand(4, 100)
    for method in ("sorted", "dense"):
        out = discrete_centroid(torch.zeros(3, 4), sets, grid, default=1.0, method=method)
        assert torch.equal(out, torch.ones(3))
    # underflowing memberships: relationship sets far narrower than the gap to the input
    fis = tp.SocialFIS(relationship={k: tp.GaussianMF(m, 1e-3)
                                     for k, m in zip(("Fam", "Acq", "Str"), (0.0, 0.1, 0.2), strict=True)})
    x = torch.tensor([0.9], requires_grad=True)
    out = fis(torch.tensor([0.0]), torch.tensor([1.0]), x)
    assert out.item() == fis.default == pytest.approx(1.0)
    out.sum().backward()
    assert torch.isfinite(x.grad).all()


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float32, torch.float64])
def test_any_float_input_dtype_is_cast(dtype):
    fis = tp.SocialFIS.from_preset("thesis-initial")
    out = fis(torch.tensor([0.5], dtype=dtype), torch.tensor([2.0], dtype=dtype), torch.tensor([0.25], dtype=dtype))
    assert out.dtype == torch.float32
    fis64 = tp.SocialFIS.from_preset("thesis-initial", dtype=torch.float64)
    assert fis64(0.5, 2.0, 0.25).dtype == torch.float64


def test_broadcasting_and_leading_shapes():
    fis = tp.SocialFIS()
    g = torch.rand(2, 1, 5)
    d = torch.rand(3, 1) * 6
    r = torch.rand(5)
    out = fis(g, d, r)
    assert out.shape == (2, 3, 5)
    torch.testing.assert_close(out[1, 2, 4], fis(g[1, 0, 4], d[2, 0], r[4]))
    assert fis(0.2, 1.0, 0.3).shape == ()


def test_distance_may_exceed_documented_range():
    fis = tp.SocialFIS()
    assert torch.isfinite(fis(0.5, 1e4, 0.5))


@pytest.mark.parametrize(
    "args,match",
    [
        ((float("nan"), 1.0, 0.5), "gender contains NaN"),
        ((0.5, float("inf"), 0.5), "distance contains infinite"),
        ((1.2, 1.0, 0.5), "gender must be <= 1"),
        ((0.5, -0.1, 0.5), "distance must be >= 0"),
        ((0.5, 1.0, -0.5), "relationship must be >= 0"),
    ],
)
def test_bad_inputs_are_named(args, match):
    with pytest.raises(tp.InvalidInputError, match=match):
        tp.SocialFIS()(*args)


def test_bad_shapes_and_types():
    fis = tp.SocialFIS()
    with pytest.raises(ValueError, match="broadcast"):
        fis(torch.rand(3), torch.rand(4), torch.rand(3))
    with pytest.raises(ValueError, match="floating-point"):
        fis(torch.tensor([1]), torch.tensor([1.0]), torch.tensor([0.5]))
    with pytest.raises(ValueError, match="expected 3 inputs"):
        tp.MamdaniFIS.forward(fis, torch.rand(3), torch.rand(3))
    with pytest.raises(ValueError, match="resolution"):
        tp.SocialFIS(resolution=1)
    with pytest.raises(ValueError, match="method"):
        tp.SocialFIS(method="fast")


def _fis_function(fis, inputs):
    names = [n for n, _ in fis.named_parameters()]
    params = tuple(p.detach().clone().requires_grad_() for _, p in fis.named_parameters())

    def f(*ps):
        return functional_call(fis, dict(zip(names, ps, strict=False)), inputs)

    return f, params, names


@pytest.mark.parametrize("method", ["sorted", "dense"])
def test_gradcheck_every_mf_parameter(method):
    fis = tp.SocialFIS.from_preset("thesis-initial", dtype=torch.float64, method=method, resolution=60)
    gen = torch.Generator().manual_seed(7)
    # distances near the Near/Far border so that the distance MFs have non-vanishing gradients
    inputs = (torch.rand(6, generator=gen, dtype=torch.float64),
              2.95 + 0.1 * torch.rand(6, generator=gen, dtype=torch.float64),
              torch.rand(6, generator=gen, dtype=torch.float64))
    f, params, names = _fis_function(fis, inputs)
    assert len(names) == 2 * 2 + 2 * 2 + 3 * 2 + 4 * 2  # every MF parameter is learnable
    assert torch.autograd.gradcheck(f, params, atol=1e-6, rtol=1e-4)
    # and each parameter really moves the output somewhere
    grads = torch.autograd.grad(f(*params).sum(), params)
    assert all(gr.abs() > 0 for gr in grads), [n for n, gr in zip(names, grads, strict=False) if gr.abs() == 0]


def test_gradients_of_routes_agree():
    gen = torch.Generator().manual_seed(3)
    inputs = tuple(torch.rand(50, generator=gen, dtype=torch.float64) * s for s in (1.0, 6.0, 1.0))
    grads = []
    for method in ("sorted", "dense"):
        fis = tp.SocialFIS.from_preset("thesis-truth", dtype=torch.float64, method=method)
        f, params, _ = _fis_function(fis, inputs)
        grads.append(torch.autograd.grad(f(*params).sum(), params))
    for a, b in zip(*grads, strict=False):
        torch.testing.assert_close(a, b, atol=1e-10, rtol=1e-8)


# ---- the orderings Table 3.1 encodes (hypothesis) ----
# Table 3.1 orders prototypes: a familiar person (r at the Fam centre) gets less space than a
# stranger (r at the Str centre), a man (r_g = 0) no more than a woman (r_g = 1; equal for
# strangers, Table 3.1 rows 3/9 and 6/12), anyone Near less than Far. The Mamdani centroid is not
# monotone *between* prototypes (the winning set's clip level drops while a neighbour's holds), so
# the tests compare prototypes, as the table does, not neighbouring inputs.

_unit = st.floats(0.0, 1.0)
_FISES = {p: tp.SocialFIS.from_preset(p, dtype=torch.float64) for p in ("thesis-initial", "thesis-truth")}


def _means(fis):
    return [float(mf.mean.detach()) for mf in fis.inputs["relationship"].values()]


@given(preset=st.sampled_from(sorted(_FISES)), g=_unit, d=st.floats(0.0, 20.0))
@settings(max_examples=150, deadline=None)
def test_familiar_smaller_than_stranger(preset, g, d):
    fis = _FISES[preset]
    fam, _, stranger = _means(fis)
    assert fis(g, d, fam).item() < fis(g, d, stranger).item() - 0.1


@given(preset=st.sampled_from(sorted(_FISES)), d=st.floats(0.0, 20.0), r=_unit)
@settings(max_examples=150, deadline=None)
def test_male_no_larger_than_female(preset, d, r):
    fis = _FISES[preset]
    assert fis(0.0, d, r).item() <= fis(1.0, d, r).item() + 1e-9


def test_male_smaller_than_female_unless_stranger():
    fis = _FISES["thesis-initial"]
    for d in (1.0, 6.0):
        for r in (0.0, 0.5):
            assert fis(0.0, d, r).item() < fis(1.0, d, r).item() - 0.1


@given(preset=st.sampled_from(sorted(_FISES)), g=_unit, r=_unit, near=st.floats(0.0, 2.7), far=st.floats(3.3, 20.0))
@settings(max_examples=150, deadline=None)
def test_near_smaller_than_far(preset, g, r, near, far):
    fis = _FISES[preset]
    assert fis(g, near, r).item() < fis(g, far, r).item()


def test_no_grad_tables_are_kept_until_an_output_set_changes():
    """The output sets and centroid tables are reused between no-grad calls (a planner's
    fixed cost per call), and rebuilt when an output MF changes in place or gradients are wanted."""
    from torchprox.fis import _TABLES

    fis = tp.SocialFIS.from_preset("thesis-initial", dtype=torch.float64)
    x = (torch.tensor([0.0, 1.0]), torch.tensor([1.0, 4.0]), torch.tensor([0.2, 0.9]))
    with torch.no_grad():
        before = fis(*x)
        kept = _TABLES[fis][3]
        assert torch.equal(fis(*x), before) and _TABLES[fis][3] is kept
        out_param = next(iter(fis.outputs.parameters()))
        out_param.add_(0.05)  # an output set moves: the tables must follow
        moved = fis(*x)
        assert _TABLES[fis][3] is not kept and not torch.equal(moved, before)
        out_param.data.sub_(0.02)  # a write through .data (no version bump) counts too
        got = fis(*x)
    torch.testing.assert_close(got, fis(*x).detach(), rtol=0, atol=0)  # with autograd: rebuilt, no cache
    with torch.no_grad():
        out_param.add_(0.02)
    fresh = tp.SocialFIS.from_preset("thesis-initial", dtype=torch.float64)
    fresh.load_state_dict(fis.state_dict())
    with torch.no_grad():
        torch.testing.assert_close(fresh(*x), moved, rtol=0, atol=0)
    out = fis(*x).sum()  # with autograd: the gradient still reaches the output sets
    (grad,) = torch.autograd.grad(out, [out_param])
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0
