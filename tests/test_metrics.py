"""Social-navigation measures (torchprox.metrics): known answers, consistency with the model."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.errors import InvalidInputError
from torchprox.metrics import (
    PERSON_RADIUS,
    PRIVATE_THRESHOLD,
    ROBOT_RADIUS,
    evaluate_path,
    interaction_degree,
    min_centre_distance,
    normalised_distance,
    path_length_difference,
    reward,
    social_map_error,
    unacceptable_degree,
    zone_fraction,
)
from torchprox.social import INTERACTION_THRESHOLD, threshold_radius


@pytest.fixture(scope="module")
def truth() -> tp.SocialModel:
    return tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64)


def _person(x=0.0, y=0.0, vx=0.0, vy=0.0, heading=0.0, gender=0.0, rel=0.5) -> np.ndarray:
    return np.array([[x, y, vx, vy, heading, gender, rel]])


ROBOT = (-6.0, 0.0)  # 6 m away: "Far" perception range


def _spreads(model, people, robot=ROBOT):
    with torch.no_grad():
        t = model.person_terms(torch.as_tensor(people), torch.as_tensor(robot, dtype=torch.float64))
        return t.sigma_s[0].item(), t.sigma_front[0].item(), model.sigma_f0.item()


def _lateral_pass(d: float, half: float = 5.0) -> np.ndarray:
    """Straight path along x at lateral offset d from a person at the origin facing +x."""
    return np.array([[-half, d], [half, d]])


def _ud_lateral(a: float, sigma: float) -> float:
    """integral over x of max(0, 2 - sqrt(x^2/sigma^2 + a^2)) dx (a = lateral offset / sigma_s)."""
    if a >= 2:
        return 0.0
    u = math.sqrt(4 - a * a)
    return sigma * (2 * u - (a * a * math.asinh(u / a) if a > 0 else 0.0))


def test_thresholds():
    assert threshold_radius(PRIVATE_THRESHOLD) == pytest.approx(2.0)
    assert threshold_radius(INTERACTION_THRESHOLD) == pytest.approx(3.0)
    assert PRIVATE_THRESHOLD == tp.PRIVATE_THRESHOLD


def test_normalised_distance_matches_model(truth):
    """A exp(-r_i^2 / 2), summed over people, is the model's cost (r from the same terms)."""
    rng = np.random.default_rng(0)
    people = np.column_stack([rng.uniform(0, 5, (4, 2)), rng.uniform(-0.5, 0.5, (4, 2)), rng.uniform(-3, 3, 4),
                              rng.random(4), rng.random(4)])
    pts = rng.uniform(-1, 6, (200, 2))
    r = normalised_distance(pts, people, (0.5, 0.5), truth)
    assert r.shape == (200, 4)
    ref = truth(torch.as_tensor(people), torch.as_tensor(pts), torch.tensor([0.5, 0.5], dtype=torch.float64))
    amp = truth.amplitude.item()
    np.testing.assert_allclose((amp * np.exp(-r**2 / 2)).sum(1), ref.detach().numpy(), rtol=1e-10, atol=1e-300)
    # one person at a time too (the per-person cost f_i)
    for i in range(4):
        fi = truth(torch.as_tensor(people[i:i + 1]), torch.as_tensor(pts),
                   torch.tensor([0.5, 0.5], dtype=torch.float64))
        np.testing.assert_allclose(amp * np.exp(-r[:, i] ** 2 / 2), fi.detach().numpy(), rtol=1e-10)


@pytest.mark.parametrize("k", [0.5, 1.5, 2.0, 2.5, 2.9, 3.5])
def test_lateral_pass_known_answers(truth, k):
    """Passing a standing person laterally at d = k * sigma_s: r_min = k, ID = clip(3 - k, 0, 1),
    UD = the analytic integral (zero outside B_p)."""
    people = _person()
    sigma_s, sigma_f, sigma_b = _spreads(truth, people)
    assert sigma_f == pytest.approx(sigma_b)  # standing
    path = _lateral_pass(k * sigma_s)
    m = evaluate_path(path, people, ROBOT, truth)
    assert m.min_normalised_distances[0] == pytest.approx(k, rel=1e-12)
    assert m.interaction_degree == pytest.approx(min(1.0, max(0.0, 3.0 - k)), abs=1e-12)
    assert interaction_degree(path, people, ROBOT, truth) == pytest.approx(m.interaction_degree)
    expected = _ud_lateral(k, sigma_b)
    assert m.unacceptable_degree == pytest.approx(expected, rel=1e-4, abs=1e-12)
    assert unacceptable_degree(path, people, ROBOT, truth) == pytest.approx(m.unacceptable_degree)
    if k >= 2:
        assert m.unacceptable_degree == 0.0 and m.intrusion_lengths_m[0] == 0.0
    else:
        assert m.unacceptable_degree > 0
        assert m.intrusion_lengths_m[0] == pytest.approx(2 * sigma_b * math.sqrt(4 - k * k), abs=0.011)
    assert m.length_m == pytest.approx(10.0)
    assert m.min_centre_distance_m == pytest.approx(k * sigma_s)
    assert m.min_distance_m == pytest.approx(k * sigma_s - PERSON_RADIUS - ROBOT_RADIUS)


