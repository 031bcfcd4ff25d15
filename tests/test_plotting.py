"""Figures a reader can read alone: labelled axes with units, a legend entry for every labelled
line and marker, initial / learned / true told apart, readable fonts and sizes, and the
learning-run figures (maps, curves, memberships) on edge cases such as an empty history."""

from __future__ import annotations

import dataclasses
import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
import torch
from matplotlib.text import Text

import torchprox as tp
from torchprox import plotting as P
from torchprox.errors import InvalidInputError
from torchprox.feedback.tuning import set_relationship_means
from torchprox.planning.tasks import PlanOutcome
from torchprox.scenarios import builtin_scenario

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def models():
    ini = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64, resolution=200)
    tru = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64, resolution=200)
    return ini, set_relationship_means(ini, (0.12, 0.35, 0.75)), tru


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# ------------------------------------------------------------------------------ the checks

def _legend_texts(fig) -> set[str]:
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return {t.get_text() for lg in legends for t in lg.get_texts()}


def _labelled(fig) -> list[str]:
    out = []
    for ax in fig.axes:
        for a in [*ax.lines, *ax.patches, *ax.collections]:
            lab = a.get_label()
            if lab and not lab.startswith("_"):
                out.append(lab)
    return out


def _xlabel_or_shared(ax, fig) -> bool:
    """A non-empty x label, or one on an Axes below that shares this one's x axis."""
    if ax.get_xlabel():
        return True
    return any(o is not ax and ax.get_shared_x_axes().joined(ax, o) and o.get_xlabel() for o in fig.axes)


def check_readable(fig, *, max_width: float = 14.0) -> None:
    """Every Axes (colourbars are inset child axes, not in ``fig.axes``) has an x and a y label,
    every labelled artist is in a legend, no text is under 9 pt, the figure fits a laptop."""
    fig.canvas.draw()
    assert fig.axes
    for ax in fig.axes:
        assert _xlabel_or_shared(ax, fig), f"no x label on {ax.get_title()!r}"
        assert ax.get_ylabel(), f"no y label on {ax.get_title()!r}"
        for im in ax.images:
            if im.colorbar is not None:
                assert im.colorbar.ax.get_ylabel(), "colourbar without a label"
    texts = _legend_texts(fig)
    missing = [lab for lab in _labelled(fig) if lab not in texts]
    assert not missing, f"labelled but not in any legend: {missing}"
    small = [(t.get_text(), t.get_fontsize()) for t in fig.findobj(Text)
             if t.get_visible() and t.get_text().strip() and t.get_fontsize() < P.MIN_FONT_SIZE]
    assert not small, f"text under {P.MIN_FONT_SIZE} pt: {small[:5]}"
    w, h = fig.get_size_inches()
    assert w <= max_width and h <= 10, (w, h)


def _render(fig, tmp_path, name):
    path = P.save_figure(fig, tmp_path / f"{name}.png")
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000
    return path


def _has_units(label: str) -> bool:
    return "(m)" in label or "dimensionless" in label or "0 =" in label


# ------------------------------------------------------------------------------------- maps

