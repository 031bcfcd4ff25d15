"""`torchprox learn` (trainers.runs.learn): outputs, TensorBoard tags, checkpoints, exact resume, signals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.feedback.log import read_interactions
from trainers.cli import main
from trainers.runs.learn import SUMMARY_KEYS, LearnConfig, learn, learning_time, read_checkpoint


def _free(**kw) -> LearnConfig:
    """A run with noise-free people (the thesis' protocol): the RL learners' rewards come from the
    shared reward cache instead of an episode planned and scored per step. No figures unless asked
    (matplotlib is most of a short run; the figures are tested where they are the point)."""
    return LearnConfig(**{"noise": 0.0, "flip": 0.0, "figures": False, **kw})


DATA = Path(__file__).parent / "data"


def test_learning_time_follows_spec():
    assert learning_time([10, 5, 1, 1.2, 1.0, 1.0]) == 2  # from iteration 2 on within 0.45 of 1.0
    assert learning_time([10, 5, 1, 2.0, 1.0, 1.0]) == 4  # iteration 3 left the band
    assert learning_time([3, 3, 3]) == 0 and learning_time([]) == 0
    assert learning_time([10, 0, 10, 0], final=0.0) == 3
    # a curve recorded once per 30-step episode answers in iterations, not episodes
    assert learning_time([10, 5, 1, 2.0, 1.0, 1.0], iterations=[0, 30, 60, 90, 120, 150]) == 120
    assert learning_time([10, 5, 3], final=1.0, iterations=[0, 30, 60]) == 60  # never settled: the last point
    with pytest.raises(tp.InvalidInputError, match="iterations must match"):
        learning_time([1, 2], iterations=[0])


@pytest.mark.slow
def test_gradient_run_learns_from_answers_and_writes_everything(tmp_path, cache):
    """A short `learn --trainer gradient` (6 episodes, 30 interactions, default noise): every output,
    the interactions in feedback.csv, and the model moved toward the truth; the full default run's
    targets (100 interactions) are measured by experiments/gradient_answers.py, not here."""
    out = tmp_path / "run"
    assert main(["learn", "--trainer", "gradient", "--iterations", "6", "--out", str(out), "--cache-dir", str(cache),
                 "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(SUMMARY_KEYS) <= set(summary)
    assert summary["trainer"] == "gradient" and summary["exploration_rate"] is None
    assert summary["iterations"] == 6 and summary["interactions"] == 30  # 5 people, one answer each per episode
    assert summary["noise"] == {"boundary_sd": 0.1, "flip": 0.05} and not summary["reads_hidden_model"]
    assert summary["fis_gap_final"] < 0.5 * summary["fis_gap_initial"]
    assert summary["social_map_error_final"] < 0.5 * summary["social_map_error_initial"]
    log = read_interactions(out / "feedback.csv")
    assert len(log) == 30 and summary["too_close_answers"] == log.count("too_close")
    assert {r.episode for r in log} == set(range(6)) and all(r.reward is None for r in log)
    model = tp.load_model(out / "model.json")
    assert isinstance(model, tp.SocialModel)
    torch.testing.assert_close(model.fis.relationship_means.double(), torch.tensor(summary["means_final"]).double())
    for name in ("model.fll", "model.fcl", "model.onnx", "maps.png", "memberships.png", "curves.png", "config.json",
                 "checkpoint.pt"):
        assert (out / name).stat().st_size > 0, name
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tb")).Reload()
    tags = set(events.Tags()["scalars"])
    for tag in ("loss/nll", "feedback/too_close", "feedback/interactions", "fis_gap/value", "social_map_error/E",
                "reward/R", "ID/value", "UD/value", "dL/m", "mf/relationship/Fam/mean", "mf/gender/M/center",
                "mf/lateral_spread/PA/mean"):
        assert tag in tags, tag
    assert "mf/plot" in events.Tags()["images"]
    assert [e.value for e in events.Scalars("feedback/interactions")] == [5.0 * k for k in range(1, 7)]


def test_resumed_run_ends_as_an_uninterrupted_one(tmp_path, cache):
    whole = learn(_free(trainer="r", iterations=150, out=str(tmp_path / "whole"), cache_dir=str(cache),
                              options={"exploration": "boltzmann"}), progress=False)
    part = _free(trainer="r", iterations=60, out=str(tmp_path / "part"), cache_dir=str(cache),
                       checkpoint_every=25, options={"exploration": "boltzmann"})
    learn(part, progress=False)
    resumed = learn(_free(trainer="r", iterations=150, out=str(tmp_path / "part"), cache_dir=str(cache),
                                checkpoint_every=25, resume=True, options={"exploration": "boltzmann"}),
                    progress=False)
    for key in ("iterations", "means_final", "reward_final", "exploration_rate", "learning_time",
                "social_map_error_final"):
        assert resumed[key] == whole[key], key
    a = read_checkpoint(tmp_path / "whole" / "checkpoint.pt")["learner"]
    b = read_checkpoint(tmp_path / "part" / "checkpoint.pt")["learner"]
    assert (a["q"] == b["q"]).all() and a["rho"] == b["rho"] and a["rng"] == b["rng"]


def test_a_run_with_noisy_people_resumes_exactly(tmp_path, cache):
    """Under the default noise every RL step is a new episode with the people: a resumed run
    restores their generator and the log, and ends as the uninterrupted one, answer for answer."""
    kw = {"trainer": "q", "scenario": "visit-2", "cache_dir": str(cache), "checkpoint_every": 3, "figures": False}
    whole = learn(LearnConfig(iterations=8, out=str(tmp_path / "whole"), **kw), progress=False)
    learn(LearnConfig(iterations=4, out=str(tmp_path / "part"), **kw), progress=False)
    resumed = learn(LearnConfig(iterations=8, out=str(tmp_path / "part"), resume=True, **kw), progress=False)
    assert resumed["interactions"] == whole["interactions"] == 16  # 8 episodes of 2 people
    assert read_interactions(tmp_path / "part" / "feedback.csv") == read_interactions(tmp_path / "whole" /
                                                                                      "feedback.csv")
    a = read_checkpoint(tmp_path / "whole" / "checkpoint.pt")
    b = read_checkpoint(tmp_path / "part" / "checkpoint.pt")
    assert (a["learner"]["q"] == b["learner"]["q"]).all() and a["source"] == b["source"]
    rewards = [r.reward for r in read_interactions(tmp_path / "whole" / "feedback.csv")]
    assert len(set(rewards)) > 2  # noisy episodes: no two states' rewards fixed by the simulator


def test_resume_and_overwrite_are_checked(tmp_path, cache):
    with pytest.raises(tp.InvalidInputError, match="no checkpoint"):
        learn(_free(trainer="q", iterations=5, out=str(tmp_path), cache_dir=str(cache), resume=True),
              progress=False)
    learn(_free(trainer="q", iterations=5, out=str(tmp_path), cache_dir=str(cache)), progress=False)
    with pytest.raises(tp.InvalidInputError, match="already holds a run"):
        learn(_free(trainer="q", iterations=5, out=str(tmp_path), cache_dir=str(cache)), progress=False)
    with pytest.raises(tp.InvalidInputError, match="another run configuration"):
        learn(_free(trainer="q", iterations=9, seed=1, out=str(tmp_path), cache_dir=str(cache), resume=True),
              progress=False)
    with pytest.raises(tp.InvalidInputError, match="unknown setting lr for --trainer q"):
        learn(_free(trainer="q", out=str(tmp_path / "x"), cache_dir=str(cache), options={"lr": 0.1}),
              progress=False)
    learn(_free(trainer="q", iterations=5, out=str(tmp_path), cache_dir=str(cache), overwrite=True),
          progress=False)
    with pytest.raises(tp.InvalidInputError, match="exclude"):
        LearnConfig(resume=True, overwrite=True)
    with pytest.raises(tp.InvalidInputError, match="trainer must be"):
        LearnConfig(trainer="dqn-not-yet")
    with pytest.raises(tp.InvalidInputError, match="LearnConfig.seed must be an int >= 0, got True"):
        LearnConfig(seed=True)
    numpy_ints = LearnConfig(seed=np.int64(2), iterations=np.int32(5))  # kept as Python ints: saved as plain data
    assert (type(numpy_ints.seed), type(numpy_ints.iterations)) == (int, int)
    assert main(["learn", "--trainer", "q", "--noise-free", "--out", str(tmp_path / "y"), "--cache-dir", str(cache),
                 "--set", "epsilon"]) == 2


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_writes_a_checkpoint_and_resume_matches(tmp_path, cache, sig):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "trainers.cli", "learn", "--trainer", "q", "--noise-free", "--iterations", "100000",
           "--checkpoint-every", "20", "--out", str(out), "--cache-dir", str(cache), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.time() + 120

    def trained() -> bool:  # the set-up checkpoint (iteration 0) comes first: wait for one of training's
        return (out / "checkpoint.pt").exists() and read_checkpoint(out / "checkpoint.pt")["learner"]["iteration"] > 0

    while not trained():
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        time.sleep(0.2)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err
    assert "checkpoint written" in err and "--resume" in err
    stopped = read_checkpoint(out / "checkpoint.pt")["learner"]["iteration"]
    assert 0 < stopped < 100000
    total = stopped + 60
    assert main(["learn", "--trainer", "q", "--noise-free", "--iterations", str(total), "--checkpoint-every", "20",
                 "--out", str(out), "--cache-dir", str(cache), "--resume", "--no-progress"]) == 0
    if sig != signal.SIGINT:  # the resumed run against an uninterrupted one: once is enough (SIGINT)
        return
    whole = tmp_path / "whole"
    assert main(["learn", "--trainer", "q", "--noise-free", "--iterations", str(total), "--checkpoint-every", "20",
                 "--out", str(whole), "--cache-dir", str(cache), "--no-progress"]) == 0
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, whole))
    for key in ("iterations", "means_final", "reward_final", "exploration_rate", "learning_time"):
        assert a[key] == b[key], key


def test_gradient_resume_with_more_iterations_and_contiguous_events(tmp_path, cache):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    part = tmp_path / "part"
    opts = {"fit_steps": 20}
    learn(LearnConfig(trainer="gradient", iterations=2, out=str(part), cache_dir=str(cache), options=opts,
                      figures=False), progress=False)
    resumed = learn(LearnConfig(trainer="gradient", iterations=4, out=str(part), cache_dir=str(cache), resume=True,
                                options=opts, figures=False), progress=False)
    whole = learn(LearnConfig(trainer="gradient", iterations=4, out=str(tmp_path / "whole"), cache_dir=str(cache),
                              options=opts, figures=False), progress=False)
    assert resumed["iterations"] == whole["iterations"] == 4
    assert resumed["means_final"] == whole["means_final"]
    assert resumed["interactions"] == whole["interactions"] == 20  # in total, across the resume
    # the same people said the same things: their noise resumed where it stopped
    assert read_interactions(part / "feedback.csv") == read_interactions(tmp_path / "whole" / "feedback.csv")
    steps = [e.step for e in EventAccumulator(str(part / "tb")).Reload().Scalars("social_map_error/E")]
    assert steps == list(range(1, 5))  # step 2, in the checkpoint, survives the resume's purge


def test_actor_critic_run_resumes_exactly(tmp_path, cache):
    opts = {"episode_length": 10, "hidden": [16]}
    learn(_free(trainer="ac", iterations=20, out=str(tmp_path / "part"), cache_dir=str(cache), options=opts),
          progress=False)
    resumed = learn(_free(trainer="ac", iterations=40, out=str(tmp_path / "part"), cache_dir=str(cache),
                                options=opts, resume=True), progress=False)
    whole = learn(_free(trainer="ac", iterations=40, out=str(tmp_path / "whole"), cache_dir=str(cache),
                              options=opts), progress=False)
    for key in ("iterations", "means_final", "reward_final", "exploration_rate", "learning_time"):
        assert resumed[key] == whole[key], key
    assert resumed["iterations"] == 40 and resumed["exploration_rate"] > 0


@pytest.mark.slow
def test_compare_runs_every_learner_on_the_same_people(tmp_path, cache):
    out = tmp_path / "cmp"
    assert main(["compare", "--trainers", "q,gradient,oracle", "--seeds", "1", "--interactions", "10", "--out",
                 str(out), "--cache-dir", str(cache), "--workers", "2", "--no-progress"]) == 0
    md = (out / "comparison.md").read_text()
    assert "| gradient | default | 1 |" in md and "| q | free | 1 |" in md
    assert "| oracle (reads the hidden model) | default |" in md  # labelled wherever it appears
    runs = json.loads((out / "runs.json").read_text())
    assert sorted((r["trainer"], r["noise_level"]) for r in runs) == sorted(
        (t, z) for t in ("q", "gradient", "oracle") for z in ("free", "default"))
    for r in runs:
        assert (out / f"{r['trainer']}-{r['noise_level']}-seed0" / "feedback.csv").exists()
        assert r["interactions"] == (0 if r["trainer"] == "oracle" else 10)  # 2 iterations or episodes of 5
        assert r["gap_curve"][0] == [0, 1.0] and r["held_out_map_error"] > 0
        assert r["fis_gap_ratio"] == pytest.approx(r["fis_gap_final"] / r["fis_gap_initial"])
    thesis = (out / "table_4_1.md").read_text()
    assert "thesis' own protocol" in thesis and "dL exactly 0" in thesis and "2390" in thesis
    assert (out / "gap_curves.png").stat().st_size > 0 and (out / "tb" / "gradient-default").is_dir()
    assert main(["compare", "--trainers", "q,sarsa", "--out", str(out), "--cache-dir", str(cache)]) == 2


@pytest.mark.parametrize("field,value", [("lr", 0.0), ("probe_z", float("nan")), ("max_iterations", 0),
                                         ("seed", True), ("parameters", "some"), ("lapse", 0.6),
                                         ("probe_bearing", "front"), ("fit_steps", 0)])
def test_bad_gradient_settings(field, value):
    from trainers.learners.gradient import GradientConfig

    with pytest.raises(tp.InvalidInputError, match=f"GradientConfig.{field} must be"):
        GradientConfig(**{field: value})


def test_no_figures_draws_nothing_and_resumes_a_run_that_drew(tmp_path, cache):
    out = tmp_path / "run"
    learn(_free(trainer="q", iterations=3, out=str(out), cache_dir=str(cache), figures=True), progress=False)
    assert all((out / n).exists() for n in ("maps.png", "memberships.png", "curves.png"))
    quiet = tmp_path / "quiet"
    summary = learn(_free(trainer="q", iterations=3, out=str(quiet), cache_dir=str(cache)), progress=False)
    assert not any(quiet.glob("*.png")) and not any(p.endswith(".png") for p in summary["written"])
    # drawing is not what the run is: a run may be resumed with the other setting
    learn(_free(trainer="q", iterations=5, out=str(out), cache_dir=str(cache), resume=True), progress=False)
    assert main(["learn", "--trainer", "q", "--noise-free", "--iterations", "2", "--out", str(tmp_path / "cli"),
                 "--cache-dir", str(cache), "--no-progress", "--no-figures"]) == 0
    assert not any((tmp_path / "cli").glob("*.png"))


@pytest.mark.parametrize("trainer", ["dqn", "ac"])
def test_deep_run_stopped_inside_a_batch_under_noise_resumes_to_the_uninterrupted_run(tmp_path, cache, trainer):
    """DQN and actor-critic collect a batch of episodes with the (noisy) people per step: a SIGINT
    inside a batch stops the run before the next episode, not at the batch's end, drops that
    batch, and --resume (which, for DQN, refills the replay buffer from the checkpoint) ends as
    the uninterrupted run, answer for answer."""
    sets = ["--set", "episode_length=8", "--set", "hidden=[8]"]
    if trainer == "dqn":
        sets += ["--set", "init_frames=8", "--set", "buffer_size=12"]  # the buffer wraps before the stop
    args = ["learn", "--trainer", trainer, "--scenario", "visit-2", "--iterations", "24", "--checkpoint-every", "8",
            "--cache-dir", str(cache), "--no-figures", "--no-progress", *sets]
    out = tmp_path / "part"
    proc = subprocess.Popen([sys.executable, "-m", "trainers.cli", *args, "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.time() + 180

    def checkpointed() -> int:  # the iteration of the latest checkpoint (-1: none yet)
        path = out / "checkpoint.pt"
        return read_checkpoint(path)["learner"]["iteration"] if path.exists() else -1

    while checkpointed() < 8:  # the first batch (8 episodes) done: the second begins at once
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "dropped" in err and "--resume" in err, err  # it stopped inside the batch
    assert read_checkpoint(out / "checkpoint.pt")["learner"]["iteration"] == 8
    assert len(read_interactions(out / "feedback.csv")) == 16  # the dropped episodes' answers are not kept
    assert main([*args, "--out", str(out), "--resume"]) == 0
    assert main([*args, "--out", str(tmp_path / "whole")]) == 0
    assert read_interactions(out / "feedback.csv") == read_interactions(tmp_path / "whole" / "feedback.csv")
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, tmp_path / "whole"))
    for key in ("iterations", "means_final", "reward_final", "exploration_rate", "interactions"):
        assert a[key] == b[key], key


def test_a_learned_model_worse_than_its_start_is_reported(tmp_path, cache, monkeypatch, capsys):
    """By the learner's own criterion: the gradient learner's and the oracle's ``criterion(model)``
    (lower is better), the RL learners' reward (higher is better)."""
    from types import SimpleNamespace

    import trainers.runs.learn as learn_module
    from trainers.runs.learn import own_criterion

    base = tp.SocialModel.from_preset("thesis-initial")
    fitted = SimpleNamespace(criterion_name="nll", criterion=lambda m: 1.0 if m is base else 2.0, model=object())
    got = own_criterion(fitted, base, None, None)
    assert got["worse_than_initial"] and got["criterion_lower_is_better"] and got["criterion_final"] == 2.0
    rl = SimpleNamespace(model=object())
    assert own_criterion(rl, base, SimpleNamespace(reward=5.0), SimpleNamespace(reward=3.0))["worse_than_initial"]
    assert not own_criterion(rl, base, SimpleNamespace(reward=5.0), SimpleNamespace(reward=5.0))["worse_than_initial"]

    args = ["learn", "--trainer", "q", "--noise-free", "--iterations", "3", "--cache-dir", str(cache), "--no-figures",
            "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["criterion"].startswith("reward R") and "WORSE" not in capsys.readouterr().out
    assert summary["worse_than_initial"] == (summary["reward_final"] < summary["reward_initial"])
    monkeypatch.setattr(learn_module, "own_criterion", lambda *a: {**own_criterion(*a), "worse_than_initial": True})
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    assert "the learned model is WORSE than the one it started from" in capsys.readouterr().out


def test_a_run_says_what_it_will_run_and_about_how_long(tmp_path, cache, capsys):
    from trainers.runs.estimate import describe, run_seconds

    assert main(["learn", "--trainer", "q", "--noise-free", "--iterations", "3", "--cache-dir", str(cache),
                 "--no-figures", "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "q on learning with 5 noise-free people: 3 iterations to run, about 1 s on a quiet machine" in err, err
    # under noise every RL iteration is an episode with each of the people: 5,000 take 6-10 minutes
    assert 200 < run_seconds("q", 5000, people=5, noisy=True) < 1200
    assert run_seconds("q", 5000, people=5, noisy=True) > 5 * run_seconds("q", 5000, people=5, noisy=False)
    assert run_seconds("q", 100, people=2, noisy=True) < run_seconds("q", 100, people=5, noisy=True)
    assert [describe(s) for s in (0.2, 40, 700, 9000)] == ["about 1 s", "about 40 s", "about 12 min", "about 2.5 h"]
