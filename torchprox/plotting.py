"""Figures: membership functions (Fig. 3.5), personal-space panels (Fig. 3.6), cost maps, plans,
approach trials (Figs. 5.11-5.15) and a learning run's maps, curves and memberships.

Every figure labels its axes with units, has a legend entry for each kind of marker and line, and
stays readable at laptop size (at most about 13.5 in wide, no text under 9 pt). Shared conventions:

* people: grey dot = man (gender ``r_g < 0.5``), white dot = woman, white arrow = heading;
* the robot's start: green square; a goal: blue ring; obstacles: hatched dark-grey boxes;
* social cost maps: ``magma_r`` from light (cost 0) to black (the amplitude ``A``); the cost is
  dimensionless;
* models: initial = dashed grey, learned = solid in the term's colour, true = a thick light line
  in the term's colour underneath (so that it shows where the learned curve covers it).

matplotlib is imported lazily with the non-interactive Agg backend; figures are saved atomically.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from .costmap import Grid, social_cost_map
from .errors import InvalidInputError
from .io import atomic_write_with
from .social import PRIVATE_THRESHOLD, SocialFIS, SocialModel

__all__ = [
    "LEARNING_CURVES",
    "MIN_FONT_SIZE",
    "curve_value_at",
    "gap_grid",
    "plot_approach",
    "plot_cost_map",
    "plot_episode",
    "plot_gap_curves",
    "plot_learning_curves",
    "plot_learning_maps",
    "plot_memberships",
    "plot_model_memberships",
    "plot_personal_space_panels",
    "plot_plan",
    "save_figure",
]

#: Smallest font size (pt) any figure uses.
MIN_FONT_SIZE = 9.0
_LEGEND_FONT = 9.5
_COST_LABEL = "social cost (dimensionless, 0 = none, A = at a person's centre)"


def _figure(**kwargs):
    """A :class:`matplotlib.figure.Figure` of its own: not pyplot's, so drawing leaves pyplot's
    state and the backend as the user has them (a notebook displays the returned figure; a
    script saves it with :func:`save_figure`)."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def _subplots(*shape: int, figsize: tuple[float, float], layout: str | None = "constrained", **kwargs):
    """``(figure, axes)`` as ``pyplot.subplots`` makes them, on a :func:`_figure`."""
    fig = _figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*shape, **kwargs)


def save_figure(fig, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save ``fig`` (a matplotlib Figure) as a PNG at ``path``, atomically; returns the path.
    pyplot's state is not touched: the figures this module draws are not pyplot's, and are freed
    like any object once nothing refers to them."""
    return atomic_write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight"))


# ---------------------------------------------------------------------------------------- scenes

def _arrow_handler():
    """Legend handler drawing a FancyArrow proxy as a small arrow (the people's heading)."""
    from matplotlib.legend_handler import HandlerPatch
    from matplotlib.patches import FancyArrow

    def make(legend, orig_handle, xdescent, ydescent, width, height, fontsize):
        return FancyArrow(-xdescent, -ydescent + height / 2, width, 0, width=0.25 * height,
                          head_width=0.9 * height, head_length=0.45 * width, length_includes_head=True)

    return {FancyArrow: HandlerPatch(patch_func=make)}


def _heading_proxy():
    from matplotlib.patches import FancyArrow

    return FancyArrow(0, 0, 1, 0, fc="w", ec="k", lw=0.8, label="heading (arrow)")


def _legend(target, handles=None, **kwargs):
    """``target.legend`` (an Axes or a Figure) with the heading-arrow handler and readable fonts;
    ``handles`` default to the labelled artists of ``target`` (the first Axes' for a Figure)."""
    from matplotlib.figure import Figure, SubFigure

    if handles is None:
        ax = target.axes[0] if isinstance(target, (Figure, SubFigure)) else target
        handles = ax.get_legend_handles_labels()[0]
    kwargs.setdefault("fontsize", _LEGEND_FONT)
    return target.legend(handles=handles, handler_map=_arrow_handler(), **kwargs)


def _draw_people(ax, people, *, arrow: float = 0.6, label: bool = True) -> None:
    """People (N, 7) as dots (grey: man, white: woman) with heading arrows ``arrow`` m long;
    ``label``: give the first man and the first woman a legend label."""
    rows = [] if people is None else torch.as_tensor(people).detach().cpu().double().tolist()
    seen = set()
    for x, y, _, _, heading, gender, _ in rows:
        kind = "man" if gender < 0.5 else "woman"
        style = ({"color": "0.45", "mec": "w"} if kind == "man" else {"color": "w", "mec": "k"})
        rule = "gender < 0.5" if kind == "man" else "gender >= 0.5"
        lab = f"person: {kind} ({rule})" if label and kind not in seen else "_nolegend_"
        seen.add(kind)
        ax.arrow(x, y, arrow * math.cos(heading), arrow * math.sin(heading), width=0.045 * arrow / 0.6,
                 head_width=0.22 * arrow / 0.6, head_length=0.2 * arrow / 0.6, length_includes_head=True,
                 fc="w", ec="k", lw=0.8, zorder=5)
        ax.plot(x, y, "o", ms=9, mew=1.4, zorder=6, label=lab, **style)


def _draw_robot(ax, xy, *, label: bool = True, text: str = "robot start") -> None:
    ax.plot(float(xy[0]), float(xy[1]), "s", color="tab:green", mec="k", mew=1.2, ms=10, zorder=7,
            label=text if label else "_nolegend_")


def _draw_goal(ax, xy, *, label: bool = True) -> None:
    ax.plot(float(xy[0]), float(xy[1]), "o", mfc="none", mec="tab:blue", mew=2.5, ms=16, zorder=10,
            label="goal" if label else "_nolegend_")


def _draw_obstacles(ax, obstacles, *, label: bool = True) -> None:
    from matplotlib.patches import Rectangle

    for i, ((x0, y0), (x1, y1)) in enumerate(obstacles):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fc="0.3", ec="k", hatch="//", lw=1.0, zorder=4,
                               label="obstacle" if label and i == 0 else "_nolegend_"))


