"""Thesis Figs. 3.8 and 3.9 (§3.4): cross the room with T-RRT on an estimated social map, the
fuzzy model beside common (small and large) lateral spreads, scored against the people's true
model; vary the number of men, then the number of familiar people, from none to all six.

    .venv/bin/python experiments/cross_room_spreads.py [--seeds 20] [--workers 2] [--out results/cross_room]

(4-6 min with the defaults on a 2-core machine: 1,120 plans, 0.35-0.48 s each in a worker; the results
are deterministic, seed by seed. ``--replot`` redraws the figures and the table from summary.csv.)

Scenario: ``torchprox.scenarios.cross_room(n_men, n_familiar)`` (6 standing people, start
bottom-left, goal top-right). Sweep "men": n_men = 0..6 with n_familiar = 3; sweep "familiar":
n_familiar = 0..6 with n_men = 3 (the point (3, 3) is in both sweeps and planned in each).
Truth: ``thesis-truth``. Estimators (the map the robot plans on):

* ``fuzzy-initial``: the fuzzy model before learning (``thesis-initial``), what the robot has in §3.4;
* ``fuzzy-true``: the fuzzy model with the true parameters (``thesis-truth``), for reference;
* ``common-small`` / ``common-large``: every person gets the same lateral spread ``sigma_s``
  whatever their gender, distance and relationship (Fig. 3.7); the frontal spread is unchanged
  (eq. 3.6). Small is below the truth's smallest sigma_s over all sweep points, large above its
  largest: ``floor(0.8 * min, 0.01)`` and ``ceil(1.2 * max, 0.01)`` (printed at the start).

Each (sweep point, estimator) is planned with ``--seeds`` T-RRT seeds (0..seeds-1) by
``torchprox.planning.tasks.plan_scenario``. Beside each T-RRT plan the grid-optimal plan on the
same estimated map (``PlanOutcome.optimal_path``, deterministic) is scored against the truth too
(``grid_*`` columns, dotted lines in the figures): it shows what the estimate itself implies,
apart from where T-RRT's randomised search ends up. Writes under ``--out``: ``cross_room.csv`` (one
row per plan), ``summary.csv`` (mean and sample std over successful plans, per sweep point and
estimator), ``fig_3_8_men.png`` and ``fig_3_9_familiar.png``; prints the summary table.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import multiprocessing as mp
import statistics
import time
from pathlib import Path

import torch

from torchprox.io import atomic_write_text
from torchprox.metrics import evaluate_path
from torchprox.planning.tasks import plan_scenario
from torchprox.plotting import save_figure
from torchprox.robot import RobotModel
from torchprox.scenarios import cross_room
from torchprox.social import PersonTerms, SocialModel

N_PEOPLE = 6
DEFAULT_COUNT = 3  # cross_room's default: half of the six people
ESTIMATORS = ("fuzzy-initial", "fuzzy-true", "common-small", "common-large")
LABELS = {
    "fuzzy-initial": "fuzzy, initial parameters (thesis-initial)",
    "fuzzy-true": "fuzzy, learned/true parameters (thesis-truth)",
    "common-small": "common sigma_s, small",
    "common-large": "common sigma_s, large",
}
STYLE = {"fuzzy-initial": ("k", "-"), "fuzzy-true": ("0.5", "--"), "common-small": ("tab:red", "-"),
         "common-large": ("tab:blue", "-")}
RAW_COLUMNS = ("sweep", "n_men", "n_familiar", "estimator", "seed", "success", "length_m",
               "unacceptable_degree", "interaction_degree", "min_distance_m", "dl_m", "cost", "grid_cost",
               "grid_length_m", "grid_unacceptable_degree", "plan_seconds", "spl", "min_person_distance_m",
               "min_body_clearance_m", "space_compliance", "personal_fraction", "heading_change_rad")
METRICS = ("length_m", "unacceptable_degree", "interaction_degree", "min_distance_m", "dl_m", "cost_ratio",
           "grid_length_m", "grid_unacceptable_degree", "spl", "min_person_distance_m", "min_body_clearance_m",
           "space_compliance", "personal_fraction", "heading_change_rad")


class CommonSpreadModel(SocialModel):
    """The social model with "common parameters" (thesis Fig. 3.7): one lateral spread ``sigma_s``
    (m) for everyone, whatever their gender, perception range and relationship. Everything else
    (frontal spread ``sigma_f0 (1 + f_f v)`` in front, eq. 3.6; amplitude) is the base model's."""

    def __init__(self, sigma_s: float, **kwargs) -> None:
        super().__init__(**kwargs)
        self.common_sigma_s = float(sigma_s)

    def person_terms(self, people, robot) -> PersonTerms:
        """The base model's :class:`~torchprox.social.PersonTerms` with ``sigma_s`` and ``k_lat``
        replaced by the common spread's."""
        terms = super().person_terms(people, robot)
        sigma_s = torch.full_like(terms.sigma_s, self.common_sigma_s)
        return terms._replace(sigma_s=sigma_s, k_lat=0.5 / sigma_s**2)


