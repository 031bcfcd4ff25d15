"""DQN and actor-critic settings on two reward landscapes: the sweep behind their defaults.

    .venv/bin/python experiments/deep_sweep.py [--iterations 5000] [--seeds 5] [--workers 2]
        [--scenarios learning,visit-5] [--cache-dir results/reward_cache]

Runs each setting of :data:`SETTINGS` (options of :class:`trainers.deep.DQNConfig` or
:class:`~trainers.deep.ACConfig` over their defaults) for ``--iterations`` environment steps and
``--seeds`` seeds on each scenario's reward, one torch thread per worker process. The reward
caches must be full (``experiments/reward_landscape.py --scenario NAME``). Prints, per setting
and scenario: how many runs end with a social-map error at most 20 % of the initial one (the
learning issue's target), the median final/initial error, how many greedy rollouts end on the
truth, the median exploration rate and the median seconds per run.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
import time
from pathlib import Path

SETTINGS = [
    ("dqn", {}),
    ("dqn", {"inputs": "onehot"}),
    ("ac", {}),
    ("ac", {"inputs": "onehot"}),
    ("ac", {"exploration": "epsilon"}),
    ("ac", {"updates_per_batch": 30, "entropy_coeff": 0.001}),
]


def _run(job: tuple[str, str, str, dict, int, int]) -> tuple[str, str, float, int, float, float]:
    import torch

    torch.set_num_threads(1)
    from torchprox.scenarios import load_scenario
    from torchprox.tuning import FeedbackReward, grid_steps, state_of
    from trainers.deep import ACConfig, DeepLearner, DQNConfig

    scenario, cache_dir, kind, options, seed, iterations = job
    reward = FeedbackReward(load_scenario(scenario), cache_dir=cache_dir)
    if len(reward) < 1331:
        raise SystemExit(f"the reward cache {reward.cache_path} is not full: run "
                         f"experiments/reward_landscape.py --scenario {scenario} --cache-dir {cache_dir}")
    cfg = (DQNConfig if kind == "dqn" else ACConfig)(seed=seed, **options)
    learner = DeepLearner(reward, cfg)
    t0 = time.perf_counter()
    while learner.iteration < iterations:
        learner.step()
    final = learner.final_state()
    e0 = reward(learner.start).social_map_error
    return (scenario, f"{kind} {options}", reward(final).social_map_error / e0,
            grid_steps(final, state_of((0.1, 0.3, 0.8))), learner.exploration_rate, time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenarios", default="learning,visit-5")
    ap.add_argument("--cache-dir", type=Path, default=Path("results/reward_cache"))
    args = ap.parse_args()
    scenarios = args.scenarios.split(",")
    jobs = [(sc, str(args.cache_dir), kind, opts, seed, args.iterations)
            for kind, opts in SETTINGS for sc in scenarios for seed in range(args.seeds)]
    with mp.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(_run, jobs, chunksize=1)
    print(f"{args.iterations} iterations, seeds 0-{args.seeds - 1}; per scenario: runs with error <= 20 % of the "
          "initial / median final/initial error / greedy rollouts on the truth / median explored % / median s")
    print(f"{'setting':<52} " + "  ".join(f"{sc:^36}" for sc in scenarios))
    for kind, opts in SETTINGS:
        name = f"{kind} {opts}"
        cells = []
        for sc in scenarios:
            rs = [r for r in results if r[0] == sc and r[1] == name]
            ratios = [r[2] for r in rs]
            cells.append(f"{sum(x <= 0.2 for x in ratios):>2}/{len(rs)}  {statistics.median(ratios):>6.3f}  "
                         f"{sum(r[3] == 0 for r in rs):>2}/{len(rs)}  {100 * statistics.median(r[4] for r in rs):>5.1f}"
                         f"  {statistics.median(r[5] for r in rs):>5.1f}")
        print(f"{name:<52} " + "  ".join(f"{c:^36}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
