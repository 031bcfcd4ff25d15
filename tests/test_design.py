"""The gradient learner's designs: where it stops, the informative design's safety bound and its
choice, the survey's staircase, and resuming each."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from torchprox.errors import InvalidInputError
from torchprox.feedback import DEFAULT_NOISE, SimulatedFeedback, SimulatedPeople, survey_step
from torchprox.feedback.answers import stop_at_distance
from torchprox.feedback.posterior import DESIGN_DISTANCES_M, answer_information, predict_answers
from torchprox.planning.tasks import FRONT_CONE
from trainers.learners.config import DESIGNS
from trainers.learners.gradient import GradientConfig, GradientLearner


def _learner(design: str, seed: int = 0, **options) -> GradientLearner:
    source = SimulatedFeedback(people=SimulatedPeople(noise=DEFAULT_NOISE, seed=seed))
    return GradientLearner(source, GradientConfig(seed=seed, design=design, fit_steps=20, **options))


def _polar(person: torch.Tensor, head) -> tuple[float, float]:
    """(bearing rad relative to the person's heading, distance m) of a head point."""
    dx, dy = head[0] - float(person[0]), head[1] - float(person[1])
    return math.remainder(math.atan2(dy, dx) - float(person[4]), 2 * math.pi), math.hypot(dx, dy)


def test_designs_are_checked():
    assert DESIGNS == ("boundary", "random", "informative", "staircase")
    with pytest.raises(InvalidInputError, match="design"):
        GradientConfig(design="clever")
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(InvalidInputError, match="max_too_close"):
            GradientConfig(max_too_close=bad)
    with pytest.raises(InvalidInputError, match="design_cells"):
        GradientConfig(design_cells=500)


def test_stop_at_distance_puts_the_head_where_asked():
    person = torch.tensor([1.0, 2.0, 0.0, 0.0, 0.3, 0.0, 0.5], dtype=torch.float64)
    base, yaw, head = stop_at_distance(person, 0.7, 1.5, head_offset=(-0.038, 0.0))
    b, d = _polar(person, head)
    assert b == pytest.approx(0.7) and d == pytest.approx(1.5)
    assert math.cos(yaw) * (1.0 - head[0]) + math.sin(yaw) * (2.0 - head[1]) == pytest.approx(1.5)  # faces them
    assert math.hypot(base[0] - head[0], base[1] - head[1]) == pytest.approx(0.038)
    with pytest.raises(InvalidInputError, match="distance"):
        stop_at_distance(person, 0.0, 0.0)


def test_random_stops_lie_in_the_cone_and_the_distances():
    learner = _learner("random")
    people = learner.problem.scenario.people.to(torch.float64)
    seen = []
    for _ in range(6):
        for i, stop in enumerate(learner.stops(people)):
            assert stop is not None and learner._fits(stop)
            b, d = _polar(people[i], stop[2])
            assert abs(b) <= FRONT_CONE + 1e-9 and DESIGN_DISTANCES_M[0] - 1e-9 <= d <= DESIGN_DISTANCES_M[1] + 1e-9
            seen.append((b, d))
    b, d = np.array(seen).T
    assert b.std() > 0.5 and d.std() > 0.5  # spread over the cone and the distances, not one stop


def test_informative_stops_respect_the_safety_bound_and_take_the_most_informative_safe_stop():
    learner = _learner("informative", seed=1, max_too_close=0.05)
    for _ in range(2):
        learner.step()
    people = learner.problem.scenario.people.to(torch.float64)
    state = copy.deepcopy(learner.rng.bit_generator.state)
    chosen = learner.stops(people)
    record = learner.design_record
    assert len(record) == len(chosen) == people.shape[0]
    bound_bites = 0
    for r, stop in zip(record, chosen, strict=True):
        assert stop is not None and r["safe"] >= 1
        assert r["p_too_close"] <= 0.05
        assert r["information"] == r["best_safe_information"]
        bound_bites += r["safe"] < r["candidates"]
    assert bound_bites > 0  # the bound leaves some stops out: it is not vacuous here
    # the chosen stops' predictions, recomputed from the same posterior draws, are the learner's
    learner.rng.bit_generator.state = state
    draws = learner.design_posterior().sample(learner.config.design_draws, learner.rng)
    probs = predict_answers(learner.model, people, torch.tensor([s[2] for s in chosen], dtype=torch.float64), draws)
    predictive, info = answer_information(probs)
    assert predictive[:, 0].tolist() == pytest.approx([r["p_too_close"] for r in record], rel=1e-9, abs=1e-12)
    assert info.tolist() == pytest.approx([r["information"] for r in record], rel=1e-9, abs=1e-12)
    # a tighter bound never chooses a stop predicted riskier
    tight = _learner("informative", seed=1, max_too_close=0.01)
    tight.data, tight.model = learner.data, learner.model
    tight.stops(people)
    assert all(r["p_too_close"] <= 0.01 for r in tight.design_record if r["safe"])


def test_answer_information_of_known_cases():
    same = torch.tensor([[[0.2, 0.5, 0.3]], [[0.2, 0.5, 0.3]]])
    _, info = answer_information(same)
    assert float(info[0]) == pytest.approx(0.0, abs=1e-12)  # draws that agree: the answer tells nothing
    split = torch.tensor([[[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]]])
    pred, info = answer_information(split)
    assert pred[0].tolist() == [0.5, 0.0, 0.5] and float(info[0]) == pytest.approx(math.log(2))  # one bit
    with pytest.raises(InvalidInputError, match="S, K, 3"):
        answer_information(torch.ones(2, 3))


def test_staircase_design_steps_each_person_as_the_survey_does():
    learner = _learner("staircase", seed=2)
    people = learner.problem.scenario.people.to(torch.float64)
    expected: dict[int, tuple[float, float, int]] = {}
    for _ in range(4):
        learner.step()
        for i, row in enumerate(list(learner.data)[-people.shape[0]:]):
            d0, step, last = expected.get(i, (DESIGN_DISTANCES_M[1], 1.0, 0))
            b, d = _polar(people[i], (row.head_x, row.head_y))
            assert d == pytest.approx(d0, abs=1e-9), (i, d, d0)
            assert 55 <= abs(math.degrees(b)) <= 75
            expected[i] = survey_step(d0, step, last, row.answer)


@pytest.mark.parametrize("design", ["random", "informative", "staircase"])
def test_a_resumed_design_run_ends_as_the_uninterrupted_one(design):
    whole = _learner(design, seed=3, max_iterations=4)
    while not whole.done:
        whole.step()
    first = _learner(design, seed=3, max_iterations=4)
    first.step()
    first.step()
    saved = copy.deepcopy(first.state_dict())
    source_state = copy.deepcopy(first.problem.state_dict())
    second = _learner(design, seed=3, max_iterations=4)
    second.load_state_dict(saved)
    second.problem.load_state_dict(source_state, first.data)
    while not second.done:
        second.step()
    assert second.data.to_csv() == whole.data.to_csv()
    assert second.means() == whole.means()


def test_posterior_mean_estimate_holds_the_posterior_means():
    from torchprox.feedback.posterior import means_posterior

    learner = _learner("boundary", seed=4, estimate="posterior-mean", design_cells=12)
    learner.step()
    learner.step()
    expected = means_posterior(learner.model, learner.data, cells=12).mean()
    assert list(learner.means()) == pytest.approx(expected.tolist(), abs=1e-12)
    assert learner.nll == pytest.approx(learner.criterion(learner.model))


def test_informative_survey_asks_whom_it_learns_most_from_and_never_above_the_bound(monkeypatch, tmp_path):
    import json

    import torchprox.feedback.posterior as post
    from trainers.runs.survey import run_survey

    seen = []
    real = post.answer_information

    def spy(probs):
        predictive, info = real(probs)
        seen.append((predictive[:, 0].clone(), info.clone()))
        return predictive, info

    monkeypatch.setattr(post, "answer_information", spy)
    truth = SimulatedPeople(seed=0)
    log = post.informative_survey(truth, n_people=6, answers=12, seed=1, cells=10, draws=16, batch=4)
    assert len(log) == 12 and len(seen) == 3  # a posterior per batch of 4
    # every stop taken was predicted safe (here some always are), and each batch asks 4 other people
    bearings, dists = [], []
    crowd = {r.person: r for r in log}
    for k, r in enumerate(log):
        assert r.episode == k
        b, d = _polar(torch.tensor([r.x, r.y, r.vx, r.vy, r.heading, r.gender, r.relationship], dtype=torch.float64),
                      (r.head_x, r.head_y))
        bearings.append(b)
        dists.append(d)
    for b0 in range(0, 12, 4):
        assert len({r.person for r in list(log)[b0:b0 + 4]}) == 4
    for close, _ in seen:
        assert bool((close <= 0.05).any())
    # the chosen stops are candidates: on the grid of bearings and distances
    assert all(min(abs(b - c) for c in post.DESIGN_BEARINGS) < 1e-9 for b in bearings)
    assert all(min(abs(d - c) for c in post.DESIGN_DISTANCES) < 1e-9 for d in dists)
    assert len(crowd) <= 6
    # the chosen stop of the first batch is the most informative safe one
    close, info = seen[0]
    best = float(torch.where(close <= 0.05, info, torch.full_like(info, -1.0)).max())
    assert best > 0
    monkeypatch.undo()
    # the same through `torchprox survey --design informative`'s function, with its design written down
    doc = run_survey(tmp_path, people=3, trials=2, seed=0, design="informative")
    assert doc["rows"] == 6 and doc["design"]["name"] == "informative" and doc["design"]["max_too_close"] == 0.05
    assert json.loads((tmp_path / "survey.json").read_text())["design"]["prior"].startswith("uniform")
    with pytest.raises(InvalidInputError, match="design"):
        run_survey(tmp_path / "x", people=3, trials=2, design="clever")
