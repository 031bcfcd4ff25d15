"""The ``torchprox`` command-line program (``torchprox = trainers.cli:main``).

It sits above both layers: the model and planning commands (``render``, ``plan``, ``scenarios``,
``export``) use :mod:`torchprox`, the learning ones (``learn``, ``compare``, ``approach``) use
:mod:`trainers`. Defaults and help of the learning commands are read from their config dataclasses
and function signatures (:class:`~trainers.runs.learn.LearnConfig`, :mod:`trainers.learners.config`,
:func:`~trainers.runs.compare.compare`, :func:`~trainers.runs.approach_study.run_approach_study`) and the learner
names from :data:`trainers.LEARNERS`, so they cannot drift. Nothing here imports TorchRL until a
command needs it, so ``torchprox --help`` stays quick.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from torchprox.errors import InvalidInputError
from torchprox.planning import PLANNERS

__all__ = ["main", "parse_set_options"]


def _claim(out: Path, what: str, names: list[str], overwrite: bool) -> None:
    """No command replaces an existing output without ``--overwrite``, and none starts on a folder it
    cannot write: the runs' one protocol (:class:`~trainers.runs.folders.RunFolder`), before any work."""
    from trainers.runs.folders import RunFolder

    RunFolder(out, what, tuple(names)).claim(overwrite=overwrite)


