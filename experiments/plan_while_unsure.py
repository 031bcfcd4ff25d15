"""Planning while unsure: the posterior's upper-quantile model beside its mean, during learning.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/plan_while_unsure.py [--seeds 10] [--q 0.9]
        [--at 5,10,20,40,100] [--design boundary] [--scenario cross-room] [--planner trrt] [--workers 2]
        [--out results/plan_while_unsure.json]

The gradient learner (``--design``, default noise) learns on the default learning scenario for
``--seeds`` seeds. After the episodes that bring it to each of ``--at`` interactions, the grid
posterior of the means given its answers so far (:func:`torchprox.feedback.means_posterior`, 30
cells a side) gives two models: the posterior mean, and the model at the posterior's ``--q``
quantile of the lateral spread (:func:`torchprox.feedback.posterior.quantile_model`). The robot
plans the task of ``--scenario`` (default ``cross-room``: across a room past its people; the
model is of people in general, so what was learned from the learning scenario's five applies to
another room's) with ``--planner`` (default ``trrt``, the robot's planner, seeded with the seed;
``grid``: the grid-optimal one) on each model's map, and the experimenter scores
each plan against the hidden model: the unacceptable degree UD
(how far the path enters people's private space, eq. 4.2), the share of the path in people's
personal band, and the path length (m). The script prints, per checkpoint and over all of them,
for both models: how many plans entered private space (UD > 0), the mean UD and share in the
personal band, and the median length. Kept per seed in ``--out`` as each finishes, so an
interrupted run resumes.
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch
from _store import ResultStore  # experiments/_store.py (scripts run from this folder)

from torchprox.feedback import DEFAULT_NOISE, SimulatedFeedback, SimulatedPeople
from torchprox.feedback.posterior import means_posterior, quantile_model
from torchprox.planning.tasks import plan_scenario
from torchprox.scenarios import builtin_scenario
from trainers.learners.gradient import GradientConfig, GradientLearner

_MEASURES = ("ud", "personal", "length_m")


def _score(outcome) -> dict:
    return {"ud": outcome.unacceptable_degree, "personal": outcome.personal_fraction, "length_m": outcome.length_m,
            "success": outcome.success}


def run(seed: int, at: list[int], q: float, design: str, scenario: str, planner: str) -> list[dict]:
    """One learner run, planned with both models at each checkpoint."""
    torch.set_num_threads(1)
    source = SimulatedFeedback(people=SimulatedPeople(noise=DEFAULT_NOISE, seed=seed))
    n = source.scenario.people.shape[0]
    learner = GradientLearner(source, GradientConfig(seed=seed, design=design, max_iterations=max(at) // n))
    truth = source.hidden_truth()  # the experimenter's scoring only
    room = builtin_scenario(scenario)
    rows = []
    while not learner.done:
        learner.step()
        if learner.interactions not in at:
            continue
        post = means_posterior(learner.model, learner.data, cells=30)
        mean_model = post.model_at(learner.model, post.mean())
        upper, report = quantile_model(post, learner.model, q=q)
        rows.append({"seed": seed, "interactions": learner.interactions,
                     "mean": _score(plan_scenario(room, mean_model, truth=truth, planner=planner, seed=seed)),
                     "upper": _score(plan_scenario(room, upper, truth=truth, planner=planner, seed=seed)),
                     "upper_fit_rms_m": report["rms_m"]})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--q", type=float, default=0.9)
    ap.add_argument("--at", default="5,10,20,40,100")
    ap.add_argument("--design", default="boundary")
    ap.add_argument("--scenario", default="cross-room")
    ap.add_argument("--planner", choices=("trrt", "grid"), default="trrt")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/plan_while_unsure.json"))
    args = ap.parse_args()
    at = [int(a) for a in args.at.split(",")]
    settings = {"q": args.q, "at": at, "design": args.design, "scenario": args.scenario, "planner": args.planner}
    store = ResultStore(args.out, settings)
    done = store.results  # str(seed) -> its rows
    todo = [s for s in range(args.seeds) if str(s) not in done]
    fixed = (at, args.q, args.design, args.scenario, args.planner)
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = pool.map(run, todo, *zip(*[fixed] * len(todo), strict=True)) if todo else []
        for s, rows in zip(todo, results, strict=True):
            store.put(str(s), rows)
            print(f"seed {s} done", flush=True)
    print(f"\n{args.seeds} seeds, design {args.design}, default noise; {args.planner} plans of {args.scenario}'s "
          f"task on the posterior mean's map and on the {args.q:g}-quantile model's, scored with the hidden model: "
          "plans entering private space (UD > 0), mean UD, mean share of the path in the personal band, median "
          "length (m)")
    print(f"{'interactions':>12}  {'UD>0 mean':>9} {'UD>0 upper':>10}  {'UD mean':>8} {'UD upper':>8}  "
          f"{'personal mean':>13} {'personal upper':>14}  {'length mean':>11} {'length upper':>12}")
    every = []
    for n in at:
        rows = [r for s in range(args.seeds) for r in done[str(s)] if r["interactions"] == n]
        every += rows
        print(f"{n:>12}  " + _line(rows))
    print(f"{'all':>12}  " + _line(every))


def _line(rows: list[dict]) -> str:
    def mean(k: str, m: str) -> float:
        return statistics.fmean(r[k][m] for r in rows)

    hit = {k: sum(r[k]["ud"] > 0 for r in rows) for k in ("mean", "upper")}
    length = {k: statistics.median(r[k]["length_m"] for r in rows) for k in ("mean", "upper")}
    frac = {k: f"{hit[k]}/{len(rows)}" for k in hit}
    return (f"{frac['mean']:>9} {frac['upper']:>10}  {mean('mean', 'ud'):8.4f} "
            f"{mean('upper', 'ud'):8.4f}  {mean('mean', 'personal'):13.4f} {mean('upper', 'personal'):14.4f}  "
            f"{length['mean']:11.2f} {length['upper']:12.2f}")


if __name__ == "__main__":
    main()
