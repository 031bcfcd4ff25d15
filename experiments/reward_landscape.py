"""The reward at all 1,331 grid states of the default learning scenario, and where its maximum lies.

    .venv/bin/python experiments/reward_landscape.py [--scenario NAME|FILE] [--workers 2] [--cache-dir DIR]
        [--out results/reward_landscape]

Before any learner is judged, check that the reward of eq. 4.4 (decision 9) over the state
grid of decision 8 peak at the true relationship means (0.1, 0.3, 0.8) or one grid step from
them. This script evaluates :class:`torchprox.feedback.tuning.FeedbackReward` (the visit-everyone task of
the `learning` scenario, or of ``--scenario``, grid-optimal robot planner, scored against thesis-truth) at every state,
in ``--workers`` processes, memoised in the reward cache (``--cache-dir``, default
``torchprox.feedback.tuning.default_cache_dir()``; an interrupted run resumes), and prints: the maximum and
its grid distance from the truth, the top ten states, the reward at the truth, at the initial
means (0, 0.5, 1) and at the truth's 26 neighbours, and the social-map error's minimum. Writes
``landscape.csv`` (one row per state) under ``--out``. About 4 minutes on 2 cores when the cache is
empty, a second when it is full.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import time
from pathlib import Path

import numpy as np

from torchprox.feedback.tuning import (
    INITIAL_MEANS,
    N_STATES,
    TRUE_MEANS,
    FeedbackReward,
    default_cache_dir,
    grid_steps,
    means_of,
    state_of,
)
from torchprox.io import atomic_write_text
from torchprox.scenarios import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="learning", help="built-in scenario name or scenario file")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("results/reward_landscape"))
    args = ap.parse_args()
    cache = args.cache_dir or default_cache_dir()
    fr = FeedbackReward(load_scenario(args.scenario), cache_dir=cache)
    print(f"reward cache: {fr.cache_path} ({len(fr)} of {N_STATES} states there)")
    t0 = time.perf_counter()

    def progress(done: int, total: int) -> None:
        if done % 100 == 0 or done == total:
            print(f"  {done}/{total} states, {time.perf_counter() - t0:.0f} s", flush=True)

    fr.precompute(workers=args.workers, progress=progress)
    records = [fr(s) for s in range(N_STATES)]
    rewards = np.array([r.reward for r in records])
    truth, initial = state_of(TRUE_MEANS), state_of(INITIAL_MEANS)
    best = int(np.argmax(rewards))
    order = np.argsort(-rewards, kind="stable")
    print(f"\n{N_STATES} states in {time.perf_counter() - t0:.1f} s; "
          f"failed plans: {sum(not r.success for r in records)}")
    print(f"maximum R = {rewards[best]:.3f} at means {means_of(best).tolist()}, "
          f"{grid_steps(best, truth)} grid step(s) from the truth {list(TRUE_MEANS)}")
    print(f"R at the truth: {rewards[truth]:.3f} (rank {int(np.flatnonzero(order == truth)[0]) + 1}); "
          f"at the initial means {list(INITIAL_MEANS)}: {rewards[initial]:.3f}")
    neighbours = [s for s in range(N_STATES) if grid_steps(s, truth) == 1]
    nb = rewards[neighbours]
    print(f"the truth's {len(neighbours)} neighbours: R from {nb.min():.3f} to {nb.max():.3f} "
          f"(median {np.median(nb):.3f}); "
          f"all other states: median {np.median(np.delete(rewards, neighbours + [truth])):.3f}")
    print("top ten:  rank  means            R        ID      UD       dL m    map error")
    for rank, s in enumerate(order[:10], 1):
        r = records[s]
        print(f"          {rank:>4}  {means_of(s).tolist()!s:<16} {r.reward:>8.3f} {r.interaction_degree:>7.3f} "
              f"{r.unacceptable_degree:>7.4f} {r.dl:>+8.4f} {r.social_map_error:>10.3e}")
    err = np.array([r.social_map_error for r in records])
    print(f"social-map error: minimum {err.min():.3e} at {means_of(int(np.argmin(err))).tolist()}; "
          f"at the initial means {err[initial]:.3e}")
    print(f"states with a social-map error at most 20 % of the initial one (the learning target): "
          f"{int((err <= 0.2 * err[initial]).sum())}")

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["state", "mu_fam", "mu_acq", "mu_str", "reward", "interaction_degree", "unacceptable_degree", "dl_m",
                "social_map_error", "success"])
    for s, r in enumerate(records):
        w.writerow([s, *means_of(s).tolist(), r.reward, r.interaction_degree, r.unacceptable_degree, r.dl,
                    r.social_map_error, r.success])
    print(f"\nwrote {atomic_write_text(args.out / 'landscape.csv', buf.getvalue())}")
    if grid_steps(best, truth) > 1:
        print("NOTE: the maximum is more than one grid step from the truth: the learners' problem is not identifiable",
              file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
