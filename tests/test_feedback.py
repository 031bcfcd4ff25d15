"""Simulated people, feedback sources and the answer model (torchprox.feedback), checked against
their documentation: SimulatedPeople, answer_probabilities / answer_log_likelihood,
stop_normalised_distance, stop_for, SocialModel.with_spread_scale, plan_scenario_legs /
score_plan / approach_stops, FeedbackReward.plan, SimulatedFeedback, LogFeedback, fit_answers,
search_means, draw_people, survey and held_out_map_error."""

from __future__ import annotations

import math
import shutil
import statistics
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import torchprox as tp
from torchprox import feedback as fb
from torchprox.errors import InvalidInputError, TorchproxError
from torchprox.feedback.log import ANSWERS, Interaction, InteractionLog
from torchprox.feedback.tuning import FeedbackReward, fis_gap, set_relationship_means, state_of
from torchprox.metrics import normalised_distance
from torchprox.metrics import reward as eq_4_4
from torchprox.planning.tasks import (
    FRONT_CONE,
    approach_stops,
    plan_scenario,
    plan_scenario_legs,
    score_plan,
    score_reward_terms,
)
from torchprox.robot import RobotModel
from torchprox.scenarios import BUILTIN_SCENARIOS, builtin_scenario
from torchprox.social import PRIVATE_THRESHOLD, SocialModel

DATA = Path(__file__).parent / "data"  # the learning scenario's reward cache
TRUE_MEANS = (0.1, 0.3, 0.8)
TRUE_STATE = state_of(TRUE_MEANS)
MEAN_NAMES = tuple(f"fis.inputs.relationship.{t}.mean" for t in ("Fam", "Acq", "Str"))
SHIPPED_HEAD_OFFSET = (-0.038, 0.0)  # m, the shipped robot's head floor point in its base frame (about)
OUTCOME_FIELDS = ("success", "length_m", "true_optimal_length_m", "dl", "interaction_degree", "unacceptable_degree",
                  "min_distance_m", "intimate_fraction", "personal_fraction", "social_fraction", "space_compliance",
                  "min_person_distance_m", "min_body_clearance_m", "spl")


def truth_model() -> SocialModel:
    return SocialModel.from_preset("thesis-truth", dtype=torch.float64)


def initial_model() -> SocialModel:
    return SocialModel.from_preset("thesis-initial", dtype=torch.float64)


def person(x=0.0, y=0.0, heading=0.0, gender=0.0, relationship=0.5, vx=0.0, vy=0.0) -> torch.Tensor:
    return torch.tensor([x, y, vx, vy, heading, gender, relationship], dtype=torch.float64)


def five_sigma(p: float, n: int) -> float:
    return 5.0 * math.sqrt(p * (1.0 - p) / n)


def stops_at(model: SocialModel, people: torch.Tensor, z: float, bearings, iterations: int = 8) -> torch.Tensor:
    """(K, 2) head points at normalised distance ``z`` of ``model`` for each person, at ``bearings``."""
    return torch.tensor([fb.stop_for(model, people[k], float(bearings[k]), z, iterations=iterations)[2]
                         for k in range(people.shape[0])], dtype=torch.float64)


@pytest.fixture(scope="module")
def learning():
    return builtin_scenario("learning")


@pytest.fixture(scope="module")
def crowd():
    """20 people from the population, each with a bearing in the front cone."""
    rng = np.random.default_rng(11)
    return fb.draw_people(20, rng), rng.uniform(-FRONT_CONE, FRONT_CONE, 20)


@pytest.fixture(scope="module")
def survey_log():
    """300 noise-free answers of thesis-truth at a survey's stops."""
    return fb.survey(fb.SimulatedPeople(noise=fb.NOISE_FREE), n_people=30, trials=10, seed=0)


# ---------------------------------------------------------------------------------------------
# SimulatedPeople


def _mixed_stops(n=200, seed=5):
    """n (people, heads) with head points 0.5-3.5 m in front of each person: all three answers."""
    rng = np.random.default_rng(seed)
    people = fb.draw_people(n, rng)
    d = rng.uniform(0.5, 3.5, n)
    th = people[:, 4].numpy() + rng.uniform(-1.2, 1.2, n)
    heads = torch.tensor(np.stack([people[:, 0].numpy() + d * np.cos(th), people[:, 1].numpy() + d * np.sin(th)], 1))
    return people, heads


def test_simulated_people_same_seed_same_answers_other_seed_other_answers():
    people, heads = _mixed_stops()
    a = fb.SimulatedPeople(seed=4).answer(people, heads)
    b = fb.SimulatedPeople(seed=4).answer(people, heads)
    c = fb.SimulatedPeople(seed=5).answer(people, heads)
    assert a == b
    assert a != c
    assert set(a) <= set(ANSWERS) and len(a) == people.shape[0]


def test_noise_free_answers_are_the_thresholds_of_the_true_normalised_distance():
    people, heads = _mixed_stops(300, seed=8)
    answers = fb.SimulatedPeople(noise=fb.NOISE_FREE, seed=1).answer(people, heads)
    with torch.no_grad():
        z = fb.stop_normalised_distance(truth_model(), people, heads).numpy()
    expected = ["too_close" if v < 2.0 else "too_far" if v > 3.0 else "comfortable" for v in z]
    assert answers == expected
    assert {a: answers.count(a) > 10 for a in ANSWERS} == dict.fromkeys(ANSWERS, True)  # all three seen
    assert fb.PRIVATE_RADIUS == pytest.approx(2.0, abs=1e-12)
    assert fb.INTERACTION_RADIUS == pytest.approx(3.0, abs=1e-12)
    assert fb.NOISE_FREE.free and not fb.DEFAULT_NOISE.free
    assert (fb.DEFAULT_NOISE.boundary_sd, fb.DEFAULT_NOISE.flip) == (0.10, 0.05)