def _scene_handles(ax, people) -> list:
    """The labelled artists of ``ax`` plus the heading-arrow proxy when there are people."""
    handles = ax.get_legend_handles_labels()[0]
    if people is not None and len(people):
        handles.append(_heading_proxy())
    return handles


def _colorbar(fig, im, ax, label: str):
    """A colourbar just right of ``ax``, as tall as the drawn map (an inset axes follows the
    equal-aspect box, where ``fig.colorbar(ax=...)`` spans the whole layout cell)."""
    cax = ax.inset_axes([1.04, 0.0, 0.045, 1.0])
    return fig.colorbar(im, cax=cax, label=label)


def _map_axes(ax, grid: Grid) -> None:
    ax.set_xlim(grid.extent[:2])
    ax.set_ylim(grid.extent[2:])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


# ----------------------------------------------------------------------------------- memberships

#: (variable, panel title, x label) of the four membership panels.
_MF_PANELS = (
    ("gender", "(a) input: gender (M, Fe)", r"gender $r_g$ (0 = male, 1 = female)"),
    ("distance", "(b) input: perception range (Near, Far)", r"perception range $r_d$ (m)"),
    ("relationship", "(c) input: relationship (Fam, Acq, Str)", r"relationship $r_i$ (0 = familiar .. 1 = stranger)"),
    ("lateral_spread", "(d) output: lateral spread (NPA, FPA, SA, PA)", r"lateral spread $\sigma_s$ (m)"),
)
#: line style of each role: ``color=None`` means the term's colour.
_MF_STYLES: dict[str, dict[str, Any]] = {
    "truth": {"ls": "-", "lw": 7.0, "alpha": 0.33, "color": None, "zorder": 1},
    "learned": {"ls": "-", "lw": 2.0, "alpha": 1.0, "color": None, "zorder": 3},
    "initial": {"ls": (0, (4, 4)), "lw": 1.4, "alpha": 1.0, "color": "0.3", "zorder": 4},
}


def _as_fis(m) -> SocialFIS | None:
    if m is None:
        return None
    if isinstance(m, SocialModel):
        return m.fis
    if isinstance(m, SocialFIS):
        return m
    raise InvalidInputError(f"expected a SocialFIS, a SocialModel or None, got {type(m).__name__}")


def _mf_figure(entries: Sequence[tuple[SocialFIS, str, str]], title: str):
    """The 2x2 membership figure of ``entries`` ``(fis, role, legend label)``, drawn in order
    (roles: keys of :data:`_MF_STYLES`); term names are written in the term's colour above the
    peak of the top-most model's curve; one figure legend tells the models apart."""
    from matplotlib.lines import Line2D
    fig, axes = _subplots(2, 2, figsize=(11.5, 8.2), layout="constrained")
    label_fis = entries[-1][0]
    for role in ("learned", "truth", "initial"):  # term names go on the learned curve if there is one
        hit = [f for f, r, _ in entries if r == role]
        if hit:
            label_fis = hit[0]
            break
    for ax, (var, panel_title, xlabel) in zip(axes.flat, _MF_PANELS, strict=False):
        for fis, role, _lab in entries:
            st = _MF_STYLES[role]
            x, terms = _mf_universe(fis, var)
            with torch.no_grad():
                for i, (name, mf) in enumerate(terms.items()):
                    y = mf(x)
                    line, = ax.plot(x.cpu().numpy(), y.cpu().numpy(), ls=st["ls"], lw=st["lw"], alpha=st["alpha"],
                                    color=st["color"] or f"C{i}", zorder=st["zorder"], solid_capstyle="butt")
                    line.set_gid(f"{role}:{name}")
                    if fis is label_fis:
                        k = int(torch.argmax(y))
                        xk = float(x[k])
                        ha = "left" if k < 0.03 * len(x) else "right" if k > 0.97 * len(x) else "center"
                        ax.text(xk, 1.035, name, color=f"C{i}", ha=ha, va="bottom", fontsize=10.5,
                                fontweight="bold", zorder=6)
        x0, _ = _mf_universe(entries[0][0], var)
        ax.set_xlim(float(x0[0]), float(x0[-1]))
        ax.set_ylim(-0.03, 1.17)
        ax.set_title(panel_title, fontsize=11.5)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("membership degree")
        ax.grid(alpha=0.25)
    handles = []
    for _, role, lab in entries:
        st = _MF_STYLES[role]
        handles.append(Line2D([], [], ls=st["ls"], lw=st["lw"], alpha=st["alpha"], color=st["color"] or "C0",
                              label=lab, solid_capstyle="butt"))
    _legend(fig, handles, loc="outside lower center", ncol=len(handles), fontsize=10.5,
            title="line style = model; colour = term (named above its peak)", title_fontsize=10)
    fig.suptitle(title, fontsize=13)
    return fig


