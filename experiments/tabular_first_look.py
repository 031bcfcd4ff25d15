"""Tabular Q- and R-learning on the real tuning problem, run by run (Table 4.1 is `torchprox compare`).

    .venv/bin/python experiments/tabular_first_look.py [--iterations 5000] [--seeds 3] [--cache-dir tests/data]

Each learner (Q, R) with each action selection (epsilon-greedy, Boltzmann), default
``TabularConfig`` otherwise, on the default learning scenario's reward (read from the reward
cache that ``experiments/reward_landscape.py`` fills; ``tests/data`` holds a full one). Prints,
per run: the final value (greedy rollout from the start), its grid distance from the true
means, the exploration rate and the first iteration at which the learner stood on the truth.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from torchprox.feedback import NOISE_FREE, SimulatedFeedback, SimulatedPeople
from torchprox.feedback.tuning import TRUE_MEANS, FeedbackReward, grid_steps, means_of, state_of
from trainers.learners.tabular import TabularConfig, TabularLearner

TRUTH = state_of(TRUE_MEANS)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--cache-dir", type=Path, default=Path("tests/data"))
    args = ap.parse_args()
    reward = FeedbackReward(cache_dir=args.cache_dir)  # the experimenter's; the learners get noise-free people
    print(f"reward cache {reward.cache_path}: {len(reward)} states known")
    print(f"{'learner':<5} {'selection':<10} {'seed':>4}  {'final means':<16} {'steps off':>9} {'explored':>8} "
          f"{'first on truth':>14} {'s':>5}")
    for algorithm in ("q", "r"):
        for exploration in ("epsilon", "boltzmann"):
            for seed in range(args.seeds):
                source = SimulatedFeedback(people=SimulatedPeople(reward.truth, noise=NOISE_FREE),
                                           cache_dir=args.cache_dir)
                learner = TabularLearner(source, TabularConfig(algorithm=algorithm, exploration=exploration,
                                                               seed=seed))
                t0 = time.perf_counter()
                first = None
                for i in range(args.iterations):
                    learner.step()
                    if learner.walk_state == TRUTH and first is None:
                        first = i + 1
                final = learner.final_state()
                off = grid_steps(final, TRUTH)
                print(f"{algorithm:<5} {exploration:<10} {seed:>4}  {means_of(final).tolist()!s:<16} {off:>9} "
                      f"{learner.exploration_rate:>8.3f} {first!s:>14} {time.perf_counter() - t0:>5.1f}")


if __name__ == "__main__":
    main()