def _int_at_least(low: int):
    """An argparse type: an int >= ``low`` (argparse names the option in the error)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
        return value
    return parse


def _defaults(fn) -> dict[str, Any]:
    """The keyword defaults of ``fn`` (the one source of a command's defaults)."""
    import inspect

    return {k: v.default for k, v in inspect.signature(fn).parameters.items()
            if v.default is not inspect.Parameter.empty}


def _cmd_render(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from torchprox.costmap import social_cost_map, to_ros_costmap
    from torchprox.export import export_model
    from torchprox.plotting import plot_cost_map, plot_memberships, plot_personal_space_panels, save_figure
    from torchprox.ros import write_pgm
    from torchprox.scenarios import builtin_scenario
    from torchprox.social import PRIVATE_THRESHOLD, SocialModel

    out = Path(args.out)
    _claim(out, "a render", ["cost_map.png", "memberships.png", "personal_space.png", "cost_map_ros.pgm",
                             "model.json", "model.fll", "model.fcl", "model.onnx"], args.overwrite)
    t0 = time.perf_counter()
    model = SocialModel.from_preset(args.preset, resolution=args.resolution)
    scene = builtin_scenario("demo")
    people, robot, grid = scene.people.float(), scene.robot().float(), scene.grid()
    with torch.no_grad():
        cost = social_cost_map(model, people, robot, grid)
    written = [
        save_figure(plot_cost_map(cost, grid, people, robot,
                                  threshold=PRIVATE_THRESHOLD * float(model.amplitude.detach()),
                                  title=f"social cost map, demo scenario ({args.preset}); cyan: private boundary"),
                    out / "cost_map.png"),
        save_figure(plot_memberships(model.fis, compare=SocialModel.from_preset("thesis-truth").fis,
                                     labels=(args.preset, "thesis-truth (the simulated people's model)")),
                    out / "memberships.png"),
        save_figure(plot_personal_space_panels(model), out / "personal_space.png"),
    ]
    ros = to_ros_costmap(cost, max_cost=float(model.amplitude.detach()))
    h, w = grid.shape
    # PGM rows run top-down: flip so that the image matches map_server's convention
    written.append(write_pgm(out / "cost_map_ros.pgm", ros.flip(0).numpy().astype(np.uint8)))
    for suffix in (".json", ".fll", ".fcl", ".onnx"):
        written.append(export_model(model, out / f"model{suffix}"))
    print(f"demo scenario: {len(people)} people, grid {h}x{w} at {grid.resolution} m, "
          f"max cost {cost.max().item():.3f}, {time.perf_counter() - t0:.1f} s")
    for p in written:
        print(f"wrote {p}")
    return 0


def _cmd_plan(args: argparse.Namespace) -> int:
    import json
    import math

    import torch

    from torchprox.export import load_model
    from torchprox.io import atomic_write_text
    from torchprox.planning.tasks import plan_scenario
    from torchprox.plotting import plot_plan, save_figure
    from torchprox.robot import default_robot
    from torchprox.scenarios import load_scenario
    from torchprox.social import SocialModel

    out = Path(args.out)
    _claim(out, "a plan", ["plan.json", "plan.png", *(["plan_bag"] if args.bag else [])], args.overwrite)
    if args.bag:
        from torchprox.ros.bag import require_rosbags

        require_rosbags()
    scenario = load_scenario(args.scenario)
    if args.model:
        model = load_model(args.model)
        if not isinstance(model, SocialModel):
            raise InvalidInputError(f"--model must hold a SocialModel, {args.model} holds a {type(model).__name__}")
        model = model.double()
    else:
        model = SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    robot = default_robot()
    outcome = plan_scenario(scenario, model, truth=truth, seed=args.seed, robot=robot)
    head = robot.start_head_position(scenario)
    doc = outcome.to_json(scenario.start, scenario.goal)
    doc["model"] = args.model or "thesis-initial"
    written = [atomic_write_text(out / "plan.json", json.dumps(doc, indent=1) + "\n"),
               save_figure(plot_plan(scenario, outcome, model, truth, head.numpy()), out / "plan.png")]
    if args.bag:
        written.append(_plan_bag(out / "plan_bag", scenario, outcome, model, robot))
    def num(v: float, unit: str = "") -> str:
        return f"{v:.3f}{unit}" if math.isfinite(v) else "n/a"

    print(f"{scenario.name} ({scenario.task}), seed {args.seed}: success {outcome.success}, length "
          f"{num(outcome.length_m, ' m')}, objective J = L + w * integral(c ds) {num(outcome.cost)} "
          f"(grid-optimal {num(outcome.optimal_cost)}), ID {num(outcome.interaction_degree)}, "
          f"UD {num(outcome.unacceptable_degree)}, {outcome.plan_seconds:.2f} s")
    print(f"  SPL {num(outcome.spl)}, closest person {num(outcome.min_person_distance_m, ' m')} (body "
          f"{num(outcome.min_body_clearance_m, ' m')}), within 0.5 m {outcome.space_compliance:.1%}, bands intimate "
          f"{outcome.intimate_fraction:.1%} / personal {outcome.personal_fraction:.1%} / social "
          f"{outcome.social_fraction:.1%}, turning {outcome.heading_change_rad:.2f} rad")
    print("  time: " + ", ".join(f"{k} {v:.2f} s" for k, v in outcome.timings_s.items()))
    if not outcome.success:
        print(f"planning failed: {outcome.failure_reason}", file=sys.stderr)
    for p in written:
        print(f"wrote {p}")
    return 0 if outcome.success else 1


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from torchprox.scenarios import BUILTIN_SCENARIOS, builtin_scenario, save_scenario

    if args.export:
        _claim(Path(args.export), "scenario files", [f"{name}.json" for name in BUILTIN_SCENARIOS], args.overwrite)
    for name in BUILTIN_SCENARIOS:
        s = builtin_scenario(name)
        people = f"{len(s.people)} {'person' if len(s.people) == 1 else 'people'}"
        print(f"{name:<16} {s.task:<9} {people:<9} {s.room[0]:g} x {s.room[1]:g} m  {s.description}")
        if args.export:
            print(f"  wrote {save_scenario(s, Path(args.export) / f'{name}.json')}")
    return 0


def _settled(iteration: int) -> str:
    """The learning time (thesis Table 4.1) in words a user can act on."""
    if iteration == 0:
        return "the social-map error never left 5 % of its final value (learning time 0: nothing to settle)"
    return f"the social-map error settled within 5 % of its final value at iteration {iteration} (learning time)"


def parse_set_options(items) -> dict[str, Any]:
    """``--set KEY=VALUE`` items (a list of str, or None) as learner options: each VALUE read as
    JSON (``0.1``, ``[64, 64]``, ``"x"``), else kept as a bare word (``exploration=boltzmann``).

    Raises:
        InvalidInputError: an item without ``=`` or without a key.
    """
    import json

    options: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InvalidInputError(f"--set takes KEY=VALUE, got {item!r}")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value  # a bare word: a string option such as exploration=boltzmann
    return options


def _cmd_learn(args: argparse.Namespace) -> int:
    from trainers.runs.learn import LearnConfig, learn, quiet_torchrl

    quiet_torchrl()
    options = parse_set_options(args.set)
    config = LearnConfig(trainer=args.trainer, scenario=args.scenario, iterations=args.iterations, seed=args.seed,
                         out=args.out, resume=args.resume, overwrite=args.overwrite,
                         checkpoint_every=args.checkpoint_every,
                         cache_dir=args.cache_dir, options=options, truth=args.truth,
                         noise=0.0 if args.noise_free else args.noise, flip=0.0 if args.noise_free else args.flip,
                         figures=not args.no_figures)
    summary = learn(config, progress=not args.no_progress)
    rows = [("relationship means (Fam, Acq, Str)", summary["means_initial"], summary["means_final"]),
            ("social-map error", summary["social_map_error_initial"], summary["social_map_error_final"]),
            ("reward R (eq. 4.4)", summary["reward_initial"], summary["reward_final"]),
            ("interaction degree ID", summary["interaction_degree_initial"], summary["interaction_degree_final"]),
            ("unacceptable degree UD", summary["unacceptable_degree_initial"], summary["unacceptable_degree_final"]),
            ("dL (m)", summary["dl_initial"], summary["dl_final"]),
            ("FIS gap (m, whole input space)", summary["fis_gap_initial"], summary["fis_gap_final"])]

    def fmt(v) -> str:
        if v is None:
            return "n/a"
        return "(" + ", ".join(f"{x:.3f}" for x in v) + ")" if isinstance(v, list) else f"{v:.6g}"

    asked = summary.get("iterations_asked")
    ran = summary["iterations"]
    note = f" ({asked} asked, rounded up to whole episodes)" if asked is not None and ran > asked else ""
    print(f"{args.trainer} on {summary['scenario']}, seed {args.seed}: {ran} iterations{note}, "
          f"{_settled(summary['learning_time'])}, {summary['wall_seconds']:.1f} s"
          + ("" if summary["exploration_rate"] is None else f", exploration rate {summary['exploration_rate']:.4f}"))
    print(f"{summary['interactions']} interactions with the simulated people, {summary['too_close_answers']} of them "
          "answered too_close" + ("; this learner READS THE HIDDEN MODEL (an upper bound, impossible with real "
                                  "people)" if summary.get("reads_hidden_model") else ""))
    print(f"{'':<36} {'before':>22} {'after':>22}   (the experimenter's measures; truth: means "
          f"{fmt(summary['means_true'])})")
    for name, before, after in rows:
        print(f"{name:<36} {fmt(before):>22} {fmt(after):>22}")
    if summary["worse_than_initial"]:
        print(f"note: the learned model is WORSE than the one it started from on the learner's own criterion, the "
              f"{summary['criterion']} ({fmt(summary['criterion_initial'])} before, "
              f"{fmt(summary['criterion_final'])} after; "
              f"{'lower' if summary['criterion_lower_is_better'] else 'higher'} is better): more iterations, or the "
              "initial model, may serve better")
    if summary.get("reward_cache"):
        print(f"reward cache: {summary['reward_cache']}")
    for p in summary["written"]:
        print(f"wrote {p}")
    print(f"TensorBoard: .venv/bin/tensorboard --logdir {shlex.quote(str(Path(args.out) / 'tb'))}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from trainers.runs.compare import compare
    from trainers.runs.learn import quiet_torchrl

    quiet_torchrl()
    result = compare(trainers=[t for t in args.trainers.split(",") if t], seeds=args.seeds,
                     interactions=args.interactions, noise=tuple(z for z in args.noise.split(",") if z),
                     scenario=args.scenario, truth=args.truth, out=args.out, workers=args.workers,
                     cache_dir=args.cache_dir, overwrite=args.overwrite, resume=args.resume, ray=args.ray,
                     progress=not args.no_progress)
    t = result["timing"]
    print(f"reward cache: {t['states_computed']} states computed in {t['fill_seconds']:.1f} s ({t['reward_cache']})")
    print("The learners on the same simulated people (medians [min, max] over the seeds; measured with the hidden "
          "model, which no learner but the oracle sees):")
    print(result["markdown"])
    if result["thesis_rows"]:
        print("Thesis Table 4.1 in its own protocol (noise-free people; R at the true means "
              f"{result['reward_truth']:.1f}, the dL = 0 artefact): see table_4_1.md")
    where = f"on the Ray cluster at {args.ray}" if args.ray else f"with {t['workers']} workers"
    print(f"total wall time: {t['total_seconds']:.1f} s {where}")
    for p in result["written"]:
        print(f"wrote {p}")
    return 0


#: The speed (m/s) at which ``plan --bag`` moves the robot along its plan.
PLAN_BAG_SPEED = 0.5


def _plan_bag(path: Path, scenario, outcome, model, robot) -> Path:
    """The plan as a ROS 2 bag: at t = 0 the first leg's social costmap (the model's costs seen
    from the start), the path and the people; the robot's pose at each vertex of the path at
    :data:`PLAN_BAG_SPEED` along it (the yaw along the segment ahead)."""
    import numpy as np
    import torch

    from torchprox.costmap import social_cost_map
    from torchprox.ros.bag import write_bag

    pts = np.asarray(outcome.path, dtype=np.float64)
    with torch.no_grad():
        cost = social_cost_map(model, scenario.people.to(model.dtype), robot.start_head_position(scenario).to(
            model.dtype), scenario.grid()).double().numpy()
    poses = [(0.0, float(scenario.start[0]), float(scenario.start[1]), float(scenario.yaw))]
    if len(pts) > 1:
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        yaws = np.arctan2(np.diff(pts[:, 1]), np.diff(pts[:, 0]))
        poses = [(float(d / PLAN_BAG_SPEED), float(p[0]), float(p[1]), float(yaws[min(i, len(yaws) - 1)]))
                 for i, (d, p) in enumerate(zip(s, pts, strict=True))]
    people = scenario.people.double().numpy()
    return write_bag(path, scenario.grid(), poses=poses, paths=[(0.0, pts)] if len(pts) else [],
                     people=[(0.0, people, np.ones(len(people), dtype=bool))], maps=[(0.0, cost)],
                     amplitude=float(model.amplitude.detach()), overwrite=True)


def _cmd_crowd(args: argparse.Namespace) -> int:
    from trainers.runs.crowd_episodes import run_crowd

    result = run_crowd(scenario=args.scenario, models=tuple(m for m in args.models.split(",") if m),
                       episodes=args.episodes, seed=args.seed, out=args.out, planner=args.planner,
                       workers=args.workers, figures=not args.no_figures, tensorboard=args.tensorboard,
                       bags=args.bag, overwrite=args.overwrite, resume=args.resume, progress=not args.no_progress)
    print(result["markdown"])
    for p in result["written"]:
        print(f"wrote {p}")
    return 0


def _load_any_model(spec: str):
    """A model file (``.json``, any :func:`torchprox.load_model` reads) or a preset name."""
    from torchprox.export import load_model
    from torchprox.social import PRESETS, SocialModel

    if spec in PRESETS and not Path(spec).exists():
        return SocialModel.from_preset(spec), spec
    return load_model(spec), Path(spec).stem


def _cmd_export(args: argparse.Namespace) -> int:
    from torchprox.export import export_model

    model, stem = _load_any_model(args.model)
    out = Path(args.out)
    if args.map_dir is not None and args.format != "ros":
        raise InvalidInputError("--map-dir applies to --format ros only")
    if args.format == "ros":
        from torchprox.ros import export_ros
        from torchprox.scenarios import load_scenario
        from torchprox.social import SocialModel

        if not isinstance(model, SocialModel):
            raise InvalidInputError(f"--format ros needs a SocialModel (people's costs), and {args.model!r} holds a "
                             f"{type(model).__name__}")
        scenario = load_scenario(args.scenario or "learning")
        written = export_ros(model, scenario, out, stem=stem, overwrite=args.overwrite, map_dir=args.map_dir)
        print(f"ros export of {args.model} on scenario {scenario.name!r}: map {scenario.grid().shape[1]}x"
              f"{scenario.grid().shape[0]} cells at {scenario.grid().resolution} m")
    else:
        if args.scenario is not None:
            raise InvalidInputError("--scenario applies to --format ros only")
        _claim(out, "an export", [f"{stem}.{args.format}"], args.overwrite)
        written = [export_model(model, out / f"{stem}.{args.format}")]
    for p in written:
        print(f"wrote {p}")
    return 0


def _cmd_approach(args: argparse.Namespace) -> int:
    from torchprox.feedback.participants import PARTICIPANTS, load_participants
    from trainers.runs.approach_study import run_approach_study, settle_table
    from trainers.runs.learn import quiet_torchrl

    quiet_torchrl()
    participants = PARTICIPANTS if args.participants is None else load_participants(args.participants)
    t0 = time.perf_counter()
    doc = run_approach_study(args.out, participants=participants, learners=args.trainer, trials=args.trials,
                             seed=args.seed, overwrite=args.overwrite, resume=args.resume,
                             progress=not args.no_progress)
    print(f"approach study: {len(participants)} participants, {args.trials} trials, learners "
          f"{', '.join(args.trainer)}, seed {args.seed}, {time.perf_counter() - t0:.1f} s")
    print("trials to settle (the first trial from which every stop lies in [B_p, B_i]; trial 0 is the initial model):")
    print(settle_table(doc))
    out = Path(args.out)
    print(f"wrote {out / 'approach.json'}, {len(participants)} figures and the per-person models in {out / 'models'}")
    return 0


#: How ``fit`` says where its start came from (``summary.json``'s ``start``).
_FIT_STARTS = {"base": "the base", "search": "the coarse grid search of the means",
               "posterior-mode": "the most probable cell of the means' posterior"}


def _cmd_fit(args: argparse.Namespace) -> int:
    from trainers.runs.fit import fit_log

    summary = fit_log(args.log, args.out, parameters=args.parameters, base=args.base, steps=args.steps,
                      overwrite=args.overwrite, progress=not args.no_progress, posterior_cells=args.posterior_cells,
                      upper_quantile=args.upper_quantile)

    def means(v: list[float]) -> str:
        return "(" + ", ".join(f"{x:.3f}" for x in v) + ")"

    a = summary["answers"]
    print(f"fit of {summary['parameters']} to {summary['interactions']} answers ({a['too_close']} too_close, "
          f"{a['comfortable']} comfortable, {a['too_far']} too_far; {summary['episodes']} episodes) of "
          f"{summary['log']}, from {summary['base']}: {summary['steps']} steps, {summary['wall_seconds']:.1f} s")
    print(f"relationship means (Fam, Acq, Str) {means(summary['means_initial'])} -> {means(summary['means_final'])}"
          f" (from {means(summary['means_start'])}: {_FIT_STARTS[summary['start']]})"
          f"; mean NLL {summary['nll_initial']:.4f} -> {summary['nll_final']:.4f} nats per answer")
    how = ("grid posterior, prior uniform on the ordered means; estimate: posterior mean"
           if summary["posterior_method"] == "grid" else "Laplace's approximation at the fit; estimate: the fit")
    print(f"parameters with 90 % intervals ({how}):")
    rows = summary["posterior"]
    width = max(len(n) for n in rows)
    for name, r in rows.items():
        print(f"  {name:<{width}}  {r['estimate']:8.4f}  [{r['low']:8.4f}, {r['high']:8.4f}]"
              f"  fitted {r['fitted']:8.4f}")
    if summary["upper_fit"] is not None:
        u = summary["upper_fit"]
        print(f"model_upper: the posterior's {u['q']:g} quantile of the lateral spread, as a fuzzy system (rms "
              f"{u['rms_m']:.4f} m from the quantile, at most {u['max_m']:.4f} m; {u['below']:.1%} of inputs more "
              "than 1 cm below it)")
    for p in summary["written"]:
        print(f"wrote {p}")
    print(f"TensorBoard: .venv/bin/tensorboard --logdir {shlex.quote(str(Path(args.out) / 'tb'))}")
    return 0


def _cmd_survey(args: argparse.Namespace) -> int:
    from trainers.runs.survey import FEEDBACK, SURVEY, run_survey

    defaults = _defaults(run_survey)
    if args.noise_free and (args.noise != defaults["noise"] or args.flip != defaults["flip"]):
        raise InvalidInputError("--noise-free excludes --noise and --flip")
    t0 = time.perf_counter()
    doc = run_survey(args.out, people=args.people, trials=args.trials, seed=args.seed, truth=args.truth,
                     noise=0.0 if args.noise_free else args.noise, flip=0.0 if args.noise_free else args.flip,
                     overwrite=args.overwrite, design=args.design)
    a = doc["answers"]
    noise = "noise-free" if doc["noise_free"] else f"noise sd {doc['noise']:g}, flip {doc['flip']:g}"
    print(f"survey: {doc['people']} people x {doc['trials']} trials = {doc['rows']} interactions "
          f"({a['too_close']} too_close, {a['comfortable']} comfortable, {a['too_far']} too_far), seed {doc['seed']}, "
          f"hidden model {doc['truth']}, {noise}, {doc['design']['name']} design, {time.perf_counter() - t0:.1f} s")
    out = Path(args.out)
    print(f"wrote {out / FEEDBACK}")
    print(f"wrote {out / SURVEY}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``torchprox`` parser: one sub-parser per command, each added by its ``_add_*`` function."""
    from torchprox import __version__

    parser = argparse.ArgumentParser(prog="torchprox", description="Learned proxemics for human-aware robot "
                                     "navigation: a fuzzy model of people's personal space, its social cost maps, "
                                     "planners, learners and exports for robots. Each command's --help says more.")
    parser.add_argument("--version", action="version", version=f"torchprox {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_render, _add_scenarios, _add_plan, _add_learn, _add_compare, _add_crowd, _add_approach, _add_fit,
                _add_survey, _add_export):
        add(sub)
    return parser


def _add_render(sub: Any) -> None:
    """Add ``torchprox render``."""
    from torchprox.social import PRESETS, SocialModel

    p = sub.add_parser("render", help="render the demo scenario's social cost map, the MF figures "
                       "(Fig. 3.5, 3.6) and export the model", description="Render the built-in demo "
                       "scenario's social cost map, the membership functions (Fig. 3.5) and personal-space "
                       "panels (Fig. 3.6), and export the model as JSON, FLL, FCL and ONNX.")
    p.add_argument("--out", default="results/render", help="output folder (default: %(default)s)")
    p.add_argument("--preset", default="thesis-initial", choices=sorted(PRESETS), help="model preset "
                   "(default: %(default)s)")
    p.add_argument("--resolution", type=_int_at_least(2), default=_defaults(SocialModel.from_preset)["resolution"],
                   help="centroid resolution: samples of the "
                   "output universe (default: %(default)s)")
    p.add_argument("--overwrite", action="store_true", help="replace the files of an earlier render in --out")
    p.set_defaults(func=_cmd_render)


def _add_scenarios(sub: Any) -> None:
    """Add ``torchprox scenarios``."""
    p = sub.add_parser("scenarios", help="list the built-in scenarios", description="List the built-in "
                       "scenarios (name, task, people, room, description); --export writes each as a scenario "
                       "file, the format `plan --scenario FILE` reads.")
    p.add_argument("--export", metavar="DIR", help="also write each scenario to DIR/NAME.json")
    p.add_argument("--overwrite", action="store_true", help="replace scenario files already in DIR")
    p.set_defaults(func=_cmd_scenarios)


def _add_plan(sub: Any) -> None:
    """Add ``torchprox plan``."""
    p = sub.add_parser("plan", help="plan a scenario's task with T-RRT and score it", description="Plan a "
                       "scenario's task (cross, visit everyone, approach) with T-RRT on the model's estimated "
                       "social map, beside the grid-optimal planner on the same map and objective, and score the "
                       "path against the people's true model (thesis-truth). Writes DIR/plan.json and "
                       "DIR/plan.png; exits 1 if planning failed.")
    p.add_argument("--scenario", required=True, metavar="NAME|FILE", help="built-in name (see `torchprox "
                   "scenarios`) or scenario file")
    p.add_argument("--model", metavar="FILE", help="model .json (a SocialModel; default: thesis-initial)")
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="planner seed (default: %(default)s)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--bag", action="store_true", help="also write DIR/plan_bag, a ROS 2 bag (MCAP) of the plan: "
                   "the first leg's social costmap, the path, the robot's poses along it at 0.5 m/s, the people "
                   "(needs pip install 'torchprox[bag]')")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier plan.json and plan.png in DIR")
    p.set_defaults(func=_cmd_plan)


def _add_learn(sub: Any) -> None:
    """Add ``torchprox learn``."""
    import dataclasses

    from trainers.learners.base import LEARNERS
    from trainers.learners.config import DEFAULT_ITERATIONS, DQNConfig, GradientConfig, field_docs
    from trainers.runs.learn import LearnConfig

    learners = list(LEARNERS)
    learn_defaults = {f.name: f.default for f in dataclasses.fields(LearnConfig)}
    learn_docs = field_docs(LearnConfig)
    p = sub.add_parser("learn", help="tune the fuzzy social model from simulated people's answers",
                       description="Tune the robot's model (thesis-initial) from the answers of simulated people "
                       "(too_close, comfortable, too_far; hidden model thesis-truth or --truth FILE; 10 % noise on "
                       "their boundaries and 5 % flipped answers unless --noise-free) with one learner: the "
                       "maximum-likelihood fit of the answers (gradient, the default; 20 episodes, 100 "
                       "interactions), tabular Q-learning (q), R-learning (r), DQN (dqn) or actor-critic (ac) on "
                       "TorchRL, on eq. 4.4's reward from the same people, or oracle: gradient descent on a "
                       "surrogate that READS THE HIDDEN MODEL (an upper bound, impossible with real people). "
                       "Writes the interactions (feedback.csv), TensorBoard events, summary.json, the "
                       "learned model (.json, .fll, .fcl, .onnx), figures and a checkpoint to DIR; Ctrl-C or SIGTERM "
                       "writes the checkpoint and exits (--resume continues; summary.json is written last, so a "
                       "folder without it is an incomplete run). docs/learning.md describes every output.")
    p.add_argument("--trainer", default=learn_defaults["trainer"], choices=learners,
                   help="the learner; oracle reads the people's hidden model, an upper bound no robot can reach "
                   "(default: %(default)s)")
    p.add_argument("--scenario", default=learn_defaults["scenario"], metavar="NAME|FILE",
                   help=learn_docs["scenario"] + " (default: %(default)s)")
    episode = DQNConfig().episode_length
    p.add_argument("--iterations", type=_int_at_least(1), metavar="N", help="iterations in total, counting those "
                   f"before a --resume (default: {DEFAULT_ITERATIONS} for q, r, dqn and ac; at most "
                   f"{GradientConfig().max_iterations} episodes for gradient, which may stop earlier, at "
                   f"convergence). dqn and ac learn in whole episodes of {episode} iterations: 100 asked run "
                   f"{-(-100 // episode) * episode}")
    p.add_argument("--seed", type=_int_at_least(0), default=learn_defaults["seed"], help=learn_docs["seed"]
                   + " (default: %(default)s)")
    p.add_argument("--out", default=learn_defaults["out"], metavar="DIR", help=learn_docs["out"]
                   + " (default: %(default)s)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint (an "
                       "error without one); it ends exactly where an uninterrupted run would")
    group.add_argument("--overwrite", action="store_true", help="start afresh in an --out that holds a run: that "
                       "run's files (checkpoint, TensorBoard events, summary, models, figures) are deleted first; "
                       "without it that is an error, so that no run is lost by accident")
    p.add_argument("--checkpoint-every", type=_int_at_least(1), default=learn_defaults["checkpoint_every"],
                   metavar="N", help=learn_docs["checkpoint_every"] + " (default: %(default)s)")
    p.add_argument("--cache-dir", metavar="DIR", help="where the noise-free rewards of the RL learners are kept "
                   "between runs (default: $TORCHPROX_CACHE, else ~/.cache/torchprox); it must be writable")
    _people_options(p, learn_docs, learn_defaults)
    p.add_argument("--no-figures", action="store_true", help="draw no figures (the PNGs and TensorBoard's "
                   "membership plots): saves about 8 s a run")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="a learner setting, repeatable, e.g. --set "
                   "epsilon=0.1 --set exploration=boltzmann; an unknown key is refused with the list of the "
                   "learner's settings (docs/learning.md describes them)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or phase lines on stderr")
    p.set_defaults(func=_cmd_learn)


def _add_compare(sub: Any) -> None:
    """Add ``torchprox compare``."""
    from trainers.runs.compare import compare

    cmp: dict[str, Any] = _defaults(compare)
    p = sub.add_parser("compare", help="run every learner on the same simulated people, over seeds and noise levels",
                       description="Run `learn` for each learner, noise level and seed in parallel processes (one "
                       "torch thread each; each run in OUT/LEARNER-NOISE-seedK/) on the same simulated people, with "
                       "the budget counted in interactions (one person approached once), and write "
                       "OUT/comparison.{md,csv} (FIS-gap ratio, held-out social-map error, interactions to 50 % and "
                       "20 % of the initial gap, too_close answers), OUT/gap_curves.png, TensorBoard under OUT/tb, "
                       "and thesis Table 4.1 in its own noise-free protocol (OUT/table_4_1.{md,csv}). The oracle "
                       "reads the hidden model (an upper bound) and is labelled so.")
    p.add_argument("--trainers", default=",".join(cmp["trainers"]), help="comma-separated (default: %(default)s)")
    p.add_argument("--seeds", type=_int_at_least(1), default=cmp["seeds"], help="seeds 0..N-1 (default: "
                   "%(default)s)")
    p.add_argument("--interactions", type=_int_at_least(1), metavar="N", help="the budget of every learner in "
                   "interactions (default: each learner's own: 100 for gradient, 25,000 for the RL learners, 5,000 "
                   "iterations of 5 people; dqn and ac round up to whole episodes)")
    p.add_argument("--noise", default=",".join(cmp["noise"]), help="comma-separated noise levels: free (noise-free "
                   "people) and default (10 %% on the boundaries, 5 %% flipped answers) (default: %(default)s)")
    p.add_argument("--truth", metavar="FILE", help="the people's hidden model, a model file (default: thesis-truth)")
    p.add_argument("--scenario", default=cmp["scenario"], metavar="NAME|FILE", help="(default: %(default)s)")
    p.add_argument("--out", default=cmp["out"], metavar="DIR", help="(default: %(default)s)")
    p.add_argument("--workers", type=_int_at_least(1), default=cmp["workers"], help="processes (default: "
                   "%(default)s)")
    p.add_argument("--cache-dir", metavar="DIR", help="reward cache folder (default: as `learn`)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--overwrite", action="store_true", help="start afresh: every run of an earlier comparison "
                       "in DIR is deleted")
    group.add_argument("--resume", action="store_true", help="complete an interrupted comparison in DIR: finished "
                       "runs are kept, interrupted ones resume from their checkpoints")
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    p.add_argument("--ray", metavar="ADDRESS", help="run the learners on a Ray cluster instead of local processes: "
                   "'local' (a Ray instance on this machine), 'auto' (the cluster this machine joined) or "
                   "'ray://HOST:10001'; needs pip install 'torchprox[ray]' (the cache is filled locally first)")
    p.set_defaults(func=_cmd_compare)


def _add_crowd(sub: Any) -> None:
    """Add ``torchprox crowd``."""
    from trainers.runs.crowd_episodes import run_crowd

    crowd: dict[str, Any] = _defaults(run_crowd)
    p = sub.add_parser("crowd", help="closed-loop episodes among walking people: each cost model on the same seeds",
                       description="Drive the robot through a scene whose people walk (social force), replanning on "
                       "each model's social map at the scene's rate, for EPISODES seeds per model; write "
                       "OUT/episodes.json (one record per episode), OUT/table.{md,csv} (mean, sd, median per model), "
                       "OUT/figures/ (one per episode) and, with --tensorboard, OUT/tb. docs/crowd.md explains "
                       "every measure.")
    p.add_argument("--scenario", default=crowd["scenario"], metavar="NAME|FILE", help="a built-in crowd scene "
                   "(crowd-crossing, crowd-corridor, crowd-group) or a scenario file (default: %(default)s)")
    p.add_argument("--models", default=",".join(crowd["models"]), help="comma-separated: none, ros-proxemic, a "
                   "preset or a model file (default: %(default)s)")
    p.add_argument("--episodes", type=_int_at_least(1), default=crowd["episodes"], help="episodes per model "
                   "(default: %(default)s)")
    p.add_argument("--seed", type=_int_at_least(0), default=crowd["seed"], help="the first episode's seed; episode "
                   "e has seed SEED + e for every model (default: %(default)s)")
    p.add_argument("--planner", choices=tuple(PLANNERS), default=crowd["planner"], help="(default: %(default)s)")
    p.add_argument("--out", default=crowd["out"], metavar="DIR", help="(default: %(default)s)")
    p.add_argument("--workers", type=_int_at_least(1), default=crowd["workers"], help="processes (default: "
                   "%(default)s)")
    p.add_argument("--no-figures", action="store_true", help="no figure per episode")
    p.add_argument("--tensorboard", action="store_true", help="write every episode's measures under OUT/tb")
    p.add_argument("--bag", action="store_true", help="write each episode as a ROS 2 bag (MCAP) under "
                   "OUT/bags/MODEL-seed-S: the social costmap, the robot's pose and path, the people (needs pip "
                   "install 'torchprox[bag]')")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--overwrite", action="store_true", help="replace an earlier run in DIR")
    group.add_argument("--resume", action="store_true", help="finish an interrupted run in DIR (same settings)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_cmd_crowd)


def _add_approach(sub: Any) -> None:
    """Add ``torchprox approach``."""
    from trainers.learners.base import ONLINE_LEARNERS
    from trainers.runs.approach_study import run_approach_study

    study: dict[str, Any] = _defaults(run_approach_study)
    p = sub.add_parser("approach", help="the approach study of thesis §5.2: learn each person's comfortable distance",
                       description="Simulate the approach study of thesis §5.2 (Figs. 5.11-5.15): the robot approaches "
                       "each participant, hears too_close, comfortable or too_far, updates its model of that "
                       "person and approaches again. Writes DIR/approach.json (last: a folder without it is an "
                       "incomplete study), DIR/NAME.png per participant, each learner's per-person model in "
                       "DIR/models/LEARNER/NAME.json, every approach as a feedback log in DIR/feedback.csv, and "
                       "each finished (learner, participant) run in DIR/partial/LEARNER/NAME.json, which --resume "
                       "keeps.")
    p.add_argument("--participants", metavar="FILE", help='JSON {"participants": [{"name", "gender", '
                   '"relationship", "B_p", "B_i"}, ...]} (default: the five built-in participants)')
    p.add_argument("--trainer", nargs="+", default=list(study["learners"]),
                   choices=list(ONLINE_LEARNERS),
                   help="one or more learners; the first fills approach.json's top-level distances "
                   "(default: %(default)s)")
    p.add_argument("--trials", type=_int_at_least(1), default=study["trials"], help="approaches per participant, "
                   "the first with the initial model (default: %(default)s)")
    p.add_argument("--seed", type=_int_at_least(0), default=study["seed"], help="seed of the q, r, dqn and ac "
                   "learners (default: %(default)s)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--overwrite", action="store_true", help="start afresh: an earlier study in DIR is deleted")
    group.add_argument("--resume", action="store_true", help="complete an interrupted study in DIR (same "
                       "participants, trials and seed): finished learner runs are kept")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_cmd_approach)


def _add_fit(sub: Any) -> None:
    """Add ``torchprox fit``."""
    from trainers.runs.fit import PARAMETERS, fit_log

    fit_defaults: dict[str, Any] = _defaults(fit_log)
    p = sub.add_parser("fit", help="learn a model from a feedback log alone (no simulation, no hidden model)",
                       description="Fit the robot's model to the answers (too_close, comfortable, too_far) of a "
                       "feedback log (docs/feedback_log.md), e.g. one that `torchprox survey` or a real robot "
                       "wrote: the maximum-likelihood fit of the answers, started from whichever explains them "
                       "best of the base model, a coarse grid search of the relationship means and the most "
                       "probable cell of their posterior. It "
                       "reads the log and the base model and nothing else. Writes DIR/model.{json,fll,fcl,onnx}, "
                       "DIR/memberships.png (base and fitted), DIR/posterior.json (each parameter's estimate and "
                       "90 % interval, and how to draw models from the posterior), TensorBoard events in DIR/tb "
                       "and DIR/summary.json (written last: a folder without it holds an incomplete fit).")
    p.add_argument("log", metavar="LOG", help="the feedback log (a CSV file with the columns of docs/feedback_log.md)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--parameters", choices=list(PARAMETERS), default=fit_defaults["parameters"],
                   help="what the fit may change: the three relationship means, or every parameter of the fuzzy "
                   "system (with a Gaussian prior on the start) (default: %(default)s)")
    p.add_argument("--base", metavar="MODEL", help="the starting model, a model .json file holding a SocialModel "
                   "(default: thesis-initial)")
    p.add_argument("--steps", type=_int_at_least(0), default=fit_defaults["steps"], metavar="N",
                   help="Adam steps of the fit; 0 keeps the start (default: %(default)s)")
    p.add_argument("--posterior-cells", type=_int_at_least(2), default=fit_defaults["posterior_cells"], metavar="N",
                   help="slices a side of the grid on which the means' posterior is computed: the posterior written "
                   "with --parameters means, and a start for either fit (at most 200; time grows as N^3) "
                   "(default: %(default)s)")
    p.add_argument("--upper-quantile", type=float, default=None, metavar="Q",
                   help="also write DIR/model_upper.{json,fll,fcl,onnx}: the model whose lateral spread is about the "
                   "posterior's Q quantile (e.g. 0.9), the wider space to plan with while unsure (`plan --model`, "
                   "`crowd --models`, `export`)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier fit's files in DIR (other files "
                   "there, such as a feedback.csv, are kept)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or phase lines on stderr")
    p.set_defaults(func=_cmd_fit)


def _add_survey(sub: Any) -> None:
    """Add ``torchprox survey``."""
    from trainers.runs.survey import DESIGNS, run_survey

    survey_defaults: dict[str, Any] = _defaults(run_survey)
    survey_docs = {"truth": "the people's hidden model: a model .json file holding a SocialModel (default: "
                   "thesis-truth)",
                   "noise": "sd of the log of each trial's factor on the people's boundaries (0.10: they vary by "
                   "about 10 %% from one approach to the next)",
                   "flip": "probability that an answer is replaced by a neighbouring one"}
    p = sub.add_parser("survey", help="simulate a data collection and write its feedback log",
                       description="Simulate a survey: draw N people from the documented population (gender 0 or 1, "
                       "relationship uniform on [0, 1], standing), approach each K times at stops 0.5-3.5 m away "
                       "within +-75 degrees of their heading, and record their answers (too_close, comfortable, "
                       "too_far) under their hidden model (thesis-truth or --truth FILE), with 10 % noise on their "
                       "boundaries and 5 % flipped answers unless --noise-free. Writes DIR/feedback.csv (a feedback "
                       "log, which `torchprox fit` reads) and DIR/survey.json (the settings and counts). The same "
                       "seed gives the same files.")
    p.add_argument("--people", type=_int_at_least(1), required=True, metavar="N", help="people drawn")
    p.add_argument("--trials", type=_int_at_least(1), required=True, metavar="K", help="approaches per person "
                   "(with --design informative, N x K approaches in all, to whom the design chooses)")
    p.add_argument("--design", choices=list(DESIGNS), default=survey_defaults["design"],
                   help="staircase: each person K times along a staircase on the distance, at one bearing 55-75 "
                   "degrees; informative: each approach to the person, bearing and distance whose answer is expected "
                   "to tell most about the relationship means, among stops predicted at most 5 %% likely to be "
                   "too close (default: %(default)s)")
    p.add_argument("--seed", type=_int_at_least(0), default=survey_defaults["seed"], metavar="S",
                   help="seeds the people drawn, the stops and the answers (default: %(default)s)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    _people_options(p, survey_docs, survey_defaults)
    p.add_argument("--overwrite", action="store_true", help="replace an earlier survey.json and feedback.csv in DIR")
    p.set_defaults(func=_cmd_survey)


def _add_export(sub: Any) -> None:
    """Add ``torchprox export``."""
    p = sub.add_parser("export", help="export a model for robots: json, fll, fcl, onnx or ros",
                       description="Export MODEL (a model .json file or a preset name) to DIR/STEM.FORMAT. "
                       "--format ros writes what a ROS 2 stack loads without torchprox: map_server maps of the "
                       "scenario's social costs and obstacles (STEM_costmap.yaml + .pgm) and of the obstacles alone "
                       "(STEM_map.yaml + .pgm) in costmap_2d values, the ONNX model (STEM.onnx), a ROS 2 node that "
                       "runs it on detected people (STEM_social_map_node.py) and a Nav2 parameter file that "
                       "stacks them (STEM_nav2.yaml); docs/deploy.md. No file is replaced without --overwrite.")
    p.add_argument("model", metavar="MODEL", help="model file (.json) or preset (thesis-initial, thesis-truth)")
    p.add_argument("--format", required=True, choices=["json", "fll", "fcl", "onnx", "ros"], help="what to write")
    p.add_argument("--scenario", metavar="NAME|FILE", help="the scenario of the ros map (default: learning, "
                   "the default learning scenario)")
    p.add_argument("--map-dir", metavar="DIR", help="--format ros: the folder the files will be in on the robot; "
                   "the Nav2 parameter file names them under it (default: bare file names, resolved from the "
                   "folder Nav2 is launched in; docs/deploy.md)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace files an earlier export wrote in DIR")
    p.set_defaults(func=_cmd_export)


def _sigterm(signum, _frame):
    raise KeyboardInterrupt(signum)


def _people_options(p: argparse.ArgumentParser, docs: dict[str, str], defaults: dict[str, Any]) -> None:
    """``--truth``, ``--noise``, ``--flip`` and ``--noise-free``: the simulated people."""
    p.add_argument("--truth", metavar="FILE", help="the simulated people's hidden model, a model file (.json) "
                   "(default: the thesis' true model, thesis-truth); only the oracle learner reads it")
    p.add_argument("--noise", type=_number_in(0.0, 1.0), default=defaults["noise"], metavar="SD",
                   help="how much each person's comfort boundaries vary from one approach to the next: the sd of "
                   "the log of a factor drawn per approach (default: %(default)s, about 10 %%)")
    p.add_argument("--flip", type=_number_in(0.0, 0.5), default=defaults["flip"], metavar="P",
                   help="the probability that a person gives a neighbouring answer instead of their own "
                   "(default: %(default)s)")
    p.add_argument("--noise-free", action="store_true", help="people answer without noise (--noise 0 --flip 0)")


def _number_in(lo: float, hi: float):
    """An argparse type: a finite real in [lo, hi]."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number in [{lo:g}, {hi:g}], got {text!r}") from None
        if not (lo <= v <= hi):
            raise argparse.ArgumentTypeError(f"must be a number in [{lo:g}, {hi:g}], got {text!r}")
        return v

    return parse


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``torchprox`` console script.

    Exit status: 0 on success, 1 when ``plan`` found no path, 2 on an error (one line naming
    it), 128 + the signal's number when SIGINT (130) or SIGTERM (143) stopped the command (one
    line saying what was kept and how to go on)."""
    import signal
    import threading

    args = build_parser().parse_args(argv)
    from torchprox.errors import Interrupted, TorchproxError

    old = None
    if threading.current_thread() is threading.main_thread():  # SIGTERM stops as Ctrl-C does
        old = signal.signal(signal.SIGTERM, _sigterm)
    try:
        return args.func(args)
    except Interrupted as exc:
        print(f"torchprox: interrupted: {exc}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt as exc:
        signum = exc.args[0] if exc.args and isinstance(exc.args[0], int) else signal.SIGINT
        print(f"torchprox: interrupted by {signal.Signals(signum).name}; every file written so far is whole "
              "(written atomically)", file=sys.stderr)
        return 128 + signum
    except (TorchproxError, ValueError, OSError) as exc:
        print(f"torchprox: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


if __name__ == "__main__":
    sys.exit(main())