def _mf_universe(fis: SocialFIS, var: str):
    if var == "lateral_spread":
        o = fis.output_variable
        assert o.hi is not None  # the output range is bounded
        return torch.linspace(o.lo, o.hi, 600, dtype=fis.dtype), fis.outputs
    hi = {"gender": 1.0, "distance": 6.0, "relationship": 1.0}[var]
    return torch.linspace(0.0, hi, 600, dtype=fis.dtype), fis.inputs[var]


def plot_memberships(fis: SocialFIS, *, compare: SocialFIS | None = None, labels=("model", "compare")):
    """Fig. 3.5: the input MFs (a) gender, (b) perception range, (c) relationship and (d) the output
    MFs (lateral spread), one panel each, membership degree against the variable (with its unit).
    ``fis`` is drawn solid in the terms' colours; ``compare`` (e.g. the ``thesis-truth`` FIS) as a
    thick light line underneath, so that it shows where the two coincide. ``labels`` name the
    two in the legend. :func:`plot_model_memberships` draws initial, learned and true together."""
    model, other = _as_fis(fis), _as_fis(compare)
    if model is None:
        raise InvalidInputError("plot_memberships needs a SocialFIS")
    entries = [(other, "truth", str(labels[1]))] if other is not None else []
    entries.append((model, "learned", str(labels[0])))
    return _mf_figure(entries, "Membership functions (thesis Fig. 3.5)")


def plot_model_memberships(initial=None, learned=None, truth=None, *,
                           labels=("initial (thesis-initial)", "learned", "true (thesis-truth)"),
                           title: str = "Membership functions: initial, learned and true models"):
    """``memberships.png`` of a learning run: the MFs of the ``initial``, ``learned`` and ``truth``
    models (each a :class:`SocialFIS` or a :class:`SocialModel`, or None to leave it out), four
    panels as :func:`plot_memberships`: (a) gender, (b) perception range (m), (c) relationship,
    (d) output lateral spread (m), membership degree up. The truth is a thick light line in the
    term's colour underneath, the learned model solid in the term's colour on top of it, the
    initial model dashed grey; ``labels`` name them (in that order) in the one legend."""
    models = [(_as_fis(initial), "initial", labels[0]), (_as_fis(learned), "learned", labels[1]),
              (_as_fis(truth), "truth", labels[2])]
    order = [models[2], models[1], models[0]]  # truth underneath, initial on top
    entries = [(f, role, str(lab)) for f, role, lab in order if f is not None]
    if not entries:
        raise InvalidInputError("plot_model_memberships needs at least one of initial, learned, truth")
    return _mf_figure(entries, title)


# ---------------------------------------------------------------------------- personal space

def _boundary(ax, model: SocialModel, person: list[float], robot, color, label, extent=2.5):
    grid = Grid.from_size((person[0] - extent, person[1] - extent), (2 * extent, 2 * extent), 0.02)
    people = torch.tensor([person], dtype=model.dtype)
    with torch.no_grad():
        cost = social_cost_map(model, people, torch.tensor(robot, dtype=model.dtype), grid)
    level = PRIVATE_THRESHOLD * float(model.amplitude.detach())
    ax.contour(cost.cpu().numpy(), levels=[level], extent=grid.extent, origin="lower", colors=[color],
               linewidths=2.0)
    ax.plot([], [], color=color, lw=2.0, label=label)  # legend proxy: contour sets carry no label


