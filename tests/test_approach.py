"""The approach study (thesis §5.2): participants, answers, settling, the learners and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.approach import (PARTICIPANTS, ApproachFeedback, Participant, answer, load_participants,
                                participants_document, settled_trial, stop_pose, stopping_distance)
from torchprox.cli import main
from torchprox.robot import RobotModel
from torchprox.tuning import set_relationship_means, state_of
from trainers.approach import approach_deep, approach_gradient, approach_tabular, run_approach_study, settle_table


@pytest.fixture(scope="module")
def robot():
    return RobotModel(dtype=torch.float64)


@pytest.fixture(scope="module")
def initial():
    return tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)


def test_initial_model_roles_match_the_thesis(initial, robot):
    # Figs. 5.11, 5.12, 5.14, 5.15: outside B_i; Fig. 5.13 (person 3): inside B_p
    answers = [answer(p, stopping_distance(initial, p, robot)) for p in PARTICIPANTS]
    assert answers == ["too far", "too far", "too close", "too far", "too far"]


def test_stopping_distance_is_measured_from_the_head_frame(initial, robot):
    p = PARTICIPANTS[0]
    x, y, yaw = stop_pose(initial, p, robot)
    base = math.hypot(x - 6.0, y - 4.0)
    head = robot.head_floor_position(torch.tensor([x, y, yaw], dtype=torch.float64))
    d = stopping_distance(initial, p, robot)
    assert d == pytest.approx(float(torch.linalg.norm(head - torch.tensor([6.0, 4.0], dtype=torch.float64))))
    # facing the person, the head (3.8 cm behind the base centre, as Pepper's) is that much farther
    assert d - base == pytest.approx(0.038, abs=1e-6)


def test_answers_at_the_boundaries():
    p = Participant("x", 0.0, 0.5, 1.0, 2.0)
    assert [answer(p, d) for d in (0.99, 1.0, 1.5, 2.0, 2.01)] == \
        ["too close", "comfortable", "comfortable", "comfortable", "too far"]
    with pytest.raises(ValueError, match="distance"):
        answer(p, float("nan"))


@pytest.mark.parametrize("kwargs, match", [
    ({"b_p": 2.0, "b_i": 1.0}, "B_p < B_i"), ({"b_p": 0.0, "b_i": 1.0}, "B_p < B_i"),
    ({"gender": 1.5}, "gender"), ({"relationship": float("nan")}, "relationship"), ({"name": "a b"}, "name"),
])
def test_participant_rejects_bad_values(kwargs, match):
    args = {"name": "p", "gender": 0.0, "relationship": 0.5, "b_p": 1.0, "b_i": 2.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        Participant(**args)


def test_participants_file_round_trip_and_errors(tmp_path):
    f = tmp_path / "p.json"
    f.write_text(json.dumps(participants_document(PARTICIPANTS)))
    assert load_participants(f) == PARTICIPANTS
    f.write_text(json.dumps({"participants": [{"name": "a", "gender": 0, "relationship": 0.5, "B_p": 1}]}))
    with pytest.raises(ValueError, match=r"missing keys \['B_i'\]"):
        load_participants(f)
    doc = participants_document(PARTICIPANTS[:1] * 2)
    f.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="unique"):
        load_participants(f)
    with pytest.raises(ValueError, match="does not exist"):
        load_participants(tmp_path / "none.json")


def test_settled_trial():
    assert settled_trial([3.0, 1.5, 1.6], 1.0, 2.0) == 1
    assert settled_trial([1.5, 3.0, 1.5, 1.5], 1.0, 2.0) == 2
    assert settled_trial([1.5, 1.5], 1.0, 2.0) == 0
    assert settled_trial([1.5, 2.5], 1.0, 2.0) is None
    with pytest.raises(ValueError):
        settled_trial([], 1.0, 2.0)


def test_feedback_is_memoised_and_matches_a_direct_approach(initial, robot):
    p = PARTICIPANTS[1]
    fb = ApproachFeedback(p, robot=robot)
    s = state_of((0.2, 0.3, 0.9))
    rec = fb(s)
    assert fb(s) is rec and len(fb) == 1
    assert rec.distance == pytest.approx(stopping_distance(set_relationship_means(initial, (0.2, 0.3, 0.9)), p, robot))
    assert rec.reward == (1.0 if rec.answer == "comfortable" else -1.0)
    assert fb.bound == 1.0


def test_gradient_learner_settles_and_never_leaves(robot):
    for p in (PARTICIPANTS[0], PARTICIPANTS[2]):  # too far, too close at first
        run = approach_gradient(p, trials=15, robot=robot)
        assert run.settled_trial is not None and run.settled_trial <= 3
        assert all(p.b_p <= d <= p.b_i for d in run.distances[run.settled_trial:])
        # the saved per-person model reproduces the last stop
        assert stopping_distance(run.model, p, robot) == pytest.approx(run.distances[-1])
        # moving the right way: the first change goes toward the band
        first_move = run.distances[1] - run.distances[0]
        assert first_move < 0 if run.answers[0] == "too far" else first_move > 0


def test_tabular_learner_is_deterministic_and_consistent(robot):
    p = PARTICIPANTS[0]
    a = approach_tabular(p, "q", trials=40, seed=3, robot=robot)
    b = approach_tabular(p, "q", trials=40, seed=3, robot=robot)
    assert a.distances == b.distances and len(a.distances) == 40
    assert a.distances[0] == pytest.approx(stopping_distance(tp.SocialModel.from_preset("thesis-initial",
                                                                                        dtype=torch.float64), p, robot))
    assert a.settled_trial == settled_trial(a.distances, p.b_p, p.b_i)
    with pytest.raises(ValueError, match="trials"):
        approach_tabular(p, "q", trials=0)


@pytest.mark.parametrize("kind", ["dqn", "ac"])
def test_deep_learners_update_after_every_answer(robot, kind):
    p = PARTICIPANTS[2]
    a = approach_deep(p, kind, trials=12, seed=1, robot=robot)
    b = approach_deep(p, kind, trials=12, seed=1, robot=robot)
    assert a.distances == b.distances and len(a.distances) == 12  # seeded: the same run twice
    assert len({round(d, 6) for d in a.distances}) > 1  # the approaches change from answer to answer
    assert a.settled_trial == settled_trial(a.distances, p.b_p, p.b_i)
    with pytest.raises(ValueError, match="kind"):
        approach_deep(p, "q", trials=2)


def test_learn_refuses_online_batches(tmp_path):
    from trainers.run import LearnConfig, learn

    with pytest.raises(ValueError, match="frames_per_batch"):
        learn(LearnConfig(trainer="dqn", out=str(tmp_path), iterations=30, options={"frames_per_batch": 1}),
              progress=False)


def test_study_writes_json_figures_and_models(tmp_path):
    doc = run_approach_study(tmp_path, participants=PARTICIPANTS[:2], learners=("gradient", "q"), trials=12)
    on_disk = json.loads((tmp_path / "approach.json").read_text())
    assert on_disk == json.loads(json.dumps(doc))
    assert [p["name"] for p in on_disk["participants"]] == ["person-1", "person-2"]
    for p in on_disk["participants"]:
        assert {"B_p", "B_i", "distances", "settled_trial"} <= set(p)
        assert len(p["distances"]) == 12 and p["distances"] == p["learners"]["gradient"]["distances"]
        assert (tmp_path / f"{p['name']}.png").stat().st_size > 0
        for k in ("gradient", "q"):
            m = tp.load_model(tmp_path / "models" / k / f"{p['name']}.json")
            assert np.allclose(m.fis.relationship_means.detach().numpy(), p["learners"][k]["means"][-1])
    assert "| person-1 |" in settle_table(doc)
    with pytest.raises(ValueError, match="exists"):
        run_approach_study(tmp_path, participants=PARTICIPANTS[:1], trials=2)
    with pytest.raises(ValueError, match="learners"):
        run_approach_study(tmp_path, learners=("ppo",), trials=2, overwrite=True)


def test_cli_approach_and_export_of_a_personal_model(tmp_path, capsys):
    f = tmp_path / "people.json"
    f.write_text(json.dumps(participants_document(PARTICIPANTS[2:3])))
    out = tmp_path / "study"
    assert main(["approach", "--participants", str(f), "--trials", "6", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| person-3 |" in text and "trials to settle" in text
    doc = json.loads((out / "approach.json").read_text())
    assert doc["participants"][0]["settled_trial"] is not None
    model = out / "models" / "gradient" / "person-3.json"
    assert main(["export", str(model), "--format", "fll", "--out", str(tmp_path / "x")]) == 0
    assert (tmp_path / "x" / "person-3.fll").read_text().startswith("Engine")
    assert main(["approach", "--participants", str(tmp_path / "missing.json"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
