"""The gradient learner from answers alone: the FIS-gap ratio it reaches within its budget, per seed.

Runs :class:`trainers.learners.gradient.GradientLearner` on the default learning scenario against live
simulated people (:class:`torchprox.feedback.SimulatedFeedback`), noise-free and under the default
noise (decision 17), for ``--seeds`` seeds (the people's seed and the learner's), and prints
per seed the FIS-gap ratio ``fis_gap(final) / fis_gap(initial)`` (the experimenter's measure,
with the hidden model), the final means and the ``too_close`` answers the learning caused, then
the median. The targets: median at most 0.2 noise-free and at most 0.35 under the
default noise, within 100 interactions.

    python experiments/gradient_answers.py --seeds 10            # both noise levels, means free
    python experiments/gradient_answers.py --seeds 10 --parameters all
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from torchprox.feedback import DEFAULT_NOISE, NOISE_FREE, SimulatedFeedback, SimulatedPeople
from torchprox.feedback.tuning import fis_gap
from trainers.learners.gradient import GradientConfig, GradientLearner


def run(seed: int, noise, parameters: str, episodes: int) -> dict:
    source = SimulatedFeedback(people=SimulatedPeople(noise=noise, seed=seed))
    learner = GradientLearner(source, GradientConfig(seed=seed, parameters=parameters, max_iterations=episodes))
    truth = source.hidden_truth()  # the experimenter's measure only; the learner never sees it
    g0 = fis_gap(learner.model, truth)
    while not learner.done:
        learner.step()
    return {"ratio": fis_gap(learner.model, truth) / g0, "means": learner.means(), "too_close": learner.too_close,
            "interactions": learner.interactions}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--parameters", choices=("means", "all"), default="means")
    ap.add_argument("--episodes", type=int, default=GradientConfig().max_iterations,
                    help="episodes of the five-person scenario (default: the learner's, 20 = 100 interactions)")
    ap.add_argument("--noise", default="free,default", help="comma-separated: free, default")
    args = ap.parse_args()
    torch.set_num_threads(1)
    levels = {"free": NOISE_FREE, "default": DEFAULT_NOISE}
    for name in args.noise.split(","):
        t0 = time.perf_counter()
        print(f"\nnoise {name} ({levels[name]}), parameters {args.parameters}, {args.episodes} episodes")
        print("seed  FIS-gap ratio  means (Fam, Acq, Str)      too_close  interactions")
        ratios = []
        for seed in range(args.seeds):
            r = run(seed, levels[name], args.parameters, args.episodes)
            ratios.append(r["ratio"])
            means = ", ".join(f"{m:.3f}" for m in r["means"])
            print(f"{seed:>4}  {r['ratio']:>13.3f}  ({means})  {r['too_close']:>9}  {r['interactions']:>12}",
                  flush=True)
        print(f"median FIS-gap ratio {statistics.median(ratios):.3f} (min {min(ratios):.3f}, max {max(ratios):.3f}); "
              f"{(time.perf_counter() - t0) / args.seeds:.1f} s per run")


if __name__ == "__main__":
    main()
