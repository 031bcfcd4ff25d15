"""T-RRT on `cross-room`: success, plan time, and cost beside the grid optimum and OMPL's T-RRT.

    .venv/bin/python experiments/bench_planning.py [--seeds 50] [--batch 256] [--quick]

One map: the `cross-room` scenario's merged map as the robot sees it from the start
(`torchprox.planning.tasks.planning_map`, thesis-initial model, 10 m x 8 m at 0.05 m). On it:

* torchprox's T-RRT (`plan_trrt`, Algorithms 1-3), one call per seed, with and without the
  smoother; the objective ``J = L + 4 * integral c ds`` of each path beside the grid-optimal
  planner's (`plan_grid`, scipy Dijkstra, 16-connected) on the same map and objective;
* the same seeds as one `plan_trrt_batch` call (the plans are the same, bit for bit; checked
  here), and a larger batch of seeds 0..B-1, giving plans per second when batched (each plan's
  ``seconds`` is then the batch's time over B);
* OMPL's C++ T-RRT (`ompl::geometric::TRRT`, Debian's libompl-dev, a driver compiled by
  `experiments/_ompl.py`) on the same grid, start and goal, with the same validity and an exact
  segment check, range 0.25 m, goal bias 0.1, cost threshold 0.95; raw, and after OMPL's
  `PathSimplifier` (shortcuts and perturbation with the cost objective). Its paths are scored
  with torchprox's objective. OMPL's T-RRT is the self-tuning variant (Devaurs et al.): the
  temperature adapts deterministically and there is no nFail_max, so this compares two
  T-RRTs, not one algorithm in two languages. Its times are of ``solve()`` (and the
  simplifier) alone, inside the C++ process; ours are whole Python calls.

Then, on cross-room with nobody familiar, the effect of ``TRRTConfig.restarts`` (best of k
independent searches) on T-RRT's cut-through mode.

Single-threaded throughout (torch and the OMPL process run on one core each). Medians over the
seeds; the machine is shared, so times wobble by 10-30 %.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from torchprox.planning import TRRTConfig, objective, path_length, plan_grid, plan_trrt, plan_trrt_batch
from torchprox.planning.tasks import planning_map
from torchprox.scenarios import builtin_scenario, cross_room

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _ompl import ompl_unavailable, run_ompl_trrt


def _row(name: str, ok: int, total: int, seconds: list[float], costs: list[float], best: float,
         per_s: float | None = None) -> str:
    ratio = [c / best for c in costs]
    within = sum(r <= 1.2 for r in ratio)
    med_t = statistics.median(seconds) * 1e3 if seconds else float("nan")
    rate = f"{per_s:9.1f}" if per_s is not None else f"{1.0 / statistics.mean(seconds):9.1f}"
    return (f"{name:<40} {ok:>3}/{total:<3} {med_t:>9.1f} {rate} {statistics.median(costs):>8.3f} "
            f"{statistics.median(ratio):>7.3f} {max(ratio):>7.3f} {within:>5}/{len(ratio):<3}")


def restarts_on_strangers(n: int) -> None:
    """T-RRT's cut-through mode and TRRTConfig.restarts: cross-room with nobody familiar, where
    one search returns a path through the crowd in about half the seeds (docs/cross_room.md)."""
    s = cross_room(3, 0)
    grid, cost = s.grid(), planning_map(s)
    best = plan_grid(cost, grid, s.start, s.goal).objective
    print(f"\ncross-room with 3 men and nobody familiar, {n} seeds, grid optimum J = {best:.3f}:")
    for k in (1, 3):
        res = [plan_trrt(cost, grid, s.start, s.goal, config=TRRTConfig(restarts=k), seed=i) for i in range(n)]
        ok = [r for r in res if r.success]
        print(_row(f"torchprox T-RRT, restarts={k}", len(ok), n, [r.seconds for r in res], [r.objective for r in ok],
                   best))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--batch", type=int, default=256, help="size of the large batch (seeds 0..B-1)")
    ap.add_argument("--quick", action="store_true", help="10 seeds, a batch of 64")
    args = ap.parse_args()
    n = 10 if args.quick else args.seeds
    if args.quick:
        args.batch = 64
    torch.set_num_threads(1)
    s = builtin_scenario("cross-room")
    grid = s.grid()
    cost = planning_map(s)
    start, goal = s.start, s.goal
    ref = plan_grid(cost, grid, start, goal)
    print(f"cross-room: {grid.shape[1]} x {grid.shape[0]} cells at {grid.resolution} m, start {start}, goal {goal}, "
          f"{n} seeds")
    print(f"grid optimum (16-connected Dijkstra): J = {ref.objective:.3f}, length {ref.length_m:.3f} m, "
          f"{ref.seconds * 1e3:.1f} ms")
    print(f"\n{'planner':<40} {'success':>7} {'ms (med)':>9} {'plans/s':>9} {'J (med)':>8} "
          f"{'J/Jopt':>7} {'max':>7} {'<=1.2x':>9}")

    rows = {}
    for label, cfg in (("torchprox T-RRT, raw", TRRTConfig(smooth=False)), ("torchprox T-RRT, smoothed", TRRTConfig())):
        res = [plan_trrt(cost, grid, start, goal, config=cfg, seed=k) for k in range(n)]
        ok = [r for r in res if r.success]
        rows[label] = res
        print(_row(label, len(ok), n, [r.seconds for r in res], [r.objective for r in ok], ref.objective))

    for label, cfg, size in (("torchprox T-RRT batch, raw", TRRTConfig(smooth=False), n),
                             ("torchprox T-RRT batch, raw", TRRTConfig(smooth=False), args.batch),
                             ("torchprox T-RRT batch, smoothed", TRRTConfig(), n)):
        t0 = time.perf_counter()
        res = plan_trrt_batch(np.broadcast_to(cost, (size, *cost.shape)), grid, start, goal, config=cfg,
                              seeds=list(range(size)))
        wall = time.perf_counter() - t0
        scalar = rows[label.replace(" batch", "")]
        same = all(np.array_equal(a.path, b.path) for a, b in zip(res, scalar, strict=False))  # the first n seeds
        ok = [r for r in res if r.success]
        print(_row(f"{label}, B={size}", len(ok), size, [r.seconds for r in res], [r.objective for r in ok],
                   ref.objective, per_s=size / wall) + ("" if same else "  (paths differ from the scalar plans!)"))

    restarts_on_strangers(max(10, n // 2 if not args.quick else 6))

    reason = ompl_unavailable()
    if reason is not None:
        print(f"\nOMPL's T-RRT: skipped ({reason})")
        return
    for label, simplify in (("OMPL 1.5 T-RRT (C++), raw", False), ("OMPL 1.5 T-RRT (C++), simplified", True)):
        res = run_ompl_trrt(cost, grid, start, goal, n_runs=n, seed=0, range_m=0.25, goal_bias=0.1, max_cost=0.95,
                            time_limit_s=10.0, simplify=simplify)
        ok = [r for r in res if r["success"]]
        secs = [r["seconds"] + r["simplify_seconds"] for r in res]
        costs = [objective(r["path"], cost, grid) for r in ok]
        print(_row(label, len(ok), n, secs, costs, ref.objective))
        if ok:
            print(f"{'':<40} median length {statistics.median(path_length(r['path']) for r in ok):.3f} m")


if __name__ == "__main__":
    main()
