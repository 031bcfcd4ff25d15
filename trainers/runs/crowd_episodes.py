"""``torchprox crowd``: the closed-loop comparison of cost models on scenes whose people walk.

Every model drives the same episodes: episode ``e`` of ``--seed S`` has seed ``S + e`` for every
model, so the people start from the same jittered positions at the same speeds (they then react
to the robot each model drives). One episode is :func:`torchprox.crowd.run_episode`.

Files in ``out`` (all written atomically; ``docs/crowd.md``):

* ``episodes.json``: ``{"format": "torchprox.crowd", "version": 1, "config": {...}, "episodes":
  [record, ...]}``, one record per episode (keys :data:`torchprox.crowd.RECORD_KEYS` and a few
  more), sorted by model then seed. It is rewritten atomically as each episode finishes, in
  whichever worker, so an interrupted run keeps every finished episode (only those still running
  are lost) and ``resume=True`` runs only the rest (the config must match).
* ``table.md`` (a row per measure, a column per model) and ``table.csv`` (a row per model): the
  success, collision and timeout rates and the mean, sd and median of every measure (over
  successful episodes for ``time_to_goal_s``).
* ``figures/MODEL-seed-S.png`` (``figures=True``): the episode's trajectories over time.
* ``tb/MODEL`` (``tensorboard=True``): every measure per episode (step = seed) for TensorBoard.
* ``bags/MODEL-seed-S/`` (``bags=True``): the episode as a ROS 2 bag (MCAP;
  :mod:`torchprox.ros.bag`), to open in Foxglove or RViz.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from torchprox.errors import FileFormatError, Interrupted, InvalidInputError
from torchprox.io import atomic_write_text, read_json
from torchprox.validate import check_choice, check_int
from trainers.runs.folders import RunFolder
from trainers.runs.interrupts import signal_name
from trainers.runs.parallel import run_jobs
from trainers.runs.tensorboard import summary_writer

__all__ = ["MEASURES", "run_crowd", "summarise"]

#: The measures the table summarises (mean, sd, median), in its column order.
MEASURES = ("time_to_goal_s", "path_length_m", "spl", "min_person_distance_m", "min_ttc_s", "space_compliance",
            "intimate_time_fraction", "personal_time_fraction", "mean_jerk", "interaction_degree",
            "unacceptable_degree")
_FORMAT = "torchprox.crowd"
_FILES = ("episodes.json", "table.md", "table.csv")


def _job(job: dict[str, Any]) -> dict[str, Any]:
    """One episode (a spawned worker's unit): returns its record; draws its figure if asked."""
    import torch

    from torchprox.crowd import cost_model, run_episode
    from torchprox.scenarios import Scenario

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small tensors: one thread is fastest, and workers do not fight over cores
    try:
        scenario = Scenario.from_dict(job["scenario"], "scenario")
        name, model = cost_model(job["model"])
        ep = run_episode(scenario, model, name=name, seed=job["seed"], planner=job["planner"],
                         optimal_length_m=job["optimal_length_m"], keep_maps=bool(job.get("bag")))
    finally:
        torch.set_num_threads(threads)
    if job["figure"]:
        from torchprox.plotting import plot_episode, save_figure

        save_figure(plot_episode(scenario, ep), job["figure"])
    if job.get("bag"):
        episode_bag(job["bag"], scenario, ep)
    return ep.record


def episode_bag(path: str | Path, scenario, ep) -> Path:
    """An episode as a ROS 2 bag (:func:`torchprox.ros.bag.write_bag`): the robot's pose at every
    step, each plan, the people at every step, the model's social costs at every replan."""
    from torchprox.ros.bag import write_bag

    poses = [(float(t), float(p[0]), float(p[1]), float(p[2])) for t, p in zip(ep.times, ep.robot, strict=True)]
    return write_bag(path, scenario.grid(), poses=poses,
                     paths=ep.plans, people=list(zip(ep.times.tolist(), ep.people, ep.present, strict=True)),
                     maps=ep.maps, overwrite=True)


def summarise(records: list[dict[str, Any]], models: list[str]) -> list[dict[str, Any]]:
    """Per model: ``episodes``, ``success_rate``, ``collision_rate``, ``timeout_rate`` and for each
    of :data:`MEASURES` its ``_mean``, ``_sd`` (sample, n - 1) and ``_median`` over the episodes
    where it is defined (``time_to_goal_s`` on successes only, ``min_ttc_s`` where some approach
    was on a collision course)."""
    rows = []
    for m in models:
        rs = [r for r in records if r["model"] == m]
        row: dict[str, Any] = {"model": m, "episodes": len(rs)}
        for key in ("success", "collision", "timeout"):
            row[f"{key}_rate"] = float(np.mean([r[key] for r in rs])) if rs else math.nan
        for key in MEASURES:
            v = np.array([r[key] for r in rs if r[key] is not None], dtype=float)
            row[f"{key}_n"] = len(v)
            row[f"{key}_mean"] = float(v.mean()) if len(v) else math.nan
            row[f"{key}_sd"] = float(v.std(ddof=1)) if len(v) > 1 else math.nan
            row[f"{key}_median"] = float(np.median(v)) if len(v) else math.nan
        rows.append(row)
    return rows


def _fmt(x: float, digits: int = 3) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}f}"


