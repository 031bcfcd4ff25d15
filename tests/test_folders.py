"""The one output-folder protocol (trainers.runs.folders.RunFolder), the planner table and the
shared static map: the rules every command and caller relies on."""

from __future__ import annotations

import os

import numpy as np
import pytest

import torchprox as tp
from torchprox.planning import PLANNERS, TRRTConfig, static_map
from trainers.runs.folders import RunFolder


def _folder(tmp_path, **kw) -> RunFolder:
    return RunFolder(tmp_path / "out", "a run", ("summary.json", "model.json", "tb", "checkpoint.pt"),
                     summary="summary.json", **kw)


def test_a_folder_holding_a_run_is_refused_unless_asked(tmp_path):
    f = _folder(tmp_path, resumable=True, marker="checkpoint.pt")
    assert f.claim() == [] and (tmp_path / "out").is_dir()  # created, nothing held
    (tmp_path / "out" / "model.json").write_text("{}")
    (tmp_path / "out" / "notes.txt").write_text("mine")
    with pytest.raises(tp.OutputExistsError, match=r"already holds a run \(model\.json\): pass --resume"):
        f.claim()
    with pytest.raises(tp.InvalidInputError, match="exclude each other"):
        f.claim(overwrite=True, resume=True)
    with pytest.raises(tp.InvalidInputError, match="holds no checkpoint.pt"):
        f.claim(resume=True)
    assert f.claim(overwrite=True) == ["model.json"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["notes.txt"]  # only the run's files go


def test_overwrite_deletes_the_summary_first_and_the_marker_last(tmp_path, monkeypatch):
    f = _folder(tmp_path, resumable=True, marker="checkpoint.pt")
    out = tmp_path / "out"
    out.mkdir()
    for n in ("checkpoint.pt", "model.json", "summary.json"):
        (out / n).write_text("x")
    (out / "tb").mkdir()
    order = []
    real = os.unlink

    def unlink(path, *a, **k):
        order.append(os.path.basename(path))
        return real(path, *a, **k)

    monkeypatch.setattr(os, "unlink", unlink)
    f.claim(overwrite=True)
    assert order[0] == "summary.json" and order[-1] == "checkpoint.pt", order
    f.mark_incomplete()  # nothing left to remove: no error


def test_a_command_without_resume_says_so_and_offers_overwrite(tmp_path):
    f = _folder(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "summary.json").write_text("{}")
    with pytest.raises(tp.OutputExistsError, match="pass --overwrite to replace it"):
        f.claim()
    with pytest.raises(tp.InvalidInputError, match="cannot resume"):
        f.claim(resume=True)


def test_out_that_is_a_file_or_not_writable_fails_before_any_work(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(tp.InvalidInputError, match="is a file, not a folder"):
        RunFolder(tmp_path / "file", "a fit", ("summary.json",)).claim()
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # root writes anywhere: make the folder's parent a file instead
            target = tmp_path / "file" / "sub"
        else:
            target = locked / "sub"
        with pytest.raises(tp.InvalidInputError, match="cannot write to --out"):
            RunFolder(target, "a fit", ("summary.json",)).claim()
    finally:
        locked.chmod(0o700)


def test_every_planner_of_the_table_plans_the_same_empty_room():
    scenario = tp.builtin_scenario("demo")
    sm = static_map(scenario)
    cost = np.where(sm.lethal, np.inf, 0.0)
    start, goal = scenario.start, scenario.goal
    for name, planner in PLANNERS.items():
        assert planner.name == name and planner.description
        res = planner.plan(cost, sm.grid, start, goal, config=TRRTConfig(), seed=0, cost_weight=4.0)
        assert res.success, name
        assert np.allclose(res.path[0], start) and np.allclose(res.path[-1], goal), name
        assert planner.max_cost(TRRTConfig(c_max=0.5)) == (0.5 if planner.cost_bounded else np.inf)


def test_the_static_map_is_built_once_and_cannot_be_changed():
    a = tp.builtin_scenario("cross-room")
    first, again = static_map(a), static_map(tp.builtin_scenario("cross-room"))
    assert first is again
    with pytest.raises(ValueError, match="read-only"):
        first.lethal[0, 0] = False
    assert first.lethal[0, 0] and first.lethal.shape == first.grid.shape  # the walls are lethal
    moved = tp.Scenario(name="other", description="cross-room with a box", task="cross", people=a.people,
                        start=a.start, goal=a.goal, room=a.room, obstacles=(((0.2, 0.2), (0.6, 0.6)),))
    assert static_map(moved) is not first and static_map(moved).boxes.any()
