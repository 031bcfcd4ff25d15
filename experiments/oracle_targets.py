"""The oracle (gradient descent on a surrogate that READS THE HIDDEN MODEL: an upper bound,
impossible with real people) against its targets, on the default learning scenario.

    .venv/bin/python experiments/oracle_targets.py [--seeds 5]

What a learner that could see inside people's heads reaches; the learner from answers alone is
experiments/gradient_answers.py. Targets (set when this was the
gradient trainer): the social-map error down to at most 5 % of its initial value within 100 iterations,
in under 60 s, with the learned means closer to the true means than the initial ones; and the
learned FIS closer to the true one over the whole input space. That last measure is the mean
absolute difference of the lateral spread over 100,000 random (gender, distance 0-8 m,
relationship) inputs, drawn once with seed 1234. Both parameter sets (the three means, and
every FIS parameter) are run for ``--seeds`` seeds. The problem is deterministic, so the seed
only seeds torch's generator and the runs agree; the script prints each seed all the same. The
medians are printed last. Wall time is the training loop alone, one torch thread.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from torchprox.feedback import SimulatedFeedback, SimulatedPeople
from torchprox.feedback.tuning import TRUE_MEANS, FeedbackReward, fis_gap
from torchprox.scenarios import builtin_scenario
from torchprox.social import SocialModel
from trainers.learners.config import OracleConfig
from trainers.learners.oracle import OracleLearner

TRUE = torch.tensor(TRUE_MEANS, dtype=torch.float64)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    s = builtin_scenario("learning")
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    init = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    reward = FeedbackReward(s)
    e0, gap0 = reward.social_map_error(init), fis_gap(init, truth)
    d0 = float((init.fis.relationship_means.detach() - TRUE).abs().max())
    print(f"initial: social-map error {e0:.4e}, means {init.fis.relationship_means.tolist()} "
          f"(max |mean - true| {d0:.3f}), FIS mean |sigma_s - true| {gap0:.4f} m")
    print(f"{'parameters':<10} {'seed':>4} {'iters':>5} {'seconds':>7} {'E/E0':>9} {'means':<24} {'max|d|':>7} "
          f"{'FIS gap m':>9} {'gap/gap0':>8}")
    for params in ("means", "all"):
        rows = []
        for seed in range(args.seeds):
            t = OracleLearner(SimulatedFeedback(s, SimulatedPeople(truth), base=init),
                              OracleConfig(parameters=params, seed=seed))
            t0 = time.perf_counter()
            while not t.done:
                t.step()
            secs = time.perf_counter() - t0
            ratio = reward.social_map_error(t.model) / e0
            means = t.model.fis.relationship_means.detach()
            dist = float((means - TRUE).abs().max())
            gap = fis_gap(t.model, truth)
            rows.append((t.iteration, secs, ratio, dist, gap))
            print(f"{params:<10} {seed:>4} {t.iteration:>5} {secs:>7.2f} {ratio:>9.2e} "
                  f"{[round(v, 3) for v in means.tolist()]!s:<24} {dist:>7.3f} {gap:>9.4f} {gap / gap0:>8.3f}")
        med = [statistics.median(r[i] for r in rows) for i in range(5)]
        print(f"{params:<10} {'med':>4} {med[0]:>5.0f} {med[1]:>7.2f} {med[2]:>9.2e} {'':<24} {med[3]:>7.3f} "
              f"{med[4]:>9.4f} {med[4] / gap0:>8.3f}")


if __name__ == "__main__":
    main()
