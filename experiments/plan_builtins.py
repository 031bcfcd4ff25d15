"""Plan every built-in scenario with T-RRT over several seeds; print success, the objective beside
the grid-optimal planner's on the same map, ID, UD and time.

    .venv/bin/python experiments/plan_builtins.py [--seeds 5] [--temperature-rule thesis|self-tuning]

The robot plans on the thesis-initial model's map and is scored against thesis-truth. This is
a first look at the planner's targets (100 % success; cost within 1.2x of the grid
optimum in 95 % of seeds), not the full benchmark (OMPL's T-RRT comes with it).
``--temperature-rule`` picks T-RRT's temperature rule (decision 20); the last two columns are
the median and the largest tree iterations of a leg.
"""

from __future__ import annotations

import argparse
import statistics

import torch

from torchprox.planning import TRRTConfig
from torchprox.planning.tasks import plan_scenario
from torchprox.scenarios import BUILTIN_SCENARIOS, builtin_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--temperature-rule", default="thesis", choices=("thesis", "self-tuning"))
    args = ap.parse_args()
    config = TRRTConfig(temperature_rule=args.temperature_rule)
    torch.set_num_threads(1)
    print(f"{'scenario':<16} {'success':>8} {'J T-RRT':>9} {'J grid':>8} {'ratio med':>9} {'ratio max':>9} "
          f"{'within 1.2x':>11} {'ID':>6} {'UD':>7} {'s/plan':>7} {'it/leg':>7} {'max it':>7}")
    all_ratios = []
    for name in BUILTIN_SCENARIOS:
        s = builtin_scenario(name)
        outs = [plan_scenario(s, seed=seed, config=config) for seed in range(args.seeds)]
        its = [leg["iterations"] for o in outs for leg in o.legs if leg.get("iterations") is not None]
        ok = [o for o in outs if o.success]
        ratios = [o.cost / o.optimal_cost for o in ok]
        all_ratios += ratios
        print(f"{name:<16} {len(ok):>4}/{len(outs):<3} {statistics.median(o.cost for o in ok):>9.3f} "
              f"{ok[0].optimal_cost:>8.3f} {statistics.median(ratios):>9.3f} {max(ratios):>9.3f} "
              f"{sum(r <= 1.2 for r in ratios):>7}/{len(ratios):<3} "
              f"{statistics.median(o.interaction_degree for o in ok):>6.2f} "
              f"{statistics.median(o.unacceptable_degree for o in ok):>7.3f} "
              f"{statistics.median(o.plan_seconds for o in outs):>7.2f} {statistics.median(its):>7.0f} {max(its):>7}")
    within = sum(r <= 1.2 for r in all_ratios) / len(all_ratios)
    print(f"all ({args.temperature_rule} rule): {len(all_ratios)} successful plans, {100 * within:.0f} % within 1.2x "
          "of the grid optimum")


if __name__ == "__main__":
    main()
