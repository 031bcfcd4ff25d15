"""Every learner over several seeds, in parallel processes: ``torchprox compare`` and thesis Table 4.1.

:func:`compare` first fills the shared reward cache of the problem (all 1,331 states, in worker
processes), when the RL runs could need more states than are missing: short runs (``--iterations
5``) evaluate the few states they reach themselves instead, and a gradient-only comparison needs
none. Then it runs :func:`trainers.run.learn` for each
(trainer, seed) in a process pool or on a Ray cluster (``ray=ADDRESS``,
:mod:`trainers.parallel`), one torch thread per process, each run in
``out/<trainer>-seed<k>/``, and writes ``out/table_4_1.csv`` and ``out/table_4_1.md``. Each row
of the table gives the learner's mean ± standard deviation over the seeds of:
- the learning time (iterations);
- the converged social-map error (x 1e-3, the thesis' unit);
- the reward error ``|R(final) - R(truth)| / |R(truth)|`` (SPEC);
- the exploration rate (%);
- the final means' largest distance from the true means;
- the median over the seeds of the social-map error's reduction, ``1 - final / initial`` (%), the
  learning issue's target measure;
- the median of the FIS gap's ratio ``fis_gap(final) / fis_gap(initial)``
  (:func:`torchprox.tuning.fis_gap`: the lateral spread's mean error over the whole input space;
  below 1 means the learned FIS is closer to the truth everywhere on average, not only on the
  training scenario);
- the median environment steps (iterations) per second of a run, the cache being warm.

``out/compare.json`` records how long the cache fill took (with how many states it computed),
the whole run's wall time and the worker count.

An existing comparison in ``out`` is refused unless ``overwrite`` (start every run afresh) or
``resume``: then each run folder is resumed (a complete run is read back, an interrupted one
continues from its checkpoint, exactly), and the table is written once all are complete. A
signal stops the fill (its states are kept in the cache) or the runs (each checkpoints) and
raises :class:`~torchprox.errors.Interrupted`.

The thesis' Table 4.1 numbers are printed beside ours; the gradient trainer has none.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from torchprox import atomic_write_text
from torchprox.errors import InvalidInputError, OutputExistsError
from torchprox.scenarios import load_scenario
from torchprox.tuning import N_STATES, TRUE_MEANS, FeedbackReward, default_cache_dir, state_of
from torchprox.validate import check_int, check_names

from .interrupts import Stop, interrupts_raise, signal_name
from .learner import LEARNERS
from .parallel import run_jobs
from .run import OUTPUTS, Interrupted, LearnConfig, json_safe, learn, planned_iterations, quiet_torchrl

__all__ = ["THESIS_TABLE_4_1", "compare"]

#: Thesis Table 4.1: learning time (iterations), converged social-map error (x 1e-3), reward
#: error, exploration rate (%) (SPEC "Results to set beside the thesis").
THESIS_TABLE_4_1 = {
    "q": (2390, 2.2723, 4.486, 26.96),
    "r": (2112, 7.6772, 8.160, 28.09),
    "ac": (2581, 1.3968, 4.497, 43.05),
    "dqn": (1840, 1.7872, 4.755, 29.56),
}


#: What :func:`compare` writes into ``out`` itself (beside the run folders).
COMPARE_OUTPUTS = ("comparison.json", "table_4_1.csv", "table_4_1.md", "runs.json", "compare.json")


def _one(config: LearnConfig) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    quiet_torchrl()  # its INFO lines would reach the terminal
    summary = learn(config, progress=False)
    summary.pop("written", None)
    return summary


def _check_resumable(out_dir: Path, settings: dict[str, Any], folders: dict[tuple[str, int], Path]) -> None:
    """``resume`` continues only the same comparison, and only run folders that are runs."""
    from torchprox import read_json
    from torchprox.errors import FileFormatError

    path = out_dir / "comparison.json"
    if path.exists():
        theirs = read_json(path, "comparison settings")
        if theirs != settings:
            raise InvalidInputError(f"{path}: --resume continues the same comparison, and this one differs "
                                    f"({theirs} here, {settings} asked); --overwrite starts afresh")
    for folder in folders.values():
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


def compare(*, trainers=tuple(LEARNERS), seeds: int = 5, iterations: int | None = None, scenario: str = "learning",
            out: str = "results/compare", workers: int = 2, cache_dir: str | None = None,
            overwrite: bool = False, resume: bool = False, ray: str | None = None,
            progress: bool = False) -> dict[str, Any]:
    """Run ``trainers`` x ``seeds`` (module docstring); returns the table rows and per-run summaries.

    The runs go to a local pool of ``workers`` processes, or to the Ray cluster at ``ray``
    (:func:`trainers.parallel.run_jobs`; the cache is filled locally first, so the cluster's
    nodes must see ``cache_dir`` and ``out``). The results are the same either way. With
    ``progress``, what is filled and run is reported on stderr as it happens.

    Raises:
        OutputExistsError: ``out`` holds a comparison or a run, and neither ``overwrite`` nor
            ``resume`` was given (checked before any work).
        Interrupted: SIGINT or SIGTERM arrived; ``resume=True`` continues.
    """
    trainers = check_names("trainers", trainers, LEARNERS)
    check_int("seeds", seeds, at_least=1)
    check_int("workers", workers, at_least=1)
    if overwrite and resume:
        raise InvalidInputError("resume and overwrite exclude each other")

    def say(msg: str) -> None:
        if progress:
            print(msg, file=sys.stderr, flush=True)

    out_dir = Path(out)
    folders = {(t, k): out_dir / f"{t}-seed{k}" for t in trainers for k in range(seeds)}
    # every run folder of any comparison here (another --seeds or --trainers included)
    runs_here = sorted(f for f in out_dir.glob("*-seed*") if f.is_dir() and any((f / n).exists() for n in OUTPUTS))
    held = [out_dir / n for n in COMPARE_OUTPUTS if (out_dir / n).exists()] + runs_here
    if held and not (overwrite or resume):
        more = " and more" if len(held) > 1 else ""
        raise OutputExistsError(f"{out_dir} already holds a comparison ({held[0]}{more}): pass --resume to complete "
                                "it, --overwrite to start it afresh, or choose another --out")
    settings = {"format": "torchprox.compare", "trainers": list(trainers), "seeds": seeds, "iterations": iterations,
                "scenario": scenario}
    if resume:
        _check_resumable(out_dir, settings, folders)
    if overwrite:  # all of it, before any work: an interrupted fresh start is then visibly incomplete
        import shutil

        for p in held:
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    atomic_write_text(out_dir / "comparison.json", json.dumps(settings, indent=1) + "\n")
    cache = str(default_cache_dir() if cache_dir is None else cache_dir)
    t0 = time.perf_counter()
    reward = FeedbackReward(load_scenario(scenario), cache_dir=cache)
    cold = N_STATES - len(reward)
    rl = [t for t in trainers if LEARNERS[t].uses_reward_cache]
    # each RL iteration plans at most two states it has not seen (the step's and the greedy end's)
    bound = sum(seeds * (2 * planned_iterations(t, iterations) + 2) for t in rl)
    fill = bool(rl) and cold > 0 and bound >= cold
    computed = 0
    if fill:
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
        computed = cold
    elif rl and cold:
        say(f"reward cache {reward.cache_path}: {len(reward)} of {N_STATES} states known; the runs need at most "
            f"{bound} new ones, fewer than the {cold} missing, so each run plans the states it reaches itself")
    fill_seconds = time.perf_counter() - t0
    truth_reward = reward(state_of(TRUE_MEANS)).reward
    reward.save()
    configs = []
    for (t, k), folder in folders.items():
        again = resume and (folder / "checkpoint.pt").exists()
        configs.append(LearnConfig(trainer=t, scenario=scenario, iterations=iterations, seed=k, out=str(folder),
                                   cache_dir=cache, overwrite=overwrite, resume=again))
    say(f"running {len(configs)} learning runs ({', '.join(trainers)} x {seeds} seeds) "
        + (f"on the Ray cluster at {ray}" if ray else f"with {workers} worker{'s' if workers > 1 else ''}")
        + (f"; {sum(c.resume for c in configs)} resumed" if resume else ""))
    bar = _bar(progress, len(configs), "compare", "run")
    try:
        summaries = run_jobs(_one, configs, workers=workers, ray=ray,
                             progress=(lambda d, n: bar.update(d - bar.n)) if bar else None)
    except Interrupted as exc:
        raise Interrupted(f"{exc}; rerun with --resume to complete the comparison", exc.signum) from None
    finally:
        if bar is not None:
            bar.close()
    rows = []
    for t in trainers:
        runs = [s for s in summaries if s["trainer"] == t]
        reward_error = [abs(s["reward_final"] - truth_reward) / abs(truth_reward) for s in runs]
        dist = [max(abs(a - b) for a, b in zip(s["means_final"], TRUE_MEANS)) for s in runs]
        rate = [None if s["exploration_rate"] is None else 100 * s["exploration_rate"] for s in runs]
        reduction = [100 * (1 - s["social_map_error_final"] / s["social_map_error_initial"]) for s in runs]
        gap = [s["fis_gap_final"] / s["fis_gap_initial"] for s in runs]
        rows.append({
            "trainer": t, "seeds": len(runs),
            "learning_time": _fmt([s["learning_time"] for s in runs], digits=0),
            "social_map_error_1e-3": _fmt([s["social_map_error_final"] for s in runs], 1e3, 4),
            "reward_error": _fmt(reward_error),
            "exploration_rate_pct": _fmt(rate, digits=2),
            "max_mean_distance": _fmt(dist),
            "iterations": _fmt([s["iterations"] for s in runs], digits=0),
            "map_error_reduction_pct_median": f"{statistics.median(reduction):.1f}",
            "fis_gap_ratio_median": f"{statistics.median(gap):.3f}",
            "steps_per_s_median": f"{statistics.median(s['iterations'] / s['wall_seconds'] for s in runs):.0f}",
            "thesis": THESIS_TABLE_4_1.get(t),
        })
    header = ["trainer", "seeds", "iterations", "learning_time", "social_map_error_1e-3", "reward_error",
              "exploration_rate_pct", "max_mean_distance", "map_error_reduction_pct_median", "fis_gap_ratio_median",
              "steps_per_s_median", "thesis (time, error 1e-3, reward error, rate %)"]
    csv_lines = [",".join(header)] + [",".join(f'"{r[k]}"' for k in header[:-1]) + f',"{r["thesis"]}"' for r in rows]
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(str(r[k]) for k in header[:-1]) + f" | {r['thesis'] or 'n/a'} |" for r in rows]
    written = [atomic_write_text(out_dir / "table_4_1.csv", "\n".join(csv_lines) + "\n"),
               atomic_write_text(out_dir / "table_4_1.md", "\n".join(md) + "\n"),
               atomic_write_text(out_dir / "runs.json",
                                 json.dumps(json_safe(summaries), indent=1, allow_nan=False) + "\n")]
    timing = {"fill_seconds": fill_seconds, "states_computed": computed, "states_missing_before": cold,
              "total_seconds": time.perf_counter() - t0, "workers": workers, "ray": ray,
              "reward_cache": str(reward.cache_path)}
    # compare.json last: its presence says the comparison is complete
    written.append(atomic_write_text(out_dir / "compare.json", json.dumps(timing, indent=1) + "\n"))
    return {"rows": rows, "runs": summaries, "reward_truth": truth_reward, "written": [str(p) for p in written],
            "markdown": "\n".join(md), "timing": timing}

