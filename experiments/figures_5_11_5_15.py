"""The approach study (thesis §5.2, Figs. 5.11-5.15): trials to settle per participant and learner.

    .venv/bin/python experiments/figures_5_11_5_15.py [--trials 100] [--seeds 5] [--out results/approach]
        [--workers 2 | --ray ADDRESS] [--reach]

Runs ``torchprox approach --trainer gradient q r dqn ac`` once per seed (``OUT/seed-K/``; the gradient
learner is deterministic, so its seeds agree, which the script checks) and prints, per
participant: B_p, B_i, the initial model's stop, the gradient learner's trials to settle and
final stop, and for Q-learning, R-learning, DQN and actor-critic the median trials to settle over
the seeds that settle, with how many of the seeds did. "Trials to settle" is the first trial from which every stop
lies in [B_p, B_i] to the end of the run (trial 0 is the initial model's stop). The figures of
seed 0 are ``OUT/seed-0/person-K.png``.

``--reach`` prints instead, per participant, the nearest and farthest stops over all 1,331 grid
states of the means and how many of them stop in the band (about 3.5 min).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from trainers import LEARNERS

#: The study's learners: the (deterministic) gradient learner first, then the seeded RL ones.
RL = tuple(k for k in LEARNERS if LEARNERS[k].uses_reward_cache)


def _one(job: tuple[str, int, int]) -> dict:
    import torch

    torch.set_num_threads(1)
    from trainers.runs.approach_study import run_approach_study

    out, seed, trials = job
    return run_approach_study(out, learners=("gradient", *RL), trials=trials, seed=seed,
                              overwrite=True)


def _reach() -> None:
    import numpy as np
    import torch

    from torchprox.feedback.participants import PARTICIPANTS, ApproachFeedback
    from torchprox.feedback.tuning import N_STATES
    from torchprox.robot import RobotModel

    robot = RobotModel(dtype=torch.float64)
    print("| participant | nearest stop m | farthest stop m | states in [B_p, B_i] |")
    print("|---|---|---|---|")
    for p in PARTICIPANTS:
        feedback = ApproachFeedback(p, robot=robot)
        d = np.array([feedback(s).distance for s in range(N_STATES)])
        inside = int(((d >= p.b_p) & (d <= p.b_i)).sum())
        print(f"| {p.name} | {d.min():.2f} | {d.max():.2f} | {inside} of {N_STATES} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("results/approach"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ray", metavar="ADDRESS", help="run the seeds on a Ray cluster (pip install 'torchprox[ray]')")
    ap.add_argument("--reach", action="store_true", help="print the stops the grid of means can reach, and stop")
    args = ap.parse_args()
    if args.reach:
        return _reach()
    from trainers.runs.parallel import run_jobs

    docs = run_jobs(_one, [(str(args.out / f"seed-{k}"), k, args.trials) for k in range(args.seeds)],
                    workers=args.workers, ray=args.ray)
    print(f"{args.trials} trials, seeds 0-{args.seeds - 1}; trials to settle (trial 0: the initial model)")
    for k in RL:
        per_seed = {p["name"]: [d["participants"][i]["learners"][k]["settled_trial"] for d in docs]
                    for i, p in enumerate(docs[0]["participants"])}
        print(f"  {k} per seed: " + "; ".join(f"{n} {v}" for n, v in per_seed.items()))
    print("| participant | gender | relationship | B_p m | B_i m | initial stop m | gradient (final stop m) "
          "| Q: median (settled seeds) | R | DQN | actor-critic |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for i, p in enumerate(docs[0]["participants"]):
        grad = [d["participants"][i]["learners"]["gradient"] for d in docs]
        if any(g["distances"] != grad[0]["distances"] for g in grad):
            raise SystemExit("the gradient learner is not deterministic across seeds")
        g = grad[0]
        cells = []
        for k in RL:
            settled = [d["participants"][i]["learners"][k]["settled_trial"] for d in docs]
            done = [s for s in settled if s is not None]
            med = f"{statistics.median(done):g}" if done else "never"
            cells.append(f"{med} ({len(done)}/{len(settled)})")
        gs = "never" if g["settled_trial"] is None else str(g["settled_trial"])
        print(f"| {p['name']} | {p['gender']:g} | {p['relationship']:g} | {p['B_p']:.2f} | {p['B_i']:.2f} | "
              f"{p['distances'][0]:.2f} | {gs} ({g['distances'][-1]:.2f}) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
