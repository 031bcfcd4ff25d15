"""The learners' settings under the default noise, on tuning seeds: the sweep behind their noisy defaults.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/noisy_sweep.py [--trainers q-answers,dqn-answers,gradient-reward]
        [--seeds 2] [--first-seed 100] [--settings 0,1,...] [--iterations N] [--workers 2] [--cache-dir DIR]
        [--out results/noisy_sweep] [--list]

Each setting of :data:`SETTINGS` (options over the learner's defaults) runs ``torchprox learn`` at
the learner's own budget (25,000 interactions: 5,000 episodes of the five-person learning
scenario) under the default noise (10 % on the boundaries, 5 % flipped answers), for ``--seeds``
seeds from ``--first-seed`` (default 100: the reported comparisons use seeds 0-9, so a setting
is never chosen on the seeds it is reported on). Each run is a folder of ``--out``; an
interrupted sweep reruns the same command and resumes (complete runs are read back, interrupted
ones continue from their checkpoints). Prints, per learner and setting, the median over the
seeds of the experimenter's FIS-gap ratio of the final model (lower is better; 1 is where it
started), the interactions after which it stays below 50 % of the initial gap, the too_close
answers per 100 interactions and the seconds per run, and marks each learner's best setting
by the median gap ratio. ``--settings`` runs some of a learner's settings only (by number), ``--iterations`` a shorter
budget (a smoke test, not a result), ``--list`` prints the settings and exits. ``sweep.md`` in ``--out``
keeps the table.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
from pathlib import Path

#: learner -> settings tried, each over the learner's defaults (``{}``: the defaults themselves).
SETTINGS: dict[str, list[dict]] = {
    "q": [{}, {"alpha": 0.1}, {"alpha": 0.1, "epsilon": 0.3}],
    "r": [{}, {"alpha": 0.1}, {"alpha": 0.1, "epsilon": 0.3}],
    "q-answers": [{"alpha": 1.0}, {"alpha": 0.3}, {"alpha": 0.1}, {"alpha": 0.03}, {"alpha": 0.1, "epsilon": 0.3},
                  {"alpha": 0.1, "epsilon": 1.0}, {"alpha": 0.1, "gamma": 0.5}],
    "dqn": [{}, {"lr": 1e-4}],
    "dqn-answers": [{}, {"lr": 1e-4}, {"batch_size": 256}, {"hidden": [256, 256]}, {"eps_steps": 10_000}],
    "ac": [{}, {"lr_actor": 3e-4, "lr_critic": 1e-3}],
    "gradient-reward": [{}, {"kappa": 1.0}, {"kappa": 4.0}, {"lengthscale": 0.1}, {"lengthscale": 0.3}],
}


def _key(options: dict) -> str:
    return ",".join(f"{k}={json.dumps(v)}" for k, v in options.items()) or "(defaults)"


def _folder(trainer: str, k: int, seed: int) -> str:
    return f"{trainer}-s{k}-seed{seed}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trainers", default="q-answers,dqn-answers,gradient-reward")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--iterations", type=int, default=None, help="iterations per run (default: the learner's own)")
    ap.add_argument("--settings", default=None, help="comma-separated setting numbers to run (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache-dir", type=Path, default=None,
                    help="the noise-free reward cache the experimenter's measures read (default: a temporary copy "
                         "of tests/data)")
    ap.add_argument("--out", type=Path, default=Path("results/noisy_sweep"))
    ap.add_argument("--list", action="store_true", help="print the settings and exit")
    args = ap.parse_args()
    trainers = args.trainers.split(",")
    unknown = [t for t in trainers if t not in SETTINGS]
    if unknown:
        raise SystemExit(f"no settings for {', '.join(unknown)}; known: {', '.join(SETTINGS)}")
    if args.list:
        for t in trainers:
            for k, options in enumerate(SETTINGS[t]):
                print(f"{t} s{k}: {_key(options)}")
        return
    from torchprox.io import atomic_write_text
    from trainers.runs.compare import NOISE_LEVELS, measured_run
    from trainers.runs.learn import LearnConfig
    from trainers.runs.parallel import run_jobs

    cache = args.cache_dir
    if cache is None:
        cache = Path(tempfile.mkdtemp())
        shutil.copytree(Path(__file__).resolve().parent.parent / "tests" / "data", cache, dirs_exist_ok=True)
    sd, flip = NOISE_LEVELS["default"]
    chosen = None if args.settings is None else {int(v) for v in args.settings.split(",")}
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    jobs, keys = [], []
    for t in trainers:
        for k, options in enumerate(SETTINGS[t]):
            if chosen is not None and k not in chosen:
                continue
            for seed in seeds:
                out = args.out / _folder(t, k, seed)
                jobs.append(LearnConfig(trainer=t, seed=seed, out=str(out), iterations=args.iterations,
                                        cache_dir=str(cache), options=options, noise=sd, flip=flip, figures=False,
                                        resume=(out / "checkpoint.pt").exists()))
                keys.append((t, k))
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"{len(jobs)} runs ({', '.join(trainers)}; seeds {seeds.start}-{seeds.stop - 1}; default noise) on "
          f"{args.workers} workers", flush=True)
    summaries = run_jobs(measured_run, jobs, workers=args.workers)
    header = ("| learner | setting | seeds | FIS-gap ratio (median) | [min, max] | interactions to 50 % | "
              "too_close / 100 | s / run | |")
    lines = [header, "|---|---|---|---|---|---|---|---|---|"]
    for t in trainers:
        cells = []
        for k, options in enumerate(SETTINGS[t]):
            runs = [sm for (tk, kk), sm in zip(keys, summaries, strict=True) if (tk, kk) == (t, k)]
            if not runs:
                continue
            ratios = [sm["fis_gap_ratio"] for sm in runs]
            to50 = [sm["interactions_to_50pct"] for sm in runs]
            reached = sorted(v for v in to50 if v is not None)
            cells.append((statistics.median(ratios), k, options, ratios,
                          f"{len(reached)}/{len(runs)}" + (f", median {statistics.median(reached):.0f}" if reached
                                                           else ""),
                          statistics.median(100 * sm["too_close_answers"] / max(sm["interactions"], 1) for sm in runs),
                          statistics.median(sm["wall_seconds"] for sm in runs)))
        best = min(cells, key=lambda c: (c[0], c[1]))[1]
        for med, k, options, ratios, to50, tc, wall in cells:
            lines.append(f"| {t} | s{k} {_key(options)} | {len(ratios)} | {med:.3f} | [{min(ratios):.3f}, "
                         f"{max(ratios):.3f}] | {to50} | {tc:.2f} | {wall:.0f} | {'best' if k == best else ''} |")
    table = "\n".join(lines) + "\n"
    atomic_write_text(args.out / "sweep.md", f"Seeds {seeds.start}-{seeds.stop - 1}, default noise, each learner's own "
                                             f"budget.\n\n" + table)
    print(table)


if __name__ == "__main__":
    main()
