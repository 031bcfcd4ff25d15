"""Are the fit's 90 % intervals of the three relationship means calibrated? Hidden truths drawn from the prior.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/posterior_calibration.py [--truths 100] [--people 25]
        [--trials 8] [--cells 50] [--first-seed 0] [--out results/posterior_calibration.json]

For each of ``--truths`` hidden truths, the relationship means (Fam, Acq, Str) are drawn from the
posterior's own prior (:data:`torchprox.feedback.posterior.MEANS_PRIOR`: three uniforms on [0, 1],
sorted, which is uniform on the ordered means), every other parameter as ``thesis-initial`` (the
robot's model; the thesis' truth differs from it in the means alone). Simulated people with that
hidden model and the default noise (10 % on the boundaries, 5 % flipped answers) answer a survey
(``--people`` people of the population, ``--trials`` staircase stops each: ``torchprox survey``'s
design), and the grid posterior of the means (``torchprox fit``'s, ``--cells`` a side, the
robot's own assumed answer noise) gives each mean's 90 % central interval. The script prints, per
mean and over all three, how often the interval held the truth (with a 95 % Wilson interval of
that rate), the median interval width and the median distance of the posterior mean from the
truth, and the seconds per truth. The truth of seed ``s`` is drawn from
``numpy.random.default_rng([s, 0xCA1])``; the survey uses seed ``s`` for its design and its
people. Results are kept per truth in ``--out`` (written atomically after each truth), so an
interrupted run resumes where it stopped.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from _store import ResultStore  # experiments/_store.py (scripts run from this folder)

import torchprox as tp
from torchprox.feedback import SimulatedPeople, survey
from torchprox.feedback.posterior import LEVEL, means_posterior
from torchprox.feedback.tuning import set_relationship_means

_TRUTH_STREAM = 0xCA1
_TERMS = ("Fam", "Acq", "Str")


def draw_truth(seed: int) -> list[float]:
    """The hidden means of truth ``seed``: three uniforms on [0, 1], sorted (the prior)."""
    return sorted(np.random.default_rng([seed, _TRUTH_STREAM]).random(3).tolist())


def one_truth(seed: int, people: int, trials: int, cells: int) -> dict:
    """Survey the people of truth ``seed`` and return the posterior's intervals beside the truth."""
    base = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    truth = draw_truth(seed)
    hidden = set_relationship_means(base, truth)
    log = survey(SimulatedPeople(hidden, seed=seed), n_people=people, trials=trials, seed=seed)
    t0 = time.perf_counter()
    post = means_posterior(base, log, cells=cells)
    seconds = time.perf_counter() - t0
    iv = post.interval(LEVEL)
    return {"seed": seed, "truth": truth, "estimate": post.mean().tolist(), "low": iv[:, 0].tolist(),
            "high": iv[:, 1].tolist(), "answers": len(log), "seconds": seconds}


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate ``k / n``."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (centre - half, centre + half)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--truths", type=int, default=100)
    ap.add_argument("--people", type=int, default=25)
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--cells", type=int, default=50)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("results/posterior_calibration.json"))
    args = ap.parse_args()
    settings = {"people": args.people, "trials": args.trials, "cells": args.cells}
    store = ResultStore(args.out, settings)
    seeds = range(args.first_seed, args.first_seed + args.truths)
    for s in seeds:
        if str(s) in store.results:
            continue
        store.put(str(s), one_truth(s, args.people, args.trials, args.cells))
        r = store.results[str(s)]
        print(f"truth {s}: {np.round(r['truth'], 3).tolist()} in "
              f"{[f'[{a:.3f}, {b:.3f}]' for a, b in zip(r['low'], r['high'], strict=True)]} ({r['seconds']:.1f} s)",
              flush=True)
    rows = [store.results[str(s)] for s in seeds]
    n = len(rows)
    print(f"\n{n} truths from the prior, {args.people} people x {args.trials} trials = {rows[0]['answers']} answers "
          f"each, default noise, {args.cells}-a-side grid; {LEVEL:.0%} central intervals")
    print(f"{'mean':<6} {'covered':>8} {'rate':>6} {'95% Wilson':>16} {'median width':>13} {'median |est-truth|':>19}")
    total = 0
    for t, name in enumerate(_TERMS):
        hit = sum(r["low"][t] <= r["truth"][t] <= r["high"][t] for r in rows)
        total += hit
        lo, hi = wilson(hit, n)
        width = statistics.median(r["high"][t] - r["low"][t] for r in rows)
        err = statistics.median(abs(r["estimate"][t] - r["truth"][t]) for r in rows)
        print(f"{name:<6} {hit:>4}/{n:<3} {hit / n:6.3f} {f'[{lo:.3f}, {hi:.3f}]':>16} {width:13.3f} {err:19.3f}")
    lo, hi = wilson(total, 3 * n)
    print(f"{'all':<6} {total:>4}/{3 * n:<3} {total / (3 * n):6.3f} {f'[{lo:.3f}, {hi:.3f}]':>16}")
    print(f"posterior: median {statistics.median(r['seconds'] for r in rows):.1f} s per truth")


if __name__ == "__main__":
    main()
