"""Which tabular settings find the true means, on two reward landscapes: the sweep behind the defaults.

    .venv/bin/python experiments/tabular_sweep.py [--iterations 5000] [--seeds 5] [--workers 2 | --ray ADDRESS]
        [--scenarios learning,visit-5] [--cache-dir results/reward_cache] [--reward-transform bound]

For Q- and R-learning, every combination of the learning rate ``alpha`` (``--alphas``, default
0.1 and 1.0), the exploration ``epsilon`` (``--epsilons``, default 0.2, 0.5, 0.7 and 1.0;
ε-greedy) and the initial table ``q_init`` (``--q-inits``, default 0 and 1, 1 being the largest
one-step reward on the env's default ``"bound"`` scale, though Q itself can reach
``1 / (1 - gamma)``), the other settings at their defaults. ``--reward-transform log1p`` runs the
same grid on the env's ``log1p`` scale. Each runs ``--iterations`` steps for ``--seeds`` seeds on
each scenario's reward (the visit-everyone task, grid-optimal robot planner; fill the caches first
with ``experiments/reward_landscape.py --scenario NAME``: the `learning` one is also in ``tests/data``).

The two landscapes differ in kind: on `learning` the reward is one spike at the truth (R = 2,942
against a floor near 10), on `visit-5` it is smooth (UD > 0 everywhere, R from 5 to 10.7 with a
plateau along the stranger mean). The target measure is the social-map error's reduction:
a run counts as reaching it when its final value's error is at most 20 % of the initial one.
Prints, per setting and scenario: how many runs reach it, the median final/initial error, how many
greedy rollouts end on the truth, and the median exploration rate. A setting chosen from it is
chosen on these two problems; docs/learning.md §4.5 says so.
"""

from __future__ import annotations

import itertools

# experiments/_sweep.py (sys.path[0] is this folder)
from _sweep import cell, common_args, full_source, outcome, run_sweep


def _run(job: tuple[str, str, dict, int, int, str]) -> tuple[str, str, float, int, float]:
    source = full_source(job[0], job[1])
    reward = source.experimenter  # the experimenter's measures; the learner gets the source
    from trainers.learners.tabular import TabularConfig, TabularLearner

    scenario, _, setting, seed, iterations, transform = job
    cfg = TabularConfig(seed=seed, reward_transform=transform, **setting)
    learner = TabularLearner(source, cfg)
    for _ in range(iterations):
        learner.step()
    return (scenario, repr(setting), *outcome(reward, learner.env.start, learner.final_state()),
            learner.exploration_rate)


def main() -> None:
    ap = common_args(__doc__.splitlines()[0])
    ap.add_argument("--reward-transform", default="bound", choices=("bound", "log1p", "raw"))
    ap.add_argument("--alphas", default="0.1,1.0")
    ap.add_argument("--epsilons", default="0.2,0.5,0.7,1.0")
    ap.add_argument("--q-inits", default="0,1")
    args = ap.parse_args()
    scenarios = args.scenarios.split(",")
    floats = [[float(v) for v in text.split(",")] for text in (args.alphas, args.epsilons, args.q_inits)]
    settings = [{"algorithm": a, "alpha": alpha, "epsilon": eps, "q_init": q}
                for a, alpha, eps, q in itertools.product(("q", "r"), *floats)]
    jobs = [(sc, str(args.cache_dir), st, seed, args.iterations, args.reward_transform)
            for st in settings for sc in scenarios for seed in range(args.seeds)]
    results = run_sweep(_run, jobs, args)
    print(f"{args.iterations} iterations, seeds 0-{args.seeds - 1}, reward scale {args.reward_transform}; "
          "per scenario: runs with error <= 20 % of the initial / median final/initial error / "
          "greedy rollouts on the truth / median explored %")
    print(f"{'setting':<62} " + "  ".join(f"{sc:^30}" for sc in scenarios))
    for st in settings:
        cells = [cell([r[2:] for r in results if r[0] == sc and r[1] == repr(st)]) for sc in scenarios]
        print(f"{st!s:<62} " + "  ".join(f"{c:^30}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
