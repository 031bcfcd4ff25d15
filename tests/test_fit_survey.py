"""``torchprox survey`` (trainers.runs.survey) and ``torchprox fit`` (trainers.runs.fit): a simulated data
collection written as a feedback log, and a model learned from a log alone."""

from __future__ import annotations

import contextlib
import copy
import csv
import io
import json
import math

import pytest
import torch

import torchprox as tp
from torchprox.errors import FileFormatError, InvalidInputError, OutputExistsError
from torchprox.feedback import (
    INTERACTION_RADIUS,
    PRIVATE_RADIUS,
    fit_answers,
    search_means,
    stop_normalised_distance,
)
from torchprox.feedback.log import ANSWERS, COLUMNS, read_interactions
from torchprox.feedback.posterior import LaplacePosterior, MeansPosterior, means_posterior, read_posterior
from torchprox.feedback.tuning import fis_gap, set_relationship_means
from torchprox.io import atomic_write_text
from trainers.cli import main
from trainers.runs.fit import OUTPUTS, SUMMARY_KEYS, fit_log
from trainers.runs.survey import run_survey

TRUE_MEANS = torch.tensor([0.1, 0.3, 0.8], dtype=torch.float64)
INITIAL_MEANS = torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64)


def _model(preset: str) -> tp.SocialModel:
    return tp.SocialModel.from_preset(preset, dtype=torch.float64)


def _boundary_answers(model: tp.SocialModel, log) -> list[str]:
    """The answers of people without noise whose hidden model is ``model``: too_close inside
    ``B_p`` (z < 2), too_far outside ``B_i`` (z > 3), comfortable between."""
    with torch.no_grad():
        z = stop_normalised_distance(model, log.people(), log.heads())
    return ["too_close" if v < PRIVATE_RADIUS else "too_far" if v > INTERACTION_RADIUS else "comfortable"
            for v in z.tolist()]


@pytest.fixture
def quick_onnx(monkeypatch):
    """fit_log with a stand-in for model.onnx: the real export (torch.export) takes seconds, and
    the command-line fit of :func:`cli_fit` checks it; the tests that use this check other things."""
    import trainers.runs.fit

    real = trainers.runs.fit.export_model

    def export(model, path):
        if str(path).endswith(".onnx"):
            return atomic_write_text(path, "ONNX stand-in\n")
        return real(model, path)

    monkeypatch.setattr(trainers.runs.fit, "export_model", export)


def _run(argv: list[str]) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(argv)
    return rc, out.getvalue()


# ---------------------------------------------------------------------------------------- survey

def test_survey_is_deterministic_for_a_seed(tmp_path):
    docs = {name: run_survey(tmp_path / name, people=6, trials=5, seed=seed)
            for name, seed in (("a", 1), ("b", 1), ("c", 2))}
    files = {name: ((tmp_path / name / "feedback.csv").read_bytes(), (tmp_path / name / "survey.json").read_bytes())
             for name in docs}
    assert files["a"] == files["b"]
    assert files["a"][0] != files["c"][0]
    assert json.loads(files["a"][1]) == docs["a"]
    log = read_interactions(tmp_path / "a" / "feedback.csv")
    # the seed draws the people and the stops too, not only the answers
    other = read_interactions(tmp_path / "c" / "feedback.csv")
    assert not log.people().equal(other.people()) and not log.heads().equal(other.heads())
    assert len(log) == docs["a"]["rows"] == 30 and len({r.person for r in log}) == 6
    assert docs["a"]["answers"] == {a: log.count(a) for a in ANSWERS}
    assert (docs["a"]["people"], docs["a"]["trials"], docs["a"]["seed"]) == (6, 5, 1)
    assert (docs["a"]["noise"], docs["a"]["flip"], docs["a"]["truth"]) == (0.10, 0.05, "thesis-truth")
    assert docs["a"]["design"]["head_distance_m"] == [0.5, 3.5]
    assert docs["a"]["population"]["relationship"] == [0.0, 1.0]