def _head(scenario) -> torch.Tensor:
    """Floor point under the robot's head at the start: where the perception range is measured
    from (decision 14), as in ``plan_scenario``."""
    return RobotModel(dtype=torch.float64).start_head_position(scenario)


def sweep_points() -> list[tuple[str, int, int]]:
    """(sweep, n_men, n_familiar) for both sweeps."""
    return ([("men", k, DEFAULT_COUNT) for k in range(N_PEOPLE + 1)]
            + [("familiar", DEFAULT_COUNT, k) for k in range(N_PEOPLE + 1)])


def choose_common_spreads() -> tuple[float, float, float, float]:
    """(small, large, truth min, truth max): the truth's lateral spreads of the people of every
    sweep point, and common spreads just outside their range."""
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    values = []
    with torch.no_grad():
        for _, n_men, n_fam in sweep_points():
            s = cross_room(n_men, n_fam)
            values += truth.person_terms(s.people, _head(s)).sigma_s.tolist()
    lo, hi = min(values), max(values)
    return math.floor(0.8 * lo * 100) / 100, math.ceil(1.2 * hi * 100) / 100, lo, hi


_MODELS: dict[str, SocialModel] = {}


def _init_worker(small: float, large: float) -> None:
    torch.set_num_threads(1)
    f64 = torch.float64
    _MODELS.update({
        "truth": SocialModel.from_preset("thesis-truth", dtype=f64),
        "fuzzy-initial": SocialModel.from_preset("thesis-initial", dtype=f64),
        "fuzzy-true": SocialModel.from_preset("thesis-truth", dtype=f64),
        "common-small": CommonSpreadModel(small, dtype=f64),
        "common-large": CommonSpreadModel(large, dtype=f64),
    })


def _plan(job: tuple[str, int, int, str, int]) -> dict:
    sweep, n_men, n_fam, estimator, seed = job
    scenario = cross_room(n_men, n_fam)
    o = plan_scenario(scenario, _MODELS[estimator], truth=_MODELS["truth"], seed=seed)
    # the grid-optimal plan on the same estimated map (plan_scenario's quality reference), scored
    # the same way: it separates what the estimate does from where T-RRT's search ends up
    g = evaluate_path(o.optimal_path, scenario.people, _head(scenario).numpy(), _MODELS["truth"])
    return {"sweep": sweep, "n_men": n_men, "n_familiar": n_fam, "estimator": estimator, "seed": seed,
            "success": o.success, "length_m": o.length_m, "unacceptable_degree": o.unacceptable_degree,
            "interaction_degree": o.interaction_degree, "min_distance_m": o.min_distance_m, "dl_m": o.dl,
            "cost": o.cost, "grid_cost": o.optimal_cost, "grid_length_m": o.optimal_length_m,
            "grid_unacceptable_degree": g.unacceptable_degree, "plan_seconds": o.plan_seconds, "spl": o.spl,
            "min_person_distance_m": o.min_person_distance_m, "min_body_clearance_m": o.min_body_clearance_m,
            "space_compliance": o.space_compliance, "personal_fraction": o.personal_fraction,
            "heading_change_rad": o.heading_change_rad}


def _csv(rows: list[dict], columns) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items() if k in columns})
    return buf.getvalue()


def summarise(rows: list[dict]) -> list[dict]:
    """Mean and sample std (n - 1) of each metric over the successful plans of each group."""
    out = []
    for sweep, n_men, n_fam in sweep_points():
        for est in ESTIMATORS:
            g = [r for r in rows
                 if (r["sweep"], r["n_men"], r["n_familiar"], r["estimator"]) == (sweep, n_men, n_fam, est)]
            ok = [r for r in g if r["success"]]
            s = {"sweep": sweep, "count": n_men if sweep == "men" else n_fam, "n_men": n_men, "n_familiar": n_fam,
                 "estimator": est, "plans": len(g), "successes": len(ok)}
            for r in ok:
                r["cost_ratio"] = r["cost"] / r["grid_cost"]
            for m in METRICS:
                v = [r[m] for r in ok]
                s[f"{m}_mean"] = statistics.fmean(v) if v else math.nan
                s[f"{m}_std"] = statistics.stdev(v) if len(v) > 1 else math.nan
            out.append(s)
    return out