def test_learning_maps_three_panels_labelled_with_people_robot_and_one_legend(models, tmp_path):
    s = builtin_scenario("learning")
    fig = P.plot_learning_maps(s, *models)
    check_readable(fig)
    axes = fig.axes
    assert len(axes) == 3
    assert ["(a)" in axes[0].get_title(), "(b)" in axes[1].get_title(), "(c)" in axes[2].get_title()] == [True] * 3
    assert "initial" in axes[0].get_title() and "learned" in axes[1].get_title() and "true" in axes[2].get_title()
    for ax in axes:
        assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
        assert len(ax.images) == 1
    # one shared colour scale with the cost's unit; the maps differ where the models do
    cbars = [im.colorbar for ax in axes for im in ax.images if im.colorbar is not None]
    assert len(cbars) == 1 and "dimensionless" in cbars[0].ax.get_ylabel() and "A = 1" in cbars[0].ax.get_ylabel()
    clims = {ax.images[0].get_clim() for ax in axes}
    assert clims == {(0.0, 1.0)}
    a0, a2 = (np.asarray(ax.images[0].get_array()) for ax in (axes[0], axes[2]))
    assert np.abs(a0 - a2).max() > 1e-3
    # people, robot start: markers with legend entries (one figure legend)
    assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in axes)
    texts = _legend_texts(fig)
    assert {"robot start", "heading (arrow)"} <= texts
    assert any(t.startswith("person: man") for t in texts) and any(t.startswith("person: woman") for t in texts)
    n = len(s.people)
    for ax in axes:
        people = [ln for ln in ax.lines if ln.get_marker() == "o"]
        assert len(people) == n
        robot = [ln for ln in ax.lines if ln.get_marker() == "s"]
        assert len(robot) == 1 and tuple(robot[0].get_xydata()[0]) == s.start
        assert len([p for p in ax.patches if type(p).__name__ == "FancyArrow"]) == n  # headings
    # the error against the truth is in the initial and learned titles
    assert "E = " in axes[0].get_title() and "E = " in axes[1].get_title()
    _render(fig, tmp_path, "maps")


def test_learning_maps_draw_obstacles_and_goal_and_omit_missing_models(models, tmp_path):
    _, lea, tru = models
    s = dataclasses.replace(builtin_scenario("demo"), obstacles=(((4.0, 0.0), (4.3, 3.0)),))
    fig = P.plot_learning_maps(s, None, lea, tru)
    check_readable(fig)
    assert len(fig.axes) == 2
    texts = _legend_texts(fig)
    assert {"obstacle", "goal"} <= texts
    for ax in fig.axes:
        assert any(type(p).__name__ == "Rectangle" and p.get_facecolor() != (1, 1, 1, 1) for p in ax.patches)
    with pytest.raises(InvalidInputError):
        P.plot_learning_maps(s, None, None, None)


# ----------------------------------------------------------------------------------- curves

def _history(n=49):
    return [{"iteration": i, "social_map_error/E": 1e-3 / i, "loss/surrogate": 0.5 / i, "loss/grad_norm": 2.0,
             "reward/visited": 1.0, **({"reward/R": 2.0 + math.log(i)} if i % 10 == 0 else {})}
            for i in range(1, n + 1)]


def test_learning_curves_human_titles_units_and_sparse_keys(tmp_path):
    fig = P.plot_learning_curves(_history())
    check_readable(fig)
    axes = fig.axes
    assert len(axes) == 3  # E, R, surrogate; the other tags are ignored
    titles = [ax.get_title() for ax in axes]
    assert not any("/" in t for t in titles), titles  # no raw TensorBoard tags as titles
    assert titles[0].startswith("social-map error") and titles[1].startswith("reward R")
    for ax in axes:
        assert ax.get_xlabel() == "iteration"
        assert ax.get_ylabel() and ax.get_legend() is not None
    assert "mean squared cost difference" in axes[0].get_ylabel() and "dimensionless" in axes[0].get_ylabel()
    assert axes[0].get_yscale() == "log" and axes[1].get_yscale() == "linear"
    (line,) = axes[1].lines  # reward/R only at iterations 10, 20, 30, 40
    assert list(line.get_xdata()) == [10, 20, 30, 40] and line.get_marker() == "o"
    assert "every 10 iterations" in line.get_label()
    _render(fig, tmp_path, "curves")


def test_learning_curves_tabular_run_has_exploration_panel():
    h = [{"iteration": i, "social_map_error/E": 1e-3 / i, "reward/R": 1.0 + i, "exploration/rate": i / 200,
          "loss/td_error": 0.1} for i in range(1, 201)]
    fig = P.plot_learning_curves(h)
    check_readable(fig)
    assert len(fig.axes) == 3 and fig.axes[2].get_title().startswith("exploration rate")
    assert "fraction" in fig.axes[2].get_ylabel()
    four = P.plot_learning_curves(h + [{"iteration": 201, "loss/surrogate": 0.1}])
    check_readable(four)
    assert len(four.axes) == 4  # 2 x 2 when all four tags are logged