def plot_personal_space_panels(model: SocialModel):
    """Fig. 3.6: private boundaries (the contour cost = ``PRIVATE_THRESHOLD * A``, as seen from the
    robot at the origin) for (a) a male and a female acquaintance, (b) a person near and far from
    the robot, (c) a familiar person and a stranger; x and y in metres. Grey dots are men, white
    dots women, arrows the heading, the green square the robot; each panel's legend names its
    two boundaries, the figure legend the markers."""
    fig, axes = _subplots(1, 3, figsize=(13.5, 3.7), layout="constrained")
    robot = [0.0, 0.0]
    # columns: x, y, vx, vy, heading, gender, relationship
    # Table 3.1 gives strangers of either gender the same set, so gender shows on acquaintances
    panels = [
        [([4.0, 2.0, 0, 0, 1.5708, 0.0, 0.5], "tab:red", "male"), ([8.0, 2.0, 0, 0, 1.5708, 1.0, 0.5], "tab:purple",
                                                                    "female")],
        [([2.0, 0.5, 0, 0, 1.5708, 1.0, 0.5], "tab:blue", "near (2.1 m)"),
         ([7.0, 0.5, 0, 0, 1.5708, 1.0, 0.5], "tab:orange", "far (7.0 m)")],
        [([4.0, 2.0, 0, 0, 1.5708, 0.0, 0.0], "tab:green", "familiar"),
         ([8.0, 2.0, 0, 0, 1.5708, 0.0, 1.0], "tab:red", "stranger")],
    ]
    titles = ["(a) gender (acquaintances, far)", "(b) perception range (women, acquaintances)",
              "(c) relationship (men, far)"]
    for j, (ax, panel, t) in enumerate(zip(axes, panels, titles, strict=False)):
        for person, color, label in panel:
            _boundary(ax, model, person, robot, color, f"private boundary: {label}")
        boundaries = ax.get_legend_handles_labels()[0]
        _draw_people(ax, [p for p, _, _ in panel], arrow=0.6, label=j == 0)
        _draw_robot(ax, robot, label=j == 0, text="robot (viewpoint)")
        _legend(ax, boundaries, loc="upper left")
        ax.set_title(t, fontsize=11.5)
        ax.set_aspect("equal")
        ax.set_xlim(-0.6, 10.2)
        ax.set_ylim(-0.6, 4.8)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.25)
    markers = [h for h in axes[0].get_legend_handles_labels()[0] if not h.get_label().startswith("private")]
    _legend(fig, markers + [_heading_proxy()], loc="outside lower center", ncol=4)
    fig.suptitle(f"Private boundaries (cost = {PRIVATE_THRESHOLD:.3f} A) from the fuzzy social model "
                 "(thesis Fig. 3.6)", fontsize=13)
    return fig


# ------------------------------------------------------------------------------------ cost maps

def plot_cost_map(cost: torch.Tensor, grid: Grid, people: torch.Tensor | None = None, robot=None,
                  *, threshold: float | None = None, title: str = "social cost map",
                  threshold_label: str | None = None):
    """A (H, W) social cost map (colour, dimensionless) over ``grid`` (x, y in metres) with the
    people (grey dot man, white dot woman, arrow heading), the robot (green square) and
    optionally the contour ``cost = threshold`` (cyan, e.g. the private boundary;
    ``threshold_label`` names it in the legend). The legend sits under the map."""
    h, w = grid.shape
    fig, ax = _subplots(figsize=(8.5, 8.5 * h / w + 1.3), layout="constrained")
    c = cost.detach().cpu().double().numpy()
    im = ax.imshow(c, origin="lower", extent=grid.extent, cmap="magma_r", vmin=0.0)
    _colorbar(fig, im, ax, _COST_LABEL)
    if threshold is not None:
        ax.contour(c, levels=[threshold], extent=grid.extent, origin="lower", colors=["tab:cyan"], linewidths=1.8)
        ax.plot([], [], color="tab:cyan", lw=1.8,
                label=threshold_label or f"contour: cost = {threshold:.3g} (e.g. private boundary)")
    arrow = 0.06 * max(grid.extent[1] - grid.extent[0], grid.extent[3] - grid.extent[2])
    _draw_people(ax, people, arrow=arrow)
    if robot is not None:
        _draw_robot(ax, torch.as_tensor(robot).detach().cpu().double().tolist(), text="robot")
    _map_axes(ax, grid)
    ax.set_title(title, fontsize=12)
    handles = _scene_handles(ax, people)
    if handles:
        _legend(ax, handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=min(len(handles), 3))
    return fig