_LABELS = {
    "time_to_goal_s": "time to goal (s; successes)", "path_length_m": "path length (m)", "spl": "SPL",
    "min_person_distance_m": "closest person, centre to centre (m)",
    "min_ttc_s": "least time to collision (s; where some approach was on a collision course)",
    "space_compliance": "space compliance (time within 0.5 m; 0 is best)",
    "intimate_time_fraction": "time in the intimate band (< 0.45 m)",
    "personal_time_fraction": "time in the personal band (0.45-1.2 m)", "mean_jerk": "mean jerk (m/s^3)",
    "interaction_degree": "interaction degree ID (sum over people of how deep into B_i the robot came)",
    "unacceptable_degree": "unacceptable degree UD (private-area intrusion, m)",
}


def _markdown(rows: list[dict[str, Any]], scenario: str, planner: str) -> str:
    """One row per measure, one column per model: the rates, then each measure as ``mean ± sd
    (median)`` over the episodes where it is defined (with their count where that differs)."""
    lines = [(f"Scenario `{scenario}`, planner `{planner}`; each measure as mean ± sd (median) over the episodes "
              "where it is defined, with their number n where that is not every episode."), "",
             "| measure | " + " | ".join(r["model"] for r in rows) + " |", "|---|" + "---|" * len(rows),
             "| episodes | " + " | ".join(str(r["episodes"]) for r in rows) + " |"]
    for key in ("success", "collision", "timeout"):
        lines.append(f"| {key} rate | " + " | ".join(_fmt(r[key + "_rate"], 2) for r in rows) + " |")
    for key in MEASURES:
        cells = []
        for r in rows:
            cell = f"{_fmt(r[key + '_mean'])} ± {_fmt(r[key + '_sd'])} ({_fmt(r[key + '_median'])})"
            if r[key + "_n"] != r["episodes"]:
                cell += f", n={r[key + '_n']}"
            cells.append(cell)
        lines.append(f"| {_LABELS[key]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _resumed(path: Path, config: dict[str, Any]) -> list[dict[str, Any]]:
    """The records an interrupted run of the same ``config`` kept in ``path`` (``episodes.json``)."""
    doc = read_json(path, "episodes file")
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
        raise FileFormatError(f"{path}: not a torchprox crowd run")
    if doc.get("config") != config:
        raise InvalidInputError(f"{path}: resume needs the same scenario, models, planner and seed as the "
                                "interrupted run")
    kept = doc.get("episodes")
    if not isinstance(kept, list) or not all(isinstance(r, dict) and isinstance(r.get("model"), str)
                                             and isinstance(r.get("seed"), int) for r in kept):
        raise FileFormatError(f"{path}: 'episodes' must be a list of records with a model and a seed")
    return kept


def _write_tensorboard(folder: Path, names: list[str], done: list[dict[str, Any]]) -> None:
    """Every record's measures under ``folder/MODEL`` (step = seed), written afresh."""
    import shutil

    shutil.rmtree(folder, ignore_errors=True)  # every record is written afresh each time
    for n in names:
        with summary_writer(folder / n) as w:
            for r in (r for r in done if r["model"] == n):
                for key in ("success", "collision", *MEASURES):
                    if r[key] is not None:
                        w.add_scalar(f"crowd/{key}", float(r[key]), r["seed"])


def run_crowd(*, scenario: str = "crowd-crossing", models: tuple[str, ...] = ("none", "ros-proxemic", "thesis-initial"),
              episodes: int = 10, seed: int = 0, out: str = "results/crowd", planner: str = "grid", workers: int = 1,
              figures: bool = True, tensorboard: bool = False, bags: bool = False, overwrite: bool = False,
              resume: bool = False, progress: bool = False) -> dict[str, Any]:
    """Run ``episodes`` closed-loop episodes of ``scenario`` for every model (module docstring).

    Args:
        scenario: a built-in crowd scene (``torchprox scenarios``) or a scenario file (task ``cross``).
        models: names for :func:`torchprox.crowd.cost_model` (``none``, ``ros-proxemic``, presets,
            model files); distinct.
        episodes: episodes per model (>= 1); seeds ``seed .. seed + episodes - 1``.
        seed: the first seed (>= 0).
        out: the output folder.
        planner: ``grid`` or ``trrt``.
        workers: spawned processes (1: this process).
        figures, tensorboard: draw a figure per episode; write TensorBoard scalars.
        bags: write each episode as a ROS 2 bag, ``bags/MODEL-seed-S/`` (needs
            ``torchprox[bag]``; :func:`episode_bag`).
        overwrite, resume: replace an earlier run's files (its figures and TensorBoard files are
            deleted first); continue an interrupted run with the same settings.
        progress: a progress bar on stderr.

    Returns:
        ``{"records", "rows", "markdown", "written"}``.

    Raises:
        OutputExistsError: ``out`` holds a run and neither ``overwrite`` nor ``resume`` was given.
        InvalidInputError, FileFormatError: bad arguments; ``resume`` with other settings.
        Interrupted: SIGINT or SIGTERM arrived (what finished is kept; ``resume=True`` goes on).
    """
    from torchprox.crowd import cost_model, optimal_length
    from torchprox.planning import PLANNERS
    from torchprox.scenarios import CrowdSettings, load_scenario

    check_int("episodes", episodes, at_least=1)
    check_int("seed", seed, at_least=0)
    check_int("workers", workers, at_least=1)
    check_choice("planner", planner, tuple(PLANNERS))
    models = tuple(models)
    if not models or len(set(models)) != len(models):
        raise InvalidInputError(f"models: give one or more distinct models, got {list(models)}")
    names = [cost_model(m)[0] for m in models]  # every model loads before any work
    if len(set(names)) != len(names):
        raise InvalidInputError(f"models: two models have the same name ({names}); rename a model file")
    sc = load_scenario(scenario)
    if sc.task != "cross" or sc.goal is None:
        raise InvalidInputError(f"scenario {sc.name!r}: the closed loop drives start to goal (task 'cross'), got "
                                f"task {sc.task!r}")
    out_dir = Path(out)
    path = out_dir / "episodes.json"
    config = {"scenario": sc.to_dict(), "models": list(models), "planner": planner, "seed": seed}
    done: list[dict[str, Any]] = []
    # the records are the marker: a resume goes on from them, or starts a run in an empty folder
    if bags:
        from torchprox.ros.bag import require_rosbags

        require_rosbags()  # a missing rosbags says so before any episode
    held = RunFolder(out_dir, "a crowd run", (*_FILES, "figures", "tb", "bags"), summary="table.md",
                     resumable=True).claim(
        overwrite=overwrite, resume=resume)
    if resume and held and not path.exists():
        raise InvalidInputError(f"--resume: {out_dir} holds no episodes.json (it holds {', '.join(held)}); "
                                "--overwrite starts the run afresh")
    if path.exists() and resume:
        done = _resumed(path, config)
    have = {(r["model"], r["seed"]) for r in done}
    l_opt = optimal_length(sc)
    fig_dir = out_dir / "figures"
    jobs = [{"scenario": sc.to_dict(), "model": m, "seed": s, "planner": planner, "optimal_length_m": l_opt,
             "figure": str(fig_dir / f"{n}-seed-{s}.png") if figures else None,
             "bag": str(out_dir / "bags" / f"{n}-seed-{s}") if bags else None}
            for m, n in zip(models, names, strict=False) for s in range(seed, seed + episodes) if (n, s) not in have]
    bar = None
    if progress:
        from tqdm import tqdm

        duration = (sc.crowd or CrowdSettings()).duration_s
        print(f"crowd on {sc.name}: {len(jobs)} episodes to run ({len(models)} model{'s' if len(models) > 1 else ''} "
              f"x {episodes} seeds{f', {len(done)} kept' if done else ''}), each up to {duration:g} s of "
              f"simulated time, with {workers} worker{'s' if workers > 1 else ''} (the bar shows the time left)",
              file=sys.stderr, flush=True)
        bar = tqdm(total=len(jobs) + len(done), initial=len(done), desc=f"crowd {sc.name}", unit="episode",
                   file=sys.stderr, leave=False)
    order = {n: i for i, n in enumerate(names)}

    def save(records: list[dict[str, Any]]) -> None:
        records.sort(key=lambda r: (order.get(r["model"], len(order)), r["seed"]))
        doc = {"format": _FORMAT, "version": 1, "config": config, "episodes": records}
        atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")

    kept = len(done)

    def keep(_index: int, record: dict[str, Any]) -> None:
        """Every finished episode into episodes.json at once, whatever the workers: an interrupt
        then loses only the episodes that were still running."""
        done.append(record)
        save(done)

    try:
        run_jobs(_job, jobs, workers=workers, on_result=keep,
                 progress=(lambda d, t: bar.update(1)) if bar is not None else None)
    except Interrupted as exc:
        raise Interrupted(f"{signal_name(exc.signum)}: {len(done) - kept} of the {len(jobs)} episodes of this run "
                          f"finished and are kept in {path} with the {kept} kept before; rerun with --resume to run "
                          "the rest", exc.signum) from None
    finally:
        if bar is not None:
            bar.close()
    if not jobs:
        save(done)
    wanted = range(seed, seed + episodes)  # a resume with fewer episodes keeps the rest in the file only
    rows = summarise([r for r in done if r["seed"] in wanted], names)
    markdown = _markdown(rows, sc.name, planner)
    written = [path, atomic_write_text(out_dir / "table.md", markdown), atomic_write_text(out_dir / "table.csv",
                                                                                            _csv(rows))]
    if tensorboard:
        _write_tensorboard(out_dir / "tb", names, done)
        written.append(out_dir / "tb")
    return {"records": done, "rows": rows, "markdown": markdown, "written": written}
