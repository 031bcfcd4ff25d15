"""How long the learners' reward takes: FeedbackReward (the default learning scenario, the grid
planner, noise-free) at grid states, one process, no cache.

    .venv/bin/python experiments/bench_reward.py [--states 60]

Prints the seconds per state (median over ``--states`` states spread over the grid), the phases of
one state's plan (``PlanOutcome.timings_s``), and the projection to all 1,331 states in one process
and in two. The issue-14 target is all 1,331 states in 60 s on the 2-core development machine.
Run it on a quiet machine: the per-state time is the median of single evaluations.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from torchprox.feedback.tuning import N_STATES, FeedbackReward, means_of, set_relationship_means


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=60, help="states timed, spread over the grid")
    args = ap.parse_args()
    if args.states < 1:
        ap.error("--states must be >= 1")
    torch.set_num_threads(1)
    fr = FeedbackReward(cache_dir=None)
    t0 = time.perf_counter()
    fr.true_optimal_length()  # planned once per scenario and truth, not per state
    once = time.perf_counter() - t0
    states = [round(i * (N_STATES - 1) / max(1, args.states - 1)) for i in range(args.states)]
    per = []
    for s in states:
        t = time.perf_counter()
        fr(s)
        per.append(time.perf_counter() - t)
    med = statistics.median(per)
    print(f"L_opt on the true map, once: {once:.3f} s")
    print(f"reward per state: median {med:.3f} s, mean {statistics.fmean(per):.3f} s over {len(per)} states "
          f"(min {min(per):.3f}, max {max(per):.3f})")
    print(f"all {N_STATES} states: about {med * N_STATES:.0f} s in one process, {med * N_STATES / 2:.0f} s in two "
          f"(target 60 s)")
    from torchprox.planning.tasks import plan_scenario_legs

    model = set_relationship_means(fr.base, means_of(states[len(states) // 2]))
    out, _ = plan_scenario_legs(fr.scenario, model, truth=fr.truth, planner="grid", robot=fr.robot,
                                true_optimal_length_m=fr.true_optimal_length())
    print("one state's phases (s): " + ", ".join(f"{k} {v:.3f}" for k, v in out.timings_s.items()))


if __name__ == "__main__":
    main()