def test_boundary_noise_makes_half_the_answers_at_the_interaction_boundary_too_far(crowd):
    people, bearings = crowd
    truth = truth_model()
    heads = stops_at(truth, people, 3.0, bearings)
    with torch.no_grad():
        assert fb.stop_normalised_distance(truth, people, heads).numpy() == pytest.approx(3.0, abs=1e-6)
    reps = 100  # 2000 trials
    answers = fb.SimulatedPeople(noise=fb.Noise(boundary_sd=0.10, flip=0.0), seed=2).answer(
        people.repeat(reps, 1), heads.repeat(reps, 1))
    n = len(answers)
    assert abs(answers.count("too_far") / n - 0.5) < five_sigma(0.5, n)
    assert answers.count("too_close") <= 2  # z = 3 is 4 sd of log(f) from z = 2 f
    # with the default noise (flips too) the frequencies are answer_probabilities' at z = 3
    answers = fb.SimulatedPeople(seed=3).answer(people.repeat(reps, 1), heads.repeat(reps, 1))
    p = fb.answer_probabilities(torch.tensor([3.0], dtype=torch.float64))[0].numpy()
    for k, name in enumerate(ANSWERS):
        assert abs(answers.count(name) / n - p[k]) < five_sigma(max(p[k], 1e-3), n) + 1e-3, name


def test_flips_replace_an_answer_by_a_neighbour_at_the_flip_rate(crowd):
    people, bearings = crowd
    truth = truth_model()
    people, bearings, reps = people[:5], bearings[:5], 400  # 2000 trials per z
    sim = fb.SimulatedPeople(noise=fb.Noise(boundary_sd=0.0, flip=0.2), seed=6)
    for z, clean, other in ((1.5, "too_close", ("comfortable",)), (3.5, "too_far", ("comfortable",)),
                            (2.5, "comfortable", ("too_close", "too_far"))):
        heads = stops_at(truth, people, z, bearings, iterations=4)
        answers = sim.answer(people.repeat(reps, 1), heads.repeat(reps, 1))
        n = len(answers)
        flipped = [a for a in answers if a != clean]
        assert set(flipped) <= set(other), (z, set(flipped))
        assert abs(len(flipped) / n - 0.2) < five_sigma(0.2, n), z
        if clean == "comfortable":  # either neighbour, equal odds
            m = len(flipped)
            assert abs(flipped.count("too_close") / m - 0.5) < five_sigma(0.5, m)


def test_state_dict_resumes_the_same_stream():
    people, heads = _mixed_stops(100, seed=9)
    p = fb.SimulatedPeople(seed=3)
    p.answer(people, heads)
    saved = p.state_dict()
    first = p.answer(people, heads)
    p.answer(people, heads)  # the saved state must not follow the generator on
    q = fb.SimulatedPeople(seed=3)
    q.load_state_dict(saved)
    assert q.answer(people, heads) == first
    p.load_state_dict(saved)
    assert p.answer(people, heads) == first
    assert saved["seed"] == 3


def test_people_stream_is_not_the_plain_seeded_generator():
    sim = fb.SimulatedPeople(seed=7)
    scales = sim.trial_scales(50)
    plain = np.exp(0.10 * np.random.default_rng(7).standard_normal(50))
    assert scales.shape == (50,)
    assert not np.allclose(scales, plain)
    assert np.all(fb.SimulatedPeople(noise=fb.NOISE_FREE).trial_scales(4) == 1.0)
    sd = float(np.log(fb.SimulatedPeople(seed=8).trial_scales(4000)).std())
    assert sd == pytest.approx(0.10, abs=0.01)


# ---------------------------------------------------------------------------------------------
# the answer model


@settings(max_examples=30, deadline=None)
@given(z1=st.floats(1e-3, 1e3), z2=st.floats(1e-3, 1e3), sd=st.floats(0.01, 1.0), lapse=st.floats(0.0, 0.5))
def test_answer_probabilities_are_ordinal_probabilities(z1, z2, sd, lapse):
    z = torch.tensor(sorted([z1, z2]), dtype=torch.float64)
    p = fb.answer_probabilities(z, sd=sd, lapse=lapse)
    assert p.shape == (2, 3)
    assert bool(((p >= 0) & (p <= 1)).all())
    assert torch.allclose(p.sum(-1), torch.ones(2, dtype=torch.float64), atol=1e-12)
    assert float(p[0, 0]) >= float(p[1, 0]) - 1e-12  # too_close falls with z
    assert float(p[0, 2]) <= float(p[1, 2]) + 1e-12  # too_far rises with z


@pytest.mark.parametrize("z", [1.6, 2.0, 2.5, 2.9, 3.0, 3.3])
def test_answer_probabilities_match_a_monte_carlo_of_the_generative_model(z):
    sd, lapse, n = 0.12, 0.1, 200_000
    rng = np.random.default_rng(int(z * 100))
    f = np.exp(sd * rng.standard_normal(n))
    codes = np.where(z < 2.0 * f, 0, np.where(z > 3.0 * f, 2, 1))
    flip = rng.random(n) < lapse
    side = rng.random(n) < 0.5
    codes = np.where(flip, np.where(codes == 1, np.where(side, 0, 2), 1), codes)
    mc = np.bincount(codes, minlength=3) / n
    p = fb.answer_probabilities(torch.tensor([z], dtype=torch.float64), sd=sd, lapse=lapse)[0].numpy()
    for k in range(3):
        assert abs(mc[k] - p[k]) < five_sigma(max(p[k], 1e-4), n) + 1e-4, (z, k, mc, p)


