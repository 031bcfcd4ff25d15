"""Fit a model to a simulated survey's answers alone: the FIS-gap ratio per seed and its median.

For each seed a survey of ``--people`` people x ``--trials`` trials (``torchprox survey``:
:func:`trainers.runs.survey.run_survey`, hidden model ``thesis-truth``, the default noise unless
``--noise``/``--flip``) is written to ``OUT/seedK/survey``, and ``torchprox fit`` (:func:`trainers.runs.fit.fit_log`,
base ``thesis-initial``) fits it once per configuration (``--parameters`` x ``--prior-sd`` for
``all`` x ``--steps``) into ``OUT/seedK/fit-...``. The fit reads the log alone; only this script,
the experimenter, reads the truth, to score the fit:

* ``ratio = fis_gap(fitted, truth) / fis_gap(thesis-initial, truth)`` (:func:`torchprox.feedback.tuning.fis_gap`:
  the mean |lateral spread difference| in m over the whole input space; 0 is the truth, 1 no gain);
* ``nll - nll(truth)``: the fitted model's mean negative log-likelihood of the answers minus the
  truth's (nats per answer). Negative: the fit explains the answers better than the truth does,
  so a worse ratio is the data's doing (too few informative answers), not the optimiser's.

The project's targets at 40 people x 10 trials, default noise, seeds 0..4: median ratio at most
0.15 with the means free, at most 0.3 with every parameter free.

    .venv/bin/python experiments/fit_survey.py --seeds 5 --people 40 --trials 10 --out results/fit_survey
    .venv/bin/python experiments/fit_survey.py --seeds 5 --parameters all --prior-sd 0.1,0.3,1.0
    .venv/bin/python experiments/fit_survey.py --seeds 5 --people 20 --trials 10 --design informative

Files under ``--out`` that an earlier run of this script wrote are replaced.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from torchprox.feedback import answer_log_likelihood, stop_normalised_distance
from torchprox.feedback.log import read_interactions
from torchprox.feedback.tuning import fis_gap
from torchprox.social import SocialModel
from trainers.runs.fit import fit_log, load_base
from trainers.runs.survey import FEEDBACK, run_survey


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v]


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v]


def _nll(model: SocialModel, log) -> float:
    with torch.no_grad():
        z = stop_normalised_distance(model, log.people(model.dtype), log.heads(model.dtype))
        return float(-answer_log_likelihood(z, log.answer_codes()).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="how many seeds (default: %(default)s)")
    ap.add_argument("--first-seed", type=int, default=0, help="the first seed (default: %(default)s): seeds "
                    "FIRST .. FIRST+N-1")
    ap.add_argument("--people", type=int, default=40, help="people per survey (default: %(default)s)")
    ap.add_argument("--trials", type=int, default=10, help="trials per person (default: %(default)s); with "
                    "--design informative, people x trials approaches in all")
    ap.add_argument("--design", choices=("staircase", "informative"), default="staircase",
                    help="the survey's design (torchprox survey --design; default: %(default)s)")
    ap.add_argument("--out", default="results/fit_survey", help="folder for the surveys and fits (default: "
                    "%(default)s)")
    ap.add_argument("--parameters", default="means,all", help="comma-separated: means, all (default: %(default)s)")
    ap.add_argument("--prior-sd", default="0.1", help="comma-separated prior sds for `all` (raw parameter units; "
                    "default: %(default)s, fit_answers')")
    ap.add_argument("--steps", default="500", help="comma-separated Adam step counts (default: %(default)s)")
    ap.add_argument("--noise", type=float, default=0.10, help="people's boundary sd (default: %(default)s)")
    ap.add_argument("--flip", type=float, default=0.05, help="people's flip probability (default: %(default)s)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default: %(default)s)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64)  # the experimenter's, never the fit's
    g0 = fis_gap(load_base(None), truth)
    configs: list[tuple[str, float | None, int]] = []
    for steps in _ints(args.steps):
        for parameters in args.parameters.split(","):
            for sd in (_floats(args.prior_sd) if parameters == "all" else [None]):
                configs.append((parameters, sd, steps))

    def label(c: tuple[str, float | None, int]) -> str:
        return f"{c[0]}" + ("" if c[1] is None else f" sd{c[1]:g}") + f" {c[2]}st"

    print(f"survey ({args.design}) {args.people} people x {args.trials} trials, noise sd {args.noise:g} flip "
          f"{args.flip:g}; "
          f"fis_gap(thesis-initial, thesis-truth) = {g0:.4f} m")
    results: dict[tuple[str, float | None, int], list[dict]] = {c: [] for c in configs}
    t0 = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        folder = Path(args.out) / f"seed{seed}"
        doc = run_survey(folder / "survey", people=args.people, trials=args.trials, seed=seed, noise=args.noise,
                         flip=args.flip, overwrite=True, design=args.design)
        log = read_interactions(folder / "survey" / FEEDBACK)
        nll_truth = _nll(truth, log)
        a = doc["answers"]
        asked = len({r.person for r in log})
        print(f"seed {seed}: {doc['rows']} answers from {asked} people ({a['too_close']} too_close, "
              f"{a['comfortable']} comfortable, "
              f"{a['too_far']} too_far); nll(truth) {nll_truth:.4f}, nll(thesis-initial) "
              f"{_nll(load_base(None), log):.4f}", flush=True)
        for c in configs:
            parameters, sd, steps = c
            name = f"fit-{parameters}" + ("" if sd is None else f"-sd{sd:g}") + f"-{steps}"
            s = fit_log(folder / "survey" / FEEDBACK, folder / name, parameters=parameters, steps=steps,
                        prior_sd=0.1 if sd is None else sd, overwrite=True, progress=False)
            fitted = load_base(folder / name / "model.json")
            r = {"ratio": fis_gap(fitted, truth) / g0, "means": s["means_final"], "start": s["means_start"],
                 "dnll": s["nll_final"] - nll_truth, "wall": s["wall_seconds"]}
            results[c].append(r)
            print(f"  {label(c):<16} ratio {r['ratio']:.3f}  means ({', '.join(f'{m:.3f}' for m in r['means'])})  "
                  f"grid start ({', '.join(f'{m:.1f}' for m in r['start'])})  nll - nll(truth) {r['dnll']:+.4f}  "
                  f"{r['wall']:.0f} s", flush=True)
    print()
    print("FIS-gap ratio fis_gap(fitted, thesis-truth) / fis_gap(thesis-initial, thesis-truth)")
    head = f"{'seed':>6} " + " ".join(f"{label(c):>16}" for c in configs)
    print(head)
    print("-" * len(head))
    for k, seed in enumerate(range(args.first_seed, args.first_seed + args.seeds)):
        print(f"{seed:>6} " + " ".join(f"{results[c][k]['ratio']:>16.3f}" for c in configs))
    print("-" * len(head))
    print(f"{'median':>6} " + " ".join(f"{statistics.median(r['ratio'] for r in results[c]):>16.3f}"
                                      for c in configs))
    print(f"{'fits':>6} " + " ".join(f"{sum(r['dnll'] < 0 for r in results[c]):>13}/{args.seeds:<2}"
                                    for c in configs) + "   (seeds whose fit beats the truth's nll)")
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
