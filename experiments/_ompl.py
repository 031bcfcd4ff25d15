"""OMPL's T-RRT on a torchprox cost map, for comparison with :func:`torchprox.planning.trrt.plan_trrt`.

    from _ompl import ompl_unavailable, run_ompl_trrt     # with experiments/ on sys.path
    .venv/bin/python experiments/_ompl.py                 # smoke demo

:func:`run_ompl_trrt` runs ``ompl::geometric::TRRT`` (OMPL 1.5.2, Debian's ``libompl-dev``) through
the C++ driver ``experiments/ompl_trrt.cpp``, compiled on first use (``g++ -O2 -std=c++17``, OMPL's
pkg-config flags, or ``-I/usr/include/ompl-1.5 -I/usr/include/eigen3 -lompl``) into
``build/ompl_trrt`` (git-ignored) and recompiled whenever the ``.cpp`` is newer. All runs of one
call plan in one driver process, sequentially, on the same map; the map goes over as raw
little-endian float64 in a temporary directory, the results come back as JSON lines.

What is the same as torchprox's T-RRT
    The configuration space is the floor position ``(x, y)`` in metres, bounded by the grid's
    extent. A point costs its cell's cost (cell ``row = floor((y - y0) / res)``,
    ``col = floor((x - x0) / res)``); a state is valid when inside the grid and its cell's cost is
    finite. An edge is checked exactly on the grid by a custom ``ob::MotionValidator``, as
    ``torchprox.planning.trrt.Segments.max_cost`` (the same arithmetic, in the same order): both
    end cells and the cell of the midpoint between each pair of consecutive grid-line crossings
    must be inside the grid and finite. The step is ``range_m`` (``delta_T``), the goal is the goal
    state with a tolerance of ``range_m``, and, as in torchprox, the returned path ends at the goal
    itself: OMPL stops at the first tree node within the tolerance, and the driver appends the goal
    when the straight edge there is allowed (``goal_appended`` says whether it did).

How OMPL 1.5's T-RRT differs (read in ``TRRT.h`` 1.5.2 and OMPL's ``TRRT.cpp`` of the same
generation, whose members ``bestCost_``/``worstCost_``/``opt_`` the header has; then confirmed on
the installed ``libompl.so`` 1.5.2 with a probe subclass: the defaults below, the accept rule with
no random draw, the ``e^0.1`` rise, the division by ``exp(dCost / (0.1 costRange))``, the
threshold test on ``dCost``, and that ``solve()`` calls ``motionCost`` once per transition test)
    * It is the self-tuning variant of Devaurs, Siméon & Cortés (ICRA 2013), not the thesis' (Jaillet
      et al. 2010) Algorithm 2: there is no ``nFail_max`` and no random draw. The new edge's
      ``dCost = opt->motionCost(q_near, q_new)`` is accepted outright when ``< 1e-4``, otherwise
      iff ``exp(-dCost / T) > 0.5`` (i.e. ``dCost < T ln 2``); an acceptance divides ``T`` by
      ``exp(dCost / (0.1 * costRange))``, ``costRange`` being the spread of the *state* costs in
      the tree so far (its internal cost normalisation, unlike torchprox's raw ``T`` in cost
      units); every refusal multiplies ``T`` by ``exp(temp_change_factor)``. There is no
      temperature floor. In effect ``T`` collapses after the first uphill acceptances once the
      tree's cost spread exceeds ``1e-4`` (a step up of ``0.1 * costRange`` divides ``T`` by
      ``e``), so OMPL's tree hugs the lowest costs it can reach: on an open 10 m map with one
      person on the straight line, its paths kept below cost 0.001 whatever ``c_max`` was.
    * The transition test sees ``motionCost``, not ``stateCost``. The driver's objective is OMPL's
      own ``MechanicalWorkOptimizationObjective`` (OMPL's default for TRRT) with ``stateCost`` the
      cell cost: ``motionCost = max(0, c_j - c_i) + 1e-5 * |q_j - q_i|``, so downhill and flat
      moves always pass and an uphill move is tested on the raw difference, as in the thesis.
    * OMPL's ``setCostThreshold`` (its "c_max") bounds that *motion* cost (refused when
      ``motionCost >= c_max``), i.e. the uphill rise of one step, not the cost of a state. With
      ``c_max_on_states=True`` (the default) the objective also gives an infinite motion cost
      (always refused) to an edge whose end cell costs more than ``max_cost`` or that crosses a
      cell costing more than ``max(max_cost, c_i)``: torchprox's rule (decision 11).
      ``setCostThreshold(max_cost)`` is applied as well, which on maps in [0, 1] almost never
      binds (a rise of ``max_cost`` within one step). ``c_max_on_states=False`` is pure OMPL.
    * Refinement control ("minimum expansion control") counts a node as refinement when its
      distance to ``q_near`` is at most ``frontier_threshold`` (OMPL default: 1 % of the space's
      diagonal, 0.14 m on a 10 m square), not when it is below ``delta_T`` as in torchprox; the
      ratio ``frontier_node_ratio`` (default 0.1) plays ``rho_T``'s part.
    * OMPL's defaults for the parameters this module sets unless told: ``init_temperature``
      100, ``temp_change_factor`` 0.1 (the factor is ``e^0.1``), ``goal_bias`` 0.05, ``range``
      (0 = self-configured: 0.2 * 0.175 of the space's diagonal), cost threshold ``inf``.
    * Nearest neighbours come from OMPL's default structure (GNAT), not brute force.

Timings
    ``seconds`` is the wall time of ``SimpleSetup::solve()`` alone (``steady_clock`` in C++; the
    setup, the map loading and the process start are outside it); ``simplify_seconds`` that of the
    simplification. A run that does not reach the goal runs until ``time_limit_s``.

Simplification (``simplify=True``)
    OMPL's ``PathSimplifier`` with the objective ``J = L + w * integral c ds`` of torchprox
    (``Segments.objective``'s midpoint rule, ``w = cost_weight``), in torchprox's three passes:
    ``shortcutPath`` (``shortcut_steps`` attempts), ``perturbPath`` (``perturb_steps`` attempts of
    ``perturb_step_m``, default ``range_m / 2``), ``shortcutPath`` again. Both only keep a change
    that lowers the objective; with ``c_max_on_states`` a segment through a cell costing more than
    ``max(max_cost, its ends)`` costs ``inf``, so none is created.

Determinism
    The driver calls ``ompl::RNG::setSeed(seed + 1)`` (OMPL refuses 0) before anything creates an
    RNG and builds a fresh planner and problem per run, each creating its RNGs in the same order,
    so a call's sequence of runs is repeatable for a seed, except that a run stopped by
    ``time_limit_s`` stops at a time-dependent iteration.
"""