def test_walking_person_front_and_back_spreads(truth):
    """A walking person's front spread is larger: the pass across the lateral axis integrates
    half with sigma_front and half with sigma_f0."""
    people = _person(vx=1.0)
    sigma_s, sigma_f, sigma_b = _spreads(truth, people)
    assert sigma_f > sigma_b
    m = evaluate_path(_lateral_pass(sigma_s), people, ROBOT, truth)
    expected = 0.5 * (_ud_lateral(1.0, sigma_f) + _ud_lateral(1.0, sigma_b))
    assert m.unacceptable_degree == pytest.approx(expected, rel=1e-4)


def test_ud_grows_with_depth_and_length(truth):
    people = _person()
    sigma_s, *_ = _spreads(truth, people)
    uds = [unacceptable_degree(_lateral_pass(k * sigma_s), people, ROBOT, truth) for k in (1.8, 1.2, 0.6, 0.0)]
    assert all(b > a for a, b in itertools.pairwise(uds))
    # a path that walks along inside the private area for longer
    inside = 0.5 * sigma_s
    short = np.array([[-0.1, inside], [0.1, inside]])
    long = np.array([[-0.3, inside], [0.3, inside]])
    assert unacceptable_degree(long, people, ROBOT, truth) > unacceptable_degree(short, people, ROBOT, truth) > 0
    # stopping at the lateral axis is half of the full symmetric pass
    half = np.array([[-5.0, inside], [0.0, inside]])
    full = unacceptable_degree(_lateral_pass(inside), people, ROBOT, truth)
    assert unacceptable_degree(half, people, ROBOT, truth) == pytest.approx(full / 2, rel=1e-6)


def test_far_path_scores_zero(truth):
    people = np.concatenate([_person(), _person(x=1.0, y=1.0, heading=2.0, gender=1.0, rel=0.9)])
    path = np.array([[-10.0, 20.0], [10.0, 20.0], [10.0, 30.0]])
    m = evaluate_path(path, people, ROBOT, truth)
    assert m.interaction_degree == 0.0 and m.unacceptable_degree == 0.0
    assert m.intimate_fraction == 0.0 and m.personal_fraction == 0.0 and m.social_fraction == 0.0
    assert m.space_compliance == 0.0
    assert m.interaction_degrees.shape == (2,) and m.unacceptable_degrees.shape == (2,)


def test_exact_min_matches_dense_sampling(truth):
    rng = np.random.default_rng(3)
    people = np.column_stack([rng.uniform(0, 4, (3, 2)), rng.uniform(-1, 1, (3, 2)), rng.uniform(-3, 3, 3),
                              rng.random(3), rng.random(3)])
    path = rng.uniform(-1, 5, (6, 2))
    m = evaluate_path(path, people, (0.0, 0.0), truth)
    t = np.linspace(0, 1, 20001)[:, None]
    dense = np.concatenate([a + t * (b - a) for a, b in itertools.pairwise(path)])
    r = normalised_distance(dense, people, (0.0, 0.0), truth).min(0)
    assert (m.min_normalised_distances <= r + 1e-12).all()
    np.testing.assert_allclose(m.min_normalised_distances, r, atol=1e-3)
    d = np.linalg.norm(dense[:, None] - people[None, :, :2], axis=-1).min(0)
    np.testing.assert_allclose(m.min_centre_distances, d, atol=1e-3)
    assert (m.min_centre_distances <= d + 1e-12).all()


