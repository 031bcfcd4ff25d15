"""Seconds per iteration of every learner, noise-free (warm reward cache) and under the default
noise, on one torch thread: the costs behind the estimates that ``learn`` and ``compare`` print at
their start (``trainers/runs/estimate.py``, ``STEP_SECONDS``).

    .venv/bin/python experiments/bench_steps.py [--scenario learning] [--cache-dir DIR]

Each learner steps a fresh run for a fixed wall budget (after one warm-up step), the gradient
learner its whole default run (its fit grows with the answers, so its first episodes are the
cheapest); a noisy iteration's cost is divided by the people it asked, the unit
``STEP_SECONDS`` keeps. The
noise-free RL figures need a warm cache: pass ``--cache-dir`` a folder holding the scenario's
full reward cache (``tests/data`` holds the default scenario's), else the first visits plan.
The printed table is the one to copy into ``STEP_SECONDS`` (rounded) when the code's speed
changes.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch

from torchprox.feedback import Noise, SimulatedFeedback, SimulatedPeople
from torchprox.feedback.people import DEFAULT_NOISE, NOISE_FREE
from torchprox.scenarios import load_scenario
from torchprox.social import SocialModel
from trainers.learners.base import LEARNERS, build_learner
from trainers.runs.estimate import STEP_SECONDS
from trainers.runs.learn import quiet_torchrl


def per_iteration(trainer: str, scenario, noise: Noise, cache_dir: str | None, budget: float) -> float:
    """Mean seconds per iteration of ``trainer`` over about ``budget`` seconds of stepping."""
    base = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    uses_cache = LEARNERS[trainer].uses_reward_cache
    source = SimulatedFeedback(scenario, SimulatedPeople(noise=noise, seed=0), base=base,
                               cache_dir=cache_dir if uses_cache else None)
    learner = build_learner(trainer, source, seed=0)
    whole = trainer == "gradient"  # its whole run: each episode refits every answer so far
    if not whole:
        learner.step()  # warm-up: first-call costs (TorchRL's collector, torch's kernels)
    start, t0 = learner.iteration, time.perf_counter()
    while (whole or time.perf_counter() - t0 < budget) and not learner.done:
        learner.step()
    return (time.perf_counter() - t0) / max(learner.iteration - start, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="learning")
    ap.add_argument("--cache-dir", default=None, help="a folder holding the scenario's reward cache (copied first)")
    ap.add_argument("--budget", type=float, default=8.0, help="seconds of stepping per learner and noise level")
    ap.add_argument("--learners", default=",".join(LEARNERS), help="comma-separated (default: all)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    quiet_torchrl()
    scenario = load_scenario(args.scenario)
    n = int(scenario.people.shape[0])
    with tempfile.TemporaryDirectory() as tmp:
        if args.cache_dir:  # a copy: this benchmark never writes into the caller's cache
            for f in os.listdir(args.cache_dir):
                if f.startswith("reward-") and f.endswith(".json"):
                    shutil.copy(os.path.join(args.cache_dir, f), tmp)
        print(f"{args.scenario}: {n} people; seconds per iteration (noisy: per person asked), one torch thread")
        print(f"{'learner':<10} {'noise-free':>12} {'noisy/person':>14}   {'STEP_SECONDS now':>22}")
        for trainer in [t for t in args.learners.split(",") if t]:
            free = per_iteration(trainer, scenario, NOISE_FREE, tmp, args.budget)
            noisy = per_iteration(trainer, scenario, DEFAULT_NOISE, tmp, args.budget)
            asked = 0 if trainer == "oracle" else n
            per_person = noisy / asked if asked else noisy
            now = STEP_SECONDS.get(trainer)
            print(f"{trainer:<10} {free:>12.4f} {per_person:>14.4f}   {now!s:>22}")


if __name__ == "__main__":
    main()