def test_answer_log_likelihood_is_the_log_probability_and_finite_for_extreme_z():
    z = torch.tensor([1e-30, 1e-6, 1.0, 2.5, 1e6, 1e30], dtype=torch.float64)
    for code in range(3):
        ll = fb.answer_log_likelihood(z, torch.full((6,), code), sd=0.1, lapse=0.05)
        assert ll.shape == (6,)
        assert bool(torch.isfinite(ll).all()), (code, ll)
        assert bool((ll <= 0).all())
    zz = torch.tensor([1.8, 2.4, 3.3], dtype=torch.float64)
    codes = torch.tensor([0, 1, 2])
    p = fb.answer_probabilities(zz, sd=0.1, lapse=0.05)
    expected = torch.log(p[torch.arange(3), codes])
    assert torch.allclose(fb.answer_log_likelihood(zz, codes, sd=0.1, lapse=0.05), expected, rtol=1e-12)


def test_answer_model_refuses_bad_noise():
    z = torch.tensor([2.5], dtype=torch.float64)
    for kwargs in ({"sd": 0.0}, {"sd": -0.1}, {"lapse": 0.6}, {"lapse": -0.1}):
        with pytest.raises(InvalidInputError):
            fb.answer_probabilities(z, **kwargs)


def test_answer_model_gradient_wrt_z():
    z = torch.tensor([1.7, 2.3, 2.8, 3.4], dtype=torch.float64, requires_grad=True)
    codes = torch.tensor([0, 1, 2, 1])
    assert torch.autograd.gradcheck(lambda v: fb.answer_log_likelihood(v, codes, sd=0.1, lapse=0.05), (z,))
    assert torch.autograd.gradcheck(lambda v: fb.answer_probabilities(v, sd=0.2, lapse=0.1), (z,))


# ---------------------------------------------------------------------------------------------
# stop_normalised_distance, stop_for


def _varied_people_heads():
    people = torch.stack([person(0.0, 0.0, 0.3, 0.0, 0.2), person(1.0, 2.0, -1.0, 1.0, 0.6, vx=0.4, vy=0.3),
                          person(3.0, 1.0, 2.0, 0.0, 0.9), person(-2.0, 4.0, 3.0, 1.0, 0.05),
                          person(5.0, 5.0, -2.5, 0.5, 1.0, vx=-0.8)])
    heads = torch.tensor([[1.0, 0.5], [1.5, 3.0], [2.2, 1.8], [-0.5, 4.2], [3.9, 4.4]], dtype=torch.float64)
    return people, heads


def test_stop_normalised_distance_is_the_metric_seen_from_the_stop():
    people, heads = _varied_people_heads()
    people = torch.cat([people, person(0.0, 0.0, 0.0, 0.0, 0.5)[None]])
    heads = torch.cat([heads, torch.tensor([[-1.2, 0.4]], dtype=torch.float64)])  # behind the last person
    for model in (truth_model(), initial_model()):
        with torch.no_grad():
            z = fb.stop_normalised_distance(model, people, heads)
        assert z.shape == (people.shape[0],) and z.dtype == torch.float64
        for k in range(people.shape[0]):
            ref = normalised_distance(heads[k:k + 1].numpy(), people[k:k + 1], heads[k].numpy(), model)
            assert float(z[k]) == pytest.approx(float(ref[0, 0]), rel=1e-9), k


def test_stop_normalised_distance_refuses_a_head_on_its_person_and_bad_shapes():
    model = truth_model()
    people, heads = _varied_people_heads()
    heads = heads.clone()
    heads[2] = people[2, :2]
    with pytest.raises(InvalidInputError):
        fb.stop_normalised_distance(model, people, heads)
    with pytest.raises(InvalidInputError):
        fb.stop_normalised_distance(model, people, heads[:3])
    with pytest.raises(InvalidInputError):
        fb.stop_normalised_distance(model, people, torch.full((5, 2), float("nan"), dtype=torch.float64))


class _Z(torch.nn.Module):
    def __init__(self, model):
        super().__init__()
        self.m = model

    def forward(self, people, heads):
        return fb.stop_normalised_distance(self.m, people, heads)


