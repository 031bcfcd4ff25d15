"""DQN and actor-critic settings on two reward landscapes: the sweep behind their defaults.

    .venv/bin/python experiments/deep_sweep.py [--iterations 5000] [--seeds 5] [--workers 2 | --ray ADDRESS]
        [--scenarios learning,visit-5] [--cache-dir results/reward_cache]

Runs each setting of :data:`SETTINGS` (options of :class:`trainers.learners.deep.DQNConfig` or
:class:`~trainers.learners.deep.ACConfig` over their defaults) for ``--iterations`` environment steps and
``--seeds`` seeds on each scenario's reward, one torch thread per worker process. The reward
caches must be full (``experiments/reward_landscape.py --scenario NAME``). Prints, per setting
and scenario: how many runs end with a social-map error at most 20 % of the initial one (the
learning target), the median final/initial error, how many greedy rollouts end on the
truth, the median exploration rate and the median seconds per run.
"""

from __future__ import annotations

import time

# experiments/_sweep.py (sys.path[0] is this folder)
from _sweep import cell, common_args, full_source, outcome, run_sweep

SETTINGS = [
    ("dqn", {"inputs": "means"}),
    ("dqn", {"inputs": "onehot"}),  # the default
    ("ac", {}),
    ("ac", {"inputs": "onehot"}),
    ("ac", {"exploration": "epsilon"}),
    ("ac", {"updates_per_batch": 30, "entropy_coeff": 0.001}),
    # a tabular softmax actor and critic: one-hot inputs, no hidden layer
    ("ac", {"inputs": "onehot", "hidden": (), "lr_actor": 0.03, "lr_critic": 0.1, "updates_per_batch": 30,
            "entropy_coeff": 0.0}),
]


def _run(job: tuple[str, str, str, dict, int, int]) -> tuple[str, str, float, int, float, float]:
    source = full_source(job[0], job[1])
    reward = source.experimenter  # the experimenter's measures; the learner gets the source
    from trainers import LEARNERS

    scenario, _, kind, options, seed, iterations = job
    learner = LEARNERS[kind](source, LEARNERS[kind].Config(seed=seed, **options))
    t0 = time.perf_counter()
    while learner.iteration < iterations:
        learner.step()
    seconds = time.perf_counter() - t0
    return (scenario, f"{kind} {options}", *outcome(reward, learner.start, learner.final_state()),
            learner.exploration_rate, seconds)


def main() -> None:
    ap = common_args(__doc__.splitlines()[0])
    args = ap.parse_args()
    scenarios = args.scenarios.split(",")
    jobs = [(sc, str(args.cache_dir), kind, opts, seed, args.iterations)
            for kind, opts in SETTINGS for sc in scenarios for seed in range(args.seeds)]
    results = run_sweep(_run, jobs, args)
    print(f"{args.iterations} iterations, seeds 0-{args.seeds - 1}; per scenario: runs with error <= 20 % of the "
          "initial / median final/initial error / greedy rollouts on the truth / median explored % / median s")
    print(f"{'setting':<52} " + "  ".join(f"{sc:^36}" for sc in scenarios))
    for kind, opts in SETTINGS:
        name = f"{kind} {opts}"
        cells = [cell([r[2:] for r in results if r[0] == sc and r[1] == name]) for sc in scenarios]
        print(f"{name:<52} " + "  ".join(f"{c:^36}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
