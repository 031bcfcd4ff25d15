"""Which tabular settings find the true means on the real reward: a small, documented sweep.

    .venv/bin/python experiments/tabular_sweep.py [--iterations 20000] [--seeds 3] [--cache-dir tests/data]

For Q- and R-learning, every combination of an optimistic or a zero initial table
(``q_init`` 10 or 0; ``log1p(R)`` is at most 8.0, so 10 is optimistic) and the exploration
``epsilon`` 0.2, 0.5 or 1.0 (ε-greedy), with the other settings at their defaults. It prints, per
setting, over the seeds: how many greedy rollouts end on the truth, how many within one grid
step, and the median exploration rate. It is a sweep on the problem itself, so a setting chosen
from it is chosen on this problem: docs/learning.md says so where it uses one.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
from pathlib import Path


from torchprox.tuning import FeedbackReward, grid_steps, state_of
from trainers.env import TuningEnv
from trainers.tabular import TabularConfig, TabularLearner

TRUTH = state_of((0.1, 0.3, 0.8))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=20000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--cache-dir", type=Path, default=Path("tests/data"))
    args = ap.parse_args()
    reward = FeedbackReward(cache_dir=args.cache_dir)
    print(f"{args.iterations} iterations, seeds 0-{args.seeds - 1}; reward cache {reward.cache_path} ({len(reward)} states)")
    print(f"{'learner':<7} {'q_init':>6} {'epsilon':>7}  {'on truth':>8} {'<= 1 step':>9} {'explored %':>10}")
    for algorithm, q_init, eps in itertools.product(("q", "r"), (0.0, 10.0), (0.2, 0.5, 1.0)):
        hits = near = 0
        rates = []
        for seed in range(args.seeds):
            learner = TabularLearner(TuningEnv(reward), TabularConfig(algorithm=algorithm, q_init=q_init, epsilon=eps,
                                                                      seed=seed))
            for _ in range(args.iterations):
                learner.step()
            off = grid_steps(learner.final_state(), TRUTH)
            hits += off == 0
            near += off <= 1
            rates.append(100 * learner.exploration_rate)
        print(f"{algorithm:<7} {q_init:>6.0f} {eps:>7.1f}  {hits:>4}/{args.seeds:<3} {near:>5}/{args.seeds:<3} "
              f"{statistics.median(rates):>10.2f}", flush=True)


if __name__ == "__main__":
    main()
