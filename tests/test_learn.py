"""`torchprox learn` (trainers.run): outputs, TensorBoard tags, checkpoints, exact resume, signals."""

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
from trainers.cli import main
from trainers.run import SUMMARY_KEYS, LearnConfig, learn, learning_time, read_checkpoint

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


def test_gradient_run_meets_its_targets_and_writes_everything(tmp_path, cache):
    out = tmp_path / "run"
    t0 = time.perf_counter()
    assert main(["learn", "--trainer", "gradient", "--out", str(out), "--cache-dir", str(cache), "--no-progress"]) == 0
    assert time.perf_counter() - t0 < 300  # a sanity bound only; figures are benchmarked, not tested
    summary = json.loads((out / "summary.json").read_text())
    assert set(SUMMARY_KEYS) <= set(summary)
    assert summary["trainer"] == "gradient" and summary["exploration_rate"] is None
    assert 1 <= summary["iterations"] <= 100  # stopped by itself
    assert summary["social_map_error_final"] <= 0.05 * summary["social_map_error_initial"]
    true = torch.tensor([0.1, 0.3, 0.8])
    before = (torch.tensor(summary["means_initial"]) - true).abs().max()
    after = (torch.tensor(summary["means_final"]) - true).abs().max()
    assert after < before and after < 0.02
    model = tp.load_model(out / "model.json")
    assert isinstance(model, tp.SocialModel)
    torch.testing.assert_close(model.fis.relationship_means.double(), torch.tensor(summary["means_final"]).double())
    for name in ("model.fll", "model.fcl", "model.onnx", "maps.png", "memberships.png", "curves.png", "config.json",
                 "checkpoint.pt"):
        assert (out / name).stat().st_size > 0, name
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tb")).Reload()
    tags = set(events.Tags()["scalars"])
    for tag in ("loss/surrogate", "social_map_error/E", "reward/R", "ID/value", "UD/value", "dL/m",
                "mf/relationship/Fam/mean", "mf/gender/M/center", "mf/lateral_spread/PA/mean"):
        assert tag in tags, tag
    assert "mf/plot" in events.Tags()["images"]
    fam = [e.value for e in events.Scalars("mf/relationship/Fam/mean")]
    assert fam[0] == 0.0 and abs(fam[-1] - 0.1) < 0.02


def test_resumed_run_ends_as_an_uninterrupted_one(tmp_path, cache):
    whole = learn(LearnConfig(trainer="r", iterations=300, out=str(tmp_path / "whole"), cache_dir=str(cache),
                              options={"exploration": "boltzmann"}), progress=False)
    part = LearnConfig(trainer="r", iterations=120, out=str(tmp_path / "part"), cache_dir=str(cache),
                       checkpoint_every=50, options={"exploration": "boltzmann"})
    learn(part, progress=False)
    resumed = learn(LearnConfig(trainer="r", iterations=300, out=str(tmp_path / "part"), cache_dir=str(cache),
                                checkpoint_every=50, resume=True, options={"exploration": "boltzmann"}),
                    progress=False)
    for key in ("iterations", "means_final", "reward_final", "exploration_rate", "learning_time",
                "social_map_error_final"):
        assert resumed[key] == whole[key], key
    a = read_checkpoint(tmp_path / "whole" / "checkpoint.pt")["learner"]
    b = read_checkpoint(tmp_path / "part" / "checkpoint.pt")["learner"]
    assert (a["q"] == b["q"]).all() and a["rho"] == b["rho"] and a["rng"] == b["rng"]


def test_resume_and_overwrite_are_checked(tmp_path, cache):
    with pytest.raises(tp.InvalidInputError, match="no checkpoint"):
        learn(LearnConfig(trainer="q", iterations=5, out=str(tmp_path), cache_dir=str(cache), resume=True),
              progress=False)
    learn(LearnConfig(trainer="q", iterations=5, out=str(tmp_path), cache_dir=str(cache)), progress=False)
    with pytest.raises(tp.InvalidInputError, match="already holds a run"):
        learn(LearnConfig(trainer="q", iterations=5, out=str(tmp_path), cache_dir=str(cache)), progress=False)
    with pytest.raises(tp.InvalidInputError, match="another run configuration"):
        learn(LearnConfig(trainer="q", iterations=9, seed=1, out=str(tmp_path), cache_dir=str(cache), resume=True),
              progress=False)
    with pytest.raises(tp.InvalidInputError, match="unknown setting lr for --trainer q"):
        learn(LearnConfig(trainer="q", out=str(tmp_path / "x"), cache_dir=str(cache), options={"lr": 0.1}),
              progress=False)
    learn(LearnConfig(trainer="q", iterations=5, out=str(tmp_path), cache_dir=str(cache), overwrite=True),
          progress=False)
    with pytest.raises(tp.InvalidInputError, match="exclude"):
        LearnConfig(resume=True, overwrite=True)
    with pytest.raises(tp.InvalidInputError, match="trainer must be"):
        LearnConfig(trainer="dqn-not-yet")
    with pytest.raises(tp.InvalidInputError, match="LearnConfig.seed must be an int >= 0, got True"):
        LearnConfig(seed=True)
    numpy_ints = LearnConfig(seed=np.int64(2), iterations=np.int32(5))  # kept as Python ints: saved as plain data
    assert (type(numpy_ints.seed), type(numpy_ints.iterations)) == (int, int)
    assert main(["learn", "--trainer", "q", "--out", str(tmp_path / "y"), "--cache-dir", str(cache),
                 "--set", "epsilon"]) == 2


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_writes_a_checkpoint_and_resume_matches(tmp_path, cache, sig):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "trainers.cli", "learn", "--trainer", "q", "--iterations", "100000",
           "--checkpoint-every", "100", "--out", str(out), "--cache-dir", str(cache), "--no-progress"]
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
    total = stopped + 150
    assert main(["learn", "--trainer", "q", "--iterations", str(total), "--checkpoint-every", "100", "--out", str(out),
                 "--cache-dir", str(cache), "--resume", "--no-progress"]) == 0
    whole = tmp_path / "whole"
    assert main(["learn", "--trainer", "q", "--iterations", str(total), "--checkpoint-every", "100",
                 "--out", str(whole), "--cache-dir", str(cache), "--no-progress"]) == 0
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, whole))
    for key in ("iterations", "means_final", "reward_final", "exploration_rate", "learning_time"):
        assert a[key] == b[key], key