def test_perception_range_from_robot_start(truth):
    """Decision 14: the spread (so r and ID) depends on where the robot was when the plan began."""
    people = _person(gender=1.0, rel=0.6)
    near, far = (1.0, 0.0), (-6.0, 0.0)
    s_near, _, _ = _spreads(truth, people, near)
    s_far, _, _ = _spreads(truth, people, far)
    assert s_near != pytest.approx(s_far)
    path = _lateral_pass(0.8)
    for robot, s in ((near, s_near), (far, s_far)):
        assert evaluate_path(path, people, robot, truth).min_normalised_distances[0] == pytest.approx(0.8 / s)


def test_band_fractions_hand_computed(truth):
    """HuNavSim's bands by the nearest person: intimate < 0.45 m, personal 0.45-1.2 m, social 1.2-3.6 m."""
    people = _person()
    path = np.array([[-2.0, 0.3], [2.0, 0.3]])
    m = evaluate_path(path, people, ROBOT, truth)
    chord = {r: 2 * math.sqrt(r**2 - 0.09) for r in (0.45, 0.5, 1.2)}
    assert m.intimate_fraction == pytest.approx(chord[0.45] / 4.0)
    assert m.personal_fraction == pytest.approx((chord[1.2] - chord[0.45]) / 4.0)
    assert m.social_fraction == pytest.approx((4.0 - chord[1.2]) / 4.0)  # the whole path is within 3.6 m
    assert m.space_compliance == pytest.approx(chord[0.5] / 4.0)
    # two people whose intimate zones overlap: the union counts once
    two = np.concatenate([_person(), _person(x=0.5)])
    path = np.array([[-2.0, 0.0], [0.0, 0.0], [2.5, 0.0]])
    m = evaluate_path(path, two, ROBOT, truth)
    assert m.intimate_fraction == pytest.approx(1.4 / 4.5)  # -0.45 .. 0.95
    np.testing.assert_allclose(m.intimate_fractions, [0.9 / 4.5, 0.9 / 4.5])
    assert m.personal_fraction == pytest.approx((2.9 - 1.4) / 4.5)  # -1.2 .. 1.7, less the intimate part
    assert m.social_fraction == pytest.approx((4.5 - 2.9) / 4.5)
    assert m.intimate_fraction + m.personal_fraction + m.social_fraction == pytest.approx(1.0)
    assert zone_fraction(path, two, 0.45) == pytest.approx(m.intimate_fraction)
    assert zone_fraction(path, two[:, :2], 10.0) == pytest.approx(1.0)
    # a zero-length path counts whether its point is inside
    assert zone_fraction(np.array([[0.2, 0.0]]), two, 0.45) == 1.0
    assert zone_fraction(np.array([[3.0, 0.0]]), two, 0.45) == 0.0


def test_body_clearance_is_exact_for_the_swept_rectangle():
    from torchprox.metrics import body_clearance
    from torchprox.robot import Footprint

    fp = Footprint(-0.2, 0.3, -0.25, 0.25, 1.0)
    # driving along +x past a person 1 m to the left: the rectangle's left side is 0.75 m from them
    assert body_clearance([[0.0, 0.0], [4.0, 0.0]], [[2.0, 1.0]], fp) == pytest.approx(0.75)
    # a person ahead of the goal: the front edge stops 0.3 m past the end point
    assert body_clearance([[0.0, 0.0], [4.0, 0.0]], [[5.0, 0.0]], fp) == pytest.approx(0.7)
    # ... and behind the start: the rear edge 0.2 m back
    assert body_clearance([[0.0, 0.0], [4.0, 0.0]], [[-1.0, 0.0]], fp) == pytest.approx(0.8)
    # a person under the footprint: 0
    assert body_clearance([[0.0, 0.0], [4.0, 0.0]], [[1.0, 0.1]], fp) == 0.0
    # heading along each segment: the same person, a path going up past them on the right
    assert body_clearance([[1.0, -2.0], [1.0, 2.0]], [[0.0, 0.0]], fp) == pytest.approx(0.75)
    # brute force: the rectangle's corners and edges sampled along a random path
    rng = np.random.default_rng(0)
    path, people = rng.uniform(0, 5, (5, 2)), rng.uniform(0, 5, (4, 2))
    best = math.inf
    for a, b in itertools.pairwise(path):
        h = math.atan2(b[1] - a[1], b[0] - a[0])
        rot = np.array([[math.cos(h), -math.sin(h)], [math.sin(h), math.cos(h)]])
        gx, gy = np.meshgrid(np.linspace(-0.2, 0.3, 51), np.linspace(-0.25, 0.25, 51))
        body = np.stack([gx.ravel(), gy.ravel()], 1) @ rot.T
        for t in np.linspace(0, 1, 401):
            pts = a + t * (b - a) + body
            best = min(best, np.linalg.norm(pts[:, None] - people[None], axis=-1).min())
    got = body_clearance(path, people, fp)
    assert got <= best + 1e-9 and got == pytest.approx(best, abs=0.02)
    assert body_clearance([[0.0, 0.0], [1.0, 0.0]], np.zeros((0, 2)), fp) == math.inf
    with pytest.raises(tp.InvalidInputError, match="footprint"):
        body_clearance([[0.0, 0.0], [1.0, 0.0]], [[0.0, 1.0]], (0.3, -0.2, -0.25, 0.25))


