"""Thesis Figs. 4.4-4.8 as PNGs.

    .venv/bin/python experiments/figures_4_4_4_8.py [--compare results/compare] [--tables results/tables_4_2_4_3]
                                                    [--out results/figures]

* Fig. 4.4: the membership functions, ``thesis-truth`` against ``thesis-initial``.
* Fig. 4.5: the learning scenario's social maps, true against initial.
* Fig. 4.6: (a) social-map error and (b) reward of each learner against iterations (seed 0).
  The curves come from the runs of ``torchprox compare`` (``--compare``, its ``<learner>-free-seed0/``
  checkpoints), so run that first.
* Figs. 4.7 and 4.8: ID and UD before and after learning against the number of people (3, 4, 5,
  facing into the group; 2 as well). The numbers come from ``experiments/tables_4_2_4_3.py``
  (``--tables``).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import torch

from torchprox.costmap import social_cost_map
from torchprox.plotting import plot_memberships, save_figure
from torchprox.scenarios import builtin_scenario
from torchprox.social import SocialModel
from trainers import LEARNERS
from trainers.runs.learn import read_checkpoint


def main() -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", type=Path, default=Path("results/compare"))
    ap.add_argument("--tables", type=Path, default=Path("results/tables_4_2_4_3"))
    ap.add_argument("--out", type=Path, default=Path("results/figures"))
    args = ap.parse_args()
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    init = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    written = [save_figure(plot_memberships(init.fis, compare=truth.fis, labels=("initial", "truth")),
                           args.out / "fig_4_4_memberships.png")]

    s = builtin_scenario("learning")
    grid, people = s.grid(), s.people.to(torch.float64)
    robot = torch.tensor(s.start, dtype=torch.float64)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    with torch.no_grad():
        for ax, model, title in zip(axes, (truth, init), ("(a) ground truth", "(b) initial estimate"), strict=False):
            im = ax.imshow(social_cost_map(model, people, robot, grid).numpy(), origin="lower", extent=grid.extent,
                           cmap="magma_r", vmin=0, vmax=1)
            ax.plot(people[:, 0], people[:, 1], "c.", ms=8)
            ax.set_title(f"Fig. 4.5 {title}")
    fig.colorbar(im, ax=axes, shrink=0.8, label="cost")
    written.append(save_figure(fig, args.out / "fig_4_5_maps.png"))

    fig, (ax_e, ax_r) = plt.subplots(1, 2, figsize=(12, 4))
    found = 0
    for name in LEARNERS:
        ckpt = args.compare / f"{name}-free-seed0" / "checkpoint.pt"  # the thesis protocol: noise-free people
        if not ckpt.exists():
            continue
        history = read_checkpoint(ckpt)["history"]
        found += 1
        it = [h["iteration"] for h in history]
        ax_e.plot(it, [h["social_map_error/E"] for h in history], label=name, lw=1)
        pts = [(h["iteration"], h["reward/R"]) for h in history if "reward/R" in h]
        ax_r.plot([p[0] for p in pts], [p[1] for p in pts], label=name, lw=1)
    ax_e.set_yscale("symlog", linthresh=1e-6)  # linear near 0, so an error of exactly 0 stays on the plot
    ax_e.set_ylim(bottom=0)
    ax_e.set_title("Fig. 4.6 (a) social-map error (greedy answer; symlog, linear below 1e-6)")
    ax_r.set_yscale("log")
    ax_r.set_title("Fig. 4.6 (b) reward R at the learner's answer")
    for ax in (ax_e, ax_r):
        ax.set_xlabel("iteration")
        ax.legend()
    fig.tight_layout()
    if found:
        written.append(save_figure(fig, args.out / "fig_4_6_learning.png"))
    else:
        print(f"Fig. 4.6 skipped: no <learner>-free-seed0/checkpoint.pt under {args.compare} (run torchprox compare)")

    table = args.tables / "tables.csv"
    if table.exists():
        rows = [r for r in csv.DictReader(table.open()) if not r["scenario"].endswith("outward")]
        rows.sort(key=lambda r: int(r["people"]))
        n = [int(r["people"]) for r in rows]
        for key, title, path in (("id", "Fig. 4.7 interaction degree ID", "fig_4_7_id.png"),
                                 ("ud", "Fig. 4.8 unacceptable degree UD", "fig_4_8_ud.png")):
            fig, ax = plt.subplots(figsize=(5.5, 4))
            for when, style in (("before", "o--"), ("after", "s-")):
                ax.plot(n, [float(r[f"{key}_{when}"]) for r in rows], style, label=f"{when} learning")
            ax.set_xlabel("number of people")
            ax.set_xticks(n)
            ax.set_title(title)
            ax.legend()
            written.append(save_figure(fig, args.out / path))
    else:
        print(f"Figs. 4.7/4.8 skipped: no {table} (run experiments/tables_4_2_4_3.py)")
    for p in written:
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
