"""Figures: membership functions (Fig. 3.5), personal-space panels (Fig. 3.6), cost maps.

matplotlib is imported lazily with the non-interactive Agg backend; figures are saved atomically.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import torch

from ._io import atomic_write_with
from .costmap import Grid, social_cost_map
from .social import PRIVATE_THRESHOLD, SocialFIS, SocialModel

__all__ = ["plot_approach", "plot_cost_map", "plot_memberships", "plot_personal_space_panels", "save_figure"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save ``fig`` as PNG atomically and close it."""
    plt = _plt()
    try:
        return atomic_write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight"))
    finally:
        plt.close(fig)


def plot_memberships(fis: SocialFIS, *, compare: SocialFIS | None = None, labels=("model", "compare")):
    """Fig. 3.5: the input MFs (gender, perception range, relationship) and the output MFs.
    ``compare`` (e.g. the ``thesis-truth`` FIS) is drawn dashed in the same colours."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ranges = {"gender": (0, 1), "distance": (0, 6), "relationship": (0, 1)}
    titles = {"gender": "(a) gender r_g", "distance": "(b) perception range r_d [m]",
              "relationship": "(c) relationship r_i", "lateral_spread": "(d) lateral spread sigma_s [m]"}
    for ax, var in zip(axes.flat, ["gender", "distance", "relationship", "lateral_spread"]):
        for fis_i, style, lab in ((fis, "-", labels[0]), (compare, "--", labels[1])):
            if fis_i is None:
                continue
            if var == "lateral_spread":
                o = fis_i.output_variable
                x = torch.linspace(o.lo, o.hi, 600, dtype=fis_i.dtype)
                terms = fis_i.outputs
            else:
                x = torch.linspace(*ranges[var], 600, dtype=fis_i.dtype)
                terms = fis_i.inputs[var]
            with torch.no_grad():
                for i, (name, mf) in enumerate(terms.items()):
                    ax.plot(x, mf(x), style, color=f"C{i}", label=f"{name} ({lab})" if compare is not None else name)
        ax.set_title(titles[var])
        ax.set_ylim(-0.02, 1.05)
        ax.set_ylabel("membership")
        ax.legend(fontsize=7)
    fig.suptitle("Membership functions (thesis Fig. 3.5)")
    fig.tight_layout()
    return fig


def _boundary(ax, model: SocialModel, person: list[float], robot, color, label, extent=2.5):
    grid = Grid.from_size((person[0] - extent, person[1] - extent), (2 * extent, 2 * extent), 0.02)
    people = torch.tensor([person], dtype=model.dtype)
    with torch.no_grad():
        cost = social_cost_map(model, people, torch.tensor(robot, dtype=model.dtype), grid)
    level = PRIVATE_THRESHOLD * float(model.amplitude.detach())
    ax.contour(cost.cpu().numpy(), levels=[level], extent=grid.extent, origin="lower", colors=[color])
    ax.plot([], [], color=color, label=label)  # legend proxy: contour sets carry no label
    ax.plot(person[0], person[1], "o", color="0.4" if person[5] < 0.5 else "w", mec="k", ms=9)
    ax.annotate("", xy=(person[0] + 0.4 * math.cos(person[4]), person[1] + 0.4 * math.sin(person[4])),
                xytext=(person[0], person[1]), arrowprops={"arrowstyle": "->"})


def plot_personal_space_panels(model: SocialModel):
    """Fig. 3.6: private boundaries (cost = PRIVATE_THRESHOLD * A) for (a) a male and a female
    acquaintance, (b) a person near and far from the robot, (c) a familiar person and a stranger.
    Grey dots are men, white dots women; arrows show the heading."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.6))
    robot = [0.0, 0.0]
    # columns: x, y, vx, vy, heading, gender, relationship
    # Table 3.1 gives strangers of either gender the same set, so gender shows on acquaintances
    _boundary(axes[0], model, [4.0, 2.0, 0, 0, 1.5708, 0.0, 0.5], robot, "tab:red", "male")
    _boundary(axes[0], model, [8.0, 2.0, 0, 0, 1.5708, 1.0, 0.5], robot, "tab:purple", "female")
    _boundary(axes[1], model, [2.0, 0.5, 0, 0, 1.5708, 1.0, 0.5], robot, "tab:blue", "near (2.1 m)")
    _boundary(axes[1], model, [7.0, 0.5, 0, 0, 1.5708, 1.0, 0.5], robot, "tab:orange", "far (7.0 m)")
    _boundary(axes[2], model, [4.0, 2.0, 0, 0, 1.5708, 0.0, 0.0], robot, "tab:green", "familiar")
    _boundary(axes[2], model, [8.0, 2.0, 0, 0, 1.5708, 0.0, 1.0], robot, "tab:red", "stranger")
    titles = ["(a) gender (acquaintances, Far)", "(b) perception range (acquaintances)", "(c) relationship (men, Far)"]
    for ax, t in zip(axes, titles):
        ax.plot(*robot, "ks", ms=8)
        ax.annotate("robot", robot, textcoords="offset points", xytext=(5, 5))
        ax.set_title(t)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("Private boundaries from the fuzzy social model (thesis Fig. 3.6)")
    fig.tight_layout()
    return fig