from __future__ import annotations

import glob
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["driver_path", "ompl_unavailable", "run_ompl_trrt"]

_HERE = Path(__file__).resolve().parent
_REPO = _HERE.parent
_SOURCE = _HERE / "ompl_trrt.cpp"
_BINARY = _REPO / "build" / "ompl_trrt"
_FALLBACK_CFLAGS = ["-I/usr/include/ompl-1.5", "-I/usr/include/eigen3"]
_FALLBACK_LIBS = ["-lompl"]
_HEADER = "/usr/include/ompl-1.5/ompl/geometric/planners/rrt/TRRT.h"
_INSTALL_HINT = "libompl-dev not installed (apt-get install libompl-dev)"
_COMPILE_TIMEOUT_S = 600.0

#: Simplification defaults: torchprox's TRRTConfig.smoothing_iterations / perturb_iterations and
#: DEFAULT_COST_WEIGHT (torchprox.planning.objective; 4.0, copied so that this module imports
#: without torchprox).
SHORTCUT_STEPS = 200
PERTURB_STEPS = 1500
COST_WEIGHT = 4.0


class _Unavailable(Exception):
    """OMPL or the compiler is missing, or the driver does not compile (one-line reason)."""


def _pkg_config_flags() -> list[str] | None:
    """``g++`` flags from ``pkg-config ompl``, cleaned up, or None when pkg-config has no OMPL.

    Debian's ``ompl.pc`` (1.5.2) carries ``-std=c++14`` (we compile as C++17), a bogus
    ``-L_link_dirs-NOTFOUND`` and absolute paths to unversioned Boost ``.so`` files that exist only
    with the Boost ``-dev`` packages; those are dropped (``libompl.so`` links Boost itself)."""
    if shutil.which("pkg-config") is None:
        return None
    try:
        cflags = subprocess.run(["pkg-config", "--cflags", "ompl"], capture_output=True, text=True, timeout=30,
                                check=False)
        libs = subprocess.run(["pkg-config", "--libs", "ompl"], capture_output=True, text=True, timeout=30,
                              check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    if cflags.returncode != 0 or libs.returncode != 0:
        return None
    keep = [f for f in cflags.stdout.split() if not f.startswith("-std=")]
    for f in libs.stdout.split():
        if f.startswith("-L") and "NOTFOUND" in f:
            continue
        if f.startswith("/") and not os.path.exists(f):
            continue
        keep.append(f)
    return keep


def _have_libompl() -> bool:
    pats = ["/usr/lib/x86_64-linux-gnu/libompl.so", "/usr/lib/*/libompl.so", "/usr/lib/libompl.so",
            "/usr/local/lib/libompl.so", "/usr/local/lib/*/libompl.so"]
    return any(glob.glob(p) for p in pats)


def _first_error(stderr: str) -> str:
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    for ln in lines:
        if "error" in ln.lower():
            return ln
    return lines[0] if lines else "(no compiler output)"


def _compile() -> Path:
    """Path of an up-to-date driver binary, compiling it if missing or older than the ``.cpp``.

    Raises:
        _Unavailable: g++ or OMPL is missing, or no set of flags compiles the driver.
    """
    if not _SOURCE.is_file():
        raise _Unavailable(f"driver source missing: {_SOURCE}")
    if _BINARY.is_file() and _BINARY.stat().st_mtime >= _SOURCE.stat().st_mtime and os.access(_BINARY, os.X_OK):
        return _BINARY
    gxx = shutil.which("g++")
    if gxx is None:
        raise _Unavailable("g++ not found")
    candidates = []
    pc = _pkg_config_flags()
    if pc is not None:
        candidates.append(pc)
    if os.path.isfile(_HEADER) and _have_libompl():
        candidates.append(_FALLBACK_CFLAGS + _FALLBACK_LIBS)
    if not candidates:
        raise _Unavailable(_INSTALL_HINT)
    _BINARY.parent.mkdir(parents=True, exist_ok=True)
    errors = []
    for flags in dict.fromkeys(tuple(c) for c in candidates):  # distinct, in order
        fd, tmp = tempfile.mkstemp(prefix=".ompl_trrt.", suffix=".tmp", dir=_BINARY.parent)
        os.close(fd)
        cflags = [f for f in flags if not f.startswith(("-l", "-L")) and not f.endswith((".so", ".a"))]
        libs = [f for f in flags if f not in cflags]
        cmd = [gxx, "-O2", *cflags, "-std=c++17", str(_SOURCE), "-o", tmp, *libs]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=_COMPILE_TIMEOUT_S, check=False)
            if proc.returncode == 0:
                os.chmod(tmp, 0o755)
                os.replace(tmp, _BINARY)
                return _BINARY
            errors.append(_first_error(proc.stderr))
        except subprocess.TimeoutExpired:
            errors.append(f"g++ timed out after {_COMPILE_TIMEOUT_S:.0f} s")
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    raise _Unavailable(f"g++ could not build {_SOURCE.name}: {errors[-1]}")


