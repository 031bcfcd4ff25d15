"""The tuning problem (thesis §4.1; decisions 8, 9, 13, 21): torchprox.feedback.tuning."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import torchprox as tp
from torchprox.feedback.tuning import (
    ACTIONS,
    GRID_VALUES,
    N_ACTIONS,
    N_ORDERED_STATES,
    N_STATES,
    ORDERED_STATES,
    STAY,
    FeedbackReward,
    check_state,
    fis_gap,
    grid_steps,
    is_ordered,
    means_of,
    order_means,
    set_relationship_means,
    state_of,
    step,
)
from torchprox.scenarios import visit_group


def test_state_grid_round_trips_and_counts():
    assert N_STATES == 1331 and N_ACTIONS == 27 and N_STATES * N_ACTIONS == 35937
    assert GRID_VALUES.tolist() == [round(0.1 * i, 1) for i in range(11)]
    for s in (0, 1, 120, 162, 665, 1330):
        assert state_of(means_of(s)) == s
    assert state_of((0.0, 0.5, 1.0)) == 5 * 11 + 10 and state_of(torch.tensor([0.1, 0.3, 0.8])) == 162
    assert ACTIONS[STAY].tolist() == [0, 0, 0]
    assert len({tuple(a) for a in ACTIONS.tolist()}) == 27


def test_steps_move_each_mean_stop_at_the_bounds_and_never_cross():
    s = state_of((0.3, 0.5, 0.7))  # every move from here keeps the order
    for a in range(N_ACTIONS):
        np.testing.assert_allclose(means_of(step(s, a)), [0.3, 0.5, 0.7] + 0.1 * ACTIONS[a], atol=1e-12)
    start = state_of((0.0, 0.5, 1.0))
    down_up_up = int(np.flatnonzero((ACTIONS == [-1, 1, 1]).all(1))[0])
    np.testing.assert_allclose(means_of(step(start, down_up_up)), [0.0, 0.6, 1.0])  # decision 13
    assert step(start, STAY) == start
    tied = state_of((0.5, 0.5, 0.5))
    fam_up = int(np.flatnonzero((ACTIONS == [1, 0, 0]).all(1))[0])
    assert step(tied, fam_up) == tied  # family past acquaintance: refused, the state stays (decision 21)
    np.testing.assert_allclose(means_of(step(tied, down_up_up)), [0.4, 0.6, 0.6])
    assert grid_steps(s, s) == 0 and grid_steps(s, state_of((0.1, 0.6, 0.7))) == 2
    assert all(grid_steps(s, step(s, a)) == int(np.abs(ACTIONS[a]).max()) for a in range(N_ACTIONS))
    crossed = state_of((0.9, 0.2, 0.1))  # the grid holds crossed states; no learner moves into one
    assert means_of(crossed)[0] > means_of(crossed)[2] and not is_ordered(crossed)
    assert len(ORDERED_STATES) == N_ORDERED_STATES == 286 and all(is_ordered(o) for o in ORDERED_STATES)
    assert sum(is_ordered(x) for x in range(N_STATES)) == 286


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(ORDERED_STATES), st.lists(st.integers(0, N_ACTIONS - 1), max_size=40))
def test_no_walk_from_an_ordered_state_reaches_a_crossed_one(start, actions):
    s = start
    for a in actions:
        s = step(s, a)
        assert is_ordered(s)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-2.0, 3.0), min_size=3, max_size=3))
def test_order_means_is_the_projection_onto_ordered_means_in_the_unit_interval(raw):
    out = order_means(raw)
    assert is_ordered(out) and 0.0 <= out[0] and out[2] <= 1.0
    np.testing.assert_allclose(order_means(out), out, atol=1e-12)  # idempotent
    # no ordered point of a fine grid of [0, 1]^3 is nearer (the projection is the nearest one)
    grid = np.array([p for p in itertools.product(np.linspace(0, 1, 21), repeat=3) if p[0] <= p[1] <= p[2]])
    best = np.linalg.norm(grid - np.asarray(raw), axis=1).min()
    assert np.linalg.norm(out - np.asarray(raw)) <= best + 1e-9


@pytest.mark.parametrize("bad", [(0.05, 0.3, 0.8), (0.1, 0.3), (-0.1, 0.3, 0.8), (0.1, 0.3, float("nan"))])
def test_off_grid_means_are_refused(bad):
    with pytest.raises(tp.InvalidInputError, match="means"):
        state_of(bad)


def test_bad_states_and_actions_are_refused():
    for bad in (-1, 1331, 1.0, True, None):
        with pytest.raises(tp.InvalidInputError, match=r"state must be an int in \[0, 1331\)"):
            means_of(bad)
        with pytest.raises(tp.InvalidInputError, match="state"):
            check_state(bad)
    assert check_state(np.int64(1330)) == 1330 and type(check_state(np.int16(7))) is int
    with pytest.raises(tp.InvalidInputError, match="action"):
        step(0, 27)


def test_set_relationship_means_copies():
    m = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    out = set_relationship_means(m, (0.1, 0.3, 0.8))
    truth = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    torch.testing.assert_close(out.fis.relationship_means, truth.fis.relationship_means)
    torch.testing.assert_close(m.fis.relationship_means, torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64))
    for (k, a), (_, b) in zip(out.state_dict().items(), truth.state_dict().items(), strict=False):
        torch.testing.assert_close(a, b, msg=k)


@pytest.fixture(scope="module")
def small():
    """A 2-person visit task: cheap enough to evaluate a handful of states."""
    return FeedbackReward(visit_group(2, "inward"))


def test_reward_is_largest_at_the_truth_among_its_neighbours(small):
    truth = state_of((0.1, 0.3, 0.8))
    at = small(truth)
    assert at.success and at.dl == 0.0 and at.unacceptable_degree == 0.0 and at.social_map_error == 0.0
    assert at.reward == pytest.approx(at.interaction_degree / 1e-3)
    for a in (0, 4, 22, 26):  # a few neighbours: every mean off by one step, or two of them
        other = small(step(truth, a))
        assert other.reward < at.reward and other.dl != 0.0 and other.social_map_error > 0.0


def test_memo_and_cache_file(tmp_path):
    scenario = visit_group(2, "inward")
    fr = FeedbackReward(scenario, cache_dir=tmp_path)
    assert fr.cache_path.parent == tmp_path and not fr.cache_path.exists()
    rec = fr(162)
    assert fr.known(162) and len(fr) == 1 and fr(162) is rec
    fr.save()
    again = FeedbackReward(scenario, cache_dir=tmp_path)
    assert len(again) == 1 and again(162) == rec
    # another problem (other weights) has another file
    other = FeedbackReward(scenario, k3=2.0, cache_dir=tmp_path)
    assert other.cache_path != fr.cache_path and len(other) == 0
    doc = json.loads(fr.cache_path.read_text())
    assert doc["fingerprint"] == fr.fingerprint and set(doc["records"]) == {"162"}
    # two runs of the same problem add to each other's records instead of overwriting them
    a, b = FeedbackReward(scenario, cache_dir=tmp_path), FeedbackReward(scenario, cache_dir=tmp_path)
    a(100)
    b(200)
    a.save()
    b.save()
    merged = FeedbackReward(scenario, cache_dir=tmp_path)
    assert {162, 100, 200} <= set(merged._records) and merged(100) == a(100)
    # a different model spec (not only different parameters) is a different problem
    coarse = FeedbackReward(scenario, truth=tp.SocialModel.from_preset("thesis-truth", resolution=50,
                                                                      dtype=torch.float64), cache_dir=tmp_path)
    assert coarse.fingerprint != fr.fingerprint
    with pytest.raises(tp.InvalidInputError, match="save_every"):
        fr.precompute([1], save_every=0)
    fr.cache_path.write_text(fr.cache_path.read_text()[:50])  # truncated (tests/test_reward_cache.py: the rest)
    with pytest.raises(tp.FileFormatError, match="not a complete JSON document.*delete the file"):
        FeedbackReward(scenario, cache_dir=tmp_path)


def test_precompute_in_worker_processes_matches_in_process(tmp_path):
    scenario = visit_group(2, "inward")
    here = FeedbackReward(scenario)
    there = FeedbackReward(scenario, cache_dir=tmp_path)
    seen = []
    there.precompute([160, 161, 162, 163], workers=2, progress=lambda d, n: seen.append((d, n)))
    assert seen[-1] == (4, 4) and there.cache_path.exists()
    for s in (160, 161, 162, 163):
        assert there(s) == here(s)


def test_reward_arguments_are_checked():
    with pytest.raises(tp.InvalidInputError, match="planner"):
        FeedbackReward(visit_group(2), planner="astar")
    with pytest.raises(tp.InvalidInputError, match="'visit' or 'approach'"):
        FeedbackReward(tp.scenarios.builtin_scenario("cross-room"))
    with pytest.raises(tp.InvalidInputError, match="k2"):
        FeedbackReward(visit_group(2), k2=-1.0)
    with pytest.raises(tp.InvalidInputError, match="workers"):
        FeedbackReward(visit_group(2)).precompute([0], workers=0)


def test_greedy_rollout_stops_at_stay_or_a_repeat():
    q = np.zeros((N_STATES, N_ACTIONS))
    up = int(np.flatnonzero((ACTIONS == [1, 0, 0]).all(1))[0])
    q[:, up] = 1.0
    q[state_of((0.3, 0.5, 1.0)), STAY] = 2.0
    from trainers.learners.base import greedy_rollout

    states = greedy_rollout(q, state_of((0.0, 0.5, 1.0)))
    assert [means_of(s)[0] for s in states] == pytest.approx([0.0, 0.1, 0.2, 0.3])
    q[:, STAY] = -1.0  # pushing Fam up past Acq is refused (decision 21): the state repeats
    assert [means_of(s)[0] for s in greedy_rollout(q, state_of((0.3, 0.8, 1.0)))] == pytest.approx(
        [0.3, 0.4, 0.5, 0.6, 0.7, 0.8])
    assert len(greedy_rollout(q, state_of((0.0, 1.0, 1.0)), max_steps=4)) == 5
    with pytest.raises(tp.InvalidInputError, match="q_values"):
        greedy_rollout(np.zeros((3, 3)), 0)


DATA = __import__("pathlib").Path(__file__).parent / "data"


def test_reward_landscape_peaks_at_the_true_means():
    """By design: the reward at all 1,331 states of the default learning scenario has its maximum at
    the true means (0.1, 0.3, 0.8) or one grid step from them. The table is the reward cache
    written by ``experiments/reward_landscape.py --cache-dir tests/data`` (5 min on 2 cores);
    three states recomputed here check that it still matches the code."""
    fr = FeedbackReward(cache_dir=DATA)
    assert len(fr) == N_STATES, (f"{fr.cache_path} is missing or stale (the problem's fingerprint changed): "
                                 "regenerate it with experiments/reward_landscape.py --cache-dir tests/data")
    table = np.array([fr(s).reward for s in range(N_STATES)])
    best = int(np.argmax(table))
    truth = state_of((0.1, 0.3, 0.8))
    assert np.abs(means_of(best) - means_of(truth)).max() <= 0.1 + 1e-9
    assert best == truth and table[truth] > 2 * np.sort(table)[-2]
    fresh = FeedbackReward()
    for s in (truth, state_of((0.0, 0.5, 1.0)), 1000):
        assert fresh(s) == fr(s), s


def test_feedback_surrogate_gradient_matches_finite_differences():
    """gradcheck by hand (the surrogate reads the model's parameters, not a function argument):
    float64 central differences of feedback_surrogate against autograd, w.r.t. the three means."""
    from torchprox.feedback.tuning import approach_errors
    from torchprox.scenarios import builtin_scenario
    from trainers.learners.oracle import feedback_surrogate

    s = builtin_scenario("learning")
    truth = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    model = set_relationship_means(tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64), (0.05, 0.45, 0.9))
    means = [model.fis.inputs["relationship"][t].mean for t in ("Fam", "Acq", "Str")]
    loss = feedback_surrogate(model, truth, s)
    grads = torch.autograd.grad(loss, means)
    h = 1e-6
    for p, g in zip(means, grads, strict=False):
        with torch.no_grad():
            p += h
            up = float(feedback_surrogate(model, truth, s))
            p -= 2 * h
            down = float(feedback_surrogate(model, truth, s))
            p += h
        assert float(g) == pytest.approx((up - down) / (2 * h), rel=1e-5, abs=1e-9)
    assert any(abs(float(g)) > 1e-3 for g in grads)
    # zero exactly at the truth: every approach pose at the true 2.5 spreads
    at_truth = set_relationship_means(model, (0.1, 0.3, 0.8))
    assert float(feedback_surrogate(at_truth, truth, s).detach()) == pytest.approx(0.0, abs=1e-24)
    errs = approach_errors(model, truth, s.people, torch.tensor(s.start))
    assert errs.shape == (len(s.people),) and torch.isfinite(errs).all()


def test_fis_gap_measures_the_whole_input_space():
    truth = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    init = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    assert fis_gap(truth, truth) == 0.0
    gap = fis_gap(init, truth)
    assert gap == fis_gap(init, truth)  # the same inputs on every call
    assert fis_gap(init, truth, seed=7) != gap  # another seed, other inputs
    assert 0.05 < gap < 0.1  # docs/learning.md §5: 0.0763 m
    # the gap is over random inputs, not one scenario: moving only the familiar mean changes it
    assert fis_gap(set_relationship_means(init, (0.1, 0.5, 1.0)), truth) < gap
    float32 = tp.SocialModel.from_preset("thesis-initial")
    assert fis_gap(float32, truth, samples=1000) == pytest.approx(fis_gap(init, truth, samples=1000), abs=1e-5)
    for kwargs, match in (({"samples": 0}, "samples"), ({"max_distance": float("nan")}, "max_distance"),
                          ({"max_distance": True}, "max_distance"), ({"seed": None}, "seed"), ({"seed": -1}, "seed")):
        with pytest.raises(tp.InvalidInputError, match=match):
            fis_gap(init, truth, **kwargs)
    with pytest.raises(tp.InvalidInputError, match="truth must be a SocialModel"):
        fis_gap(init, None)
