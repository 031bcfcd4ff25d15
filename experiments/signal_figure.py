"""One figure of the 2 x 2 (method: RL or gradient; signal: eq. 4.4's reward or the answers) from
the runs of several comparisons.

    .venv/bin/python experiments/signal_figure.py --runs results/compare_budget,results/compare_answers,...
        [--learners q,dqn,q-answers,dqn-answers,gradient-reward,gradient] [--out docs/figures/gap_curves_signal.png]

Reads each ``--runs`` folder's ``runs.json`` (what ``torchprox compare`` writes) and draws
:func:`torchprox.plotting.plot_gap_curves` over the runs of ``--learners`` found there (one line
per learner, the median over its seeds, their range shaded; both noise levels; the oracle's line
where a folder holds its runs). A learner found in two folders takes the runs of the first.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", required=True, help="comma-separated comparison folders")
    ap.add_argument("--learners", default="q,dqn,q-answers,dqn-answers,gradient-reward,gradient")
    ap.add_argument("--out", type=Path, default=Path("docs/figures/gap_curves_signal.png"))
    args = ap.parse_args()
    import numpy as np

    from torchprox.plotting import plot_gap_curves, save_figure

    learners = args.learners.split(",")
    found: dict[str, list[dict]] = {}
    oracle: dict[str, list[float]] = {}
    for folder in args.runs.split(","):
        runs = json.loads((Path(folder) / "runs.json").read_text())
        for sm in runs:
            if sm["trainer"] == "oracle":
                oracle.setdefault(sm["noise_level"], []).append(sm["fis_gap_ratio"])
        for t in learners:
            if t not in found and any(sm["trainer"] == t for sm in runs):
                found[t] = [sm for sm in runs if sm["trainer"] == t]
    missing = [t for t in learners if t not in found]
    if missing:
        raise SystemExit(f"no runs of {', '.join(missing)} in {args.runs}")
    noise = sorted({sm["noise_level"] for runs in found.values() for sm in runs}, key=["free", "default"].index)
    curves = {z: {t: [[(int(n), float(r)) for n, r in sm["gap_curve"]] for sm in found[t] if sm["noise_level"] == z]
                  for t in learners} for z in noise}
    fig = plot_gap_curves(curves, oracle={z: float(np.median(v)) for z, v in oracle.items()})
    print(f"wrote {save_figure(fig, args.out)}: {', '.join(f'{t} ({len(found[t])} runs)' for t in learners)}")


if __name__ == "__main__":
    main()
