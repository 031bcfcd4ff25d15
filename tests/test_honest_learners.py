"""No learner but the oracle sees the hidden model (decision 19): every learner run on a
feedback log, a file that holds no model of anyone, learns exactly what it learned from the live
simulated people who produced the log; the oracle is the one that cannot run on a log."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.feedback import LogFeedback, SimulatedFeedback, SimulatedPeople
from torchprox.feedback.log import read_interactions, write_interactions
from torchprox.scenarios import visit_group
from trainers import LEARNERS
from trainers.learners.base import build_learner

_TINY = {"q": {}, "r": {}, "dqn": {"episode_length": 2, "hidden": [8], "init_frames": 2, "batch_size": 2},
         "ac": {"episode_length": 2, "hidden": [8]}, "gradient": {"max_iterations": 3, "fit_steps": 10},
         "q-answers": {}, "dqn-answers": {"episode_length": 2, "hidden": [8], "init_frames": 2, "batch_size": 2},
         "gradient-reward": {}}
_STEPS = {"q": 6, "r": 6, "dqn": 3, "ac": 3, "gradient": 3, "q-answers": 6, "dqn-answers": 3, "gradient-reward": 6}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in ("dqn", "ac", "dqn-answers") else n
                                  for n in LEARNERS if n != "oracle"])
def test_a_learner_learns_the_same_from_the_log_of_its_own_run(name, tmp_path):
    scenario = visit_group(2)
    live = SimulatedFeedback(scenario, SimulatedPeople(seed=5))  # the default noise
    a = build_learner(name, live, seed=1, options=_TINY[name])
    seen = [a.step() for _ in range(_STEPS[name])]
    path = write_interactions(live.log, tmp_path / "feedback.csv")
    assert len(live.log) == a.iteration * 2  # one interaction per person per episode (decision 18)
    replay = LogFeedback(read_interactions(path), scenario=scenario)  # the file only: no model of anyone
    b = build_learner(name, replay, seed=1, options=_TINY[name])
    again = [b.step() for _ in range(_STEPS[name])]
    assert again == seen  # the same rewards, losses and answers, step by step
    for (k, va), (_, vb) in zip(a.model.state_dict().items(), b.model.state_dict().items(), strict=False):
        assert torch.equal(va, vb), k
    assert b.grid_state == a.grid_state
    assert replay.log == live.log  # it asked the log for exactly what it had asked the people


def test_the_log_source_holds_no_model_but_the_robots_own():
    log = SimulatedFeedback(visit_group(2), SimulatedPeople(seed=1))
    log.reward(0)
    replay = LogFeedback(log.log, scenario=visit_group(2))
    found: list[tp.SocialModel] = []

    def walk(obj, depth=0):
        if isinstance(obj, tp.SocialModel):
            found.append(obj)
            return
        if depth > 6 or isinstance(obj, (str, bytes, int, float, torch.Tensor, np.ndarray)):
            return
        items = obj.values() if isinstance(obj, dict) else obj if isinstance(obj, (list, tuple)) else \
            vars(obj).values() if hasattr(obj, "__dict__") else ()
        for v in items:
            walk(v, depth + 1)

    walk(replay)
    assert found == [replay.base]


def test_the_oracle_reads_the_hidden_model_and_so_cannot_learn_from_a_log():
    cls = LEARNERS["oracle"]
    assert cls.reads_hidden_model
    live = SimulatedFeedback(visit_group(2), SimulatedPeople(seed=1))
    assert build_learner("oracle", live).truth is live.hidden_truth()
    with pytest.raises(tp.InvalidInputError, match="reads their hidden model"):
        build_learner("oracle", LogFeedback(live.log, scenario=visit_group(2)))


_FORBIDDEN = {"hidden_truth", "hidden_participant", "experimenter", "feedback_surrogate", "approach_errors", "truth",
              "_truth", "_reward", "_participant"}


def test_no_learner_module_but_the_oracles_names_the_hidden_model():
    """The learners' source code reads nothing of the people but their answers: no attribute or
    name that leads to the hidden model (``.truth``, ``hidden_truth()``, the white-box surrogate,
    the source's experimenter side) appears in a learner's module, except the oracle's."""
    modules = {inspect.getmodule(LEARNERS[n]) for n in LEARNERS if n != "oracle"}
    modules.add(inspect.getmodule(__import__("trainers.learners.env", fromlist=["TuningEnv"]).TuningEnv))
    modules.add(inspect.getmodule(__import__("trainers.learners.approach", fromlist=["x"]).ApproachGradient))
    for mod in modules:
        tree = ast.parse(Path(mod.__file__).read_text())
        names = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
        names |= {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
        names |= {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
        assert not (names & _FORBIDDEN), (mod.__name__, sorted(names & _FORBIDDEN))
    oracle = Path(inspect.getmodule(LEARNERS["oracle"]).__file__).read_text()
    assert "hidden_truth" in oracle  # the probe can see a forbidden name where there is one
