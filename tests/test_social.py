"""SocialModel: the cost against the proxemic-layer formula re-derived here, its invariants
(hypothesis), gradients w.r.t. the people's states, shapes and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import torchprox as tp
from torchprox.social import PersonTerms


def reference_cost(people: np.ndarray, points: np.ndarray, sigma_s: np.ndarray, sigma_f0: float, f_f: float, a: float):
    """ROS social_navigation_layers' proxemic-layer Gaussian, re-derived from eqs. 3.1-3.6 with
    decisions 2 and 3: angle-based, one person and one point at a time."""
    out = np.zeros(len(points))
    for i, (x, y, vx, vy, th, _, _) in enumerate(people):
        v = math.hypot(vx, vy)
        for m, (px, py) in enumerate(points):
            d = math.hypot(px - x, py - y)
            theta = math.atan2(py - y, px - x)
            front = math.cos(theta - th) > 0
            sf = sigma_f0 * (1 + f_f * v) if front else sigma_f0
            b_fr = (d * math.cos(theta - th)) ** 2 / (2 * sf**2)
            b_la = (d * math.sin(theta - th)) ** 2 / (2 * sigma_s[i] ** 2)
            out[m] += a * math.exp(-(b_fr + b_la))
    return out


def random_people(n: int, gen: torch.Generator, dtype=torch.float64) -> torch.Tensor:
    p = torch.rand(n, 7, generator=gen, dtype=dtype)
    p[:, :2] *= 6.0
    p[:, 2:4] = (p[:, 2:4] - 0.5) * 2.0
    p[:, 4] = (p[:, 4] - 0.5) * 2 * math.pi
    return p


def test_cost_matches_re_derived_formula():
    gen = torch.Generator().manual_seed(0)
    model = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    people = random_people(4, gen)
    points = torch.rand(300, 2, generator=gen, dtype=torch.float64) * 6.0
    robot = torch.tensor([0.5, 0.2], dtype=torch.float64)
    dist = torch.linalg.vector_norm(people[:, :2] - robot, dim=-1)
    sigma_s = model.fis(people[:, 5], dist, people[:, 6]).detach().numpy()
    ref = reference_cost(people.numpy(), points.numpy(), sigma_s, 0.45, 0.8, 1.0)
    ours = model(people, points, robot).detach().numpy()
    np.testing.assert_allclose(ours, ref, rtol=1e-10, atol=1e-12)


def test_perception_range_is_measured_from_the_robot():
    model = tp.SocialModel()
    person = torch.tensor([[4.0, 0.0, 0.0, 0.0, math.pi / 2, 1.0, 0.5]])
    side = torch.tensor([[5.0, 0.0]])  # a point on the person's side: the lateral spread decides
    near = model(person, side, torch.tensor([2.0, 0.0]))  # 2 m: Near
    far = model(person, side, torch.tensor([-2.0, 0.0]))  # 6 m: Far
    assert far.item() > near.item()


def test_people_container_equals_tensor_form():
    gen = torch.Generator().manual_seed(1)
    t = random_people(3, gen, torch.float32)
    people = tp.People.from_tensor(t)
    assert torch.equal(people.tensor(), t)
    model = tp.SocialModel()
    pts = torch.rand(10, 2, generator=gen)
    assert torch.equal(model(people, pts, torch.zeros(2)), model(t, pts, torch.zeros(2)))
    recs = tp.People.from_records([{"x": 1.0, "y": 2.0, "gender": 0.3, "relationship": 0.9}])
    assert recs.tensor().tolist() == [[1.0, 2.0, 0.0, 0.0, 0.0, pytest.approx(0.3), pytest.approx(0.9)]]
    with pytest.raises(tp.InvalidInputError, match="lacks"):
        tp.People.from_records([{"x": 1.0, "y": 2.0}])


def test_batched_leading_shapes_and_valid_mask():
    gen = torch.Generator().manual_seed(2)
    model = tp.SocialModel(dtype=torch.float64)
    people = torch.stack([random_people(3, gen) for _ in range(2)])  # (2, 3, 7): two scenes
    points = torch.rand(7, 2, generator=gen, dtype=torch.float64)
    robot = torch.rand(2, 2, generator=gen, dtype=torch.float64)
    out = model(people, points, robot)
    assert out.shape == (2, 7)
    for b in range(2):
        torch.testing.assert_close(out[b], model(people[b], points, robot[b]))
    valid = torch.tensor([[True, True, False], [True, False, False]])
    masked = model(people, points, robot, valid=valid)
    torch.testing.assert_close(masked[1], model(people[1, :1], points, robot[1]))
    with pytest.raises(tp.InvalidInputError, match="valid"):
        model(people, points, robot, valid=valid.float())


def test_tiled_evaluation_matches_untiled(monkeypatch):
    from torchprox import social

    gen = torch.Generator().manual_seed(3)
    model = tp.SocialModel(dtype=torch.float64)
    people, points = random_people(5, gen), torch.rand(2000, 2, generator=gen, dtype=torch.float64) * 6
    whole = model(people, points, torch.zeros(2, dtype=torch.float64))
    monkeypatch.setattr(social, "_CHUNK_ELEMENTS", 500)
    torch.testing.assert_close(model(people, points, torch.zeros(2, dtype=torch.float64)), whole, rtol=0, atol=0)


@pytest.mark.parametrize(
    "people,points,robot,match",
    [
        (torch.rand(3, 6), torch.rand(4, 2), torch.zeros(2), r"people must have shape \(\.\.\., 7\)"),
        (torch.rand(7), torch.rand(4, 2), torch.zeros(2), r"people must have shape \(\.\.\., N, 7\)"),
        (torch.rand(3, 7), torch.rand(4, 3), torch.zeros(2), r"points must have shape \(\.\.\., 2\)"),
        (torch.rand(3, 7), torch.rand(4, 2), torch.zeros(3), r"robot must have shape"),
        (torch.full((3, 7), float("nan")), torch.rand(4, 2), torch.zeros(2), "people contains NaN"),
        (torch.rand(3, 7), torch.full((4, 2), float("inf")), torch.zeros(2), "points contains infinite"),
        (torch.rand(3, 7), torch.rand(4, 2), torch.tensor([float("nan"), 0.0]), "robot contains NaN"),
        (torch.rand(3, 7) * torch.tensor([1, 1, 1, 1, 1, 2, 1]) + torch.tensor([0, 0, 0, 0, 0, 1.0, 0]),
         torch.rand(4, 2), torch.zeros(2), r"gender\) must be <= 1"),
        (torch.rand(3, 7) - torch.tensor([0, 0, 0, 0, 0, 0, 2.0]), torch.rand(4, 2), torch.zeros(2),
         r"relationship\) must be >= 0"),
    ],
)
def test_bad_arguments_are_named(people, points, robot, match):
    with pytest.raises(tp.InvalidInputError, match=match):
        tp.SocialModel()(people, points, robot)


@pytest.mark.parametrize("kw", [{"sigma_f0": 0.0}, {"sigma_f0": -1.0}, {"f_f": -0.1}, {"amplitude": 0.0},
                                {"amplitude": float("nan")}])
def test_bad_parameters(kw):
    with pytest.raises(ValueError):
        tp.SocialModel(**kw)


def test_gradcheck_wrt_people_states():
    gen = torch.Generator().manual_seed(4)
    model = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64, resolution=80)
    people = random_people(3, gen)
    people[:, :2] += torch.tensor([2.9, 0.0], dtype=torch.float64)  # some near the Near/Far border
    points = torch.rand(12, 2, generator=gen, dtype=torch.float64) * 6
    robot = torch.tensor([0.1, 0.2], dtype=torch.float64, requires_grad=True)
    people.requires_grad_()
    assert torch.autograd.gradcheck(lambda p, r: model(p, points, r), (people, robot))
    pts = points.clone().requires_grad_()
    assert torch.autograd.gradcheck(lambda q: model(people.detach(), q, robot.detach()), (pts,))


def test_gradcheck_wrt_model_parameters():
    from torch.func import functional_call

    gen = torch.Generator().manual_seed(5)
    model = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64, resolution=60)
    people, points = random_people(3, gen), torch.rand(10, 2, generator=gen, dtype=torch.float64) * 6
    names = [n for n, _ in model.named_parameters() if not n.startswith("fis.")]
    assert names == ["parametrizations.sigma_f0.original", "parametrizations.f_f.original",
                     "parametrizations.amplitude.original"]
    params = tuple(dict(model.named_parameters())[n].detach().clone().requires_grad_() for n in names)
    f = lambda *ps: functional_call(model, dict(zip(names, ps, strict=True)),
                                    (people, points, torch.zeros(2, dtype=torch.float64)))
    assert torch.autograd.gradcheck(f, params)


# ---- invariants (hypothesis) ----

_MODEL = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
_coord = st.floats(-10.0, 10.0)
_person = st.tuples(_coord, _coord, st.floats(-2, 2), st.floats(-2, 2), st.floats(-math.pi, math.pi),
                    st.floats(0, 1), st.floats(0, 1))


@given(st.lists(_person, min_size=1, max_size=5), st.lists(st.tuples(_coord, _coord), min_size=1, max_size=20),
       st.tuples(_coord, _coord))
@settings(max_examples=100, deadline=None)
def test_cost_is_non_negative_and_bounded(people, points, robot):
    p = torch.tensor(people, dtype=torch.float64)
    c = _MODEL(p, torch.tensor(points, dtype=torch.float64), torch.tensor(robot, dtype=torch.float64))
    assert torch.all(c >= 0)
    assert torch.all(c <= len(people) * float(_MODEL.amplitude.detach()) + 1e-12)


@given(_person, st.floats(0.1, 5.0))
@settings(max_examples=100, deadline=None)
def test_peak_at_a_lone_person_equals_amplitude(person, amplitude):
    model = tp.SocialModel(amplitude=amplitude, dtype=torch.float64)
    p = torch.tensor([person], dtype=torch.float64)
    c = model(p, p[:, :2], torch.zeros(2, dtype=torch.float64))
    assert c.item() == pytest.approx(amplitude, rel=1e-12)


@given(_person, st.floats(0.05, 3.0), st.floats(-3.0, 3.0))
@settings(max_examples=100, deadline=None)
def test_left_right_symmetry(person, lateral, along):
    p = torch.tensor([person], dtype=torch.float64)
    x, y, th = person[0], person[1], person[4]
    fwd = torch.tensor([math.cos(th), math.sin(th)], dtype=torch.float64)
    left = torch.tensor([-math.sin(th), math.cos(th)], dtype=torch.float64)
    base = torch.tensor([x, y], dtype=torch.float64) + along * fwd
    pts = torch.stack([base + lateral * left, base - lateral * left])
    c = _MODEL(p, pts, torch.tensor([20.0, 20.0], dtype=torch.float64))
    assert c[0].item() == pytest.approx(c[1].item(), rel=1e-9, abs=1e-300)


@given(_person, st.floats(0.2, 2.0), st.floats(0.1, 2.0))
@settings(max_examples=100, deadline=None)
def test_front_is_stretched_by_speed(person, dist, speed):
    x, y, _, _, th, g, r = person
    fwd = torch.tensor([math.cos(th), math.sin(th)], dtype=torch.float64)
    centre = torch.tensor([x, y], dtype=torch.float64)
    pts = torch.stack([centre + dist * fwd, centre - dist * fwd])
    robot = torch.zeros(2, dtype=torch.float64)
    still = torch.tensor([[x, y, 0.0, 0.0, th, g, r]], dtype=torch.float64)
    moving = torch.tensor([[x, y, speed * math.cos(th), speed * math.sin(th), th, g, r]], dtype=torch.float64)
    c_still, c_moving = _MODEL(still, pts, robot), _MODEL(moving, pts, robot)
    assert c_moving[0] > c_still[0]  # more space in front of a walking person (decision 3)
    assert c_moving[1].item() == pytest.approx(c_still[1].item(), rel=1e-12, abs=1e-300)  # behind: sigma_f0
    assert c_moving[0] > c_moving[1]


def test_leading_dims_that_do_not_broadcast_are_named():
    model = tp.SocialModel()
    with pytest.raises(tp.InvalidInputError, match="leading dims of people"):
        model(torch.rand(2, 3, 7), torch.rand(4, 2), torch.zeros(3, 2))
    with pytest.raises(tp.InvalidInputError, match="leading dims of people"):
        model(torch.rand(2, 3, 7), torch.rand(5, 4, 2), torch.zeros(2))
    with pytest.raises(tp.InvalidInputError, match="valid"):
        model(torch.rand(2, 3, 7), torch.rand(4, 2), torch.zeros(2), valid=torch.ones(5, 3, dtype=torch.bool))
    with pytest.raises(tp.InvalidInputError, match="sigma_f0 must be"):
        tp.SocialModel(sigma_f0=-1.0)


def test_person_terms_is_a_typed_record():
    gen = torch.Generator().manual_seed(3)
    model = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    people, robot = random_people(4, gen), torch.tensor([0.5, 0.2], dtype=torch.float64)
    t = model.person_terms(people, robot)
    assert isinstance(t, PersonTerms) and t._fields == ("x", "y", "cos", "sin", "k_back", "k_front", "k_lat",
                                                          "sigma_s", "sigma_front")
    assert all(v.shape == (4,) for v in t)
    dist = torch.linalg.vector_norm(people[:, :2] - robot, dim=-1)
    assert torch.equal(t.sigma_s, model.fis(people[:, 5], dist, people[:, 6]))
    torch.testing.assert_close(t.k_lat, 0.5 / t.sigma_s**2, rtol=0, atol=0)
    assert torch.equal(t.x, people[:, 0]) and torch.equal(t.cos, torch.cos(people[:, 4]))
    assert t[7] is t.sigma_s and t._fields[7] == "sigma_s"  # a NamedTuple: fields by name and by position


def test_spread_along_is_the_spread_in_that_direction():
    model = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    man = torch.tensor([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]], dtype=torch.float64)
    t = model.person_terms(man, torch.tensor([5.0, 0.0], dtype=torch.float64))
    assert t.spread_along(0.0).item() == pytest.approx(t.sigma_front.item(), rel=1e-15)
    assert t.spread_along(math.pi / 2).item() == pytest.approx(t.sigma_s.item(), rel=1e-12)
    # a point at 2 s(phi) along phi lies on B_p: the person's own cost there is exp(-2) A
    phi = torch.tensor([-1.0, -0.3, 0.4, 1.2], dtype=torch.float64)
    d = 2 * t.spread_along(phi)
    pts = torch.stack([d * torch.cos(phi), d * torch.sin(phi)], -1)
    torch.testing.assert_close(model(man, pts, torch.tensor([5.0, 0.0], dtype=torch.float64)),
                               torch.full((4,), math.exp(-2.0), dtype=torch.float64), rtol=1e-12, atol=0)
    assert torch.equal(t.spread_along(phi[1]), t.spread_along(phi[1:2]))
    with pytest.raises(tp.InvalidInputError, match="bearing must be a finite number"):
        t.spread_along(float("nan"))


def test_check_people_gives_the_models_dtype_and_refuses_bad_people():
    model = tp.SocialModel(dtype=torch.float64)
    t = random_people(3, torch.Generator().manual_seed(0), torch.float32)
    checked = model.check_people(tp.People.from_tensor(t))
    assert checked.dtype == torch.float64 and torch.equal(checked, t.double())
    with pytest.raises(tp.InvalidInputError, match=r"people must have shape \(\.\.\., N, 7\)"):
        model.check_people(torch.zeros(7))
    with pytest.raises(tp.InvalidInputError, match="gender"):
        model.check_people(torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.5]]))