def test_gradient_resume_with_more_iterations_and_contiguous_events(tmp_path, cache):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    part = tmp_path / "part"
    learn(LearnConfig(trainer="gradient", iterations=5, out=str(part), cache_dir=str(cache)), progress=False)
    resumed = learn(LearnConfig(trainer="gradient", iterations=10, out=str(part), cache_dir=str(cache), resume=True),
                    progress=False)
    whole = learn(LearnConfig(trainer="gradient", iterations=10, out=str(tmp_path / "whole"), cache_dir=str(cache)),
                  progress=False)
    assert resumed["iterations"] == whole["iterations"] == 10
    assert resumed["means_final"] == whole["means_final"]
    steps = [e.step for e in EventAccumulator(str(part / "tb")).Reload().Scalars("social_map_error/E")]
    assert steps == list(range(1, 11))  # step 5, in the checkpoint, survives the resume's purge


def test_actor_critic_run_resumes_exactly(tmp_path, cache):
    opts = {"episode_length": 10, "hidden": [16]}
    learn(LearnConfig(trainer="ac", iterations=20, out=str(tmp_path / "part"), cache_dir=str(cache), options=opts),
          progress=False)
    resumed = learn(LearnConfig(trainer="ac", iterations=40, out=str(tmp_path / "part"), cache_dir=str(cache),
                                options=opts, resume=True), progress=False)
    whole = learn(LearnConfig(trainer="ac", iterations=40, out=str(tmp_path / "whole"), cache_dir=str(cache),
                              options=opts), progress=False)
    for key in ("iterations", "means_final", "reward_final", "exploration_rate", "learning_time"):
        assert resumed[key] == whole[key], key
    assert resumed["iterations"] == 40 and resumed["exploration_rate"] > 0


def test_compare_writes_table_4_1(tmp_path, cache):
    out = tmp_path / "cmp"
    assert main(["compare", "--trainers", "q,gradient", "--seeds", "2", "--iterations", "20", "--out", str(out),
                 "--cache-dir", str(cache), "--workers", "2"]) == 0
    md = (out / "table_4_1.md").read_text()
    assert "| q | 2 |" in md and "| gradient | 2 |" in md and "2390" in md  # the thesis' Q-learning time
    assert "map_error_reduction_pct_median" in md and "fis_gap_ratio_median" in md
    runs = json.loads((out / "runs.json").read_text())
    assert sorted((r["trainer"], r["seed"]) for r in runs) == [("gradient", 0), ("gradient", 1), ("q", 0), ("q", 1)]
    assert all((out / f"{r['trainer']}-seed{r['seed']}" / "summary.json").exists() for r in runs)
    timing = json.loads((out / "compare.json").read_text())
    assert timing["states_computed"] == 0 and 0 <= timing["fill_seconds"] <= timing["total_seconds"]
    for r in runs:  # the gradient trainer brings its FIS closer to the truth everywhere, not only here
        assert r["fis_gap_initial"] > 0.05
        if r["trainer"] == "gradient":
            assert r["fis_gap_final"] < 0.1 * r["fis_gap_initial"]
    assert main(["compare", "--trainers", "q,sarsa", "--out", str(out), "--cache-dir", str(cache)]) == 2


@pytest.mark.parametrize("field,value", [("lr", 0.0), ("tolerance", float("nan")), ("max_iterations", 0),
                                         ("seed", True), ("parameters", "some")])
def test_bad_gradient_settings(field, value):
    from trainers.gradient import GradientConfig

    with pytest.raises(tp.InvalidInputError, match=f"GradientConfig.{field} must be"):
        GradientConfig(**{field: value})
