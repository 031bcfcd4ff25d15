"""Thesis Tables 4.2 and 4.3: ID and UD before and after learning, by group size and facing.

    .venv/bin/python experiments/tables_4_2_4_3.py [--trainer gradient|q] [--seeds 5] [--out DIR]
        [--iterations 5000] [--workers 2] [--cache-dir results/reward_cache]

For each group (``visit-2`` to ``visit-5`` facing into the group, and ``visit-4-outward``)
the robot's model is learned on that group's people: by the gradient learner from their answers
(default: 20 episodes, under the default noise of decision 17; output in
``results/tables_4_2_4_3``), by the oracle that reads the hidden model (``--trainer oracle``, an
upper bound), or by tabular Q-learning with its defaults (``--trainer q``, ``--iterations`` steps,
seed 0, on the group's visit-task reward from noise-free people, the thesis' protocol, whose cache
is filled first in ``--workers`` processes; output in ``results/tables_4_2_4_3_q``). Then the
visit-everyone task is planned with
T-RRT (the thesis' planner) on the initial and on the learned model, ``--seeds`` seeds each, and
scored against the people's true model. Prints and writes (``tables.md``, ``tables.csv``) the mean
interaction degree ID and unacceptable degree UD before and after, beside the thesis' numbers.
"""

from __future__ import annotations

import argparse
import csv
import io
import statistics
import time
from pathlib import Path

import torch

from torchprox.feedback import NOISE_FREE, SimulatedFeedback, SimulatedPeople
from torchprox.feedback.tuning import means_of, set_relationship_means
from torchprox.io import atomic_write_text
from torchprox.planning.tasks import plan_scenario
from torchprox.scenarios import builtin_scenario
from torchprox.social import SocialModel
from trainers.learners.gradient import GradientLearner
from trainers.learners.oracle import OracleLearner
from trainers.learners.tabular import QLearner

#: Thesis Table 4.2 (people: ID initial, ID after, UD initial, UD after) and Table 4.3 (facing
#: into / out of the centre, 4 people; the "out" row repeats Table 4.2's 3-person row, decision 15).
THESIS = {
    "visit-2": (5.6804, 5.7923, 0.9742, 0.2528),
    "visit-3": (5.5694, 7.6095, 1.8829, 0.2321),
    "visit-4": (5.261, 6.6644, 3.4072, 0.9995),
    "visit-5": None,  # for Figs. 4.7/4.8 (3, 4 and 5 people); no table row in the thesis
    "visit-4-outward": None,
}


def learn(s, init: SocialModel, truth: SocialModel, args) -> tuple[SocialModel, list[float], int]:
    """The model learned on scenario ``s`` by ``args.trainer``, its means and its iterations."""
    if args.trainer in ("gradient", "oracle"):
        source = SimulatedFeedback(s, SimulatedPeople(truth), base=init)  # the default noise
        trainer = GradientLearner(source) if args.trainer == "gradient" else OracleLearner(source)
        while not trainer.done:
            trainer.step()
        return trainer.model, trainer.means(), trainer.iteration
    source = SimulatedFeedback(s, SimulatedPeople(truth, noise=NOISE_FREE), base=init, cache_dir=args.cache_dir)
    source.experimenter.precompute(workers=args.workers)
    learner = QLearner(source)
    for _ in range(args.iterations):
        learner.step()
    means = means_of(learner.final_state()).tolist()
    return set_relationship_means(init, means), means, learner.iteration


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--trainer", choices=("gradient", "oracle", "q"), default="gradient")
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache-dir", type=Path, default=Path("results/reward_cache"))
    args = ap.parse_args()
    if args.out is None:
        args.out = Path("results/tables_4_2_4_3" + ("" if args.trainer == "gradient" else f"_{args.trainer}"))
    torch.set_num_threads(1)
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    init = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    rows = []
    t0 = time.perf_counter()
    for name in THESIS:
        s = builtin_scenario(name)
        learned, means, iterations = learn(s, init, truth, args)
        row = {"scenario": name, "people": len(s.people), "learned_means": [round(v, 3) for v in means],
               "iterations": iterations}
        for label, model in (("before", init), ("after", learned)):
            outs = [plan_scenario(s, model, truth=truth, seed=k) for k in range(args.seeds)]
            row[f"id_{label}"] = statistics.mean(o.interaction_degree for o in outs)
            row[f"ud_{label}"] = statistics.mean(o.unacceptable_degree for o in outs)
            row[f"success_{label}"] = sum(o.success for o in outs)
        rows.append(row)
        print(f"{name}: {row}", flush=True)
    head = (f"| group | people | learned means ({args.trainer}) | ID before | ID after | UD before | UD after | "
            "thesis ID before / after | thesis UD before / after |")
    md = [head, "|" + "---|" * 9]
    for r in rows:
        th = THESIS[r["scenario"]]
        md.append(f"| {r['scenario']} | {r['people']} | {tuple(r['learned_means'])} | {r['id_before']:.3f} | "
                  f"{r['id_after']:.3f} | {r['ud_before']:.4f} | {r['ud_after']:.4f} | "
                  + (f"{th[0]} / {th[1]} | {th[2]} / {th[3]} |" if th else "n/a | n/a |"))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    print("\n".join(md))
    print(f"{time.perf_counter() - t0:.0f} s")
    for p in (atomic_write_text(args.out / "tables.md", "\n".join(md) + "\n"),
              atomic_write_text(args.out / "tables.csv", buf.getvalue())):
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
