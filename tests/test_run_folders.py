"""Run folders and outputs: nothing lost, nothing raw.

No command writes into another's output by default or replaces an output without --overwrite;
a signal in any phase of learn, compare and approach gives one line and exit 128 + signum and
leaves a folder that is complete or visibly incomplete (no summary.json / approach.json yet),
which --resume completes; a failed set-up leaves nothing; checkpoints cannot execute code.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

import torchprox as tp
from torchprox.feedback import NOISE_FREE, SimulatedFeedback, SimulatedPeople
from torchprox.feedback.participants import PARTICIPANTS
from torchprox.feedback.tuning import FeedbackReward
from torchprox.io import read_json
from trainers.cli import build_parser, main
from trainers.learners.base import LEARNERS, build_learner
from trainers.runs import learn as run_mod
from trainers.runs.learn import OUTPUTS, LearnConfig, learn, read_checkpoint


def _free(**kw) -> LearnConfig:
    """A run with noise-free people (the thesis' protocol): the RL learners' rewards come from the
    shared reward cache instead of an episode planned and scored per step."""
    return LearnConfig(noise=0.0, flip=0.0, **kw)


DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def gradient_run(tmp_path_factory):
    """One complete 2-iteration gradient run (read-only: copy it before changing it), shared by
    the tests that need a valid run folder, checkpoint or summary."""
    out = tmp_path_factory.mktemp("gradient") / "run"
    summary = learn(LearnConfig(trainer="gradient", iterations=2, out=str(out)), progress=False)
    return out, summary


def _signal_during(monkeypatch, target, name: str, sig: int, *, after: int = 0):
    """Make ``target.name`` deliver ``sig`` to this process on its call number ``after`` (0-based),
    then run as usual: the signal arrives in the middle of that phase, as a real one would."""
    real = getattr(target, name)
    calls = {"n": 0}

    def wrapped(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == after + 1:
            os.kill(os.getpid(), sig)
            time.sleep(0.05)  # the handler runs at the next bytecode boundary
        return real(*args, **kwargs)

    monkeypatch.setattr(target, name, wrapped)


# --------------------------------------------------------------------------- item 1: no silent overwrite


def test_render_has_its_own_default_folder_and_never_overwrites(tmp_path, capsys):
    args = build_parser().parse_args(["render"])
    assert args.out == "results/render"  # not results/default, where `make run` writes the learned model
    assert main(["render", "--out", str(tmp_path), "--resolution", "50"]) == 0
    before = (tmp_path / "model.json").read_bytes()
    capsys.readouterr()
    assert main(["render", "--out", str(tmp_path), "--resolution", "60"]) == 2
    err = capsys.readouterr().err
    assert "already holds a render" in err and "--overwrite" in err and err.count("\n") == 1
    assert (tmp_path / "model.json").read_bytes() == before  # (--overwrite writes: test_cli's render test)


def test_render_into_a_learn_folder_is_refused(tmp_path, capsys):
    (tmp_path / "model.json").write_text("the learned model")
    assert main(["render", "--out", str(tmp_path), "--resolution", "50"]) == 2
    assert (tmp_path / "model.json").read_text() == "the learned model"


@pytest.mark.parametrize("fmt,name", [("json", "thesis-truth.json"), ("fll", "thesis-truth.fll"),
                                      ("fcl", "thesis-truth.fcl"), ("onnx", "thesis-truth.onnx"),
                                      ("ros", "thesis-truth_nav2.yaml")])
def test_export_refuses_to_overwrite(tmp_path, capsys, fmt, name):
    (tmp_path / name).write_text("an earlier export")  # (a real second ros export: tests/test_ros.py)
    assert main(["export", "thesis-truth", "--format", fmt, "--out", str(tmp_path)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == [name] and (tmp_path / name).read_text() == "an earlier export"
    if fmt == "json":
        assert main(["export", "thesis-truth", "--format", fmt, "--out", str(tmp_path), "--overwrite"]) == 0
        assert tp.load_model(tmp_path / name).fis.relationship_means.tolist() == pytest.approx([0.1, 0.3, 0.8])


def test_plan_and_scenarios_export_refuse_to_overwrite(tmp_path, capsys):
    (tmp_path / "plan.json").write_text("{}")
    assert main(["plan", "--scenario", "approach-1", "--out", str(tmp_path)]) == 2
    assert (tmp_path / "plan.json").read_text() == "{}"
    (tmp_path / "demo.json").write_text("{}")
    assert main(["scenarios", "--export", str(tmp_path)]) == 2
    assert (tmp_path / "demo.json").read_text() == "{}"
    assert "--overwrite" in capsys.readouterr().err


# --------------------------------------------------------------------------- item 3: signals in every phase


@pytest.mark.parametrize("phase,sig", [
    ("initial", signal.SIGINT), ("final", signal.SIGTERM), ("exports", signal.SIGINT), ("figures", signal.SIGTERM),
])
def test_a_signal_in_any_phase_of_learn_leaves_a_resumable_folder(tmp_path, monkeypatch, capsys, phase, sig,
                                                                  gradient_run):
    out = tmp_path / "run"
    cmd = ["learn", "--trainer", "gradient", "--iterations", "2", "--out", str(out), "--no-progress"]
    if phase == "initial":
        _signal_during(monkeypatch, FeedbackReward, "evaluate_model", sig, after=0)
    elif phase == "final":
        _signal_during(monkeypatch, FeedbackReward, "evaluate_model", sig, after=1)
    elif phase == "exports":
        _signal_during(monkeypatch, run_mod, "export_model", sig, after=2)
    else:
        _signal_during(monkeypatch, run_mod, "_figures", sig)
    assert main(cmd) == 128 + sig
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert signal.Signals(sig).name in err and "--resume" in err
    assert (out / "checkpoint.pt").exists() and not (out / "summary.json").exists()  # visibly incomplete
    assert not list(out.glob(".*.tmp"))  # nothing half-written
    monkeypatch.undo()
    assert main(cmd + ["--resume"]) == 0
    resumed = json.loads((out / "summary.json").read_text())
    whole = gradient_run[1]  # the same settings, uninterrupted
    for key in ("iterations", "means_final", "reward_final", "social_map_error_final", "learning_time"):
        assert resumed[key] == whole[key], key
    for name in ("maps.png", "memberships.png", "curves.png", "model.onnx"):
        assert (out / name).stat().st_size > 0
    if phase == "figures":
        stamp = (out / "summary.json").stat().st_mtime_ns
        assert main(cmd + ["--resume"]) == 0  # a complete run: nothing to do, the same summary
        assert (out / "summary.json").stat().st_mtime_ns == stamp and "0 iterations" not in capsys.readouterr().out


def test_approach_study_interrupted_then_resumed_equals_a_whole_one(tmp_path, monkeypatch):
    from trainers.runs import approach_study as ap
    from trainers.runs.approach_study import run_approach_study

    people = PARTICIPANTS[:2]
    _signal_during(monkeypatch, ap, "approach_run", signal.SIGINT, after=1)
    with pytest.raises(tp.Interrupted, match="1 of 2 learner runs are kept") as exc:
        run_approach_study(tmp_path / "a", participants=people, trials=4, figures=False)
    assert exc.value.signum == signal.SIGINT and not (tmp_path / "a" / "approach.json").exists()
    monkeypatch.undo()
    with pytest.raises(tp.OutputExistsError):
        run_approach_study(tmp_path / "a", participants=people, trials=4, figures=False)
    with pytest.raises(tp.FileFormatError, match="another study"):
        run_approach_study(tmp_path / "a", participants=people, trials=5, figures=False, resume=True)
    resumed = run_approach_study(tmp_path / "a", participants=people, trials=4, figures=False, resume=True)
    whole = run_approach_study(tmp_path / "b", participants=people, trials=4, figures=False)

    def strip(doc):  # wall times differ
        for p in doc["participants"]:
            for r in p["learners"].values():
                r.pop("seconds")
        return doc

    assert strip(resumed) == strip(whole)
    assert (tmp_path / "a" / "approach.json").exists()
    # a complete study resumed with other settings is refused, and keeps its approach.json
    with pytest.raises(tp.FileFormatError, match="another study"):
        run_approach_study(tmp_path / "b", participants=people, trials=5, figures=False, resume=True)
    assert (tmp_path / "b" / "approach.json").exists()
    bad = tmp_path / "a" / "partial" / "gradient" / f"{people[0].name}.json"
    doc = json.loads(bad.read_text())
    doc["run"] = {}
    bad.write_text(json.dumps(doc))
    with pytest.raises(tp.FileFormatError, match="field 'run'"):
        run_approach_study(tmp_path / "a", participants=people, trials=4, figures=False, resume=True)


def test_compare_interrupted_exits_cleanly_and_resumes(tmp_path, cache):
    out = tmp_path / "cmp"
    # 500 q iterations per seed: long enough to be under way when the signal comes (each run's start
    # alone is seconds), short enough for make test
    cmd = [sys.executable, "-m", "trainers.cli", "compare", "--trainers", "q", "--seeds", "2", "--interactions",
           "2500", "--noise", "free", "--workers", "2", "--out", str(out), "--cache-dir", str(cache), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.time() + 180
    while not all((out / f"q-free-seed{k}" / "config.json").exists() for k in range(2)):
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=180)
    if proc.returncode == 0:  # the runs finished before the signal: nothing to check on this machine
        pytest.skip("the runs were done before the signal arrived")
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().count("\n") == 0, err
    assert "--resume" in err and not (out / "table_4_1.md").exists()
    from trainers.runs.compare import compare

    with pytest.raises(tp.OutputExistsError, match="--resume"):  # an incomplete comparison is not run over
        compare(trainers=["q"], seeds=2, interactions=2500, noise=("free",), out=str(out), cache_dir=str(cache))
    res = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    runs = json.loads((out / "runs.json").read_text())
    whole = learn(_free(trainer="q", iterations=500, seed=1, out=str(tmp_path / "whole"),
                              cache_dir=str(cache)), progress=False)
    assert runs[1]["means_final"] == whole["means_final"] and runs[1]["learning_time"] == whole["learning_time"]


# --------------------------------------------------------------------------- item 4: a failed run leaves nothing


def test_a_failed_set_up_leaves_no_run_behind(tmp_path, capsys):
    out = tmp_path / "run"
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    assert main(["learn", "--trainer", "q", "--noise-free", "--iterations", "3", "--out", str(out), "--cache-dir",
                 str(not_a_dir), "--no-progress"]) == 2
    assert "cache" in capsys.readouterr().err
    assert not out.exists() or not any((out / n).exists() for n in OUTPUTS)
    assert main(["learn", "--trainer", "q", "--noise-free", "--iterations", "3", "--out", str(out), "--cache-dir",
                 str(tmp_path / "c2"), "--set", "nope=1", "--no-progress"]) == 2
    assert not out.exists() or not any((out / n).exists() for n in OUTPUTS)


def test_a_folder_with_any_part_of_a_run_is_refused(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text("{}")
    (out / "tb").mkdir()
    with pytest.raises(tp.OutputExistsError, match="already holds a run"):
        learn(LearnConfig(trainer="gradient", iterations=1, out=str(out)), progress=False)
    with pytest.raises(tp.InvalidInputError, match="no checkpoint"):
        learn(LearnConfig(trainer="gradient", iterations=1, out=str(out), resume=True), progress=False)
    (out / "notes.txt").write_text("mine")
    learn(LearnConfig(trainer="gradient", iterations=1, out=str(out), overwrite=True), progress=False)
    assert (out / "notes.txt").read_text() == "mine"  # overwrite deletes the run's files only


# --------------------------------------------------------------------------- item 12: checkpoints


class _Payload:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def test_a_checkpoint_that_would_run_code_is_refused(tmp_path, gradient_run):
    shutil.copytree(gradient_run[0], tmp_path, dirs_exist_ok=True)
    touched = tmp_path / "pwned"
    doc = {"format": "torchprox.learn-checkpoint", "x": _Payload(touched)}
    torch.save(doc, tmp_path / "checkpoint.pt", pickle_protocol=pickle.HIGHEST_PROTOCOL)
    with pytest.raises(tp.FileFormatError, match="checkpoint"):
        learn(LearnConfig(trainer="gradient", iterations=2, out=str(tmp_path), resume=True), progress=False)
    assert not touched.exists()


def _valid_checkpoint(tmp_path, run: Path) -> bytes:
    shutil.copytree(run, tmp_path / "valid")
    return (tmp_path / "valid" / "checkpoint.pt").read_bytes()


def test_checkpoint_round_trips_numpy_state_with_weights_only(tmp_path, cache):
    learn(_free(trainer="q", iterations=3, out=str(tmp_path), cache_dir=str(cache)), progress=False)
    doc = read_checkpoint(tmp_path / "checkpoint.pt")
    assert doc["learner"]["q"].shape == (1331, 27) and doc["learner"]["q"].dtype.name == "float64"
    torch.load(tmp_path / "checkpoint.pt", weights_only=True)  # plain data and tensors only


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_checkpoint_loader_fuzz(tmp_path, gradient_run):
    """Mutated checkpoints (bytes, structure) raise only TorchproxError naming the file: 500 cases."""
    _fuzz_checkpoints(tmp_path, gradient_run[0], 500)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_checkpoint_loader_fuzz_long(tmp_path, gradient_run):
    """The same, 10,000 cases (``make test-slow``)."""
    _fuzz_checkpoints(tmp_path, gradient_run[0], 10_000)


def _fuzz_checkpoints(tmp_path, run: Path, examples: int) -> None:
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    good = _valid_checkpoint(tmp_path, run)
    path = tmp_path / "fuzz" / "checkpoint.pt"
    path.parent.mkdir()
    base = torch.load(tmp_path / "valid" / "checkpoint.pt", weights_only=True)

    tensors = st.sampled_from([torch.zeros(2, dtype=torch.bfloat16), torch.ones(3), torch.tensor(True),
                               {"__ndarray__": torch.zeros(2, dtype=torch.bfloat16)}, {"__ndarray__": 5}])
    junk = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=5)
                        | tensors,
                        lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=4), c, max_size=3),
                        max_leaves=6)

    @st.composite
    def mutated(draw):
        kind = draw(st.sampled_from(["truncate", "flip", "structure", "structure"]))
        if kind == "truncate":
            return good[:draw(st.integers(0, len(good) - 1))]
        if kind == "flip":
            data = bytearray(good)
            for _ in range(draw(st.integers(1, 8))):
                i = draw(st.integers(0, len(data) - 1))
                data[i] ^= draw(st.integers(1, 255))
            return bytes(data)
        doc = _copy(base)
        node = doc
        for _ in range(draw(st.integers(0, 3))):  # walk down to a random container
            if isinstance(node, dict) and node:
                key = draw(st.sampled_from(sorted(node, key=str)))
                if isinstance(node[key], (dict, list)) and node[key]:
                    node = node[key]
            elif isinstance(node, list) and node:
                i = draw(st.integers(0, len(node) - 1))
                if isinstance(node[i], (dict, list)) and node[i]:
                    node = node[i]
        if isinstance(node, dict) and node:
            key = draw(st.sampled_from(sorted(node, key=str)))
            if draw(st.booleans()):
                del node[key]
            else:
                node[key] = draw(junk)
        elif isinstance(node, list) and node:
            node[draw(st.integers(0, len(node) - 1))] = draw(junk)
        import io

        buf = io.BytesIO()
        torch.save(doc, buf)
        return buf.getvalue()

    config = LearnConfig(**base["config"])  # the run that resumes: its own settings, not the file's

    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    @given(mutated())
    def check(data):
        path.write_bytes(data)
        try:
            read_checkpoint(path)
            run_mod._load_checkpoint(path.parent, config, build_learner(config.trainer, _SOURCE, seed=config.seed,
                                                                          options=config.options), _SOURCE)
        except tp.TorchproxError as exc:
            assert str(path) in str(exc)

    check()


def _copy(obj):
    if isinstance(obj, dict):
        return {k: _copy(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_copy(v) for v in obj]
    return obj


_BASE = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
_SOURCE = SimulatedFeedback(tp.scenarios.builtin_scenario("learning"), SimulatedPeople(), base=_BASE)


# --------------------------------------------------------------------------- items 2, 5 and 7: every pair, honest words


def test_the_oracle_on_approach_1_runs_and_says_why_it_stopped(tmp_path, capsys):
    assert main(["learn", "--trainer", "oracle", "--scenario", "approach-1", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "0 iterations" in captured.out and "nothing to learn" in captured.err
    assert "READS THE HIDDEN MODEL" in captured.out  # labelled wherever it appears
    assert "reward cache" not in captured.out  # a gradient run uses none
    assert (tmp_path / "curves.png").stat().st_size > 0


def test_words_name_the_option_and_the_unit(tmp_path, capsys, cache):
    with pytest.raises(SystemExit):
        main(["plan", "--scenario", "demo", "--seed", "-3", "--out", str(tmp_path)])
    assert "argument --seed" in capsys.readouterr().err
    assert main(["learn", "--trainer", "q", "--noise-free", "--out", str(tmp_path / "a"), "--cache-dir", str(cache),
                 "--set", "alpah=0.5"]) == 2
    err = capsys.readouterr().err
    assert "alpah" in err and "alpha" in err and "epsilon" in err  # the valid keys are listed
    with pytest.raises(tp.InvalidInputError) as exc:
        LearnConfig(iterations=0)
    assert "None" not in str(exc.value)
    assert main(["learn", "--trainer", "dqn", "--noise-free", "--iterations", "5", "--out", str(tmp_path / "d"),
                 "--cache-dir", str(cache), "--set", "hidden=[8]"]) == 0
    captured = capsys.readouterr()
    assert "30 iterations (5 asked, rounded up to whole episodes)" in captured.out
    assert "learning time" in captured.out  # said as what it means: when the social-map error settled
    assert "settled within 5 % of its final value at iteration" in captured.out or "never left 5 %" in captured.out
    assert "[torchrl]" not in captured.err and "INFO" not in captured.err


def _accepted_scenarios() -> list[str]:
    """The built-in scenarios `learn` accepts (the tuning reward needs people to approach), each
    problem once (``visit-4-inward`` is ``visit-4`` under another name)."""
    seen, names = [], []
    for n in tp.scenarios.BUILTIN_SCENARIOS:
        s = tp.scenarios.builtin_scenario(n)
        doc = {k: v for k, v in s.to_dict().items() if k not in ("name", "description")}
        if s.task != "cross" and doc not in seen:
            seen.append(doc)
            names.append(n)
    return names


_TINY = {"q": {}, "r": {}, "dqn": {"episode_length": 2, "hidden": [8]}, "ac": {"episode_length": 2, "hidden": [8]},
         "gradient": {"fit_steps": 5}, "oracle": {}, "q-answers": {},
         "dqn-answers": {"episode_length": 2, "hidden": [8]}, "gradient-reward": {"restarts": 1}}


@pytest.mark.parametrize("name", _accepted_scenarios())
def test_every_trainer_runs_on_every_scenario_it_accepts(name, tmp_path):
    """Each (trainer, scenario) pair on a tiny budget: the learner steps, gives its model, and
    its curves and maps draw (the part of `learn` that depends on the pair; the whole command for
    every pair is the slow test below)."""
    import matplotlib.pyplot as plt

    from torchprox.plotting import plot_learning_curves, plot_learning_maps

    scenario = tp.scenarios.builtin_scenario(name)
    base = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    # noise-free people: each RL reward is the state's memoised one, not an episode scored per step
    source = SimulatedFeedback(scenario, SimulatedPeople(noise=NOISE_FREE), base=base)
    reward = source.experimenter
    for trainer in LEARNERS:
        learner = build_learner(trainer, source, options=_TINY[trainer])
        planned = learner.planned(learner.config, 2)
        history = []
        while not (learner.done or learner.iteration >= planned):
            history.append({"iteration": learner.iteration + 1, **learner.step()})
        assert all(h["iteration"] <= planned for h in history)
        model = learner.model
        assert isinstance(model, tp.SocialModel)
        assert reward.social_map_error(model) >= 0
        plt.close(plot_learning_curves(history))
    plt.close(plot_learning_maps(scenario, base, model, reward.truth))


@pytest.mark.slow
@pytest.mark.parametrize("trainer", list(LEARNERS))
@pytest.mark.parametrize("name", _accepted_scenarios())
def test_every_trainer_and_scenario_through_the_command(trainer, name, tmp_path, capsys):
    """The whole `torchprox learn` for every pair, 2 iterations (dqn, ac: one 2-step episode)."""
    cmd = ["learn", "--trainer", trainer, "--scenario", name, "--iterations", "2", "--out", str(tmp_path / "run"),
           "--cache-dir", str(tmp_path / "cache"), "--no-progress"]
    for key, value in _TINY[trainer].items():
        cmd += ["--set", f"{key}={json.dumps(value)}"]
    assert main(cmd) == 0, capsys.readouterr().err
    for n in ("summary.json", "model.onnx", "maps.png", "memberships.png", "curves.png"):
        assert (tmp_path / "run" / n).stat().st_size > 0


def test_summary_loader_fuzz(tmp_path, gradient_run):
    """A mutated summary.json (the run's record that `--resume` of a complete run reads back)
    raises only FileFormatError naming the file: 500 cases."""
    from hypothesis import HealthCheck, given, settings
    from test_loaders import mutated_documents  # tests/ is on sys.path (pytest rootdir conftest)

    from trainers.runs.learn import read_summary

    valid = json.loads((gradient_run[0] / "summary.json").read_text())
    path = tmp_path / "summary.json"

    @settings(max_examples=500, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    @given(mutated_documents(valid))
    def check(data):
        path.write_bytes(data)
        try:
            read_summary(path, LearnConfig(trainer="gradient"))
        except tp.TorchproxError as exc:
            assert str(path) in str(exc)

    check()


def test_compare_fills_only_what_short_runs_need(tmp_path, monkeypatch, capsys):
    from trainers.runs.compare import compare

    def no_fill(self, *args, **kwargs):
        raise AssertionError("a 3-iteration comparison must not fill the 1,331 states")

    monkeypatch.setattr(FeedbackReward, "precompute", no_fill)
    result = compare(trainers=["q"], seeds=1, interactions=15, noise=("free",), out=str(tmp_path / "cmp"), workers=1,
                     cache_dir=str(tmp_path / "cache"), progress=True)
    assert result["timing"]["states_computed"] == 0
    assert "plans the states it reaches itself" in capsys.readouterr().err
    cache = json.loads(next((tmp_path / "cache").glob("reward-*.json")).read_text())
    assert 1 <= len(cache["records"]) <= 2 * 3 + 2 + 1  # the runs' states and the truth's
    with pytest.raises(tp.OutputExistsError, match="--resume"):
        compare(trainers=["q"], seeds=1, interactions=15, noise=("free",), out=str(tmp_path / "cmp"), workers=1,
                cache_dir=str(tmp_path / "cache"))
    with pytest.raises(tp.InvalidInputError, match="same comparison"):
        compare(trainers=["q"], seeds=1, interactions=20, noise=("free",), out=str(tmp_path / "cmp"), workers=1,
                cache_dir=str(tmp_path / "cache"), resume=True)
    stray = tmp_path / "cmp" / "ac-seed7"  # a run of an earlier, larger comparison
    stray.mkdir()
    (stray / "config.json").write_text("{}")
    (tmp_path / "cmp" / "notes.txt").write_text("mine")
    compare(trainers=["q"], seeds=1, interactions=15, noise=("free",), out=str(tmp_path / "cmp"), workers=1,
            cache_dir=str(tmp_path / "cache"), overwrite=True)
    assert not stray.exists() and (tmp_path / "cmp" / "notes.txt").read_text() == "mine"
    read_json(tmp_path / "cmp" / "runs.json")  # standard JSON: no Infinity


def test_compare_interrupted_while_filling_keeps_the_filled_states(tmp_path, capfd):
    """Ctrl-C during the reward-cache fill: one Interrupted, the states computed so far kept in
    the cache, and no traceback from the fill's worker processes."""
    import threading

    from trainers.runs.compare import compare

    def send():
        deadline = time.time() + 120
        while not list((tmp_path / "cache").glob("reward-*.json")) and time.time() < deadline:
            time.sleep(0.1)  # the fill saves every 50 states: wait for the first save
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=send, daemon=True).start()
    with pytest.raises(tp.Interrupted, match="while filling the reward cache") as exc:
        compare(trainers=["q"], seeds=1, out=str(tmp_path / "cmp"), workers=2, cache_dir=str(tmp_path / "cache"))
    assert exc.value.signum == signal.SIGINT
    cache = read_json(next((tmp_path / "cache").glob("reward-*.json")))
    assert len(cache["records"]) >= 50
    err = capfd.readouterr().err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