def driver_path() -> Path:
    """The compiled driver (``build/ompl_trrt``), compiling it if needed.

    Raises:
        RuntimeError: OMPL is unavailable (the message is :func:`ompl_unavailable`'s reason).
    """
    try:
        return _compile()
    except _Unavailable as e:
        raise RuntimeError(f"OMPL T-RRT unavailable: {e}") from None


def ompl_unavailable() -> str | None:
    """None when g++ and OMPL are present and the driver compiles (compiling it now if needed);
    otherwise a one-line reason, e.g. ``"g++ not found"``. Never raises for these cases."""
    try:
        _compile()
    except _Unavailable as e:
        return str(e)
    except OSError as e:  # e.g. build/ not writable
        return f"cannot build the OMPL driver: {e}"
    return None


def _finite(name: str, v, *, low: float | None = None, strict: bool = True, allow_inf: bool = False) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {v!r}") from None
    if math.isnan(f) or (math.isinf(f) and not allow_inf):
        raise ValueError(f"{name} must be finite, got {v!r}")
    if low is not None and (f <= low if strict else f < low):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {low}, got {v!r}")
    return f


def _cell_cost(cost: np.ndarray, grid, name: str, point) -> tuple[float, float, float]:
    try:
        x, y = (float(v) for v in point)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be two numbers (x, y) in metres, got {point!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name} must be finite, got {point!r}")
    x0, y0 = (float(v) for v in grid.origin)
    res = float(grid.resolution)
    h, w = cost.shape
    col, row = math.floor((x - x0) / res), math.floor((y - y0) / res)
    if not (0 <= row < h and 0 <= col < w):
        raise ValueError(f"{name} ({x}, {y}) is outside the grid, x in [{x0}, {x0 + w * res}), "
                         f"y in [{y0}, {y0 + h * res}) m")
    c = float(cost[row, col])
    if not math.isfinite(c):
        raise ValueError(f"{name} ({x}, {y}) lies in a lethal cell (infinite cost)")
    return x, y, c