def test_noise_free_survey_answers_match_the_truth_boundaries(tmp_path):
    run_survey(tmp_path / "free", people=20, trials=5, seed=3, noise=0.0, flip=0.0)
    log = read_interactions(tmp_path / "free" / "feedback.csv")
    answers = [r.answer for r in log]
    assert answers == _boundary_answers(_model("thesis-truth"), log)
    assert {"comfortable", "too_far"} <= set(answers)  # the staircase walks in from beyond B_i: few too_close
    # the check tells the models apart: thesis-initial's people would have answered otherwise
    assert answers != _boundary_answers(_model("thesis-initial"), log)
    # --truth FILE: the people's hidden model is the file's
    truth = tp.export_model(_model("thesis-initial"), tmp_path / "truth.json")
    doc = run_survey(tmp_path / "other", people=20, trials=5, seed=3, noise=0.0, flip=0.0, truth=str(truth))
    other = read_interactions(tmp_path / "other" / "feedback.csv")
    assert [r.answer for r in other] == _boundary_answers(_model("thesis-initial"), other)
    assert doc["truth"] == str(truth) and doc["noise_free"] is True
    # and the default noise changes some answers at the same stops
    run_survey(tmp_path / "noisy", people=20, trials=5, seed=3)
    noisy = read_interactions(tmp_path / "noisy" / "feedback.csv")
    assert noisy.people().equal(log.people()) and [r.answer for r in noisy] != answers


def test_survey_refuses_an_existing_log_unless_overwrite(tmp_path):
    run_survey(tmp_path, people=2, trials=2, seed=0)
    before = (tmp_path / "feedback.csv").read_bytes()
    with pytest.raises(OutputExistsError, match="feedback.csv"):
        run_survey(tmp_path, people=2, trials=2, seed=1)
    assert (tmp_path / "feedback.csv").read_bytes() == before
    doc = run_survey(tmp_path, people=2, trials=2, seed=1, overwrite=True)
    assert (tmp_path / "feedback.csv").read_bytes() != before and doc["seed"] == 1
    with pytest.raises(InvalidInputError, match="people"):
        run_survey(tmp_path / "x", people=0, trials=2)


# ------------------------------------------------------------------------------------------- fit

@pytest.fixture(scope="module")
def cli_fit(tmp_path_factory):
    """``torchprox survey`` (noise-free, thesis-truth, 20 people x 10 trials: two staircases'
    worth of answers per person) then ``torchprox fit`` of its log, through the command line. How
    close such fits get over seeds is experiments/fit_survey.py's to measure; this checks one."""
    root = tmp_path_factory.mktemp("cli")
    survey = _run(["survey", "--people", "20", "--trials", "10", "--seed", "3", "--noise-free",
                   "--out", str(root / "survey")])
    fit = _run(["fit", str(root / "survey" / "feedback.csv"), "--out", str(root / "fit"), "--steps", "100",
                "--posterior-cells", "20", "--upper-quantile", "0.9", "--no-progress"])
    return root, survey, fit


def test_cli_survey_and_fit_return_0_and_print_what_they_wrote(cli_fit):
    root, (rc_survey, said_survey), (rc_fit, said_fit) = cli_fit
    assert rc_survey == 0 and rc_fit == 0
    assert f"wrote {root / 'survey' / 'feedback.csv'}" in said_survey
    assert f"wrote {root / 'survey' / 'survey.json'}" in said_survey
    assert "20 people x 10 trials = 200 interactions" in said_survey
    for name in ("summary.json", "model.json", "model.fll", "model.fcl", "model.onnx", "memberships.png"):
        assert f"wrote {root / 'fit' / name}" in said_fit, name
    assert "relationship means (Fam, Acq, Str) (0.000, 0.500, 1.000) ->" in said_fit
    assert f"wrote {root / 'fit' / 'posterior.json'}" in said_fit
    # each mean's estimate and 90 % interval, as posterior.json holds them
    post = json.loads((root / "fit" / "posterior.json").read_text())
    assert "parameters with 90 % intervals (grid posterior, prior uniform on the ordered means" in said_fit
    for name, r in post["parameters"].items():
        assert f"{name}  {r['estimate']:8.4f}  [{r['low']:8.4f}, {r['high']:8.4f}]" in said_fit, name
    assert "model_upper: the posterior's 0.9 quantile of the lateral spread" in said_fit


