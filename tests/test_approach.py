"""The approach study (thesis §5.2): participants, answers, settling, the learners and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.feedback.log import read_interactions
from torchprox.feedback.participants import (
    PARTICIPANTS,
    ApproachFeedback,
    Participant,
    answer,
    load_participants,
    participants_document,
    settled_trial,
    stop_pose,
    stopping_distance,
)
from torchprox.feedback.tuning import set_relationship_means, state_of
from torchprox.robot import RobotModel
from trainers.cli import main
from trainers.runs.approach_study import approach_run, run_approach_study, settle_table


@pytest.fixture(scope="module")
def robot():
    return RobotModel(dtype=torch.float64)


@pytest.fixture(scope="module")
def initial():
    return tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)


def test_initial_model_roles_match_the_thesis(initial, robot):
    # Figs. 5.11, 5.12, 5.14, 5.15: outside B_i; Fig. 5.13 (person 3): inside B_p
    answers = [answer(p, stopping_distance(initial, p, robot)) for p in PARTICIPANTS]
    assert answers == ["too_far", "too_far", "too_close", "too_far", "too_far"]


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
        ["too_close", "comfortable", "comfortable", "comfortable", "too_far"]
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


# docs/approach.md, "Result: trials to settle" (100 trials; the RL learners per seed 0-4)
INITIAL_STOPS = {"person-1": 2.21, "person-2": 1.88, "person-3": 1.18, "person-4": 1.89, "person-5": 2.21}  # m
GRADIENT_SETTLES = {"person-1": (1, 1.62), "person-2": (2, 1.35), "person-3": (1, 1.57), "person-4": (11, 1.43),
                    "person-5": (2, 1.67)}  # trial, final stop m
TABULAR_SETTLES = {  # participant: (Q per seed, R per seed); None: not settled after 100 trials
    "person-1": ((8, 10, 15, 15, 12), (8, 10, 15, 15, 12)),
    "person-2": ((40, 48, 16, 40, 10), (40, 48, 16, 40, 10)),
    "person-3": ((15, 40, 21, 63, 26), (15, 40, 21, 63, 26)),
    "person-4": ((45, 53, 38, 59, 89), (45, 53, 38, 59, 89)),
    "person-5": ((43, 7, 39, 12, 13), (43, 7, 39, 12, 13)),
}


def test_gradient_learner_settles_for_everyone_as_documented(robot):
    """The documented initial stops; the gradient learner settles for all five people at the
    documented trial, with the documented final stop, and never leaves the band. After a "comfortable" answer it
    does not move, so a 15-trial run settles where the documented 100-trial one does."""
    for p in PARTICIPANTS:
        run = approach_run(p, "gradient", trials=15, robot=robot)
        trial, final = GRADIENT_SETTLES[p.name]
        assert run.distances[0] == pytest.approx(INITIAL_STOPS[p.name], abs=0.005), p.name
        assert run.settled_trial == trial, p.name
        assert run.distances[-1] == pytest.approx(final, abs=0.005), p.name
        assert all(p.b_p <= d <= p.b_i for d in run.distances[trial:])
        assert all(m == run.means[trial] for m in run.means[trial:])  # it stays where it settled
        # the saved per-person model reproduces the last stop
        assert stopping_distance(run.model, p, robot) == pytest.approx(run.distances[-1])
        # moving the right way: the first change goes toward the band
        first_move = run.distances[1] - run.distances[0]
        assert first_move < 0 if run.answers[0] == "too_far" else first_move > 0


def test_q_learning_settles_for_person_1_as_documented(robot):
    p = PARTICIPANTS[0]
    run = approach_run(p, "q", trials=100, seed=0, robot=robot)
    assert run.settled_trial == TABULAR_SETTLES[p.name][0][0] == 8


def test_r_learning_stays_at_a_comfortable_stop(robot):
    """Person 2, seed 0 (docs/approach.md): with rho starting at 0, R-learning's first
    comfortable stop, (0.3, 0.6, 1), drew it into a +1/-1 loop with (0.2, 0.7, 1) whose values
    rose above STAY's untried 0, so it never tried staying. The study starts rho at the largest
    reward, 1, and R-learning settles at trial 40 there and stays."""
    from torchprox.feedback.tuning import STAY
    from trainers.learners.tabular import RLearner, TabularConfig

    p = PARTICIPANTS[1]
    feedback = ApproachFeedback(p, robot=robot)
    learner = RLearner(feedback, TabularConfig(algorithm="r", epsilon=0.0, episode_length=None, reward_transform="raw",
                                               seed=0))  # rho_init = 0, the default

    def walk() -> int:
        learner.step()
        return learner.walk_state

    states = [learner.state] + [walk() for _ in range(99)]
    comfortable, close = state_of((0.3, 0.6, 1.0)), state_of((0.2, 0.7, 1.0))
    assert states[5:] == [close, comfortable] * 47 + [close]
    assert learner.visits[comfortable, STAY] == 0 and learner.q[comfortable].max() > learner.q[comfortable, STAY] == 0
    assert settled_trial([feedback(s).distance for s in states], p.b_p, p.b_i) is None
    run = approach_run(p, "r", trials=100, seed=0, robot=robot)
    assert run.settled_trial == TABULAR_SETTLES[p.name][1][0] == 40
    assert all(m == run.means[-1] for m in run.means[run.settled_trial:])  # it stayed: STAY, trial after trial


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["q", "r"])
def test_tabular_learners_settle_as_the_table_says(robot, algorithm):
    """The per-seed Q and R rows of docs/approach.md (100 trials, seeds 0-4; 0.5-1.5 min each)."""
    k = ("q", "r").index(algorithm)
    for p in PARTICIPANTS:
        got = tuple(approach_run(p, algorithm, trials=100, seed=s, robot=robot).settled_trial for s in range(5))
        assert got == TABULAR_SETTLES[p.name][k], p.name


def test_tabular_learner_is_deterministic_and_consistent(robot):
    p = PARTICIPANTS[0]
    a = approach_run(p, "q", trials=40, seed=3, robot=robot)
    b = approach_run(p, "q", trials=40, seed=3, robot=robot)
    assert a.distances == b.distances and len(a.distances) == 40
    assert a.distances[0] == pytest.approx(stopping_distance(tp.SocialModel.from_preset("thesis-initial",
                                                                                        dtype=torch.float64), p, robot))
    assert a.settled_trial == settled_trial(a.distances, p.b_p, p.b_i)
    with pytest.raises(ValueError, match="trials"):
        approach_run(p, "q", trials=0)


@pytest.mark.parametrize("kind", ["dqn", "ac"])
def test_deep_learners_update_after_every_answer(robot, kind):
    p = PARTICIPANTS[2]
    a = approach_run(p, kind, trials=12, seed=1, robot=robot)
    b = approach_run(p, kind, trials=12, seed=1, robot=robot)
    assert a.distances == b.distances and len(a.distances) == 12  # seeded: the same run twice
    assert len({round(d, 6) for d in a.distances}) > 1  # the approaches change from answer to answer
    assert a.settled_trial == settled_trial(a.distances, p.b_p, p.b_i)
    with pytest.raises(ValueError, match="learner must be one of"):
        approach_run(p, "ppo", trials=2)


def test_learn_refuses_online_batches(tmp_path):
    from trainers.runs.learn import LearnConfig, learn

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
    # every approach, as a feedback log: 2 learners x 2 participants x 12 trials, the answers said
    log = read_interactions(tmp_path / "feedback.csv")
    assert len(log) == 48 and [r.person for r in log[:12]] == ["person-1"] * 12
    assert [r.answer for r in log[:12]] == on_disk["participants"][0]["learners"]["gradient"][
        "answers"]
    heads = np.array([[r.head_x - r.x, r.head_y - r.y] for r in log[:12]])
    assert np.allclose(np.linalg.norm(heads, axis=1), on_disk["participants"][0]["distances"])  # head distances
    with pytest.raises(ValueError, match="already holds an approach study"):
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