def plot_learning_maps(scenario, initial: SocialModel | None, learned: SocialModel | None,
                       truth: SocialModel | None, *, labels=("initial (thesis-initial)", "learned",
                                                               "true (thesis-truth)")):
    """``maps.png`` of a learning run: the social cost map of the (a) initial, (b) learned and
    (c) true models over ``scenario``'s grid (x, y in metres), every person seen from the
    robot's start as the social-map error E measures it, one colour scale from 0 to the largest
    amplitude ``A`` (dimensionless cost). A None model leaves its panel out; with the truth
    drawn, the other panels' titles give their E against it. Each panel shows the people (grey
    dot man, white dot woman, arrow heading), the robot's start (green square), the goal and the
    obstacles if the scenario has them; one legend under the panels names them."""
    from .metrics import social_map_error
    panels = [(m, lab) for m, lab in zip((initial, learned, truth), labels, strict=False) if m is not None]
    if not panels:
        raise InvalidInputError("plot_learning_maps needs at least one of initial, learned, truth")
    grid = scenario.grid()
    robot = torch.tensor(scenario.start, dtype=torch.float64)
    with torch.no_grad():
        maps = [social_cost_map(m, scenario.people.to(m.device, m.dtype), robot.to(m.device, m.dtype), grid)
                .double().cpu() for m, _ in panels]
        true_map = maps[-1] if truth is not None else None
    vmax = max(float(m.amplitude.detach()) for m, _ in panels)
    n = len(panels)
    h, w = grid.shape
    fig, axes = _subplots(1, n, figsize=(min(4.2 * n + 1.3, 13.5), 4.2 * h / w + 1.3), squeeze=False,
                             layout="constrained")
    arrow = 0.07 * max(grid.extent[1] - grid.extent[0], grid.extent[3] - grid.extent[2])
    for j, (ax, c, (_m, lab)) in enumerate(zip(axes[0], maps, panels, strict=False)):
        im = ax.imshow(c.numpy(), origin="lower", extent=grid.extent, cmap="magma_r", vmin=0.0, vmax=vmax)
        _draw_obstacles(ax, scenario.obstacles, label=j == 0)
        _draw_people(ax, scenario.people, arrow=arrow, label=j == 0)
        _draw_robot(ax, scenario.start, label=j == 0)
        if scenario.goal is not None:
            _draw_goal(ax, scenario.goal, label=j == 0)
        _map_axes(ax, grid)
        title = f"({'abc'[j]}) {lab}"
        if true_map is not None and c is not true_map:
            title += f"\nE = {social_map_error(c, true_map):.2e}"
        elif true_map is not None:
            title += "\n(the people's hidden model)"
        ax.set_title(title, fontsize=11.5)
    _colorbar(fig, im, axes[0][-1], f"social cost (dimensionless, 0 .. A = {vmax:g})")
    handles = _scene_handles(axes[0][0], scenario.people)
    _legend(fig, handles, loc="outside lower center", ncol=len(handles))
    fig.suptitle(f"Social cost maps of the {scenario.name} scenario, seen from the robot's start "
                 "(E: mean squared cost difference to the truth)", fontsize=12.5)
    return fig


# ------------------------------------------------------------------------------------ curves

#: tag -> (panel title, y label, log scale) of the learning curves.
LEARNING_CURVES: dict[str, tuple[str, str, bool]] = {
    "social_map_error/E": ("social-map error E (Fig. 4.6a)",
                           "E: mean squared cost difference\nto the truth (dimensionless)", True),
    "reward/R": ("reward R (eq. 4.4)", "R = ID / (UD + |dL| + eps)", False),
    "loss/surrogate": ("surrogate loss (oracle: reads the hidden model)",
                       "mean squared stop error\n(true spreads squared)", True),
    "loss/nll": ("answers' mean negative log-likelihood (gradient)",
                 "mean -log P(answer) over every\nanswer heard so far (nats)", False),
    "fis_gap/value": ("FIS gap to the truth (whole input space)", "mean |sigma_s - sigma_s,true| (m)", True),
    "exploration/rate": ("exploration rate (eq. 4.16)", "fraction of state-action\npairs visited (0..1)", False),
}


def plot_learning_curves(history: Sequence[Mapping[str, Any]], *, keys: Sequence[str] | None = None,
                         initial: Mapping[str, float] | None = None):
    """``curves.png`` of a learning run: one panel per logged quantity of ``history`` (the run's
    list of ``{"iteration": i, tag: value, ...}``), against the iteration (integer ticks; each
    curve starts at iteration 0 with the value in ``initial``, tag -> value of the model before
    learning, where it has one). The negative log-likelihood is the mean over every answer heard
    so far, so it may rise as answers come that the model explains less well. The panels: the social-map error
    E (log scale), the reward R of eq. 4.4, the gradient trainer's surrogate loss (log scale) and
    the RL trainers' exploration rate, those of :data:`LEARNING_CURVES` that the history holds
    (``keys``: a subset of them, in the order wanted), each with a human title and a y label with its unit. Tags
    logged only at some iterations (the gradient trainer's R, every 10 steps) are drawn at those
    iterations, with markers; other tags are ignored. An empty history (no iteration run) gives
    one panel that says so instead of failing. Each line's legend gives its TensorBoard tag."""
    from matplotlib.ticker import MaxNLocator

    history = list(history)
    wanted = list(LEARNING_CURVES) if keys is None else list(keys)
    unknown = [k for k in wanted if k not in LEARNING_CURVES]
    if unknown:
        raise InvalidInputError(f"unknown learning-curve keys {unknown}; known: {list(LEARNING_CURVES)}")
    present = [k for k in wanted if any(k in h and h[k] is not None for h in history)]
    if not present:
        fig, ax = _subplots(figsize=(6.5, 3.6), layout="constrained")
        why = "no iterations run" if not history else "none of " + ", ".join(wanted) + " logged"
        ax.text(0.5, 0.5, why, ha="center", va="center", fontsize=14, transform=ax.transAxes)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlabel("iteration")
        ax.set_ylabel("logged value")
        ax.set_title(f"learning curves ({len(history)} iterations logged)", fontsize=12)
        return fig
    n = len(present)
    rows, cols = (1, n) if n <= 3 else (2, 2)
    fig, axes = _subplots(rows, cols, figsize=(4.2 * cols + 0.5, 3.6 * rows + 0.3), squeeze=False,
                             layout="constrained")
    for ax, k in zip(axes.flat, present, strict=False):
        title, ylabel, log = LEARNING_CURVES[k]
        pts = sorted((float(h["iteration"]), float(h[k])) for h in history if k in h and h[k] is not None)
        sparse = len(pts) < len(history)
        every = ""
        if sparse and len(pts) > 1:
            steps = sorted({round(b - a) for a, b in itertools.pairwise(p[0] for p in pts)})
            regular = len(steps) == 1 and steps[0] > 0
            every = f" (every {steps[0]:g} iterations)" if regular else f" ({len(pts)} iterations)"
        if initial is not None and initial.get(k) is not None and not any(p[0] == 0 for p in pts):
            pts.insert(0, (0.0, float(initial[k])))  # the model before learning
        xs, ys = [p[0] for p in pts], [p[1] for p in pts]
        ax.plot(xs, ys, "-", lw=1.5, color="tab:blue", marker="o" if len(pts) <= 60 else None, ms=3.5,
                label=f"tag {k}{every}")
        finite = [y for y in ys if math.isfinite(y)]
        if log and finite and min(finite) > 0:
            ax.set_yscale("log")
            ylabel += ", log scale"
        ax.set_title(title, fontsize=11.5)
        ax.set_xlabel("iteration")
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5, integer=True))  # no 0.5 of an iteration
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        _legend(ax, loc="best", fontsize=9)
    for ax in list(axes.flat)[n:]:
        ax.remove()
    last = max(float(h["iteration"]) for h in history)
    fig.suptitle(f"Learning curves ({len(history)} logged iterations, last {last:g})", fontsize=12.5)
    return fig


