"""Which tabular settings find the true means, on two reward landscapes: the sweep behind the defaults.

    .venv/bin/python experiments/tabular_sweep.py [--iterations 5000] [--seeds 5] [--workers 2]
        [--scenarios learning,visit-5] [--cache-dir results/reward_cache] [--reward-transform bound]

For Q- and R-learning, every combination of the learning rate ``alpha`` (``--alphas``, default
0.1 and 1.0), the exploration ``epsilon`` (``--epsilons``, default 0.2, 0.5, 0.7 and 1.0;
ε-greedy) and the initial table ``q_init`` (``--q-inits``, default 0 and 1, 1 being the largest
one-step reward on the env's default ``"bound"`` scale), the other settings at their defaults. ``--reward-transform log1p`` runs the same grid on the env's ``log1p`` scale. Each runs ``--iterations`` steps for ``--seeds`` seeds on each scenario's reward (the
visit-everyone task, grid-optimal robot planner; fill the caches first with
``experiments/reward_landscape.py --scenario NAME``: the `learning` one is also in ``tests/data``).

The two landscapes differ in kind: on `learning` the reward is one spike at the truth (R = 2,942
against a floor near 10), on `visit-5` it is smooth (UD > 0 everywhere, R from 5 to 10.7 with a
plateau along the stranger mean). The issue's target measure is the social-map error's reduction:
a run counts as reaching it when its final value's error is at most 20 % of the initial one.
Prints, per setting and scenario: how many runs reach it, the median final/initial error, how many
greedy rollouts end on the truth, and the median exploration rate. A setting chosen from it is
chosen on these two problems; docs/learning.md §5 says so.
"""

from __future__ import annotations

import argparse
import itertools
import multiprocessing as mp
import statistics
from pathlib import Path



def _run(job: tuple[str, str, dict, int, int, str]) -> tuple[str, str, float, int, float]:
    import torch

    torch.set_num_threads(1)
    from torchprox.scenarios import load_scenario
    from torchprox.tuning import FeedbackReward, grid_steps, state_of
    from trainers.env import TuningEnv
    from trainers.tabular import TabularConfig, TabularLearner

    scenario, cache_dir, setting, seed, iterations, transform = job
    reward = FeedbackReward(load_scenario(scenario), cache_dir=cache_dir)
    if len(reward) < 1331:
        raise SystemExit(f"the reward cache {reward.cache_path} is not full: run "
                         f"experiments/reward_landscape.py --scenario {scenario} --cache-dir {cache_dir}")
    cfg = TabularConfig(seed=seed, reward_transform=transform, **setting)
    learner = TabularLearner(TuningEnv(reward, reward_transform=cfg.reward_transform), cfg)
    for _ in range(iterations):
        learner.step()
    final = learner.final_state()
    e0 = reward(learner.env.start).social_map_error
    return scenario, repr(setting), reward(final).social_map_error / e0, grid_steps(final, state_of((0.1, 0.3, 0.8))), \
        learner.exploration_rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenarios", default="learning,visit-5")
    ap.add_argument("--cache-dir", type=Path, default=Path("results/reward_cache"))
    ap.add_argument("--reward-transform", default="bound", choices=("bound", "log1p", "raw"))
    ap.add_argument("--alphas", default="0.1,1.0")
    ap.add_argument("--epsilons", default="0.2,0.5,0.7,1.0")
    ap.add_argument("--q-inits", default="0,1")
    args = ap.parse_args()
    scenarios = args.scenarios.split(",")
    floats = [[float(v) for v in text.split(",")] for text in (args.alphas, args.epsilons, args.q_inits)]
    settings = [dict(algorithm=a, alpha=alpha, epsilon=eps, q_init=q)
                for a, alpha, eps, q in itertools.product(("q", "r"), *floats)]
    jobs = [(sc, str(args.cache_dir), st, seed, args.iterations, args.reward_transform)
            for st in settings for sc in scenarios for seed in range(args.seeds)]
    with mp.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(_run, jobs, chunksize=1)
    print(f"{args.iterations} iterations, seeds 0-{args.seeds - 1}, reward scale {args.reward_transform}; per scenario: runs with error <= 20 % of the "
          "initial / median final/initial error / greedy rollouts on the truth / median explored %")
    print(f"{'setting':<62} " + "  ".join(f"{sc:^30}" for sc in scenarios))
    for st in settings:
        cells = []
        for sc in scenarios:
            rs = [r for r in results if r[0] == sc and r[1] == repr(st)]
            ratios = [r[2] for r in rs]
            cells.append(f"{sum(x <= 0.2 for x in ratios):>2}/{len(rs)}  {statistics.median(ratios):>6.3f}  "
                         f"{sum(r[3] == 0 for r in rs):>2}/{len(rs)}  {100 * statistics.median(r[4] for r in rs):>5.1f}")
        print(f"{str(st):<62} " + "  ".join(f"{c:^30}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