@pytest.mark.parametrize("history", [[], [{"iteration": 1, "loss/grad_norm": 0.3}]])
def test_learning_curves_with_nothing_to_draw_say_so(history, tmp_path):
    fig = P.plot_learning_curves(history)  # 0 columns crashed matplotlib before
    check_readable(fig)
    (ax,) = fig.axes
    said = " ".join(t.get_text() for t in ax.texts)
    assert ("no iterations run" in said) == (not history)
    assert said
    _render(fig, tmp_path, "curves_empty")


def test_learning_curves_linear_scale_for_non_positive_values():
    fig = P.plot_learning_curves([{"iteration": i, "social_map_error/E": 0.0} for i in range(1, 5)])
    assert fig.axes[0].get_yscale() == "linear"
    with pytest.raises(InvalidInputError):
        P.plot_learning_curves(_history(), keys=["reward/visited"])


# ------------------------------------------------------------------------------ memberships

def _role_styles(ax):
    styles = {}
    for ln in ax.lines:
        gid = ln.get_gid()
        if gid:
            role = gid.split(":")[0]
            styles.setdefault(role, set()).add((str(ln.get_linestyle()), ln.get_linewidth(), ln.get_alpha(),
                                                ln.get_zorder()))
    return styles


def test_model_memberships_tell_initial_learned_and_true_apart(models, tmp_path):
    ini, lea, tru = models
    fig = P.plot_model_memberships(ini, lea, tru)
    check_readable(fig)
    assert len(fig.axes) == 4
    xlabels = [ax.get_xlabel() for ax in fig.axes]
    assert all(_has_units(x) for x in xlabels), xlabels
    assert "male" in xlabels[0] and "female" in xlabels[0] and "(m)" in xlabels[1]
    assert "familiar" in xlabels[2] and "stranger" in xlabels[2] and "(m)" in xlabels[3]
    assert all(ax.get_ylabel() == "membership degree" for ax in fig.axes)
    assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in fig.axes)
    assert _legend_texts(fig) >= {"initial (thesis-initial)", "learned", "true (thesis-truth)"}
    for ax in fig.axes:
        st = _role_styles(ax)
        assert set(st) == {"initial", "learned", "truth"}
        one = {r: next(iter(v)) for r, v in st.items()}
        assert all(len(v) == 1 for v in st.values())  # one style per model
        assert len({s[:3] for s in one.values()}) == 3  # distinct (linestyle, width, alpha)
        # the truth is thick, light and underneath, so the learned curve cannot hide it
        assert one["truth"][1] > 2 * one["learned"][1] and one["truth"][2] < 0.6
        assert one["truth"][3] < one["learned"][3]
        # the initial model is grey, the others in the terms' colours
        grey = {matplotlib.colors.to_hex(ln.get_color()) for ln in ax.lines if ln.get_gid().startswith("initial")}
        assert len(grey) == 1
        terms = {matplotlib.colors.to_hex(ln.get_color()) for ln in ax.lines if ln.get_gid().startswith("learned")}
        assert len(terms) == len([ln for ln in ax.lines if ln.get_gid().startswith("learned")]) and not terms & grey
    _render(fig, tmp_path, "memberships")


def test_model_memberships_accept_fis_and_omit_none(models):
    _, lea, tru = models
    fig = P.plot_model_memberships(None, lea.fis, tru.fis, labels=("a", "mine", "truth"))
    check_readable(fig)
    assert set(_role_styles(fig.axes[2])) == {"learned", "truth"}
    assert _legend_texts(fig) >= {"mine", "truth"} and "a" not in _legend_texts(fig)
    with pytest.raises(InvalidInputError):
        P.plot_model_memberships()