def gap_grid(last: int, *, first: int = 5, per_decade: int = 10) -> list[int]:
    """Interaction counts from ``first`` to ``last``, log-spaced with at least ``per_decade``
    points a decade (integers, rounded, each once): where every learner of a comparison is
    measured, so that their curves are read at the same counts."""
    import numpy as np

    last = max(int(last), int(first))
    decades = max(math.log10(last / first), 0.0)
    n = max(2, math.ceil(decades * per_decade) + 1)
    return sorted({round(float(v)) for v in np.geomspace(first, last, n)})


def curve_value_at(curve: Sequence[tuple[int, float]], n: int) -> float:
    """A logged curve's value after ``n`` interactions: its last point at or before ``n`` (the
    model does not change between steps)."""
    v = curve[0][1]
    for m, r in curve:
        if m > n:
            break
        v = r
    return v


def plot_gap_curves(curves: Mapping[str, Mapping[str, Sequence[Sequence[tuple[int, float]]]]], *,
                    oracle: Mapping[str, float] | None = None, first: int = 5, per_decade: int = 10):
    """The comparison's figure: the FIS gap against interactions, one panel per noise level.

    Args:
        curves: ``curves[noise][learner]`` is one curve per seed, each a list of
            ``(interactions, FIS gap / initial gap)`` points (the ratio holds until the next
            point), starting at ``(0, 1.0)``.
        oracle: ``oracle[noise]``, the oracle's ratio (it reads the hidden model and asks
            nobody): a labelled reference line.
        first, per_decade: the common interaction counts (:func:`gap_grid`) every learner is
            read at, from ``first`` to the largest count any curve reaches.

    Returns:
        The figure: on a log axis of interactions, each learner's median over its seeds (a step
        line) and the seeds' range (shaded), the 50 % and 20 % levels, the oracle's line.
    """
    import numpy as np
    from matplotlib.ticker import FuncFormatter, LogLocator

    if not curves:
        raise InvalidInputError("curves must hold at least one noise level")
    panels = list(curves)
    fig, axes = _subplots(1, len(panels), figsize=(6.0 * len(panels), 4.4), squeeze=False, sharey=True)
    colors = {name: f"C{i}" for i, name in enumerate(dict.fromkeys(n for z in panels for n in curves[z]))}
    for ax, z in zip(axes[0], panels, strict=True):
        last = max((c[-1][0] for runs in curves[z].values() for c in runs if c), default=first)
        grid = gap_grid(last, first=first, per_decade=per_decade)
        for name, runs in curves[z].items():
            runs = [c for c in runs if c]
            if not runs:
                continue
            own = [n for n in grid if n <= min(c[-1][0] for c in runs)] or grid[:1]  # to where every seed got
            values = np.array([[curve_value_at(c, n) for n in own] for c in runs])  # (seeds, counts)
            ax.fill_between(own, values.min(0), values.max(0), step="post", color=colors[name], alpha=0.18, lw=0)
            ax.plot(own, np.median(values, 0), drawstyle="steps-post", color=colors[name], lw=1.8,
                    label=f"{name} (median of {len(runs)} seeds; shaded: their range)")
        for level in (0.5, 0.2):
            ax.axhline(level, color="0.45", lw=0.9, ls="--")
            ax.annotate(f"{level:.0%}", (0.0, level), xycoords=("axes fraction", "data"), xytext=(3, 2),
                        textcoords="offset points", ha="left", va="bottom", fontsize=9, color="0.3")
        if oracle is not None and z in oracle:
            ax.axhline(oracle[z], color="k", lw=1.2, ls=":", label=f"oracle (reads the hidden model): {oracle[z]:.3g}")
        ax.set_xscale("log")
        ax.set_xlim(first, grid[-1])
        ax.xaxis.set_major_locator(LogLocator(base=10))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}"))
        ax.set_xlabel("interactions (one person approached once), log scale")
        ax.set_ylabel("FIS gap / initial gap")
        ax.set_ylim(bottom=0.0)
        ax.set_title(f"noise: {z}", fontsize=11.5)
        ax.grid(alpha=0.3, which="both")
    handles: dict[str, Any] = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncols=2, fontsize=_LEGEND_FONT)
    fig.suptitle("How fast each learner closes the FIS gap (dashed: 50 % and 20 % of the initial gap)", fontsize=12.5)
    return fig