def test_heading_change_and_spl():
    from torchprox.metrics import heading_change, spl

    assert heading_change([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]) == 0.0
    assert heading_change([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]]) == pytest.approx(math.pi / 2)
    assert heading_change([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]) == pytest.approx(math.pi)
    # turning left then right: absolute values add; across the +-pi seam the wrap takes the short way
    assert heading_change([[0, 0], [1, 0], [2, 1], [3, 1]]) == pytest.approx(math.pi / 2)
    assert heading_change([[0, 0], [-1, 0.1], [-2, -0.1]]) == pytest.approx(
        abs(math.remainder(math.atan2(-0.2, -1) - math.atan2(0.1, -1), 2 * math.pi)))
    assert spl(True, 10.0, 8.0) == pytest.approx(0.8) and spl(True, 7.9, 8.0) == 1.0
    assert spl(False, 10.0, 8.0) == 0.0 and math.isnan(spl(True, 10.0, math.inf))
    with pytest.raises(tp.InvalidInputError, match="length_m"):
        spl(True, -1.0, 8.0)


def test_min_distance(truth):
    people = np.concatenate([_person(x=0.0, y=0.0), _person(x=3.0, y=-2.0)])
    path = np.array([[-1.0, 1.0], [1.0, 1.0], [3.0, 0.0]])
    assert min_centre_distance(path, people) == pytest.approx(1.0)
    m = evaluate_path(path, people, ROBOT, truth, person_radius=0.3, robot_radius=0.2)
    np.testing.assert_allclose(m.min_centre_distances, [1.0, 2.0])
    assert m.min_distance_m == pytest.approx(0.5)
    # projection onto the middle of a segment, not only vertices
    assert min_centre_distance(np.array([[-1.0, 0.5], [1.0, 0.5]]), people[:, :2]) == pytest.approx(0.5)


def test_single_point_and_no_people(truth):
    m = evaluate_path(np.array([[0.0, 0.0]]), _person(), ROBOT, truth)
    assert m.length_m == 0.0 and m.unacceptable_degree == 0.0 and m.interaction_degree == 1.0
    assert m.intimate_fraction == 1.0
    m = evaluate_path(torch.tensor([[0.0, 0.0], [1.0, 0.0]]), np.zeros((0, 7)), ROBOT, truth)
    assert m.interaction_degree == 0.0 and m.unacceptable_degree == 0.0
    assert m.min_centre_distance_m == math.inf and m.personal_fraction == 0.0


def test_per_person_thresholds(truth):
    """The approach experiment's people with their own boundaries: (N,) thresholds."""
    two = np.concatenate([_person(), _person(x=20.0)])
    sigma_s, *_ = _spreads(truth, two[:1])
    path = _lateral_pass(2.5 * sigma_s)
    tau_p = np.array([math.exp(-0.5 * 2.6**2), PRIVATE_THRESHOLD])  # person 0: B_p at 2.6 spreads
    tau_i = np.array([math.exp(-0.5 * 4.0**2), INTERACTION_THRESHOLD])
    m = evaluate_path(path, two, ROBOT, truth, private_threshold=tau_p, interaction_threshold=tau_i)
    assert m.interaction_degrees[0] == pytest.approx(1.0)
    assert m.unacceptable_degrees[0] > 0
    assert evaluate_path(path, two, ROBOT, truth).interaction_degrees[0] == pytest.approx(0.5)


def test_torch_inputs(truth):
    people = _person()
    path = _lateral_pass(0.3)
    a = evaluate_path(path, people, ROBOT, truth)
    b = evaluate_path(torch.as_tensor(path, dtype=torch.float32), torch.as_tensor(people), torch.tensor(ROBOT),
                      tp.SocialModel.from_preset("thesis-truth"))
    assert b.unacceptable_degree == pytest.approx(a.unacceptable_degree, rel=1e-5)
    assert isinstance(b.unacceptable_degree, float) and isinstance(b.interaction_degrees, np.ndarray)
    c = evaluate_path(path, tp.People.from_tensor(torch.as_tensor(people)), ROBOT, truth)
    assert c.unacceptable_degree == a.unacceptable_degree


