"""Every learner on the same simulated people, over seeds and noise levels: ``torchprox compare``.

The honest comparison (decisions 17-19). Every learner learns from the same people (the
hidden model ``thesis-truth`` or ``truth``), noise-free and under the default noise (10 % on the
boundaries, 5 % flipped answers), for ``seeds`` seeds each; the budget is counted in
*interactions* (one person approached once; an RL iteration or a gradient episode on the
five-person task costs five, decision 18). Each run is :func:`trainers.runs.learn.learn`, in a process
pool or on a Ray cluster (:mod:`trainers.runs.parallel`), one torch thread per process, in
``out/<trainer>-<noise>-seed<k>/``. Per run, measured by the experimenter with the hidden model
(no learner sees these):

- ``fis_gap_ratio``: :func:`torchprox.feedback.tuning.fis_gap` of the final model over the initial one (the
  lateral spread's mean error over the whole input space);
- ``held_out_map_error``: :func:`torchprox.feedback.held_out_map_error`, the social-map error on
  20 scenes drawn from the population, none of them seen in learning (x 1e-3);
- ``interactions_to_50pct`` and ``interactions_to_20pct``: the interactions after which the FIS gap
  stays at or below 50 % (20 %) of its initial value to the end of the run (None: not within the
  budget);
- ``too_close_answers``: the discomfort learning caused.

``out/comparison.md`` and ``.csv`` give the median and the spread (min-max) over the seeds per
learner and noise level; ``out/gap_curves.png`` and TensorBoard (``out/tb/<trainer>-<noise>``,
tag ``fis_gap_ratio/median`` against interactions) the gap's median curve. The ``oracle`` reads the
hidden model: its rows say so, and it asks nobody (0 interactions).

Thesis Table 4.1 in the thesis' own protocol (noise-free people; learning time, social-map error,
reward error, exploration rate) is ``out/table_4_1.md`` and ``.csv``, from the noise-free runs, with
the thesis' numbers beside. Noise-free, the grid planner's ``dL`` is exactly 0 at the true means,
so ``R`` spikes there (2,942 against a median 4.5): an artefact of the deterministic simulator
that the RL learners can exploit (docs/learning.md); under noise it is gone.

Before the runs, the shared reward cache of the noise-free problem is filled (all 1,331 states, in
worker processes) when the noise-free RL runs could need more states than are missing.
``out/compare.json`` records the timings. An existing comparison in ``out`` is refused unless
``overwrite`` or ``resume`` (each run folder resumes exactly; complete runs are read back). A
signal stops the fill or the runs (each checkpoints) and raises
:class:`~torchprox.errors.Interrupted`.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from torchprox.errors import InvalidInputError
from torchprox.feedback.tuning import N_STATES, TRUE_MEANS, FeedbackReward, default_cache_dir, state_of
from torchprox.io import atomic_write_text
from torchprox.scenarios import load_scenario
from torchprox.validate import check_int, check_names
from trainers.learners.base import LEARNERS
from trainers.runs.estimate import describe, run_seconds
from trainers.runs.folders import RunFolder
from trainers.runs.interrupts import Stop, interrupts_raise, signal_name
from trainers.runs.learn import OUTPUTS, Interrupted, LearnConfig, json_safe, learn, planned_iterations, quiet_torchrl
from trainers.runs.parallel import run_jobs
from trainers.runs.tensorboard import summary_writer

__all__ = ["NOISE_LEVELS", "THESIS_TABLE_4_1", "compare", "measured_run"]

#: Thesis Table 4.1: learning time (iterations), converged social-map error (x 1e-3), reward
#: error, exploration rate (%) (the measures the thesis reports).
THESIS_TABLE_4_1 = {
    "q": (2390, 2.2723, 4.486, 26.96),
    "r": (2112, 7.6772, 8.160, 28.09),
    "ac": (2581, 1.3968, 4.497, 43.05),
    "dqn": (1840, 1.7872, 4.755, 29.56),
}


#: What :func:`compare` writes into ``out`` itself (beside the run folders).
COMPARE_OUTPUTS = ("comparison.json", "comparison.csv", "comparison.md", "table_4_1.csv", "table_4_1.md",
                   "gap_curves.png", "runs.json", "compare.json")


#: The noise levels of a comparison: name -> (boundary sd, flip probability).
NOISE_LEVELS = {"free": (0.0, 0.0), "default": (0.10, 0.05)}


def measured_run(config: LearnConfig) -> dict[str, Any]:
    """One :func:`~trainers.runs.learn.learn` run on one torch thread, and its experimenter's
    measures (module docstring): the run's ``summary.json`` content plus ``gap_curve`` ((interactions,
    FIS-gap ratio) pairs from 0), ``fis_gap_ratio``, ``interactions_to_50pct``,
    ``interactions_to_20pct`` and ``held_out_map_error``. A complete run in ``config.out`` with
    ``config.resume`` is read back, not rerun. What the comparison and the sweeps run per job."""
    import torch

    from torchprox import SocialModel, load_model
    from torchprox.feedback import held_out_map_error
    from trainers.runs.learn import load_truth, read_checkpoint

    torch.set_num_threads(1)
    quiet_torchrl()  # its INFO lines would reach the terminal
    summary = learn(config, progress=False)
    summary.pop("written", None)
    out = Path(config.out)
    history = read_checkpoint(out / "checkpoint.pt")["history"]
    g0 = summary["fis_gap_initial"]
    curve = [(0, 1.0)] + [(int(h.get("feedback/interactions", 0)), h["fis_gap/value"] / g0) for h in history
                          if "fis_gap/value" in h]
    summary["gap_curve"] = curve
    summary["fis_gap_ratio"] = summary["fis_gap_final"] / g0
    for pct in (50, 20):
        summary[f"interactions_to_{pct}pct"] = _stays_below(curve, pct / 100)
    truth = load_truth(config.truth)
    learned = load_model(out / "model.json")
    assert isinstance(learned, SocialModel)  # learn writes the SocialModel it tuned
    summary["held_out_map_error"] = held_out_map_error(learned, truth)
    return summary


def _stays_below(curve: list[tuple[int, float]], level: float) -> int | None:
    """The interactions after which the ratio stays at or below ``level`` to the end, or None."""
    at = None
    for n, r in curve:
        if r <= level:
            at = n if at is None else at
        else:
            at = None
    return at


def _check_resumable(out_dir: Path, settings: dict[str, Any], folders: list[Path]) -> None:
    """``resume`` continues only the same comparison, and only run folders that are runs."""
    from torchprox.errors import FileFormatError
    from torchprox.io import read_json

    path = out_dir / "comparison.json"
    if path.exists():
        theirs = read_json(path, "comparison settings")
        if theirs != settings:
            raise InvalidInputError(f"{path}: --resume continues the same comparison, and this one differs "
                                    f"({theirs} here, {settings} asked); --overwrite starts afresh")
    for folder in folders:
        if any((folder / n).exists() for n in OUTPUTS) and not (folder / "checkpoint.pt").exists():
            raise FileFormatError(f"{folder}: holds part of a run but no checkpoint.pt, so it cannot be resumed; "
                                  "--overwrite starts the comparison afresh")


def _bar(progress: bool, total: int, desc: str, unit: str):
    """A tqdm bar on stderr (counts, rate, time left), or None without ``progress``."""
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False)


def _fmt(values: list[float | None], scale: float = 1.0, digits: int = 3) -> str:
    vals = [v * scale for v in values if v is not None]
    if not vals:
        return "n/a"
    sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return f"{statistics.mean(vals):.{digits}f} ± {sd:.{digits}f}"


def _run_estimate(config: LearnConfig, people: int) -> float:
    """Seconds one run of the comparison takes on one core (:mod:`trainers.runs.estimate`): its
    iterations, plus some 15 s of set-up, evaluation and figures."""
    iterations = planned_iterations(config.trainer, config.iterations)
    noisy = config.noise > 0 or config.flip > 0
    return 15.0 + run_seconds(config.trainer, iterations, people=people, noisy=noisy)


def _budget(trainer: str, interactions: int | None, people: int) -> int | None:
    """The iterations of ``trainer`` for ``interactions`` (None: the learner's own default)."""
    if interactions is None:
        return None
    if getattr(LEARNERS[trainer], "reads_hidden_model", False):
        return None  # the oracle asks nobody: its own steps
    return max(1, interactions // people)


def _median(values: list[float | None]) -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "not within budget"
    return f"{statistics.median(vals):.3g}" + (f" [{min(vals):.3g}, {max(vals):.3g}]" if len(vals) > 1 else "") \
        + (f" ({len(vals)} of {len(values)})" if len(vals) < len(values) else "")


def compare(*, trainers=tuple(LEARNERS), seeds: int = 10, interactions: int | None = None,
            noise: tuple[str, ...] = ("free", "default"), scenario: str = "learning", truth: str | None = None,
            out: str = "results/compare", workers: int = 2, cache_dir: str | None = None, overwrite: bool = False,
            resume: bool = False, ray: str | None = None, progress: bool = False) -> dict[str, Any]:
    """Run ``trainers`` x ``noise`` x ``seeds`` on the same people (module docstring); returns the
    table rows and the per-run summaries.

    Args:
        trainers: names of :data:`~trainers.learners.base.LEARNERS`.
        seeds: seeds 0 .. seeds-1 of each learner (of its people too: the same people for every learner).
        interactions: the budget of every learner in interactions (None: each learner's default,
            100 for gradient and 25,000, the thesis' 5,000 iterations, for the RL learners).
        noise: names of :data:`NOISE_LEVELS`.
        scenario, truth: the task and the people's hidden model (a model file; None: thesis-truth).
        out, workers, cache_dir, overwrite, resume, ray, progress: where and how (module docstring;
            with ``ray`` the cluster's nodes must see ``cache_dir`` and ``out``).

    Raises:
        OutputExistsError: ``out`` holds a comparison or a run, and neither ``overwrite`` nor
            ``resume`` was given (checked before any work).
        Interrupted: SIGINT or SIGTERM arrived; ``resume=True`` continues.
    """
    trainers = check_names("trainers", trainers, LEARNERS)
    noise = check_names("noise", noise, tuple(NOISE_LEVELS))
    check_int("seeds", seeds, at_least=1)
    check_int("workers", workers, at_least=1)
    if interactions is not None:
        check_int("interactions", interactions, at_least=1)
    if overwrite and resume:
        raise InvalidInputError("resume and overwrite exclude each other")

    def say(msg: str) -> None:
        if progress:
            print(msg, file=sys.stderr, flush=True)

    task = load_scenario(scenario)
    n_people = int(task.people.shape[0])
    out_dir = Path(out)
    folders = {(t, z, k): out_dir / f"{t}-{z}-seed{k}" for t in trainers for z in noise for k in range(seeds)}
    runs_here = sorted(f for f in out_dir.glob("*-seed*") if f.is_dir() and any((f / n).exists() for n in OUTPUTS))
    # the comparison's own files and every run folder of an earlier one: all of it is deleted by
    # overwrite before any work, so that an interrupted fresh start is visibly incomplete
    outputs = (*COMPARE_OUTPUTS, "tb", *(f.name for f in runs_here))
    RunFolder(out_dir, "a comparison", outputs, summary="compare.json", resumable=True).claim(
        overwrite=overwrite, resume=resume)
    settings = {"format": "torchprox.compare", "version": 2, "trainers": list(trainers), "seeds": seeds,
                "interactions": interactions, "noise": list(noise), "scenario": scenario, "truth": truth}
    if resume:
        _check_resumable(out_dir, settings, list(folders.values()))
    settings_path = atomic_write_text(out_dir / "comparison.json", json.dumps(settings, indent=1) + "\n")
    cache = str(default_cache_dir() if cache_dir is None else cache_dir)
    t0 = time.perf_counter()
    from trainers.runs.learn import load_truth

    reward = FeedbackReward(task, truth=load_truth(truth), cache_dir=cache)  # the noise-free runs' cache
    cold = N_STATES - len(reward)
    rl = [t for t in trainers if LEARNERS[t].uses_reward_cache] if "free" in noise else []
    # each RL iteration plans at most two states it has not seen (the step's and the greedy end's)
    bound = sum(seeds * (2 * planned_iterations(t, _budget(t, interactions, n_people)) + 2) for t in rl)
    computed = _fill_cache(reward, rl, cold, bound, workers, progress, say)
    fill_seconds = time.perf_counter() - t0
    truth_reward = reward(state_of(TRUE_MEANS)).reward
    reward.save()
    configs = []
    for (t, z, k), folder in folders.items():
        again = resume and (folder / "checkpoint.pt").exists()
        sd, flip = NOISE_LEVELS[z]
        configs.append(LearnConfig(trainer=t, scenario=scenario, iterations=_budget(t, interactions, n_people), seed=k,
                                   out=str(folder), cache_dir=cache, overwrite=overwrite, resume=again, truth=truth,
                                   noise=sd, flip=flip))
    work = sum(_run_estimate(c, n_people) for c in configs)
    say(f"running {len(configs)} learning runs ({', '.join(trainers)} x noise {', '.join(noise)} x {seeds} seeds) "
        + (f"on the Ray cluster at {ray}" if ray else f"with {workers} worker{'s' if workers > 1 else ''}")
        + (f"; {sum(c.resume for c in configs)} resumed" if resume else "")
        + f": {describe(work)} of one core's work"
        + ("" if ray else f", {describe(work / min(workers, len(configs)))} on {min(workers, len(configs))} "
           "free cores")
        + " (resumed runs count whole; the bar shows the time left)")
    bar = _bar(progress, len(configs), "compare", "run")
    try:
        summaries = run_jobs(measured_run, configs, workers=workers, ray=ray,
                             progress=(lambda d, n: bar.update(d - bar.n)) if bar else None)
    except Interrupted as exc:
        raise Interrupted(f"{exc}; rerun with --resume to complete the comparison", exc.signum) from None
    finally:
        if bar is not None:
            bar.close()
    for c, sm in zip(configs, summaries, strict=False):
        sm["noise_level"] = next(z for z, v in NOISE_LEVELS.items() if v == (c.noise, c.flip))
    rows = _rows(trainers, noise, summaries)
    header = list(rows[0])
    written = [settings_path, atomic_write_text(out_dir / "comparison.csv", _csv(header, rows)),
               atomic_write_text(out_dir / "comparison.md", _md(header, rows))]
    thesis_rows = _table_4_1(trainers, [sm for sm in summaries if sm["noise_level"] == "free"], truth_reward)
    if thesis_rows:
        th = list(thesis_rows[0])
        written += [atomic_write_text(out_dir / "table_4_1.csv", _csv(th, thesis_rows)),
                    atomic_write_text(out_dir / "table_4_1.md", _TABLE_4_1_NOTE + _md(th, thesis_rows))]
    written += _curves(out_dir, trainers, noise, summaries)
    written.append(atomic_write_text(out_dir / "runs.json", json.dumps(json_safe(summaries), indent=1,
                                                                       allow_nan=False) + "\n"))
    timing = {"fill_seconds": fill_seconds, "states_computed": computed, "states_missing_before": cold,
              "total_seconds": time.perf_counter() - t0, "workers": workers, "ray": ray,
              "reward_cache": str(reward.cache_path)}
    # compare.json last: its presence says the comparison is complete
    written.append(atomic_write_text(out_dir / "compare.json", json.dumps(timing, indent=1) + "\n"))
    return {"rows": rows, "thesis_rows": thesis_rows, "runs": summaries, "reward_truth": truth_reward,
            "written": [str(p) for p in written], "markdown": _md(header, rows), "timing": timing}


def _fill_cache(reward: FeedbackReward, rl: list[str], cold: int, bound: int, workers: int, progress: bool,
                say: Callable[[str], None]) -> int:
    """Fill the noise-free reward cache with ``workers`` processes when the RL runs ``rl`` may plan
    more of the ``cold`` missing states (at most ``bound``) than there are; returns how many were
    computed (0 when the runs plan the states they reach themselves)."""
    if bool(rl) and cold > 0 and bound >= cold:
        say(f"reward cache {reward.cache_path}: {len(reward)} of {N_STATES} states known; filling the {cold} missing "
            f"with {workers} worker{'s' if workers > 1 else ''} (each takes a fraction of a second; the bar shows the "
            "rate and time left; Ctrl-C keeps what is filled)")
        bar = _bar(progress, cold, "reward cache", "state")
        try:
            with interrupts_raise():
                reward.precompute(workers=workers, progress=(lambda d, n: bar.update(d - bar.n)) if bar else None)
        except (Stop, KeyboardInterrupt) as exc:
            signum = getattr(exc, "signum", 2)
            raise Interrupted(f"{signal_name(signum)} while filling the reward cache: {len(reward)} of {N_STATES} "
                              f"states are kept in {reward.cache_path}; rerun to fill the rest", signum) from None
        finally:
            if bar is not None:
                bar.close()
        return cold
    if rl and cold:
        say(f"reward cache {reward.cache_path}: {len(reward)} of {N_STATES} states known; the noise-free runs need "
            f"at most {bound} new ones, fewer than the {cold} missing, so each run plans the states it reaches itself")
    return 0


def _rows(trainers: Sequence[str], noise: Sequence[str], summaries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``comparison.md``'s rows: per learner and noise level, the medians over the seeds."""
    rows = []
    for t in trainers:
        oracle = bool(getattr(LEARNERS[t], "reads_hidden_model", False))
        for z in noise:
            runs = [sm for sm in summaries if sm["trainer"] == t and sm["noise_level"] == z]
            rows.append({
                "learner": t + (" (reads the hidden model)" if oracle else ""), "noise": z, "seeds": len(runs),
                "interactions": _median([sm["interactions"] for sm in runs]),
                "fis_gap_ratio": _median([sm["fis_gap_ratio"] for sm in runs]),
                "held_out_map_error_1e-3": _median([1e3 * sm["held_out_map_error"] for sm in runs]),
                "interactions_to_50pct": _median([sm["interactions_to_50pct"] for sm in runs]),
                "interactions_to_20pct": _median([sm["interactions_to_20pct"] for sm in runs]),
                "too_close_answers": _median([sm["too_close_answers"] for sm in runs]),
            })
    return rows


_TABLE_4_1_NOTE = ("Thesis Table 4.1 in the thesis' own protocol: noise-free simulated people. The grid planner "
                   "makes dL exactly 0 at the true means, so the reward spikes there, an artefact of a deterministic "
                   "simulator, not learning from people (docs/learning.md).\n\n")


def _table_4_1(trainers, runs: list[dict[str, Any]], truth_reward: float) -> list[dict[str, Any]]:
    rows = []
    for t in trainers:
        mine = [sm for sm in runs if sm["trainer"] == t]
        if not mine:
            continue
        rate = [None if sm["exploration_rate"] is None else 100 * sm["exploration_rate"] for sm in mine]
        rows.append({
            "learner": t + (" (reads the hidden model)" if getattr(LEARNERS[t], "reads_hidden_model", False) else ""),
            "seeds": len(mine),
            "iterations": _fmt([sm["iterations"] for sm in mine], digits=0),
            "learning_time": _fmt([sm["learning_time"] for sm in mine], digits=0),
            "social_map_error_1e-3": _fmt([sm["social_map_error_final"] for sm in mine], 1e3, 4),
            "reward_error": _fmt([abs(sm["reward_final"] - truth_reward) / abs(truth_reward) for sm in mine]),
            "exploration_rate_pct": _fmt(rate, digits=2),
            "max_mean_distance": _fmt([max(abs(a - b) for a, b in zip(sm["means_final"], TRUE_MEANS, strict=True))
                                       for sm in mine]),
            "thesis (time, error 1e-3, reward error, rate %)": THESIS_TABLE_4_1.get(t) or "n/a",
        })
    return rows


def _csv(header: list[str], rows: list[dict[str, Any]]) -> str:
    return "\n".join([",".join(header)] + [",".join(f'"{r[k]}"' for k in header) for r in rows]) + "\n"


def _md(header: list[str], rows: list[dict[str, Any]]) -> str:
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(str(r[k]) for k in header) + " |" for r in rows]
    return "\n".join(md) + "\n"


def _curves(out_dir: Path, trainers, noise, summaries: list[dict[str, Any]]) -> list[Path]:
    """The FIS gap ratio against interactions (:func:`~torchprox.plotting.plot_gap_curves`: a
    PNG), and its median over the seeds at the common counts in TensorBoard."""
    import numpy as np

    from torchprox.plotting import curve_value_at, gap_grid, plot_gap_curves, save_figure

    curves: dict[str, dict[str, list[list[tuple[int, float]]]]] = {}
    oracle: dict[str, float] = {}
    for z in noise:
        curves[z] = {}
        for t in trainers:
            runs = [sm for sm in summaries if sm["trainer"] == t and sm["noise_level"] == z]
            if not runs:
                continue
            if getattr(LEARNERS[t], "reads_hidden_model", False):  # asks nobody: a reference line
                oracle[z] = float(np.median([sm["fis_gap_ratio"] for sm in runs]))
                continue
            curves[z][t] = [[(int(n), float(r)) for n, r in sm["gap_curve"]] for sm in runs]
            grid = gap_grid(max(c[-1][0] for c in curves[z][t]))
            with summary_writer(out_dir / "tb" / f"{t}-{z}") as w:
                for n in grid:
                    median = float(np.median([curve_value_at(c, n) for c in curves[z][t]]))
                    w.add_scalar("fis_gap_ratio/median", median, n)
    return [save_figure(plot_gap_curves(curves, oracle=oracle), out_dir / "gap_curves.png")]