# -------------------------------------------------------------------------------------- plans

def plot_plan(scenario, outcome, model: SocialModel, truth: SocialModel, robot_xy):
    """``plan.png``: the estimated social map (colour, dimensionless cost) the robot planned on,
    seen from ``robot_xy`` (m), over the scenario's room (x, y in metres), with the obstacles
    (hatched), the people (grey dot man, white dot woman, arrow heading), their true private
    (B_p, cyan solid) and quality-interaction (B_i, cyan dashed) boundaries, the T-RRT path
    (green), the grid-optimal path (blue dashed), the waypoints (red stars), the start (green
    square) and the goal if any; the legend sits under the map."""
    from .metrics import normalised_distance
    grid = scenario.grid()
    people = scenario.people.to(model.dtype)
    robot = torch.as_tensor(robot_xy, dtype=model.dtype)
    with torch.no_grad():
        est = social_cost_map(model, people, robot, grid)
    h, w = grid.shape
    fig, ax = _subplots(figsize=(9, 9 * h / w + 1.6), layout="constrained")
    im = ax.imshow(est.double().cpu().numpy(), origin="lower", extent=grid.extent, cmap="magma_r", vmin=0.0)
    _colorbar(fig, im, ax, "estimated " + _COST_LABEL)
    _draw_obstacles(ax, scenario.obstacles)
    if len(people):
        r = normalised_distance(grid.points(torch.float64).numpy(), scenario.people, robot_xy, truth).min(-1)
        r = r.reshape(grid.shape)
        ax.contour(r, levels=[2.0], extent=grid.extent, origin="lower", colors=["tab:cyan"], linestyles="solid",
                   linewidths=1.6)
        ax.contour(r, levels=[3.0], extent=grid.extent, origin="lower", colors=["tab:cyan"], linestyles="dashed",
                   linewidths=1.6)
        ax.plot([], [], color="tab:cyan", lw=1.6, label="true private boundary B_p")
        ax.plot([], [], color="tab:cyan", lw=1.6, ls="--", label="true interaction boundary B_i")
    arrow = 0.06 * max(grid.extent[1] - grid.extent[0], grid.extent[3] - grid.extent[2])
    _draw_people(ax, scenario.people, arrow=arrow)
    if len(outcome.optimal_path):
        ax.plot(outcome.optimal_path[:, 0], outcome.optimal_path[:, 1], "--", color="tab:blue", lw=1.8, zorder=8,
                label=f"grid-optimal path (J = {outcome.optimal_cost:.2f})")
    if len(outcome.path):
        ax.plot(outcome.path[:, 0], outcome.path[:, 1], "-", color="tab:green", lw=2.2, zorder=8,
                label=f"T-RRT path (J = {outcome.cost:.2f}, L = {outcome.length_m:.2f} m)")
    for i, (wx, wy) in enumerate(outcome.waypoints):
        ax.plot(wx, wy, "*", color="tab:red", mec="k", mew=0.6, ms=13, zorder=9,
                label="waypoint" if i == 0 else "_nolegend_")
    _draw_robot(ax, scenario.start)
    if scenario.goal is not None:
        _draw_goal(ax, scenario.goal)
    _map_axes(ax, grid)
    ax.set_title(f"{scenario.name} ({scenario.task}): interaction degree ID {outcome.interaction_degree:.2f}, "
                 f"unacceptable degree UD {outcome.unacceptable_degree:.3f}", fontsize=11.5)
    handles = _scene_handles(ax, scenario.people)
    _legend(ax, handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3)
    return fig


