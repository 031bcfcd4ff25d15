"""Where the gradient learner stops: its designs side by side on the same seeds, under the default noise.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/design_study.py [--designs boundary,random,informative,staircase]
        [--seeds 10] [--first-seed 0] [--episodes 20] [--set KEY=VALUE ...] [--workers 2]
        [--out results/design_study.json]

Each design of :data:`trainers.learners.config.DESIGNS` (``GradientConfig.design``) runs the
gradient learner on the default learning scenario (five people, one interaction each per
episode) against live simulated people with the default noise (10 % on the boundaries, 5 %
flipped answers), for ``--seeds`` seeds (the people's seed and the learner's: every design meets
the same people with the same trial draws), ``--episodes`` episodes (default 20: 100
interactions). After every episode the experimenter scores the learner's model with the hidden
one (the FIS-gap ratio ``fis_gap(model) / fis_gap(initial)``; the learner never sees it) and
counts the ``too_close`` answers so far. The script prints, per design, the median over seeds of
the ratio and of the ``too_close`` answers at 40 and at 100 interactions (and at the last
episode, if other), how many seeds beat the random design at each, and per seed the
ratios; ``--set`` passes options to every design's config (e.g. ``max_too_close=0.1``). Each
(design, seed) run is kept in ``--out`` as soon as it ends (written atomically), so an
interrupted study resumes.
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch
from _store import ResultStore  # experiments/_store.py (scripts run from this folder)

from torchprox.feedback import DEFAULT_NOISE, SimulatedFeedback, SimulatedPeople
from torchprox.feedback.tuning import fis_gap
from trainers.cli import parse_set_options
from trainers.learners.config import DESIGNS
from trainers.learners.gradient import GradientConfig, GradientLearner

#: The interactions at which the study reports (the five-person scenario: after episodes 8 and 20).
CHECKPOINTS = (40, 100)


def run(design: str, seed: int, episodes: int, options: dict) -> dict:
    """One learner run; per episode the FIS-gap ratio and the ``too_close`` answers so far."""
    torch.set_num_threads(1)
    source = SimulatedFeedback(people=SimulatedPeople(noise=DEFAULT_NOISE, seed=seed))
    learner = GradientLearner(source, GradientConfig(seed=seed, max_iterations=episodes, design=design, **options))
    truth = source.hidden_truth()  # the experimenter's measure only; the learner never sees it
    g0 = fis_gap(learner.model, truth)
    t0 = time.perf_counter()
    curve = []
    while not learner.done:
        learner.step()
        curve.append({"interactions": learner.interactions, "ratio": fis_gap(learner.model, truth) / g0,
                      "too_close": learner.too_close})
    return {"design": design, "seed": seed, "curve": curve, "means": learner.means(),
            "seconds": time.perf_counter() - t0}


def _at(run_: dict, interactions: int) -> dict | None:
    rows = [c for c in run_["curve"] if c["interactions"] <= interactions]
    return rows[-1] if rows else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", default=",".join(DESIGNS))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/design_study.json"))
    args = ap.parse_args()
    options = parse_set_options(args.set)  # as `torchprox learn --set` reads them
    designs = args.designs.split(",")
    settings = {"episodes": args.episodes, "options": options}
    store = ResultStore(args.out, settings)
    done = store.results  # "design/seed" -> run
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    todo = [(d, s) for d in designs for s in seeds if f"{d}/{s}" not in done]

    def keep(r: dict) -> None:
        store.put(f"{r['design']}/{r['seed']}", r)
        last = r["curve"][-1]
        print(f"{r['design']:>11} seed {r['seed']}: ratio {last['ratio']:.3f}, too_close {last['too_close']} "
              f"({r['seconds']:.0f} s)", flush=True)

    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for r in pool.map(run, *zip(*[(d, s, args.episodes, options) for d, s in todo], strict=True)) if todo else []:
            keep(r)

    marks = sorted({*CHECKPOINTS, args.episodes * 5} & set(range(1, args.episodes * 5 + 1)))
    print(f"\n{len(seeds)} seeds ({seeds[0]}-{seeds[-1]}), default noise, options {options or '(defaults)'}: "
          "median FIS-gap ratio [min, max] and median too_close answers so far")
    header = "".join(f"  {f'at {m}':>28}" for m in marks)
    print(f"{'design':>11}{header}  {'s/run':>6}")
    for d in designs:
        runs = [done[f"{d}/{s}"] for s in seeds]
        cells = []
        for m in marks:
            at = [_at(r, m) for r in runs]
            ratios = [a["ratio"] for a in at if a]
            close = [a["too_close"] for a in at if a]
            cells.append(f"{statistics.median(ratios):.3f} [{min(ratios):.3f}, {max(ratios):.3f}] "
                         f"tc {statistics.median(close):g}")
        secs = statistics.median(r["seconds"] for r in runs)
        print(f"{d:>11}" + "".join(f"  {c:>28}" for c in cells) + f"  {secs:6.0f}")
    if "random" in designs:
        for d in designs:
            if d == "random":
                continue
            wins = []
            for m in marks:
                better = sum(_at(done[f"{d}/{s}"], m)["ratio"] < _at(done[f"random/{s}"], m)["ratio"]  # type: ignore[index]
                             for s in seeds)
                wins.append(f"{better}/{len(seeds)} at {m}")
            print(f"{d} beats random on {', '.join(wins)} seeds")
    print("\nper seed, FIS-gap ratio at " + " / ".join(str(m) for m in marks))
    for d in designs:
        row = ["/".join(f"{_at(done[f'{d}/{s}'], m)['ratio']:.3f}" for m in marks) for s in seeds]  # type: ignore[index]
        print(f"{d:>11}: " + "  ".join(row))


if __name__ == "__main__":
    main()
