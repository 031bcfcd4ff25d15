"""Paired differences between two models of a `torchprox crowd` run: the same seeds, so the same
people's starts and speeds, one episode each (docs/crowd.md §6).

    .venv/bin/python experiments/crowd_paired.py results/crowd/crowd-crossing [--a thesis-initial] [--b ros-proxemic]

For each measure, over the seeds where both models define it: the mean of ``a - b``, its 95 %
interval (Student's t over the paired differences), and in how many seeds ``a`` was below ``b``
(and above). Prints a Markdown table. A difference whose interval holds 0 is not told apart from
none by these episodes.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from scipy import stats

from trainers.runs.crowd_episodes import MEASURES


def paired(records: list[dict], a: str, b: str, key: str) -> tuple[int, float, float, float, int, int]:
    """(n, mean a - b, interval low, interval high, seeds a < b, seeds a > b) over the seeds both define."""
    by = {(r["model"], r["seed"]): r for r in records}
    seeds = sorted({r["seed"] for r in records})
    d = np.array([by[(a, s)][key] - by[(b, s)][key] for s in seeds
                  if (a, s) in by and (b, s) in by and by[(a, s)][key] is not None and by[(b, s)][key] is not None],
                 dtype=float)
    if len(d) < 2:
        return len(d), math.nan, math.nan, math.nan, 0, 0
    half = stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / math.sqrt(len(d))
    lower, higher = int((d < 0).sum()), int((d > 0).sum())
    return len(d), float(d.mean()), float(d.mean() - half), float(d.mean() + half), lower, higher


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a torchprox crowd output folder (with episodes.json)")
    ap.add_argument("--a", default="thesis-initial")
    ap.add_argument("--b", default="ros-proxemic")
    args = ap.parse_args()
    doc = json.loads((Path(args.run) / "episodes.json").read_text())
    records = doc["episodes"]
    scenario = doc["config"]["scenario"]["name"]
    print(f"{scenario}: {args.a} - {args.b}, paired by seed")
    print()
    print("| measure | n | mean difference | 95 % interval | seeds lower | seeds higher |")
    print("|---|---|---|---|---|---|")
    for key in ("success", *MEASURES):
        n, m, lo, hi, below, above = paired(records, args.a, args.b, key)
        print(f"| {key} | {n} | {m:+.3f} | [{lo:+.3f}, {hi:+.3f}] | {below} | {above} |")


if __name__ == "__main__":
    main()