def test_social_map_error():
    rng = np.random.default_rng(0)
    t = rng.random((16, 20))
    assert social_map_error(t, t.copy()) == 0.0
    e = t.copy()
    e[:8] += 0.1
    assert social_map_error(torch.as_tensor(e), t) == pytest.approx(0.01 / 2)
    mask = np.zeros((16, 20), dtype=bool)
    mask[:8] = True
    assert social_map_error(e, t, mask=mask) == pytest.approx(0.01)
    lethal = t.copy()
    lethal[0, 0] = np.inf
    with pytest.raises(InvalidInputError, match="infinite"):
        social_map_error(lethal, t)
    assert social_map_error(lethal, t, mask=np.isfinite(lethal)) == 0.0


def test_reward_and_dl():
    assert path_length_difference(12.5, 10.0) == pytest.approx(2.5)
    assert path_length_difference(9.0, 10.0) == pytest.approx(-1.0)
    assert path_length_difference(math.inf, 10.0) == math.inf
    assert reward(2.0, 0.5, -0.3) == pytest.approx(2.0 / (0.5 + 0.3 + 1e-3))
    assert reward(2.0, 0.0, 0.0) == pytest.approx(2000.0)
    assert reward(3.0, 0.5, 0.2, k1=2.0, k2=3.0, k3=0.5, eps=0.01) == pytest.approx(6.0 / (1.5 + 0.1 + 0.01))
    assert reward(3.0, math.inf, 0.2) == 0.0
    assert reward(3.0, math.inf, 0.2, k2=0.0) == pytest.approx(3.0 / (0.2 + 1e-3))


@pytest.mark.parametrize(
    "call",
    [
        lambda m: evaluate_path(np.zeros((3, 3)), _person(), ROBOT, m),
        lambda m: evaluate_path(np.zeros((0, 2)), _person(), ROBOT, m),
        lambda m: evaluate_path(np.array([[0.0, np.nan]]), _person(), ROBOT, m),
        lambda m: evaluate_path(np.zeros((2, 2)), np.zeros((1, 6)), ROBOT, m),
        lambda m: evaluate_path(np.zeros((2, 2)), _person(gender=2.0), ROBOT, m),
        lambda m: evaluate_path(np.zeros((2, 2)), _person(), (0.0,), m),
        lambda m: evaluate_path(np.zeros((2, 2)), _person(), ROBOT, "truth"),
        lambda m: evaluate_path(np.zeros((2, 2)), _person(), ROBOT, m, step=0.0),
        lambda m: evaluate_path(np.zeros((2, 2)), _person(), ROBOT, m, person_radius=-0.1),
        lambda m: evaluate_path(np.zeros((2, 2)), _person(), ROBOT, m, private_threshold=INTERACTION_THRESHOLD,
                                interaction_threshold=PRIVATE_THRESHOLD),
        lambda m: evaluate_path(np.zeros((2, 2)), _person(), ROBOT, m, private_threshold=1.5),
        lambda m: evaluate_path(np.zeros((2, 2)), _person(), ROBOT, m, private_threshold=np.ones(3) * 0.1),
        lambda m: normalised_distance(np.zeros(2), _person(), ROBOT, m),
        lambda m: zone_fraction(np.zeros((2, 2)), _person(), 0.0),
        lambda m: min_centre_distance(np.zeros((2, 2)), np.zeros((2, 3))),
        lambda m: social_map_error(np.zeros((3, 3)), np.zeros((3, 4))),
        lambda m: social_map_error(np.zeros(3), np.zeros(3)),
        lambda m: social_map_error(np.zeros((3, 3)), np.zeros((3, 3)), mask=np.zeros((3, 3))),
        lambda m: reward(-1.0, 0.0, 0.0),
        lambda m: reward(1.0, -1.0, 0.0),
        lambda m: reward(1.0, 0.0, math.nan),
        lambda m: reward(1.0, 0.0, 0.0, eps=0.0),
        lambda m: reward(1.0, 0.0, 0.0, k1=-1.0),
        lambda m: path_length_difference(-1.0, 2.0),
        lambda m: path_length_difference(1.0, math.inf),
        lambda m: threshold_radius(0.0),
    ],
)
def test_bad_inputs(truth, call):
    with pytest.raises(InvalidInputError):
        call(truth)