def _fmt(v) -> str:
    return "default" if v is None else repr(float(v))


def run_ompl_trrt(cost: np.ndarray, grid, start, goal, *, n_runs: int, seed: int = 0, range_m: float = 0.25,
                  goal_bias: float = 0.1, max_cost: float = 0.95, init_temperature: float | None = None,
                  temp_change_factor: float | None = None, time_limit_s: float = 10.0, simplify: bool = False,
                  c_max_on_states: bool = True, frontier_threshold: float | None = None,
                  frontier_node_ratio: float | None = None, shortcut_steps: int = SHORTCUT_STEPS,
                  perturb_steps: int = PERTURB_STEPS, perturb_step_m: float | None = None,
                  cost_weight: float = COST_WEIGHT) -> list[dict]:
    """Plan ``n_runs`` times from ``start`` to ``goal`` with OMPL's T-RRT (module docstring).

    Args:
        cost: (H, W) float cost map (cost units, ``inf`` in lethal cells, >= 0, no NaN), rows
            along y.
        grid: a :class:`torchprox.costmap.Grid` (``origin`` (x0, y0) m of cell [0, 0]'s lower-left
            corner, ``shape`` (H, W), ``resolution`` m); ``shape`` must match ``cost``.
        start, goal: (x, y) metres, inside the grid and not lethal; the goal must cost at most
            ``max_cost`` when ``c_max_on_states`` (no node there could pass the transition test).
        n_runs: number of plans (int >= 0), run one after the other in one process.
        seed: OMPL's RNG seed for the whole sequence of runs (int in [0, 2**32 - 2]).
        range_m: T-RRT's step ``setRange`` (m, > 0), also the goal tolerance.
        goal_bias: probability in [0, 1] of sampling the goal (``setGoalBias``).
        max_cost: ``setCostThreshold`` (and torchprox's state ``c_max`` when ``c_max_on_states``);
            > 0, ``inf`` allowed.
        init_temperature: ``setInitTemperature`` (> 0); None keeps OMPL's default (100).
        temp_change_factor: ``setTempChangeFactor`` (> 0; T is multiplied by ``e^factor`` on each
            refusal); None keeps OMPL's default (0.1).
        time_limit_s: ``solve()``'s time limit per run, seconds (> 0).
        simplify: run PathSimplifier (shortcut, perturb, shortcut) on each solution.
        c_max_on_states: also refuse edges into cells above ``max_cost`` (torchprox's rule; module
            docstring). False: OMPL's threshold on the motion cost only.
        frontier_threshold, frontier_node_ratio: T-RRT's refinement control (m; ratio in [0, 1]);
            None keeps OMPL's defaults (1 % of the diagonal; 0.1).
        shortcut_steps, perturb_steps: attempts per shortcut pass / in the perturbation pass
            (ints >= 0; 0 skips the pass).
        perturb_step_m: perturbation step (m, > 0); None: ``range_m / 2``.
        cost_weight: ``w`` of the simplifier's objective ``L + w * integral c ds`` (>= 0).

    Returns:
        One dict per run, in order: ``success`` (bool, an exact solution was found), ``seconds``
        (float, ``solve()`` wall time), ``simplify_seconds`` (float, 0.0 without ``simplify``),
        ``path`` ((P, 2) float64 metres from start to goal; (0, 2) on failure), ``states`` (int,
        tree vertices from ``PlannerData``) and ``goal_appended`` (bool, the goal was appended to
        OMPL's path, which ended within ``range_m`` of it).

    Raises:
        ValueError: a bad argument (the message names it).
        RuntimeError: OMPL unavailable, or the driver failed (with its stderr).
    """
    c = np.asarray(cost, dtype=np.float64)
    if c.ndim != 2:
        raise ValueError(f"cost must be a 2-D (H, W) array, got shape {c.shape}")
    if tuple(int(n) for n in grid.shape) != c.shape:
        raise ValueError(f"cost has shape {c.shape} but grid.shape is {tuple(grid.shape)}")
    if np.isnan(c).any() or (c < 0).any():
        raise ValueError("cost must be >= 0 or inf, without NaN")
    res = _finite("grid.resolution", grid.resolution, low=0.0)
    x0 = _finite("grid.origin[0]", grid.origin[0])
    y0 = _finite("grid.origin[1]", grid.origin[1])
    if isinstance(n_runs, bool) or not isinstance(n_runs, (int, np.integer)) or n_runs < 0:
        raise ValueError(f"n_runs must be an int >= 0, got {n_runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= 2**32 - 2:
        raise ValueError(f"seed must be an int in [0, 2**32 - 2], got {seed!r}")
    range_m = _finite("range_m", range_m, low=0.0)
    goal_bias = _finite("goal_bias", goal_bias, low=0.0, strict=False)
    if goal_bias > 1.0:
        raise ValueError(f"goal_bias must be in [0, 1], got {goal_bias!r}")
    max_cost = _finite("max_cost", max_cost, low=0.0, allow_inf=True)
    if init_temperature is not None:
        init_temperature = _finite("init_temperature", init_temperature, low=0.0)
    if temp_change_factor is not None:
        temp_change_factor = _finite("temp_change_factor", temp_change_factor, low=0.0)
    if frontier_threshold is not None:
        frontier_threshold = _finite("frontier_threshold", frontier_threshold, low=0.0)
    if frontier_node_ratio is not None:
        frontier_node_ratio = _finite("frontier_node_ratio", frontier_node_ratio, low=0.0, strict=False)
    time_limit_s = _finite("time_limit_s", time_limit_s, low=0.0)
    for name, v in (("shortcut_steps", shortcut_steps), ("perturb_steps", perturb_steps)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be an int >= 0, got {v!r}")
    perturb_step_m = range_m / 2.0 if perturb_step_m is None else _finite("perturb_step_m", perturb_step_m, low=0.0)
    cost_weight = _finite("cost_weight", cost_weight, low=0.0, strict=False)
    sx, sy, _ = _cell_cost(c, grid, "start", start)
    gx, gy, c_goal = _cell_cost(c, grid, "goal", goal)
    if c_max_on_states and c_goal > max_cost:
        raise ValueError(f"goal ({gx}, {gy}) costs {c_goal:.6g} > max_cost ({max_cost!r}): no node there "
                         f"passes the transition test (c_max_on_states=True)")
    if n_runs == 0:
        return []

    binary = driver_path()
    h, w = c.shape
    problem = {
        "rows": h, "cols": w, "x0": repr(x0), "y0": repr(y0), "resolution": repr(res),
        "sx": repr(sx), "sy": repr(sy), "gx": repr(gx), "gy": repr(gy),
        "n_runs": int(n_runs), "seed": int(seed), "range": repr(range_m), "goal_bias": repr(goal_bias),
        "max_cost": repr(max_cost), "c_max_on_states": int(bool(c_max_on_states)),
        "init_temperature": _fmt(init_temperature), "temp_change_factor": _fmt(temp_change_factor),
        "frontier_threshold": _fmt(frontier_threshold), "frontier_node_ratio": _fmt(frontier_node_ratio),
        "time_limit": repr(time_limit_s), "simplify": int(bool(simplify)),
        "shortcut_steps": int(shortcut_steps), "perturb_steps": int(perturb_steps),
        "perturb_step": repr(perturb_step_m), "cost_weight": repr(cost_weight),
    }
    # Every run may use its whole time limit; simplification and start-up get generous slack.
    timeout = 60.0 + n_runs * (time_limit_s + 30.0)
    with tempfile.TemporaryDirectory(prefix="ompl_trrt_") as tmp:
        d = Path(tmp)
        (d / "problem.txt").write_text("".join(f"{k} {v}\n" for k, v in problem.items()))
        np.ascontiguousarray(c, dtype="<f8").tofile(d / "cost.f64")
        try:
            proc = subprocess.run([str(binary), str(d)], capture_output=True, text=True, timeout=timeout,
                                  check=False)
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"ompl_trrt did not finish within {timeout:.0f} s ({n_runs} runs of at most "
                               f"{time_limit_s} s)") from None
        if proc.returncode != 0:
            raise RuntimeError(f"ompl_trrt exited with status {proc.returncode}: "
                               f"{proc.stderr.strip() or '(no stderr)'}")
        lines = (d / "results.jsonl").read_text().splitlines()
    if len(lines) != n_runs:
        raise RuntimeError(f"ompl_trrt wrote {len(lines)} results for {n_runs} runs; stderr: {proc.stderr.strip()}")
    out = []
    for line in lines:
        r = json.loads(line)
        path = np.asarray(r["path"], dtype=np.float64).reshape(-1, 2)
        out.append({
            "success": bool(r["success"]),
            "seconds": float(r["seconds"]),
            "simplify_seconds": float(r["simplify_seconds"]),
            "path": path if r["success"] else np.zeros((0, 2)),
            "states": None if r["states"] is None else int(r["states"]),
            "goal_appended": bool(r["goal_appended"]),
        })
    return out


def _demo() -> None:
    """10 m x 10 m at 0.1 m: one person-like Gaussian (peak 1 at (5, 5), sigma 0.8 m) and a lethal
    wall at x in [6.5, 6.7) m with a gap for y in [4, 6) m; (1, 1) -> (9, 9), 5 runs."""
    import itertools
    import statistics

    sys.path.insert(0, str(_REPO))
    from torchprox.costmap import Grid
    from torchprox.planning.objective import DEFAULT_COST_WEIGHT, objective, path_length
    from torchprox.planning.trrt import Segments

    assert DEFAULT_COST_WEIGHT == COST_WEIGHT, "COST_WEIGHT is out of step with torchprox"
    reason = ompl_unavailable()
    if reason is not None:
        print(f"OMPL T-RRT unavailable: {reason}")
        return
    grid = Grid.from_size((0.0, 0.0), (10.0, 10.0), 0.1)
    h, w = grid.shape
    xs = grid.origin[0] + (np.arange(w) + 0.5) * grid.resolution
    ys = grid.origin[1] + (np.arange(h) + 0.5) * grid.resolution
    X, Y = np.meshgrid(xs, ys)
    cost = np.exp(-((X - 5.0) ** 2 + (Y - 5.0) ** 2) / (2 * 0.8**2))
    cost[(X >= 6.5) & (X < 6.7) & ~((Y >= 4.0) & (Y < 6.0))] = np.inf
    start, goal, n = (1.0, 1.0), (9.0, 9.0), 5
    seg = Segments(cost, grid)

    for simplify in (False, True):
        runs = run_ompl_trrt(cost, grid, start, goal, n_runs=n, seed=0, simplify=simplify)
        again = run_ompl_trrt(cost, grid, start, goal, n_runs=n, seed=0, simplify=simplify)
        same = all(a["success"] == b["success"] and np.array_equal(a["path"], b["path"])
                   for a, b in zip(runs, again, strict=True))
        ok = [r for r in runs if r["success"]]
        for r in ok:
            p = r["path"]
            assert np.array_equal(p[0], start), "path must start at the start"
            assert np.array_equal(p[-1], goal) or not r["goal_appended"]
            worst = [seg.max_cost(a, b) for a, b in itertools.pairwise(p)]
            assert all(math.isfinite(v) for v in worst), "a segment fails torchprox's exact check"
            r["worst"] = max(worst)
        solve_ms = statistics.median(r["seconds"] for r in runs) * 1e3
        simplify_ms = statistics.median(r["simplify_seconds"] for r in ok) * 1e3 if simplify else None
        print(f"simplify={simplify}: success {len(ok)}/{n}, median solve {solve_ms:.2f} ms"
              + (f", median simplify {simplify_ms:.2f} ms" if simplify else "")
              + f", deterministic for seed 0: {same}")
        for i, r in enumerate(runs):
            if r["success"]:
                j = objective(r["path"], cost, grid, COST_WEIGHT)
                print(f"  run {i}: length {path_length(r['path']):6.3f} m, J {j:6.3f}, "
                      f"{len(r['path']):3d} waypoints, {r['states']:5d} tree states, max cell cost {r['worst']:.3f}, "
                      f"goal appended {r['goal_appended']}, all segments pass Segments.max_cost")
            else:
                print(f"  run {i}: failed ({r['states']} tree states)")


if __name__ == "__main__":
    _demo()
