"""What each episode signal says about the truth under noise: eq. 4.4's reward against the answers'.

    .venv/bin/python experiments/noisy_landscape.py [--trials 20] [--seed 0] [--cache-dir DIR]
        [--out results/noisy_landscape.csv] [--means "0.1,0.3,0.8;0.4,0.5,0.5"]

At every one of the 286 ordered states of the learning scenario (decision 21), ``--trials``
episodes with the default noise (10 % on the boundaries, 5 % flipped answers), each scored two
ways (:data:`torchprox.feedback.REWARD_SIGNALS`): eq. 4.4's reward R of the task planned with the
state's means against that episode's people, and the reward of the same people's answers at the
approach poses (+1 comfortable, -1 too_close, -0.5 too_far, averaged). Beside them the
experimenter's FIS gap of the state's model (:func:`~torchprox.feedback.tuning.fis_gap`, against
the hidden model). A signal a learner can learn the truth from has its expected value highest at
or near the truth: printed are, per signal, the rank of the true state among the 286, the gap
ratio of the state it ranks first, and Spearman's correlation between its mean and the negative
gap. One CSV row per state goes to ``--out``. The noise-free reward cache (``--cache-dir``,
default a copy of the committed one in ``tests/data`` is fine) makes the plans cheap; about 5
minutes on one thread.

``--means`` asks only the given states (semicolon-separated triples), each ``--trials`` times,
and prints each signal's mean with its standard error: a closer look at a few candidates.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def _ranks(v: np.ndarray) -> np.ndarray:
    order = np.argsort(v, kind="stable")
    r = np.empty(len(v))
    r[order] = np.arange(len(v))
    return r


def spearman(a, b) -> float:
    """Spearman's rank correlation of two equal-length sequences (ties in stable order)."""
    ra, rb = _ranks(np.asarray(a, float)), _ranks(np.asarray(b, float))
    return float(np.corrcoef(ra, rb)[0, 1])


def _ask(source, state: int, trials: int) -> tuple[np.ndarray, np.ndarray]:
    """``trials`` noisy episodes at ``state`` scored by eq. 4.4, then ``trials`` by the answers:
    two (trials,) arrays."""
    return (np.array([source.reward(state) for _ in range(trials)]),
            np.array([source.reward(state, signal="answers") for _ in range(trials)]))


def _candidates(source, means: list[tuple[float, ...]], trials: int, truth, g0: float) -> None:
    """Each state of ``means`` asked ``trials`` times: each signal's mean and standard error."""
    from torchprox.feedback.tuning import fis_gap, state_of

    print(f"{trials} noisy episodes per state (default noise); mean +- standard error")
    print(f"{'means':<16} {'FIS-gap ratio':>13} {'R':>18} {'log(1 + R)':>16} {'answers':>16}")
    t0 = time.perf_counter()
    for m in means:
        r, a = _ask(source, state_of(m), trials)
        gap = fis_gap(source.experimenter.model_with(m), truth) / g0

        def cell(v: np.ndarray, digits: int) -> str:
            return f"{v.mean():.{digits}f} +- {v.std(ddof=1) / math.sqrt(len(v)):.{digits}f}"

        print(f"{' '.join(f'{v:.1f}' for v in m):<16} {gap:>13.3f} {cell(r, 1):>18} {cell(np.log1p(r), 3):>16} "
              f"{cell(a, 3):>16}", flush=True)
    print(f"{time.perf_counter() - t0:.0f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache-dir", type=Path, default=None,
                    help="the noise-free reward cache (default: a temporary copy of tests/data)")
    ap.add_argument("--out", type=Path, default=Path("results/noisy_landscape.csv"))
    ap.add_argument("--means", default=None, help="only these states: 'f,a,s;f,a,s;...' (see above)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from torchprox.feedback import SimulatedFeedback, SimulatedPeople
    from torchprox.feedback.tuning import ORDERED_STATES, TRUE_MEANS, fis_gap, means_of, state_of
    from torchprox.io import atomic_write_text

    cache = args.cache_dir
    if cache is None:
        cache = Path(tempfile.mkdtemp())
        shutil.copytree(Path(__file__).resolve().parent.parent / "tests" / "data", cache, dirs_exist_ok=True)
    source = SimulatedFeedback(people=SimulatedPeople(seed=args.seed), cache_dir=cache)
    truth = source.experimenter.truth
    g0 = fis_gap(source.base, truth)
    if args.means is not None:
        _candidates(source, [tuple(float(v) for v in m.split(",")) for m in args.means.split(";")], args.trials,
                    truth, g0)
        return
    rows = []
    t0 = time.perf_counter()
    for i, s in enumerate(ORDERED_STATES):
        s = int(s)
        r, a = _ask(source, s, args.trials)
        gap = fis_gap(source.experimenter.model_with(means_of(s)), truth) / g0
        rows.append({"state": s, "means": " ".join(f"{m:.1f}" for m in means_of(s)), "R_mean": r.mean(),
                     "log1p_R_mean": np.log1p(r).mean(), "answers_mean": a.mean(), "fis_gap_ratio": gap})
        if (i + 1) % 50 == 0:
            print(f"{i + 1}/{len(ORDERED_STATES)} states, {time.perf_counter() - t0:.0f} s", flush=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, buf.getvalue())
    true_state = state_of(TRUE_MEANS)
    gaps = np.array([row["fis_gap_ratio"] for row in rows])
    print(f"\n{len(rows)} ordered states x {args.trials} noisy episodes (default noise, people seed {args.seed}), "
          f"{time.perf_counter() - t0:.0f} s; the truth is state {true_state} ({' '.join(map(str, TRUE_MEANS))})")
    print(f"{'signal':<16} {'rank of truth':>13} {'first: means':>14} {'its gap ratio':>13} {'spearman(-gap)':>14}")
    for key in ("R_mean", "log1p_R_mean", "answers_mean"):
        v = np.array([row[key] for row in rows])
        order = np.argsort(-v, kind="stable")
        rank = int(np.flatnonzero(np.array([rows[k]["state"] for k in order]) == true_state)[0]) + 1
        first = rows[int(order[0])]
        rho = spearman(v, -gaps)
        print(f"{key:<16} {rank:>9}/{len(rows)} {first['means']:>14} {first['fis_gap_ratio']:>13.3f} "
              f"{rho if math.isfinite(rho) else float('nan'):>14.3f}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