def plot_cost_map(cost: torch.Tensor, grid: Grid, people: torch.Tensor | None = None, robot=None,
                  *, threshold: float | None = None, title: str = "social cost map"):
    """A (H, W) cost map with people (dots, heading arrows), the robot, and optionally the
    contour ``cost = threshold`` (e.g. the private boundary)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 8 * grid.shape[0] / grid.shape[1] + 0.5))
    c = cost.detach().cpu().numpy()
    im = ax.imshow(c, origin="lower", extent=grid.extent, cmap="magma_r")
    fig.colorbar(im, ax=ax, label="cost", shrink=0.8)
    if threshold is not None:
        ax.contour(c, levels=[threshold], extent=grid.extent, origin="lower", colors=["tab:cyan"])
    if people is not None:
        for x, y, _, _, heading, gender, _ in people.detach().cpu().tolist():
            ax.plot(x, y, "o", color="0.4" if gender < 0.5 else "w", mec="k", ms=8)
            ax.arrow(x, y, 0.4 * math.cos(heading), 0.4 * math.sin(heading), head_width=0.12, color="k")
    if robot is not None:
        r = torch.as_tensor(robot).detach().cpu()
        ax.plot(r[0], r[1], "s", color="tab:green", mec="k", ms=10, label="robot")
        ax.legend(loc="upper right")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    return fig


def plot_plan(scenario, outcome, model: SocialModel, truth: SocialModel, robot_xy):
    """``plan.png``: the estimated social map the robot planned on, the people (dots, heading
    arrows), their true private (B_p, solid) and quality-interaction (B_i, dashed) boundaries,
    the T-RRT path, the grid-optimal path and the waypoints."""
    from .metrics import normalised_distance

    plt = _plt()
    grid = scenario.grid()
    people = scenario.people.to(model.dtype)
    robot = torch.as_tensor(robot_xy, dtype=model.dtype)
    with torch.no_grad():
        est = social_cost_map(model, people, robot, grid)
    fig, ax = plt.subplots(figsize=(9, 9 * grid.shape[0] / grid.shape[1] + 0.6))
    im = ax.imshow(est.cpu().numpy(), origin="lower", extent=grid.extent, cmap="magma_r")
    fig.colorbar(im, ax=ax, label="estimated social cost", shrink=0.8)
    occ = scenario.occupancy()
    if occ.any():
        ax.contourf(occ.astype(float), levels=[0.5, 1.5], extent=grid.extent, origin="lower", colors=["0.3"])
    if len(people):
        r = normalised_distance(grid.points(torch.float64).numpy(), scenario.people, robot_xy, truth).min(-1)
        r = r.reshape(grid.shape)
        ax.contour(r, levels=[2.0], extent=grid.extent, origin="lower", colors=["tab:cyan"], linestyles="solid")
        ax.contour(r, levels=[3.0], extent=grid.extent, origin="lower", colors=["tab:cyan"], linestyles="dashed")
        ax.plot([], [], color="tab:cyan", label="true B_p")
        ax.plot([], [], color="tab:cyan", ls="--", label="true B_i")
    for x, y, _, _, heading, gender, _ in scenario.people.tolist():
        ax.plot(x, y, "o", color="0.4" if gender < 0.5 else "w", mec="k", ms=8)
        ax.arrow(x, y, 0.4 * math.cos(heading), 0.4 * math.sin(heading), head_width=0.12, color="k")
    if len(outcome.optimal_path):
        ax.plot(outcome.optimal_path[:, 0], outcome.optimal_path[:, 1], "--", color="tab:blue", lw=1.5,
                label=f"grid-optimal (J = {outcome.optimal_cost:.2f})")
    if len(outcome.path):
        ax.plot(outcome.path[:, 0], outcome.path[:, 1], "-", color="tab:green", lw=2,
                label=f"T-RRT (J = {outcome.cost:.2f}, L = {outcome.length_m:.2f} m)")
    for wx, wy in outcome.waypoints:
        ax.plot(wx, wy, "*", color="tab:red", ms=11)
    ax.plot(*scenario.start, "s", color="tab:green", mec="k", ms=10, label="start")
    ax.set_xlim(grid.extent[:2])
    ax.set_ylim(grid.extent[2:])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{scenario.name}: ID {outcome.interaction_degree:.2f}, UD {outcome.unacceptable_degree:.3f}")
    ax.legend(loc="upper left", fontsize=8)
    return fig


def plot_approach(name: str, b_p: float, b_i: float, runs: dict[str, list[float]]):
    """Figs. 5.11-5.15: the stopping distance (m, blue) at every trial of each learner in
    ``runs`` (``{learner: distances}``, one panel each; trial 0 is the initial model's stop)
    against the participant's quality-interaction boundary ``B_i`` (green) and private boundary
    ``B_p`` (red)."""
    plt = _plt()
    rows = max(len(runs), 1)
    fig, axes = plt.subplots(rows, 1, figsize=(6.4, 0.6 + 1.7 * rows), sharex=True, squeeze=False)
    everything = [v for d in runs.values() for v in d] + [b_p, b_i]
    lo, hi = min(everything), max(everything)
    pad = 0.08 * (hi - lo + 1e-9)
    for ax, (learner, d) in zip(axes[:, 0], runs.items()):
        ax.axhspan(b_p, b_i, color="tab:green", alpha=0.08, lw=0)
        ax.axhline(b_i, color="tab:green", lw=1.5, label=f"B_i = {b_i:.2f} m")
        ax.axhline(b_p, color="tab:red", lw=1.5, label=f"B_p = {b_p:.2f} m")
        ax.plot(range(len(d)), d, "-", color="tab:blue", marker="o", ms=2.5, lw=1.3, label="stopping distance")
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"{learner}\n(m)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right", ncol=3)
    axes[0, 0].set_title(f"{name}: interaction distance against B_i (green) and B_p (red)")
    axes[-1, 0].set_xlabel("trial (0: initial model)")
    fig.tight_layout()
    return fig