def test_plot_memberships_existing_signature(models, tmp_path):
    ini, _, tru = models
    fig = P.plot_memberships(ini.fis, compare=tru.fis, labels=("thesis-initial", "thesis-truth"))
    check_readable(fig)
    assert _legend_texts(fig) >= {"thesis-initial", "thesis-truth"}
    assert set(_role_styles(fig.axes[0])) == {"learned", "truth"}
    alone = P.plot_memberships(ini.fis)
    check_readable(alone)
    assert set(_role_styles(alone.axes[0])) == {"learned"}
    _render(fig, tmp_path, "memberships_compare")


# ------------------------------------------------------------------------ the other figures

def test_cost_map_labelled_with_legend(models, tmp_path):
    ini, _, _ = models
    scene = builtin_scenario("demo")
    grid = scene.grid()
    with torch.no_grad():
        cost = tp.social_cost_map(ini, scene.people, scene.robot(), grid)
    fig = P.plot_cost_map(cost, grid, scene.people, scene.robot(), threshold=tp.PRIVATE_THRESHOLD, title="demo")
    check_readable(fig)
    texts = _legend_texts(fig)
    assert {"robot", "heading (arrow)"} <= texts and any("cost = 0.135" in t for t in texts)
    assert "dimensionless" in fig.axes[0].images[0].colorbar.ax.get_ylabel()
    _render(fig, tmp_path, "cost_map")
    bare = P.plot_cost_map(cost, grid)  # no people, no robot: still labelled, no empty legend
    check_readable(bare)
    assert bare.axes[0].get_legend() is None


def test_personal_space_panels_labelled_with_legends(models, tmp_path):
    fig = P.plot_personal_space_panels(models[0])
    check_readable(fig)
    assert len(fig.axes) == 3 and all(ax.get_legend() is not None for ax in fig.axes)
    assert {"robot (viewpoint)", "heading (arrow)"} <= _legend_texts(fig)
    assert all(ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)" for ax in fig.axes)
    _render(fig, tmp_path, "personal_space")


def test_plot_plan_labelled_with_every_marker_in_the_legend(models, tmp_path):
    ini, _, tru = models
    s = dataclasses.replace(builtin_scenario("demo"), obstacles=(((4.0, 0.0), (4.3, 3.0)),))
    path = np.array([s.start, (5.0, 3.3), s.goal])
    outcome = PlanOutcome(scenario=s.name, task=s.task, seed=0, success=True, path=path, waypoints=[s.goal],
                          length_m=12.0, cost=13.9, optimal_path=path + 0.05, optimal_length_m=12.1, optimal_cost=14.1,
                          true_optimal_length_m=12.0, interaction_degree=2.4, unacceptable_degree=0.0,
                          min_distance_m=1.0, intimate_fraction=0.0, personal_fraction=0.1, plan_seconds=0.1)
    fig = P.plot_plan(s, outcome, ini, tru, np.array(s.start))
    check_readable(fig)
    texts = _legend_texts(fig)
    assert {"obstacle", "waypoint", "robot start", "goal", "heading (arrow)", "true private boundary B_p",
            "true interaction boundary B_i"} <= texts
    assert any(t.startswith("T-RRT path") for t in texts) and any(t.startswith("grid-optimal") for t in texts)
    _render(fig, tmp_path, "plan")


def test_plot_approach_one_legend_and_units(tmp_path):
    runs = {"gradient": [1.5 + 0.5 * (1 - math.exp(-i / 3)) for i in range(31)],
            "q": [1.2 + 0.02 * i for i in range(31)]}
    fig = P.plot_approach("P3", 0.9, 1.6, runs)
    check_readable(fig)
    assert len(fig.legends) == 1
    assert {"stopping distance", "B_i = 1.60 m (interaction)", "B_p = 0.90 m (private)"} <= _legend_texts(fig)
    assert all("(m)" in ax.get_ylabel() for ax in fig.axes)
    assert fig.axes[-1].get_xlabel().startswith("trial")
    _render(fig, tmp_path, "approach")
    empty = P.plot_approach("P0", 0.9, 1.6, {})
    check_readable(empty)