def test_fit_writes_an_upper_quantile_model_that_plans_and_exports_as_any(cli_fit, tmp_path):
    root = cli_fit[0]
    summary = json.loads((root / "fit" / "summary.json").read_text())
    assert summary["upper_quantile"] == 0.9 and summary["upper_fit"]["rms_m"] < 0.02
    upper, fitted = tp.load_model(root / "fit" / "model_upper.json"), tp.load_model(root / "fit" / "model.json")
    assert isinstance(upper, tp.SocialModel) and isinstance(fitted, tp.SocialModel)
    g = torch.tensor([0.0, 1.0]).repeat_interleave(200)
    d, r = torch.linspace(0.0, 8.0, 400), torch.rand(400, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        assert float((upper.fis(g, d, r) - fitted.fis(g, d, r)).mean()) > 0  # wider where unsure
    # the commands take it as any model file
    assert main(["plan", "--scenario", "demo", "--model", str(root / "fit" / "model_upper.json"),
                 "--out", str(tmp_path / "plan")]) in (0, 1)
    assert (tmp_path / "plan" / "plan.json").exists()
    assert main(["export", str(root / "fit" / "model_upper.json"), "--format", "fll", "--out", str(tmp_path)]) == 0
    assert main(["crowd", "--scenario", "crowd-group", "--models", str(root / "fit" / "model_upper.json"),
                 "--episodes", "1", "--out", str(tmp_path / "crowd")]) == 0
    assert (tmp_path / "crowd" / "episodes.json").exists()


def test_fit_of_a_noise_free_survey_moves_the_means_toward_the_truth(cli_fit):
    root = cli_fit[0]
    summary = json.loads((root / "fit" / "summary.json").read_text())
    assert set(SUMMARY_KEYS) <= set(summary)
    log = read_interactions(root / "survey" / "feedback.csv")
    assert summary["log"] == str(root / "survey" / "feedback.csv")
    assert (summary["interactions"], summary["episodes"], summary["steps"]) == (200, 200, 100)
    assert summary["answers"] == {a: log.count(a) for a in ANSWERS}
    assert (summary["parameters"], summary["base"]) == ("means", "thesis-initial")
    assert summary["means_initial"] == INITIAL_MEANS.tolist()
    assert summary["nll_final"] < summary["nll_initial"] and summary["wall_seconds"] > 0
    model = tp.load_model(root / "fit" / "model.json")
    assert isinstance(model, tp.SocialModel)
    means = model.fis.relationship_means.detach().double()
    assert means.tolist() == summary["means_final"]
    before = float((INITIAL_MEANS - TRUE_MEANS).norm())
    assert float((means - TRUE_MEANS).norm()) < 0.5 * before, means
    # the posterior of the same answers: noise-free and 200 answers, the true means inside the intervals
    post = read_posterior(root / "fit" / "posterior.json")
    assert isinstance(post, MeansPosterior) and post.cells == 20 and post.answers == 200
    assert summary["posterior_method"] == "grid"
    for t, name in enumerate(post.names):
        row = summary["posterior"][name]
        assert row["low"] <= float(TRUE_MEANS[t]) <= row["high"], (name, row)
        assert row["fitted"] == summary["means_final"][t]
    truth = _model("thesis-truth")
    assert fis_gap(model, truth) < 0.5 * fis_gap(_model("thesis-initial"), truth)


def test_fit_writes_every_output(cli_fit):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # type: ignore[import-untyped]

    fit = cli_fit[0] / "fit"
    for name in OUTPUTS:
        assert (fit / name).exists(), name
    for name in ("model.fll", "model.fcl", "model.onnx", "memberships.png"):
        assert (fit / name).stat().st_size > 0, name
    assert (fit / "memberships.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(fit.glob(".*.tmp"))  # atomic writes leave no temporary file
    events = EventAccumulator(str(fit / "tb")).Reload()
    assert [e.step for e in events.Scalars("loss/nll")] == [0, 25, 50, 75, 100]
    for term in ("Fam", "Acq", "Str"):
        assert len(events.Scalars(f"mf/relationship/{term}/mean")) == 5, term
    summary = json.loads((fit / "summary.json").read_text())
    assert events.Scalars("mf/relationship/Fam/mean")[-1].value == pytest.approx(summary["means_final"][0])
    assert "mf/plot" in events.Tags()["images"]


def test_fit_refuses_an_existing_output_unless_overwrite(tmp_path, quick_onnx):
    run_survey(tmp_path / "s", people=3, trials=3, seed=0)
    log = tmp_path / "s" / "feedback.csv"
    out = tmp_path / "s"  # beside the log: a fit's files are its own, the log is not one of them
    (out / "summary.json").write_text("{}\n")
    with pytest.raises(OutputExistsError, match="summary.json"):
        fit_log(log, out, steps=0, progress=False)
    assert (out / "summary.json").read_text() == "{}\n" and not (out / "model.json").exists()
    (out / "notes.txt").write_text("mine\n")
    summary = fit_log(log, out, steps=0, progress=False, overwrite=True)
    assert summary["steps"] == 0 and summary["means_final"] == summary["means_start"]
    assert json.loads((out / "summary.json").read_text())["interactions"] == 9
    assert (out / "notes.txt").read_text() == "mine\n" and log.exists()
    with pytest.raises(OutputExistsError, match="already holds a fit"):
        fit_log(log, out, steps=0, progress=False)
    assert _run(["fit", str(log), "--out", str(out), "--steps", "0", "--no-progress"])[0] == 2


def test_fit_refuses_a_bad_log_naming_the_row_and_field(tmp_path, capsys):
    run_survey(tmp_path / "s", people=2, trials=2, seed=0)
    lines = (tmp_path / "s" / "feedback.csv").read_text().splitlines(keepends=True)
    lines[2] = lines[2].replace(",too_far,", ",close,").replace(",comfortable,", ",close,") \
        .replace(",too_close,", ",close,")
    bad = tmp_path / "bad.csv"
    bad.write_text("".join(lines))
    out = tmp_path / "out"
    out.mkdir()
    (out / "model.json").write_text("kept\n")
    with pytest.raises(FileFormatError, match=r"row 3, field 'answer'.*'close'"):
        fit_log(bad, out, overwrite=True, progress=False)
    assert (out / "model.json").read_text() == "kept\n"  # a bad log deletes nothing
    empty = tmp_path / "empty.csv"
    empty.write_text(",".join(COLUMNS) + "\n")
    with pytest.raises(InvalidInputError, match="no interactions"):
        fit_log(empty, out, overwrite=True, progress=False)
    with pytest.raises(FileFormatError, match="cannot read"):
        fit_log(tmp_path / "missing.csv", out, overwrite=True, progress=False)
    with pytest.raises(InvalidInputError, match="parameters"):
        fit_log(bad, out, parameters="some", progress=False)
    capsys.readouterr()
    assert main(["fit", str(bad), "--out", str(out), "--overwrite", "--no-progress"]) == 2
    assert "row 3, field 'answer'" in capsys.readouterr().err


def test_survey_cli_refuses_noise_free_with_noise(tmp_path, capsys):
    assert main(["survey", "--people", "2", "--trials", "2", "--noise-free", "--noise", "0.2",
                 "--out", str(tmp_path)]) == 2
    assert "--noise-free excludes" in capsys.readouterr().err
    assert not (tmp_path / "feedback.csv").exists()


def test_fit_reads_a_hand_written_log_and_no_hidden_model(tmp_path, monkeypatch, quick_onnx):
    """A log written with the csv module, holding only the documented columns (empty reward and
    robot_state cells, \\r\\n line ends): the fit of every parameter reads it, loads no model but
    its base, and equals one fit_answers call from the same start (the chunks are one fit)."""
    people, heads = [], []
    for i, (gender, rel) in enumerate([(0.0, 0.1), (1.0, 0.3), (0.0, 0.8), (1.0, 0.9), (0.0, 0.5)]):
        for d, bearing in ((0.6, 1.2), (0.8, -1.0), (1.1, 1.3), (1.5, -1.2), (2.2, 0.9)):
            # beside the person: the FIS sets the lateral spread (straight ahead, it has no say)
            x, y, heading = 2.0 * i, 1.0, 0.3 * i
            people.append([x, y, 0.0, 0.0, heading, gender, rel])
            heads.append([x + d * math.cos(heading + bearing), y + d * math.sin(heading + bearing)])
    with torch.no_grad():
        z = stop_normalised_distance(_model("thesis-truth"), torch.tensor(people, dtype=torch.float64),
                                     torch.tensor(heads, dtype=torch.float64))
    answers = ["too_close" if v < PRIVATE_RADIUS else "too_far" if v > INTERACTION_RADIUS else "comfortable"
               for v in z.tolist()]
    assert len(set(answers)) == 3
    path = tmp_path / "hand.csv"
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)  # the csv module's defaults: \r\n line ends, minimal quoting
        writer.writerow(COLUMNS)
        for k, ((x, y, vx, vy, heading, gender, rel), (hx, hy), answer) in enumerate(zip(people, heads, answers,
                                                                                                strict=True)):
            yaw = math.atan2(y - hy, x - hx)  # facing the person
            writer.writerow(["1", k, f"visitor {k // 5}", x, y, vx, vy, heading, gender, rel, hx, hy, yaw, hx, hy,
                             answer, "", ""])
    assert b"\r\n" in path.read_bytes() and path.read_text().startswith(",".join(COLUMNS))

    loaded: list[str] = []
    model_preset = tp.SocialModel.from_preset.__func__  # type: ignore[attr-defined]
    fis_preset = tp.SocialFIS.from_preset.__func__  # type: ignore[attr-defined]

    def spy(original):
        def from_preset(cls, name, *args, **kwargs):
            loaded.append(name)
            return original(cls, name, *args, **kwargs)
        return classmethod(from_preset)

    def no_truth(*_args, **_kwargs):
        raise AssertionError("the fit read the people's hidden model")

    monkeypatch.setattr(tp.SocialModel, "from_preset", spy(model_preset))
    monkeypatch.setattr(tp.SocialFIS, "from_preset", spy(fis_preset))
    monkeypatch.setattr("trainers.runs.learn.load_truth", no_truth)
    summary = fit_log(path, tmp_path / "fit", parameters="all", steps=30, progress=False)
    monkeypatch.undo()
    assert "thesis-initial" in loaded and "thesis-truth" not in loaded, loaded
    assert summary["interactions"] == 25 and summary["episodes"] == 25 and summary["parameters"] == "all"
    assert summary["answers"] == {a: answers.count(a) for a in ANSWERS}

    log = read_interactions(path)
    base = _model("thesis-initial")
    start, nll = search_means(base, log)
    # the start is the best-explaining of the base, the coarse search and the fine posterior's mode
    post = means_posterior(base, log, cells=50)
    mode = ((post.index[int(post.probability.argmax())] + 0.5) / 50).tolist()
    assert summary["posterior_mode"] == pytest.approx(mode) and summary["search_means"] == list(start)
    options = {"base": (summary["nll_initial"], None), "search": (nll, start),
               "posterior-mode": (summary["nll_posterior_mode"], mode)}
    assert summary["start"] == min(options, key=lambda k: options[k][0])
    chosen = options[summary["start"]][1]
    expected = copy.deepcopy(base) if chosen is None else set_relationship_means(base, chosen)
    assert summary["means_start"] == expected.fis.relationship_means.tolist()
    fit_answers(expected, log, parameters="all", steps=30)
    fitted = tp.load_model(tmp_path / "fit" / "model.json")
    assert isinstance(fitted, tp.SocialModel)
    moved = 0
    for (name, a), b, b0 in zip(expected.fis.named_parameters(), fitted.fis.parameters(), base.fis.parameters(),
                                strict=True):
        torch.testing.assert_close(b.detach().double(), a.detach(), rtol=0, atol=1e-12, msg=name)
        moved += not torch.equal(b.detach().double(), b0.detach())
    assert moved > 3  # every parameter was free, not just the means
    # and its posterior is Laplace's at the fitted mode, over every parameter
    post = read_posterior(tmp_path / "fit" / "posterior.json")
    assert isinstance(post, LaplacePosterior) and summary["posterior_method"] == "laplace"
    assert set(summary["posterior"]) == set(post.names) and len(post.names) == len(list(base.fis.parameters()))
    for name in post.names:
        row = summary["posterior"][name]
        assert row["low"] <= row["estimate"] <= row["high"], name
    assert post.mode.tolist() == pytest.approx([float(p.detach()) for p in fitted.fis.parameters()])
