"""How long the learners' reward takes, on one thread: the noisy RL step and the noise-free cache.

    .venv/bin/python experiments/bench_reward.py [--states 60] [--steps 60]

1. The noisy step: ``SimulatedFeedback.reward`` under the default noise (the people of seed 0) at
   states already visited, so that the robot's plan is known and the step is what every later
   visit costs: the plan scored against that trial's people (ID, UD and ``L_opt`` on the trial's
   true map) and the people's answers. Median over ``--steps`` steps; target 20 ms.
2. The same trial's score by two routes in the same run, on the same trial scales: the fast one
   the step uses (``score_reward_terms``: one model call for the legs, ``L_opt`` by the windowed
   search, a scaled truth that shares its parameters) and the whole-map one it replaced (a deep
   copy of the truth, ``evaluate_path`` per leg, each leg's whole true map and ``plan_grid`` on
   it: ``true_optimal_length(..., search="full")``). Their values are checked equal to the last
   bit; the ratio of their medians is printed.
3. The noise-free reward of a grid state (``FeedbackReward``, no cache): the median over
   ``--states`` states spread over the grid, the phases of one state's plan
   (``PlanOutcome.timings_s``), and the projection to all 1,331 states in one process.

Run it on a quiet machine: every figure is a median of single evaluations.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from torchprox.feedback import SimulatedFeedback, SimulatedPeople
from torchprox.feedback.tuning import N_STATES, ORDERED_STATES, FeedbackReward, means_of, set_relationship_means
from torchprox.metrics import evaluate_path
from torchprox.metrics import reward as eq_4_4
from torchprox.planning.tasks import plan_scenario_legs, score_reward_terms, true_optimal_length


def _spread(items, n: int) -> list:
    return [items[round(i * (len(items) - 1) / max(1, n - 1))] for i in range(n)]


def noisy_step(steps: int) -> None:
    source = SimulatedFeedback(people=SimulatedPeople(seed=0))
    states = _spread(ORDERED_STATES, 20)
    for s in states:  # the first visit plans the state's task: paid once per state
        source.reward(s)
    per = []
    for k in range(steps):
        t = time.perf_counter()
        source.reward(states[k % len(states)])
        per.append(time.perf_counter() - t)
    print(f"noisy step (default noise, a visited state): median {statistics.median(per) * 1e3:.1f} ms over "
          f"{steps} steps (min {min(per) * 1e3:.1f}, max {max(per) * 1e3:.1f}; target 20 ms)")


def whole_map_score(outcome, legs, scenario, truth, scales, robot, cost_weight) -> tuple[float, float, float]:
    """The trial's (ID, UD, dL) as the step computed them before it was made fast."""
    day = truth.with_spread_scale(scales)  # a deep copy
    ids, ud = np.zeros(len(scenario.people)), 0.0
    for path, head in legs:
        m = evaluate_path(path, scenario.people, head, day, footprint=robot.footprint())
        ids = np.maximum(ids, m.interaction_degrees)
        ud += m.unacceptable_degree
    l_opt = true_optimal_length(scenario, day, robot=robot, cost_weight=cost_weight, search="full")
    return float(ids.sum()), ud, outcome.length_m - l_opt


def trial_scores(trials: int) -> None:
    fr = FeedbackReward(cache_dir=None)
    scenario, robot = fr.scenario, fr.robot
    rng = np.random.default_rng(0)
    fast, full = [], []
    for k in range(trials):
        s = ORDERED_STATES[k * 7 % len(ORDERED_STATES)]
        outcome, legs = fr.plan(s)
        if not outcome.success:
            continue
        scales = torch.tensor(1.0 + 0.1 * rng.standard_normal(len(scenario.people)), dtype=torch.float64)
        t = time.perf_counter()
        day = fr.truth.with_spread_scale(scales, share_parameters=True)
        a = score_reward_terms(outcome, legs, scenario, day, robot=robot, cost_weight=fr.cost_weight)
        fast.append(time.perf_counter() - t)
        t = time.perf_counter()
        b = whole_map_score(outcome, legs, scenario, fr.truth, scales, robot, fr.cost_weight)
        full.append(time.perf_counter() - t)
        if a != b or eq_4_4(*a, **fr.weights) != eq_4_4(*b, **fr.weights):
            raise SystemExit(f"the routes disagree at state {s}: {a} != {b}")
    f, w = statistics.median(fast), statistics.median(full)
    print(f"one trial's score, {len(fast)} trials, equal to the last bit: fast route {f * 1e3:.1f} ms, whole-map "
          f"route {w * 1e3:.1f} ms (median), {w / f:.1f}x")


def noise_free(n_states: int) -> None:
    fr = FeedbackReward(cache_dir=None)
    t0 = time.perf_counter()
    fr.true_optimal_length()  # planned once per scenario and truth, not per state
    once = time.perf_counter() - t0
    states = _spread(list(range(N_STATES)), n_states)
    per = []
    for s in states:
        t = time.perf_counter()
        fr(s)
        per.append(time.perf_counter() - t)
    med = statistics.median(per)
    print(f"L_opt on the true map, once: {once:.3f} s")
    print(f"noise-free reward per state: median {med:.3f} s, mean {statistics.fmean(per):.3f} s over {len(per)} "
          f"states (min {min(per):.3f}, max {max(per):.3f})")
    print(f"all {N_STATES} states: about {med * N_STATES:.0f} s in one process (target 30 s)")
    model = set_relationship_means(fr.base, means_of(states[len(states) // 2]))
    out, _ = plan_scenario_legs(fr.scenario, model, truth=fr.truth, planner="grid", robot=fr.robot,
                                true_optimal_length_m=fr.true_optimal_length())
    print("one state's phases (s): " + ", ".join(f"{k} {v:.3f}" for k, v in out.timings_s.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=60, help="noise-free states timed, spread over the grid")
    ap.add_argument("--steps", type=int, default=60, help="noisy steps timed (and trials scored by both routes)")
    args = ap.parse_args()
    if args.states < 1 or args.steps < 1:
        ap.error("--states and --steps must be >= 1")
    torch.set_num_threads(1)
    noisy_step(args.steps)
    trial_scores(min(args.steps, 30))
    noise_free(args.states)


if __name__ == "__main__":
    main()