def plot_episode(scenario, episode):
    """A closed-loop episode (:class:`~torchprox.crowd.Episode`) over the room (x, y in metres): the
    robot's trajectory coloured by time (s, colour bar), each person's trajectory as a thin grey
    line with a dot every second in the same time colours (so where a person was when the robot
    was somewhere reads off the colours), a large grey dot where each person was at the episode's
    end (the legend says so, with the time), the obstacles (hatched), the start (green square),
    the goal (blue ring), and a red cross where a collision ended it; the title gives the model,
    seed, how it ended and ID/UD."""
    from matplotlib.colors import Normalize

    grid = scenario.grid()
    h, w = grid.shape
    fig, ax = _subplots(figsize=(9, max(3.2, 9 * h / w + 1.4)), layout="constrained")
    rec = episode.record
    t, xy = episode.times, episode.robot[:, :2]
    norm = Normalize(float(t[0]), float(t[-1]) if len(t) > 1 else float(t[0]) + 1.0)
    rate = max(1, round(1.0 / (t[1] - t[0]))) if len(t) > 1 else 1
    labelled = False
    for i in range(episode.people.shape[1]):
        keep = episode.present[:, i]
        p, when = episode.people[keep, i, :2], t[keep]
        if not len(p):
            continue
        first, labelled = not labelled, True
        ax.plot(p[:, 0], p[:, 1], "-", color="0.55", lw=0.9, zorder=3)
        ax.scatter(p[::rate, 0], p[::rate, 1], c=when[::rate], cmap="viridis", norm=norm, s=13, edgecolors="0.35",
                   linewidths=0.4, zorder=3, label="person, a dot every 1 s (colour: time)" if first else "_nolegend_")
        ax.plot(p[-1, 0], p[-1, 1], "o", color="0.45", mec="w", ms=8, zorder=4,
                label=f"person at the end ({when[-1]:.1f} s)" if first else "_nolegend_")
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=t, cmap="viridis", norm=norm, s=9, zorder=6, label="robot")
    _colorbar(fig, sc, ax, "time (s)")
    _draw_obstacles(ax, scenario.obstacles)
    _draw_robot(ax, scenario.start)
    _draw_goal(ax, scenario.goal)
    if rec.get("collision"):
        ax.plot(xy[-1, 0], xy[-1, 1], "x", color="tab:red", mew=3, ms=14, zorder=11, label="collision")
    _map_axes(ax, grid)
    end = {"goal": f"goal at {t[-1]:.1f} s", "collision": f"collision at {t[-1]:.1f} s",
           "timeout": f"timeout at {t[-1]:.0f} s"}[rec["end"]]
    ax.set_title(f"{scenario.name}, model {rec['model']}, seed {rec['seed']}: {end}; ID "
                 f"{rec['interaction_degree']:.2f}, UD {rec['unacceptable_degree']:.3f}", fontsize=11)
    _legend(ax, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=5)
    return fig


def plot_approach(name: str, b_p: float, b_i: float, runs: dict[str, list[float]]):
    """Figs. 5.11-5.15: the stopping distance (m, blue) at every trial of each learner in
    ``runs`` (``{learner: distances}``, one panel each; trial 0 is the initial model's stop)
    against the participant's quality-interaction boundary ``B_i`` (green) and private boundary
    ``B_p`` (red), the band between them shaded; one legend above the panels."""
    rows = max(len(runs), 1)
    fig, axes = _subplots(rows, 1, figsize=(8, 1.6 + 2.0 * rows), sharex=True, squeeze=False,
                             layout="constrained")
    everything = [v for d in runs.values() for v in d] + [b_p, b_i]
    lo, hi = min(everything), max(everything)
    pad = 0.08 * (hi - lo + 1e-9)
    for j, (ax, (learner, d)) in enumerate(zip(axes[:, 0], runs.items(), strict=False)):
        first = j == 0
        ax.axhspan(b_p, b_i, color="tab:green", alpha=0.1, lw=0,
                   label="between B_p and B_i (acceptable)" if first else "_nolegend_")
        ax.axhline(b_i, color="tab:green", lw=1.5, label=f"B_i = {b_i:.2f} m (interaction)" if first else "_nolegend_")
        ax.axhline(b_p, color="tab:red", lw=1.5, label=f"B_p = {b_p:.2f} m (private)" if first else "_nolegend_")
        ax.plot(range(len(d)), d, "-", color="tab:blue", marker="o", ms=3, lw=1.3,
                label="stopping distance" if first else "_nolegend_")
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"{learner}:\ndistance (m)")
        ax.grid(alpha=0.3)
    if not runs:
        ax = axes[0, 0]
        ax.axhline(b_i, color="tab:green", lw=1.5, label=f"B_i = {b_i:.2f} m (interaction)")
        ax.axhline(b_p, color="tab:red", lw=1.5, label=f"B_p = {b_p:.2f} m (private)")
        ax.text(0.5, 0.5, "no learner runs", ha="center", va="center", transform=ax.transAxes, fontsize=12)
        ax.set_ylabel("distance (m)")
    _legend(fig, axes[0, 0].get_legend_handles_labels()[0], loc="outside lower center", ncol=2)
    fig.suptitle(f"{name}: distance at which the robot stopped, per trial", fontsize=12)
    axes[-1, 0].set_xlabel("trial (0: initial model)")
    return fig