def test_stop_normalised_distance_gradient_wrt_the_relationship_means():
    people, heads = _varied_people_heads()
    wrapper = _Z(truth_model())

    def z_of(means):
        return torch.func.functional_call(wrapper, {"m." + n: means[i] for i, n in enumerate(MEAN_NAMES)},
                                          (people, heads))

    means = torch.tensor(TRUE_MEANS, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(z_of(means).sum(), means)
    assert float(grad.abs().sum()) > 0  # the means matter
    assert torch.autograd.gradcheck(z_of, (means,))


@pytest.mark.parametrize("offset", [SHIPPED_HEAD_OFFSET, (0.05, 0.02)])
def test_stop_for_puts_the_head_at_the_asked_z_and_faces_the_person(offset):
    model = truth_model()
    p = person(1.0, -2.0, 0.7, 1.0, 0.35)
    for bearing, z in ((0.0, 2.5), (0.9, 2.0), (-1.3, 3.0), (math.pi / 2, 2.2)):
        (bx, by), yaw, (hx, hy) = fb.stop_for(model, p, bearing, z, head_offset=offset)
        with torch.no_grad():
            got = float(fb.stop_normalised_distance(model, p[None], torch.tensor([[hx, hy]], dtype=torch.float64)))
        assert got == pytest.approx(z, abs=1e-3)
        # the head lies along the bearing, relative to the person's heading
        along = math.atan2(hy + 2.0, hx - 1.0) - (0.7 + bearing)
        assert math.remainder(along, 2 * math.pi) == pytest.approx(0, abs=1e-9)
        # the base is the head minus the offset rotated by the yaw
        c, s = math.cos(yaw), math.sin(yaw)
        assert (bx + c * offset[0] - s * offset[1], by + s * offset[0] + c * offset[1]) == pytest.approx((hx, hy),
                                                                                                         abs=1e-12)
        # facing the person from the head
        assert math.remainder(math.atan2(-2.0 - hy, 1.0 - hx) - yaw, 2 * math.pi) == pytest.approx(0, abs=1e-9)
        if offset[1] == 0.0:  # base, head and person in a line: the base faces the person too
            assert math.remainder(math.atan2(-2.0 - by, 1.0 - bx) - yaw, 2 * math.pi) == pytest.approx(0, abs=1e-9)
    with pytest.raises(InvalidInputError):
        fb.stop_for(model, p, 0.0, 0.0)
    with pytest.raises(InvalidInputError):
        fb.stop_for(model, p, 2.0, 2.5)  # behind the person


# ---------------------------------------------------------------------------------------------
# SocialModel.with_spread_scale


def test_with_spread_scale_one_changes_nothing():
    model = truth_model()
    people, _ = _varied_people_heads()
    robot = torch.tensor([2.0, 2.0], dtype=torch.float64)
    for scale in (1.0, torch.ones(5, dtype=torch.float64)):
        a, b = model.person_terms(people, robot), model.with_spread_scale(scale).person_terms(people, robot)
        for name in a._fields:
            assert torch.equal(getattr(a, name), getattr(b, name)), name


def test_a_spread_scale_that_shares_parameters_gives_the_copys_terms_and_leaves_the_model_alone():
    model = truth_model()
    people, _ = _varied_people_heads()
    robot = torch.tensor([2.0, 2.0], dtype=torch.float64)
    scale = torch.linspace(0.8, 1.2, 5, dtype=torch.float64)
    copied, shared = model.with_spread_scale(scale), model.with_spread_scale(scale, share_parameters=True)
    a, b = copied.person_terms(people, robot), shared.person_terms(people, robot)
    for name in a._fields:
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    assert model.spread_scale is None and shared.fis is model.fis and copied.fis is not model.fis


def test_with_spread_scale_scales_the_spreads_and_the_boundaries():
    model = truth_model()
    people, heads = _varied_people_heads()
    robot = torch.tensor([2.0, 2.0], dtype=torch.float64)
    f = torch.tensor([1.1, 0.8, 1.3, 0.95, 1.02], dtype=torch.float64)
    scaled = model.with_spread_scale(f)
    assert model.spread_scale is None  # a copy: the original is untouched
    a, b = model.person_terms(people, robot), scaled.person_terms(people, robot)
    assert torch.allclose(b.sigma_s, a.sigma_s * f, rtol=1e-12)
    assert torch.allclose(b.sigma_front, a.sigma_front * f, rtol=1e-12)
    assert torch.allclose(b.k_back, a.k_back / f**2, rtol=1e-12)
    assert torch.equal(b.x, a.x) and torch.equal(b.cos, a.cos)
    with torch.no_grad():
        z0 = fb.stop_normalised_distance(model, people, heads)
        z1 = fb.stop_normalised_distance(model.with_spread_scale(1.3), people, heads)
    assert torch.allclose(z1, z0 / 1.3, rtol=1e-12)
    r0 = normalised_distance(heads.numpy(), people, robot.numpy(), model)
    r1 = normalised_distance(heads.numpy(), people, robot.numpy(), scaled)
    assert np.allclose(r1, r0 / f.numpy()[None, :], rtol=1e-10)
    # B_p moves by f: a lone person's cost is the private threshold at 2 f sigma_s to the side
    lone = person(0.0, 0.0, 0.0, 1.0, 0.4)[None]
    eye = torch.tensor([5.0, 0.0], dtype=torch.float64)
    sigma = float(model.person_terms(lone, eye).sigma_s.detach()[0])
    for g in (0.7, 1.25):
        with torch.no_grad():
            cost = model.with_spread_scale(g)(lone, torch.tensor([[0.0, 2.0 * g * sigma]], dtype=torch.float64), eye)
        assert float(cost[0]) == pytest.approx(PRIVATE_THRESHOLD, rel=1e-9)


def test_stop_normalised_distance_scales_with_one_factor_and_refuses_one_per_person():
    """stop_normalised_distance evaluates each person alone (its docstring): a scalar factor divides
    every z, a per-person one is refused with a clear error (SimulatedPeople scales the thresholds)."""
    model = truth_model()
    people, heads = _varied_people_heads()
    with torch.no_grad():
        z0 = fb.stop_normalised_distance(model, people, heads)
        z1 = fb.stop_normalised_distance(model.with_spread_scale(1.25), people, heads)
    assert torch.allclose(z1, z0 / 1.25, rtol=1e-12)
    f = torch.tensor([1.1, 0.8, 1.3, 0.95, 1.02], dtype=torch.float64)
    with pytest.raises(InvalidInputError, match="scales the spreads of 5 people"):
        fb.stop_normalised_distance(model.with_spread_scale(f), people, heads)


def test_with_spread_scale_refuses_bad_factors(tmp_path):
    model = truth_model()
    people, _ = _varied_people_heads()
    robot = torch.tensor([2.0, 2.0], dtype=torch.float64)
    with pytest.raises(InvalidInputError):
        model.with_spread_scale(torch.ones(3, dtype=torch.float64)).person_terms(people, robot)  # 3 for 5 people
    for bad in (0.0, -1.0, [1.0, 0.0, 1.0, 1.0, 1.0], float("nan"), float("inf"), [[1.0, 1.0]]):
        with pytest.raises(InvalidInputError):
            model.with_spread_scale(bad)
    tp.export_model(model, tmp_path / "plain.json")  # the unscaled model exports
    with pytest.raises(TorchproxError):
        tp.export_model(model.with_spread_scale(1.1), tmp_path / "scaled.json")
    assert not (tmp_path / "scaled.json").exists()


# ---------------------------------------------------------------------------------------------
# plan_scenario_legs, score_plan, approach_stops (the learning scenario, grid planner)

NOISY_SCALES = (1.08, 0.93, 1.12, 0.96, 1.04)


def _scaled_truth() -> SocialModel:
    return truth_model().with_spread_scale(torch.tensor(NOISY_SCALES, dtype=torch.float64))


def _true_means_model() -> SocialModel:
    return set_relationship_means(initial_model(), TRUE_MEANS)


@pytest.fixture(scope="module")
def plan_true(learning):
    """The grid plan of the learning task made with the true means, scored against thesis-truth, with its legs."""
    return plan_scenario_legs(learning, _true_means_model(), truth=truth_model(), planner="grid")


@pytest.fixture(scope="module")
def plan_true_scaled_truth(learning):
    """plan_scenario of the same task and model against a scaled truth (the reference for score_plan)."""
    return plan_scenario(learning, _true_means_model(), truth=_scaled_truth(), planner="grid")


def _same_outcome(a, b):
    for name in OUTCOME_FIELDS:
        assert getattr(a, name) == getattr(b, name), name
    assert a.waypoints == b.waypoints
    assert np.array_equal(a.path, b.path)


def test_score_plan_with_the_same_truth_reproduces_the_outcome(learning, plan_true):
    outcome, legs = plan_true
    assert outcome.success and len(legs) == learning.people.shape[0]
    for path, head in legs:
        assert path.ndim == 2 and path.shape[1] == 2 and head.shape == (2,)
    _same_outcome(score_plan(outcome, legs, learning, truth_model()), outcome)
    assert outcome.dl == 0.0  # the grid plan on the true model is the plan behind L_opt


def test_score_plan_with_a_scaled_truth_is_plan_scenario_with_it(learning, plan_true, plan_true_scaled_truth):
    outcome, legs = plan_true
    rescored = score_plan(outcome, legs, learning, _scaled_truth())
    _same_outcome(rescored, plan_true_scaled_truth)
    assert rescored.interaction_degree != outcome.interaction_degree  # the score did change
    assert math.isfinite(rescored.dl) and rescored.dl != 0.0  # dL at the true means is no longer 0
    assert rescored.length_m == outcome.length_m  # the plan is kept, its score is not
    with pytest.raises(InvalidInputError):
        score_plan(outcome, legs, learning, "thesis-truth")


def test_score_reward_terms_are_score_plans_to_the_last_bit(learning, plan_true):
    """The noisy step's fast route (one model call for the legs, L_opt by the windowed search, a
    scaled truth that shares its parameters) gives score_plan's ID, UD and dL exactly, and
    score_plan's L_opt is the whole-map route's."""
    from torchprox.planning.tasks import true_optimal_length

    outcome, legs = plan_true
    robot = RobotModel(dtype=torch.float64)
    rng = np.random.default_rng(3)
    for k in range(6):
        scales = torch.tensor(rng.uniform(0.75, 1.25, 5) if k else np.ones(5), dtype=torch.float64)
        copied, shared = (truth_model().with_spread_scale(scales, share_parameters=s) for s in (False, True))
        full = score_plan(outcome, legs, learning, copied)
        assert score_reward_terms(outcome, legs, learning, shared) == (
            full.interaction_degree, full.unacceptable_degree, full.dl)
        assert full.true_optimal_length_m == true_optimal_length(learning, copied, robot=robot, search="full")


#: SimulatedFeedback rewards under the default noise, people seeds 0 and 1, at these states
#: (each visited twice), as float.hex, recorded with the whole-map route (every leg's map made
#: in full, plan_grid, evaluate_path, a deep copy of the truth per trial) before the noisy step
#: was made fast: the fast route must give them to the last bit.
NOISY_REWARD_STATES = [0, 50, 157, 292, 472, 1330, 0, 50, 157, 292, 472, 1330]
NOISY_REWARDS_HEX = {
    0: [
        "0x1.07a2511ba2850p+4",
        "0x1.7e0c8096cfa51p+2",
        "0x1.30229ee1c925ep+3",
        "0x1.7d8a9f5b406c5p+5",
        "0x1.4ed146ef574f6p+1",
        "0x1.129ee1cf1897ep+2",
        "0x1.7f1ec6f34f80dp+3",
        "0x1.f7a18a7a29f59p+3",
        "0x1.f98566a356430p+2",
        "0x1.cdaa22aa3ac77p+3",
        "0x1.6ad279d4dea42p+1",
        "0x1.5c74c303ea96dp+3",
    ],
    1: [
        "0x1.407388759f789p+6",
        "0x1.2c3c1e32cc44fp+2",
        "0x1.1cd5547f441bap+4",
        "0x1.c87abfd287f34p+2",
        "0x1.3aa385d5cea64p+1",
        "0x1.039c29cbf0486p+2",
        "0x1.40e331be1abd9p+2",
        "0x1.8196a64f6ce31p+1",
        "0x1.0f0303a66e520p+3",
        "0x1.d8e87b0fe0e32p+1",
        "0x1.0ff5511475019p+1",
        "0x1.e7fea61c2b2c0p+2",
    ],
}


def test_noisy_rewards_are_bit_identical_to_the_whole_map_route(learning):
    for seed, want in NOISY_REWARDS_HEX.items():
        source = fb.SimulatedFeedback(learning, fb.SimulatedPeople(seed=seed))
        assert [float(source.reward(s)).hex() for s in NOISY_REWARD_STATES] == want, seed


def test_approach_stops_are_the_plans_waypoints(learning, plan_true_scaled_truth):
    robot = RobotModel(dtype=torch.float64)
    outcome = plan_true_scaled_truth
    stops = approach_stops(learning, _true_means_model())
    assert len(stops) == learning.people.shape[0]
    assert [xy for _, xy, _, _ in stops] == outcome.waypoints
    assert [p for p, _, _, _ in stops] == [leg["person"] for leg in outcome.legs]
    prev = learning.start
    for _, xy, yaw, head in stops:
        assert yaw == pytest.approx(math.atan2(xy[1] - prev[1], xy[0] - prev[0]), abs=1e-12)
        want = robot.head_floor_position(torch.tensor([xy[0], xy[1], yaw], dtype=torch.float64)).numpy()
        assert np.allclose(head, want, atol=1e-12)
        prev = xy
    cross = next(name for name in BUILTIN_SCENARIOS if builtin_scenario(name).task == "cross")
    with pytest.raises(InvalidInputError):
        approach_stops(builtin_scenario(cross), initial_model())


# ---------------------------------------------------------------------------------------------
# SimulatedFeedback


@pytest.fixture(scope="module")
def noise_free_feedback(learning, tmp_path_factory):
    """Noise-free people on the learning scenario, with a copy of the shipped reward cache (tests/data)."""
    cache = tmp_path_factory.mktemp("cache")
    shutil.copytree(DATA, cache, dirs_exist_ok=True)
    sf = fb.SimulatedFeedback(learning, fb.SimulatedPeople(noise=fb.NOISE_FREE, seed=0), cache_dir=cache)
    return sf, sf.reward(TRUE_STATE), cache


@pytest.fixture(scope="module")
def noisy_feedback(learning):
    sf = fb.SimulatedFeedback(learning, fb.SimulatedPeople(seed=0))
    return sf, [sf.reward(TRUE_STATE) for _ in range(8)]


def test_episode_logs_one_row_per_person_at_the_asked_heads(learning):
    sf = fb.SimulatedFeedback(learning, fb.SimulatedPeople(noise=fb.NOISE_FREE))
    truth = truth_model()
    seen = []

    def chooser(people):
        seen.append(people.clone())
        return [fb.stop_for(sf.base, people[i], 0.2 * i - 0.4, 2.0 + 0.3 * i, head_offset=SHIPPED_HEAD_OFFSET)
                for i in range(people.shape[0])]

    n = learning.people.shape[0]
    rows = sf.episode(chooser)
    rows2 = sf.episode(chooser)
    assert torch.equal(seen[0], learning.people.to(torch.float64))
    assert len(rows) == len(rows2) == n
    assert sf.interactions == len(sf.log) == 2 * n
    assert [r.episode for r in rows] == [rows[0].episode] * n
    assert rows2[0].episode > rows[0].episode
    chosen = chooser(learning.people.to(torch.float64))
    heads = torch.tensor([c[2] for c in chosen], dtype=torch.float64)
    with torch.no_grad():
        z = fb.stop_normalised_distance(truth, learning.people.to(torch.float64), heads).numpy()
    for i, (r, c) in enumerate(zip(rows, chosen, strict=False)):
        assert (r.head_x, r.head_y) == c[2] and (r.stop_x, r.stop_y) == c[0] and r.stop_yaw == c[1]
        assert r.observed() == tuple(float(v) for v in learning.people[i])
        assert r.answer == ("too_close" if z[i] < 2 else "too_far" if z[i] > 3 else "comfortable")
        assert r.reward is None and r.robot_state is None
    with pytest.raises(InvalidInputError):
        sf.episode(lambda people: chosen[:2])


def test_noise_free_reward_is_the_feedback_reward(learning, noise_free_feedback, plan_true):
    sf, r, cache = noise_free_feedback
    assert r == FeedbackReward(learning, cache_dir=cache)(TRUE_STATE).reward
    outcome = plan_true[0]  # planned here, not read from the cache
    assert r == pytest.approx(eq_4_4(outcome.interaction_degree, outcome.unacceptable_degree, outcome.dl), rel=1e-12)
    assert r > 1000  # the dL = 0 spike at the true means
    rows = list(sf.log)
    assert len(rows) == learning.people.shape[0] == sf.interactions
    assert all(row.reward == r and row.robot_state == TRUE_STATE for row in rows)
    assert [(row.stop_x, row.stop_y) for row in rows] == outcome.waypoints  # at the plan's approach poses
    assert sorted(row.person for row in rows) == sorted(f"person{i}" for i in range(learning.people.shape[0]))
    assert sf.bound == pytest.approx(learning.people.shape[0] / 1e-3)


def test_noisy_rewards_have_no_deterministic_needle(learning, noise_free_feedback, noisy_feedback):
    spike = noise_free_feedback[1]
    sf, rewards = noisy_feedback
    print(f"noise-free reward at the true means: {spike}; under the default noise: {rewards}, "
          f"median {statistics.median(rewards)}")
    assert rewards[0] != rewards[1]
    assert len(set(rewards)) > 1
    assert all(0.0 <= r <= sf.bound for r in rewards)
    assert statistics.median(rewards) < 0.1 * spike
    n = learning.people.shape[0]
    assert sf.interactions == 8 * n
    episodes = sf.log.episodes()
    assert len(episodes) == 8
    for ep, r in zip(episodes, rewards, strict=False):
        assert len(ep) == n and all(row.reward == r and row.robot_state == TRUE_STATE for row in ep)
    assert [ep[0].episode for ep in episodes] == sorted({ep[0].episode for ep in episodes})


def test_feedback_reward_plan_is_memoised_and_is_the_plan(noisy_feedback, plan_true, noise_free_feedback):
    sf, _ = noisy_feedback
    fr = sf.experimenter
    got = fr.plan(TRUE_STATE)
    assert fr.plan(TRUE_STATE) is got
    assert fr.known(TRUE_STATE)
    outcome, legs = got
    _same_outcome(outcome, plan_true[0])
    assert len(legs) == len(plan_true[1])
    for (p, h), (q, k) in zip(legs, plan_true[1], strict=False):
        assert np.array_equal(p, q) and np.array_equal(h, k)
    assert fr(TRUE_STATE).reward == eq_4_4(outcome.interaction_degree, outcome.unacceptable_degree, outcome.dl)
    assert fr(TRUE_STATE).reward == noise_free_feedback[1]
    assert sf.hidden_truth() is fr.truth


# ---------------------------------------------------------------------------------------------
# LogFeedback


def _row(episode, pid, answer="comfortable", reward=None, state=None, x=0.0):
    return Interaction(episode=episode, person=pid, x=x, y=0.0, vx=0.0, vy=0.0, heading=0.0, gender=0.0,
                       relationship=0.5, stop_x=x + 1.2, stop_y=0.0, stop_yaw=math.pi, head_x=x + 1.16, head_y=0.0,
                       answer=answer, reward=reward, robot_state=state)


def _recorded_log():
    return InteractionLog([
        _row(0, "a"), _row(0, "b", "too_far", x=3.0),
        _row(1, "a", "too_close"),
        _row(2, "a", reward=5.0, state=100), _row(2, "b", reward=5.0, state=100, x=3.0),
        _row(3, "a", reward=7.5, state=200),
        _row(4, "a", reward=2.25, state=100),
    ])


def _never(people):
    raise AssertionError("LogFeedback must not ask for stops")


def test_log_feedback_replays_episodes_in_order():
    log = _recorded_log()
    src = fb.LogFeedback(log)
    assert isinstance(src, fb.FeedbackSource)
    for ep in log.episodes():
        assert src.episode(_never) == ep
    assert src.interactions == len(log) and src.log == log
    with pytest.raises(InvalidInputError):
        src.episode(_never)


def test_log_feedback_rewards_per_state_in_order():
    src = fb.LogFeedback(_recorded_log())
    assert src.reward(100) == 5.0
    assert src.reward(200) == 7.5
    assert src.reward(100) == 2.25
    assert src.interactions == 4
    with pytest.raises(InvalidInputError):
        src.reward(100)  # both recorded episodes used
    with pytest.raises(InvalidInputError):
        src.reward(300)  # never recorded
    with pytest.raises(InvalidInputError):
        fb.LogFeedback(InteractionLog([_row(0, "a", state=5)])).reward(5)  # recorded without a reward


def _models_in(obj, skip, seen=None):
    """Every SocialModel or SocialFIS reachable from ``obj`` through vars(), containers, not ``skip``."""
    seen = set() if seen is None else seen
    if id(obj) in seen or obj is skip:
        return []
    seen.add(id(obj))
    found = [obj] if isinstance(obj, (SocialModel, tp.SocialFIS)) else []
    if isinstance(obj, dict):
        children = [*obj.keys(), *obj.values()]
    elif isinstance(obj, (list, tuple, set, frozenset)):
        children = list(obj)
    elif hasattr(obj, "__dict__") and not isinstance(obj, type):  # objects, modules (their _modules too)
        children = list(vars(obj).values())
    else:
        children = []
    for child in children:
        found += _models_in(child, skip, seen)
    return found


def test_log_feedback_holds_no_model_but_its_base(learning):
    src = fb.LogFeedback(_recorded_log(), scenario=learning)
    src.episode(_never)
    src.reward(100)
    assert isinstance(src.base, SocialModel)
    assert _models_in(src, skip=src.base) == []
    assert src.bound == pytest.approx(learning.people.shape[0] / 1e-3)
    # the walk does find a model where there is one
    live = fb.SimulatedFeedback(learning, fb.SimulatedPeople(noise=fb.NOISE_FREE))
    assert _models_in(live, skip=live.base) != []


# ---------------------------------------------------------------------------------------------
# fit_answers, search_means


def _nll(model, log, **kw):
    with torch.no_grad():
        z = fb.stop_normalised_distance(model, log.people(model.dtype), log.heads(model.dtype))
        return float(-fb.answer_log_likelihood(z, log.answer_codes(), **kw).mean())


def test_fit_answers_brings_the_model_closer_from_noise_free_answers(survey_log):
    """300 noise-free survey answers: the fit's likelihood beats the start's and the FIS moves toward
    the truth; it does not land on the true means (measured: (0.247, 0.351, 0.564), FIS-gap ratio
    0.39, with a higher likelihood there than at the truth: uniformly drawn stops pin the Str mean
    poorly), so the test asks for the gap ratio, not the means."""
    assert len(survey_log) == 300
    model = initial_model()
    start = _nll(model, survey_log)
    out = fb.fit_answers(model, survey_log)
    assert all(not p.requires_grad for p in model.parameters())
    assert out["steps"] == 200
    assert out["nll"] == pytest.approx(_nll(model, survey_log), rel=1e-9)
    assert out["nll"] < start
    ratio = fis_gap(model, truth_model()) / fis_gap(initial_model(), truth_model())
    assert ratio < 0.6, ratio


def test_fit_answers_refuses_an_empty_log_and_clears_requires_grad(survey_log):
    model = initial_model()
    with pytest.raises(InvalidInputError):
        fb.fit_answers(model, InteractionLog())
    with pytest.raises(InvalidInputError):
        fb.search_means(model, InteractionLog())
    before = model.fis.relationship_means.detach().clone()
    fb.fit_answers(model, survey_log[:40], steps=3, parameters="all")
    assert all(not p.requires_grad for p in model.parameters())
    assert not torch.equal(model.fis.relationship_means.detach(), before)  # it did fit
    assert bool(((model.fis.relationship_means >= 0) & (model.fis.relationship_means <= 1)).all())


def test_search_means_returns_the_grid_minimum(survey_log):
    log = survey_log[:100]
    model = initial_model()
    values = (0.0, 0.3, 0.5, 1.0)  # holds thesis-initial's means (0, 0.5, 1)
    before = model.fis.relationship_means.detach().clone()
    triple, nll = fb.search_means(model, log, values=values)
    assert torch.equal(model.fis.relationship_means.detach(), before)  # not changed
    assert len(triple) == 3 and all(v in values for v in triple)
    assert nll <= _nll(initial_model(), log) + 1e-12
    assert nll == pytest.approx(_nll(set_relationship_means(initial_model(), triple), log), rel=1e-9)


# ---------------------------------------------------------------------------------------------
# the population, the survey, the held-out map error


def test_draw_people_follows_the_population():
    rng = np.random.default_rng(21)
    people = fb.draw_people(600, rng, robot_xy=(4.0, -1.0))
    assert people.shape == (600, 7) and people.dtype == torch.float64
    assert set(people[:, 5].tolist()) == {0.0, 1.0}
    assert abs(float(people[:, 5].mean()) - 0.5) < five_sigma(0.5, 600)
    rel = people[:, 6]
    assert bool(((rel >= 0) & (rel <= 1)).all()) and float(rel.min()) < 0.05 and float(rel.max()) > 0.95
    assert bool((people[:, 2:4] == 0).all())  # standing
    d = torch.hypot(people[:, 0] - 4.0, people[:, 1] + 1.0)
    assert bool(((d >= 1.0) & (d <= 6.0)).all()) and float(d.min()) < 1.1 and float(d.max()) > 5.9
    assert bool(((people[:, 4] >= -math.pi) & (people[:, 4] <= math.pi)).all())
    assert fb.draw_people(0, rng).shape == (0, 7)


def test_survey_stops_answers_and_ids(survey_log):
    rows = list(survey_log)
    assert len(rows) == 300
    assert [r.person for r in rows[::10]] == [f"p{i + 1:04d}" for i in range(30)]
    truth = truth_model()
    with torch.no_grad():
        z = fb.stop_normalised_distance(truth, survey_log.people(), survey_log.heads()).numpy()
    for k, r in enumerate(rows):
        assert r.observed() == rows[k - k % 10].observed()  # the same person for their 10 trials
        d = math.hypot(r.head_x - r.x, r.head_y - r.y)
        assert 0.5 - 1e-9 <= d <= 3.5 + 1e-9
        bearing = math.remainder(math.atan2(r.head_y - r.y, r.head_x - r.x) - r.heading, 2 * math.pi)
        assert abs(bearing) <= FRONT_CONE + 1e-9
        assert math.remainder(math.atan2(r.y - r.head_y, r.x - r.head_x) - r.stop_yaw, 2 * math.pi) == \
            pytest.approx(0.0, abs=1e-9)
        assert math.hypot(r.stop_x - r.head_x, r.stop_y - r.head_y) == pytest.approx(0.038, abs=2e-3)
        assert r.answer == ("too_close" if z[k] < 2 else "too_far" if z[k] > 3 else "comfortable")
    again = fb.survey(fb.SimulatedPeople(noise=fb.NOISE_FREE), n_people=3, trials=2, seed=0)
    assert again == fb.survey(fb.SimulatedPeople(noise=fb.NOISE_FREE), n_people=3, trials=2, seed=0)
    assert again != fb.survey(fb.SimulatedPeople(noise=fb.NOISE_FREE), n_people=3, trials=2, seed=1)


def test_survey_makes_each_trial_an_episode(survey_log):
    """The docstring: each trial is an episode of its own; person i's are episodes i*trials ..."""
    episodes = survey_log.episodes()
    assert len(episodes) == 300 and all(len(ep) == 1 for ep in episodes)
    for i in range(30):
        assert {r.person for r in survey_log[i * 10:(i + 1) * 10]} == {f"p{i + 1:04d}"}
        assert [r.episode for r in survey_log[i * 10:(i + 1) * 10]] == list(range(i * 10, i * 10 + 10))


def test_held_out_map_error():
    truth = truth_model()
    assert fb.held_out_map_error(truth, truth_model()) == 0.0
    err = fb.held_out_map_error(initial_model(), truth, scenes=5)
    assert err > 0.0
    assert fb.held_out_map_error(initial_model(), truth, scenes=5) == err  # the same scenes
