"""Thesis Tables 4.2 and 4.3: ID and UD before and after learning, by group size and facing.

    .venv/bin/python experiments/tables_4_2_4_3.py [--seeds 5] [--out results/tables_4_2_4_3]

For each group (``visit-2`` to ``visit-5`` facing into the group, and ``visit-4-outward``)
the robot's model is learned on that group's people by the gradient trainer (the RL learners do
not yet reach the truth, docs/learning.md §9). Then the visit-everyone task is planned with
T-RRT (the thesis' planner) on the initial and on the learned model, ``--seeds`` seeds each, and
scored against the people's true model. Prints and writes (``tables.md``, ``tables.csv``) the mean
interaction degree ID and unacceptable degree UD before and after, beside the thesis' numbers.
"""

from __future__ import annotations

import argparse
import io
import csv
import statistics
import time
from pathlib import Path

import torch

from torchprox import atomic_write_text
from torchprox.planning.tasks import plan_scenario
from torchprox.scenarios import builtin_scenario
from torchprox.social import SocialModel
from trainers.gradient import GradientTrainer

#: Thesis Table 4.2 (people: ID initial, ID after, UD initial, UD after) and Table 4.3 (facing
#: into / out of the centre, 4 people; the "out" row repeats Table 4.2's 3-person row, SPEC 15).
THESIS = {
    "visit-2": (5.6804, 5.7923, 0.9742, 0.2528),
    "visit-3": (5.5694, 7.6095, 1.8829, 0.2321),
    "visit-4": (5.261, 6.6644, 3.4072, 0.9995),
    "visit-5": None,  # for Figs. 4.7/4.8 (3, 4 and 5 people); no table row in the thesis
    "visit-4-outward": None,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("results/tables_4_2_4_3"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    init = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    rows = []
    t0 = time.perf_counter()
    for name in THESIS:
        s = builtin_scenario(name)
        trainer = GradientTrainer(init, truth, s)
        while not trainer.done:
            trainer.step()
        row = {"scenario": name, "people": len(s.people), "learned_means": [round(v, 3) for v in trainer.means()],
               "iterations": trainer.iteration}
        for label, model in (("before", init), ("after", trainer.model)):
            outs = [plan_scenario(s, model, truth=truth, seed=k) for k in range(args.seeds)]
            row[f"id_{label}"] = statistics.mean(o.interaction_degree for o in outs)
            row[f"ud_{label}"] = statistics.mean(o.unacceptable_degree for o in outs)
            row[f"success_{label}"] = sum(o.success for o in outs)
        rows.append(row)
        print(f"{name}: {row}", flush=True)
    head = ("| group | people | learned means (gradient) | ID before | ID after | UD before | UD after | "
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
