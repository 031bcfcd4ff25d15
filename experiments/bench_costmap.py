"""Social cost-map cell-person evaluations per second (CPU) beside a bare ``torch.exp`` over the
same number of elements.

What it measures: one call of ``torchprox.social_cost_map(model, people, robot, grid)``, on
both routes (the default eager tiles, and ``compiled=True``: the grid-separable kernel fused by
``torch.compile``), for the ``thesis-initial`` :class:`torchprox.SocialModel`, N = 20 seeded people in a 20 m x 20 m
room and a 0.02 m grid (1000 x 1000 cells), counted as H*W*N cell-person evaluations per call.
The floor is ``torch.exp(x)`` on a pre-allocated random float32 tensor of H*W*N elements, its
output allocated by the call as usual: every cell-person pair of the cost (eq. 3.2) needs at
least one exp, so the library cannot beat this by much. Both run under
``torch.inference_mode()`` with ``torch.set_num_threads(2)`` (the 2-core machine this was written
for); each is warmed up once at the timed size, then timed ``--repeats`` times with
``time.perf_counter``; best (min) and median are reported.

Target: the cost map within 3x of the bare exp floor (library time / exp time <= 3, best times);
judged on the compiled route, the one to use for large maps, with the eager route beside it.

Run from the repository root:

    .venv/bin/python experiments/bench_costmap.py            # full run (~5 s on 2 quiet cores)
    .venv/bin/python experiments/bench_costmap.py --quick    # 0.04 m grid, fewer repeats
    .venv/bin/python experiments/bench_costmap.py --shared   # beside another PyTorch process (~2 min)

``--shared``: a robot's computer runs other processes. For 20, 100 and 1,000 people on a 400 x
400 grid (0.05 m over 20 m), each map is timed in a fresh process of its own, alone and then
beside a *neighbour* that this script starts: another PyTorch process multiplying 256 x 256
matrices on two threads without pause (many small parallel regions, as a typical PyTorch job
has). Both runs are made with OpenMP's default wait policy and with ``OMP_WAIT_POLICY=PASSIVE``
(the ``torchprox`` command sets it before torch loads), two torch threads each. Target: beside the
neighbour at most 2x the time alone.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time

import torch
from _timing import timed  # experiments/_timing.py (scripts run from anywhere: sys.path[0] is this folder)

import torchprox as tp

THREADS = 2
TARGET_RATIO = 3.0
ROOM = 20.0  # m


def make_people(n: int, g: torch.Generator) -> torch.Tensor:
    """(n, 7) float32: x, y in the room, velocity of speed 0..1.5 m/s, heading, gender, relationship."""
    pos = torch.rand(n, 2, generator=g) * ROOM
    speed = torch.rand(n, generator=g) * 1.5
    course = torch.rand(n, generator=g) * 2 * math.pi - math.pi
    heading = torch.rand(n, generator=g) * 2 * math.pi - math.pi
    gender = torch.rand(n, generator=g)
    relationship = torch.rand(n, generator=g)
    cols = [pos[:, 0], pos[:, 1], speed * torch.cos(course), speed * torch.sin(course), heading, gender, relationship]
    return torch.stack(cols, -1).to(torch.float32)


#: The neighbour of ``--shared``: another PyTorch job computing on two threads of its own.
NEIGHBOUR = ("import torch\ntorch.set_num_threads(2)\na = torch.randn(256, 256)\n"
             "while True:\n    b = a @ a\n    a = torch.tanh(b * 1e-2)\n")
SHARED_PEOPLE = (20, 100, 1000)
SHARED_TARGET = 2.0


def _child(n: int, res: float, repeats: int) -> None:
    """Time one cost map size (``--child``) and print ``{"best": s, "median": s}`` as JSON."""
    torch.set_num_threads(THREADS)
    model = tp.SocialModel.from_preset("thesis-initial")
    people = make_people(n, torch.Generator().manual_seed(0))
    grid = tp.Grid.from_size((0.0, 0.0), (ROOM, ROOM), res)
    with torch.inference_mode():
        times, _ = timed(lambda: tp.social_cost_map(model, people, torch.tensor([1.0, 1.0]), grid), repeats)
    print(json.dumps({"best": min(times), "median": statistics.median(times)}))


def _time_in_child(n: int, policy: str | None, repeats: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "OMP_NUM_THREADS")}
    if policy is not None:
        env["OMP_WAIT_POLICY"] = policy
    out = subprocess.run([sys.executable, __file__, "--child", str(n), "--resolution", "0.05", "--repeats",
                          str(repeats)], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def shared(repeats: int) -> None:
    """``--shared`` (module docstring): each size alone and beside the neighbour, both wait policies."""
    print("social cost map on a shared machine: alone, and beside another PyTorch process on its own two threads")
    print(f"torch {torch.__version__}, os.cpu_count() = {os.cpu_count()}, {THREADS} torch threads per map process; "
          f"400 x 400 cells; best of {repeats}; load average at start "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    head = f"{'people':>7} {'OMP_WAIT_POLICY':>16} {'alone ms':>10} {'beside ms':>10} {'ratio':>7}"
    print(head)
    print("-" * len(head))
    worst = {}
    for policy in (None, "PASSIVE"):
        for n in SHARED_PEOPLE:
            alone = _time_in_child(n, policy, repeats)
            neighbour = subprocess.Popen([sys.executable, "-c", NEIGHBOUR], stdout=subprocess.DEVNULL,
                                         env={k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"})
            try:
                time.sleep(1.0)  # let it start computing
                beside = _time_in_child(n, policy, repeats)
            finally:
                neighbour.kill()
                neighbour.wait()
            ratio = beside["best"] / alone["best"]
            worst[policy] = max(worst.get(policy, 0.0), ratio)
            print(f"{n:>7} {policy or '(default)':>16} {alone['best'] * 1e3:>10.1f} {beside['best'] * 1e3:>10.1f} "
                  f"{ratio:>6.2f}x", flush=True)
    for policy, r in worst.items():
        print(f"{policy or 'default policy'}: worst ratio {r:.2f}x -> "
              f"{'PASS' if r <= SHARED_TARGET else 'FAIL'} (target {SHARED_TARGET:g}x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", action="store_true", help="alone and beside another PyTorch process (docstring)")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="0.04 m grid (500 x 500) and 3 repeats (a few seconds)")
    ap.add_argument("--resolution", type=float, default=None, help="cell side in m (default 0.02; quick 0.04)")
    ap.add_argument("--people", type=int, default=20, help="number of people N (default 20)")
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats (default 7; quick 3)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    res = args.resolution or (0.04 if args.quick else 0.02)
    repeats = args.repeats or (3 if args.quick else 7)
    if args.child is not None:
        return _child(args.child, res, repeats)
    if args.shared:
        return shared(args.repeats or 3)
    n = args.people

    torch.set_num_threads(THREADS)
    g = torch.Generator().manual_seed(args.seed)
    model = tp.SocialModel.from_preset("thesis-initial")
    people = make_people(n, g)
    robot = torch.tensor([1.0, 1.0])
    grid = tp.Grid.from_size((0.0, 0.0), (ROOM, ROOM), res)
    h, w = grid.shape
    elements = h * w * n

    print("social cost map vs bare torch.exp floor (CPU), thesis-initial SocialModel")
    print(f"torch {torch.__version__}, torch.set_num_threads({THREADS}) -> get_num_threads() = "
          f"{torch.get_num_threads()}, os.cpu_count() = {os.cpu_count()}, {platform.machine()}, "
          f"python {platform.python_version()}")
    print(f"load average (1/5/15 min) at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())} "
          "(other processes on the machine make the timings noisy; best-of-N is the figure to trust)")
    print(f"mode: {'quick' if args.quick else 'full'}; seed {args.seed}; {n} people in a {ROOM:g} m x {ROOM:g} m room, "
          f"robot at (1, 1) m; grid {h} x {w} cells of {res:g} m; H*W*N = {elements:,} cell-person evaluations "
          "per call")
    print(f"warm-up once at the timed size, then {repeats} timed repeats (time.perf_counter), torch.inference_mode()")
    print()

    with torch.inference_mode():
        times_map, cost = timed(lambda: tp.social_cost_map(model, people, robot, grid), repeats)
        t0 = time.perf_counter()  # first call at the timed size: compiles a kernel for this grid
        tp.social_cost_map(model, people, robot, grid, compiled=True)
        compile_s = time.perf_counter() - t0
        times_comp, cost_comp = timed(lambda: tp.social_cost_map(model, people, robot, grid, compiled=True), repeats)
        # the floor: exp over as many elements, arguments in the cost's range (exponent <= 0)
        x = -torch.rand(elements, generator=g, dtype=torch.float32) * 20.0
        times_exp, _ = timed(lambda: torch.exp(x), repeats)
        # for information only: the same exp into a pre-allocated output (no allocation / page faults)
        buf = torch.empty_like(x)
        times_exp_out, _ = timed(lambda: torch.exp(x, out=buf), repeats)
        # for information only: where the library's time goes (public pieces of the same call)
        times_pts, _ = timed(lambda: grid.points(model.dtype), repeats)
        times_terms, _ = timed(lambda: model.person_terms(people, robot), repeats)

    assert cost.shape == (h, w) and bool(torch.isfinite(cost).all())
    print(f"cost map: shape {tuple(cost.shape)}, min {cost.min().item():.4g}, max {cost.max().item():.4g}, "
          f"mean {cost.mean().item():.4g}; compiled route differs by at most "
          f"{(cost_comp - cost).abs().max().item():.2g}; its first call (compiling) took {compile_s:.1f} s")
    print()

    def row(name: str, times: list[float], count: int | None) -> str:
        best, med = min(times), statistics.median(times)
        per = f"{count / best:>16,.0f} {count / med:>16,.0f}" if count else f"{'':>16} {'':>16}"
        return f"{name:<36} {best * 1e3:>10.2f} {med * 1e3:>10.2f} {per}"

    head = f"{'operation':<36} {'best ms':>10} {'median ms':>10} {'evals/s (best)':>16} {'evals/s (median)':>16}"
    print(head)
    print("-" * len(head))
    print(row("social_cost_map, compiled=True", times_comp, elements))
    print(row("social_cost_map, eager tiles", times_map, elements))
    print(row(f"torch.exp over {elements:,} float32", times_exp, elements))
    print(row("  info: torch.exp(x, out=preallocated)", times_exp_out, elements))
    print(row("  info: grid.points()", times_pts, None))
    print(row("  info: model.person_terms() (FIS)", times_terms, None))
    print("  times (ms), compiled:        " + ", ".join(f"{t * 1e3:.1f}" for t in times_comp))
    print("  times (ms), eager tiles:     " + ", ".join(f"{t * 1e3:.1f}" for t in times_map))
    print("  times (ms), torch.exp:       " + ", ".join(f"{t * 1e3:.1f}" for t in times_exp))
    print()

    ratio = min(times_comp) / min(times_exp)
    ratio_med = statistics.median(times_comp) / statistics.median(times_exp)
    verdict = "PASS" if ratio <= TARGET_RATIO else "FAIL"
    print(f"ratio compiled time / exp time: {ratio:.2f}x (best), {ratio_med:.2f}x (median)")
    print(f"ratio eager-tiles time / exp time: {min(times_map) / min(times_exp):.2f}x (best), "
          f"{statistics.median(times_map) / statistics.median(times_exp):.2f}x (median)")
    print(f"(info: compiled is {min(times_comp) / min(times_exp_out):.2f}x the exp into a pre-allocated output; the "
          "floor above includes allocating, and page-faulting, its H*W*N output as a bare torch.exp does)")
    print(f"target: within {TARGET_RATIO:g}x of the bare exp floor (best times) -> {verdict}")
    print(f"load average (1/5/15 min) at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