def plot_sweep(summary: list[dict], sweep: str, small: float, large: float, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, metric, ylabel in ((axes[0], "length_m", "path length [m]"),
                               (axes[1], "unacceptable_degree", "unacceptable degree UD [m x spreads]")):
        for est in ESTIMATORS:
            pts = sorted((s for s in summary if s["sweep"] == sweep and s["estimator"] == est),
                         key=lambda s: s["count"])
            x = [s["count"] for s in pts]
            mean = [s[f"{metric}_mean"] for s in pts]
            std = [0.0 if math.isnan(s[f"{metric}_std"]) else s[f"{metric}_std"] for s in pts]
            color, ls = STYLE[est]
            label = LABELS[est] + (f" = {small:.2f} m" if est == "common-small" else
                                   f" = {large:.2f} m" if est == "common-large" else "")
            ax.plot(x, mean, ls, color=color, marker="o", ms=4, label=label)
            ax.fill_between(x, [m - d for m, d in zip(mean, std, strict=True)],
                            [m + d for m, d in zip(mean, std, strict=True)],
                            color=color, alpha=0.15, lw=0)
            ax.plot(x, [s[f"grid_{metric}_mean"] for s in pts], ":", color=color, lw=1.2)
        ax.plot([], [], ":", color="0.3", label="dotted: grid-optimal plan on the same estimated map")
        ax.set_xlabel("number of men" if sweep == "men" else "number of familiar people")
        ax.set_ylabel(ylabel)
        ax.set_xticks(range(N_PEOPLE + 1))
        ax.grid(alpha=0.3)
    axes[0].set_title("(a) path length")
    axes[1].set_title("(b) unacceptable degree (vs. thesis-truth)")
    handles, labels = axes[0].get_legend_handles_labels()
    other = "familiar" if sweep == "men" else "men"
    fig.suptitle(f"{title} ({N_PEOPLE} people, {DEFAULT_COUNT} {other}; T-RRT mean +- std over seeds)")
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    return fig


def write_figures(summary: list[dict], small: float, large: float, out: Path) -> None:
    save_figure(plot_sweep(summary, "men", small, large, "Fig. 3.8: number of men"), out / "fig_3_8_men.png")
    save_figure(plot_sweep(summary, "familiar", small, large, "Fig. 3.9: number of familiar people"),
                out / "fig_3_9_familiar.png")


def read_summary(path: Path) -> list[dict]:
    """``summary.csv`` back as :func:`summarise` returns it."""
    text = {"sweep", "estimator"}
    ints = {"count", "n_men", "n_familiar", "plans", "successes"}
    with open(path, encoding="utf-8", newline="") as fh:
        return [{k: v if k in text else int(v) if k in ints else float(v) for k, v in r.items()}
                for r in csv.DictReader(fh)]


def print_summary(summary: list[dict]) -> None:
    print("T-RRT plans (mean +- sample std over successful seeds); J/J_grid: T-RRT objective over the grid "
          "optimum's on the same map; grid L, grid UD: the grid-optimal plan on the same estimated map")
    print(f"{'sweep':<9}{'count':>5}  {'estimator':<14}{'ok':>6}  {'length m':>17}  {'UD':>17}  {'ID':>15}  "
          f"{'clearance m':>15}  {'J/J_grid':>15}  {'grid L':>7}  {'grid UD':>7}")
    def ms(s, m, w, p):
        return f"{s[m + '_mean']:.{p}f} +- {s[m + '_std']:.{p}f}".rjust(w)

    for s in summary:
        print(f"{s['sweep']:<9}{s['count']:>5}  {s['estimator']:<14}{s['successes']:>3}/{s['plans']:<2}  "
              f"{ms(s, 'length_m', 17, 3)}  {ms(s, 'unacceptable_degree', 17, 4)}  "
              f"{ms(s, 'interaction_degree', 15, 3)}  "
              f"{ms(s, 'min_distance_m', 15, 3)}  {ms(s, 'cost_ratio', 15, 3)}  {s['grid_length_m_mean']:>7.3f}  "
              f"{s['grid_unacceptable_degree_mean']:>7.4f}")


def markdown_tables(summary: list[dict]) -> str:
    """The two sweeps as the Markdown tables of docs/cross_room.md (mean +- sample std over the
    successful seeds; the grid-optimal columns are one deterministic plan)."""
    head = ("| {what} | estimator | T-RRT length m | T-RRT UD | SPL | closest person m | personal band | turning rad "
            "| grid-optimal length m | grid-optimal UD |\n|---|---|---|---|---|---|---|---|---|---|\n")
    short = {"fuzzy-initial": "fuzzy, initial (thesis-initial)", "fuzzy-true": "fuzzy, learned/true (thesis-truth)",
             "common-small": "common small", "common-large": "common large"}
    out = []
    for sweep, what in (("men", "men"), ("familiar", "familiar")):
        lines = [head.format(what=what)]
        for s in (x for x in summary if x["sweep"] == sweep):
            def ms(m: str, p: int, s: dict = s) -> str:
                return f"{float(s[m + '_mean']):.{p}f} ± {float(s[m + '_std']):.{p}f}"
            lines.append(f"| {s['count']} | {short[s['estimator']]} | {ms('length_m', 3)} | "
                         f"{ms('unacceptable_degree', 4)} | {ms('spl', 3)} | {ms('min_person_distance_m', 3)} | "
                         f"{ms('personal_fraction', 3)} | {ms('heading_change_rad', 2)} | "
                         f"{float(s['grid_length_m_mean']):.3f} | {float(s['grid_unacceptable_degree_mean']):.4f} |\n")
        out.append("".join(lines))
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="T-RRT seeds per sweep point and estimator")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (one torch thread each)")
    ap.add_argument("--out", default="results/cross_room", help="output folder")
    ap.add_argument("--replot", action="store_true",
                    help="plan nothing: redraw the figures and reprint the table from --out's summary.csv")
    args = ap.parse_args()
    if args.seeds < 1 or args.workers < 1:
        ap.error("--seeds and --workers must be >= 1")
    torch.set_num_threads(1)
    out = Path(args.out)
    small, large, lo, hi = choose_common_spreads()
    print(f"truth sigma_s over the sweeps' people: {lo:.4f} .. {hi:.4f} m")
    print(f"common spreads: small = {small:.2f} m (lateral B_p {2 * small:.2f} m), "
          f"large = {large:.2f} m (lateral B_p {2 * large:.2f} m)")
    if args.replot:
        summary = read_summary(out / "summary.csv")
        write_figures(summary, small, large, out)
        atomic_write_text(out / "tables.md", markdown_tables(summary))
        print_summary(summary)
        return
    jobs = [(sw, nm, nf, est, seed) for sw, nm, nf in sweep_points() for est in ESTIMATORS
            for seed in range(args.seeds)]
    print(f"{len(jobs)} plans on {args.workers} worker(s)", flush=True)
    t0 = time.perf_counter()
    rows = []
    ctx = mp.get_context("spawn")
    with ctx.Pool(args.workers, initializer=_init_worker, initargs=(small, large)) as pool:
        for i, r in enumerate(pool.imap_unordered(_plan, jobs, chunksize=4), 1):
            rows.append(r)
            if i == 1 or i % 100 == 0 or i == len(jobs):
                el = time.perf_counter() - t0
                per = statistics.fmean(x["plan_seconds"] for x in rows)
                print(f"  {i}/{len(jobs)} plans, {el:.0f} s elapsed, {per:.3f} s per plan (in-worker), "
                      f"ETA {el / i * (len(jobs) - i):.0f} s", flush=True)
    wall = time.perf_counter() - t0
    key = {j[:4] + (j[4],): n for n, j in enumerate(jobs)}
    rows.sort(key=lambda r: key[(r["sweep"], r["n_men"], r["n_familiar"], r["estimator"], r["seed"])])
    summary = summarise(rows)
    atomic_write_text(out / "cross_room.csv", _csv(rows, RAW_COLUMNS))
    atomic_write_text(out / "summary.csv", _csv(summary, list(summary[0])))
    atomic_write_text(out / "tables.md", markdown_tables(summary))
    write_figures(summary, small, large, out)
    failed = sum(not r["success"] for r in rows)
    print(f"done: {len(rows)} plans in {wall:.0f} s wall ({failed} failed); wrote {out}/cross_room.csv, summary.csv, "
          f"tables.md, fig_3_8_men.png, fig_3_9_familiar.png")
    print_summary(summary)


if __name__ == "__main__":
    main()
