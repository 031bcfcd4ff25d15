"""What the learner sweeps share (experiments/tabular_sweep.py, experiments/deep_sweep.py): the
full reward of a scenario, a run's outcome, and one printed cell per scenario."""

from __future__ import annotations

import statistics

from torchprox.feedback.tuning import TRUE_MEANS


def full_reward(scenario: str, cache_dir: str):
    """The scenario's :class:`~torchprox.feedback.tuning.FeedbackReward`, one torch thread; exits naming
    the command that fills its cache when the cache is not full."""
    import torch

    torch.set_num_threads(1)
    from torchprox.feedback.tuning import N_STATES, FeedbackReward
    from torchprox.scenarios import load_scenario

    reward = FeedbackReward(load_scenario(scenario), cache_dir=cache_dir)
    if len(reward) < N_STATES:
        raise SystemExit(f"the reward cache {reward.cache_path} is not full: run "
                         f"experiments/reward_landscape.py --scenario {scenario} --cache-dir {cache_dir}")
    return reward


def full_source(scenario: str, cache_dir: str):
    """Noise-free simulated people on the scenario (the thesis' protocol), whose experimenter's
    reward is :func:`full_reward`'s: what the learners are given (they never see the reward's
    hidden model)."""
    from torchprox.feedback import NOISE_FREE, SimulatedFeedback, SimulatedPeople
    from torchprox.scenarios import load_scenario

    reward = full_reward(scenario, cache_dir)
    return SimulatedFeedback(load_scenario(scenario), SimulatedPeople(reward.truth, noise=NOISE_FREE),
                             base=reward.base, cache_dir=cache_dir)


def outcome(reward, start: int, final: int) -> tuple[float, int]:
    """(final/initial social-map error, grid steps from the final state to the true means)."""
    from torchprox.feedback.tuning import grid_steps, state_of

    return (reward(final).social_map_error / reward(start).social_map_error,
            grid_steps(final, state_of(TRUE_MEANS)))


def cell(runs: list[tuple]) -> str:
    """One scenario's summary of runs ``(error ratio, steps to the truth, exploration rate, ...)``:
    runs within 20 % of the initial error, the median ratio, rollouts on the truth, the median
    explored %, and the median of a fourth field (seconds) when there is one."""
    ratios = [r[0] for r in runs]
    text = (f"{sum(x <= 0.2 for x in ratios):>2}/{len(runs)}  {statistics.median(ratios):>6.3f}  "
            f"{sum(r[1] == 0 for r in runs):>2}/{len(runs)}  {100 * statistics.median(r[2] for r in runs):>5.1f}")
    if runs and len(runs[0]) > 3:
        text += f"  {statistics.median(r[3] for r in runs):>5.1f}"
    return text


def common_args(description: str):
    """An argument parser with the options both sweeps take."""
    import argparse
    from pathlib import Path

    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2, help="local processes (default: %(default)s)")
    ap.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster ('local', 'auto', 'ray://HOST:10001'; "
                    "pip install 'torchprox[ray]') instead of local processes; the same results")
    ap.add_argument("--scenarios", default="learning,visit-5")
    ap.add_argument("--cache-dir", type=Path, default=Path("results/reward_cache"))
    return ap


def run_sweep(fn, jobs: list, args) -> list:
    """The sweep's jobs on ``--workers`` local processes, or on the Ray cluster at ``--ray``
    (:func:`trainers.runs.parallel.run_jobs`); results in job order either way. Ray's workers get this
    folder and the repository root on their ``PYTHONPATH``, so they import ``_sweep`` as the
    script does (on a remote cluster the same paths must hold the same checkout)."""
    import os
    from pathlib import Path

    from trainers.runs.parallel import run_jobs

    here = Path(__file__).resolve().parent
    env = {"env_vars": {"PYTHONPATH": os.pathsep.join([str(here), str(here.parent)])}} if args.ray else None
    return run_jobs(fn, jobs, workers=args.workers, ray=args.ray, runtime_env=env)