def test_plotting_leaves_the_backend_and_pyplot_alone(tmp_path):
    """A library never sets the backend: a user's own backend (svg here) and pyplot's figures stay
    theirs after torchprox draws and saves."""
    import os
    import subprocess
    import sys

    code = ("import matplotlib; before = matplotlib.get_backend()\n"
            "import matplotlib.pyplot as plt\n"
            "import torchprox as tp\n"
            "from torchprox import plotting as P\n"
            "m = tp.SocialModel.from_preset('thesis-initial')\n"
            "fig = P.plot_memberships(m.fis)\n"
            "P.save_figure(fig, 'm.png')\n"
            "assert matplotlib.get_backend() == before, (before, matplotlib.get_backend())\n"
            "assert plt.get_fignums() == [], plt.get_fignums()\n"
            "print(before)\n")
    env = {**os.environ, "MPLBACKEND": "svg"}
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                         check=False, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "svg" and (tmp_path / "m.png").read_bytes()[:8] == PNG_MAGIC


def test_short_runs_get_whole_iteration_ticks_and_start_at_iteration_0(tmp_path):
    """A 3-episode gradient run: ticks are whole iterations, every curve with a value before
    learning starts there, and the NLL panel says it is a mean over the answers heard so far."""
    history = [{"iteration": i, "social_map_error/E": 1e-3 / i, "loss/nll": 0.5 + 0.1 * i} for i in (1, 2, 3)]
    fig = P.plot_learning_curves(history, initial={"social_map_error/E": 2e-3, "loss/nll": None})
    check_readable(fig)
    fig.canvas.draw()
    for ax in fig.axes:
        ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
        assert ticks and all(float(t).is_integer() for t in ticks), ticks
    e, nll = fig.axes
    assert list(e.lines[0].get_xdata()) == [0, 1, 2, 3] and e.lines[0].get_ydata()[0] == 2e-3
    assert list(nll.lines[0].get_xdata()) == [1, 2, 3]  # no answers before the first episode: no point at 0
    assert "mean" in nll.get_title() and "heard so far" in nll.get_ylabel()
    _render(fig, tmp_path, "curves_short")


def test_gap_grid_has_ten_points_a_decade_from_5_to_25000():
    g = P.gap_grid(25_000)
    assert g[0] == 5 and g[-1] == 25_000 and g == sorted(set(g))
    for lo in (10, 100, 1000):
        assert sum(lo <= n < 10 * lo for n in g) >= 10


def test_gap_curves_read_every_learner_at_the_same_counts_on_a_log_axis():
    curves = {"free": {"q": [[(0, 1.0), (500, 0.6), (25_000, 0.1)], [(0, 1.0), (25_000, 0.3)]],
                       "gradient": [[(0, 1.0), (5, 0.5), (100, 0.01)]] * 3},
              "default": {"q": [[(0, 1.0), (25_000, 0.4)]]}}
    fig = P.plot_gap_curves(curves, oracle={"free": 0.0078, "default": 0.0078})
    ax_free, ax_noisy = fig.axes[:2]
    assert ax_free.get_xscale() == "log" and ax_free.get_xlim() == (5, 25_000)
    lines = {ln.get_label().split(" ")[0]: ln for ln in ax_free.get_lines()}
    q, grad = lines["q"], lines["gradient"]
    assert list(q.get_xdata()) == P.gap_grid(25_000)
    assert max(grad.get_xdata()) <= 100  # the gradient run ended at 100: its line stops there
    assert list(q.get_ydata())[-1] == pytest.approx(0.2)  # the median of 0.1 and 0.3 at the end
    assert any(ln.get_label().startswith("oracle (reads the hidden model)") for ln in ax_noisy.get_lines())
    assert len(ax_free.collections) == 2  # one shaded range per learner
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("q (median of 2 seeds") for t in labels)
    with pytest.raises(InvalidInputError):
        P.plot_gap_curves({})
