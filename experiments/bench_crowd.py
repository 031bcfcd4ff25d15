"""How fast the closed loop runs: a 60 s episode with 20 walking people (people and controller at
10 Hz, replanning at 2 Hz), against real time.

    .venv/bin/python experiments/bench_crowd.py [--models thesis-initial,ros-proxemic,none] [--trrt] [--quick]

The scene: a 30 m x 8 m hall (0.1 m cells), twenty people walking to and fro across it on their own
lines (looping waypoints, 1.0-1.3 m/s), the robot from (0.8, 4) to (29.2, 4): at Pepper's 0.55 m/s
it needs at least 52 s, so the episode runs its whole 60 s or close to it. Prints, per model and
planner, the simulated and wall seconds and their ratio (the target: at least 5x real
time on the 2-core development machine; one run each after an untimed 1 s warm-up that pays the
imports; the machine is shared: rerun for a spread). One torch thread, as the workers of ``torchprox crowd`` run.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import torch

from torchprox.crowd import cost_model, run_episode
from torchprox.robot import RobotModel
from torchprox.scenarios import CrowdSettings, Scenario, Walk


def hall(n: int = 20) -> Scenario:
    """The benchmark's scene (module docstring)."""
    rows, walks = [], []
    for i in range(n):
        x = 2.5 + 25.0 * i / (n - 1)
        up = i % 2 == 0
        y = 1.0 + (0.9 * i) % 6.0
        speed = 1.0 + 0.1 * (i % 4)
        rows.append((x, y, 0.0, speed if up else -speed, math.pi / 2 if up else -math.pi / 2, float(i % 2),
                     (i % 5) / 4))
        ends = ((x, 7.2), (x, 0.8)) if up else ((x, 0.8), (x, 7.2))
        walks.append(Walk(waypoints=ends, speed=speed, loop=True))
    return Scenario(name="bench-hall-20", task="cross", people=torch.tensor(rows, dtype=torch.float64),
                    start=(0.8, 4.0), goal=(29.2, 4.0), room=(30.0, 8.0), resolution=0.1, walks=tuple(walks),
                    crowd=CrowdSettings(duration_s=60.0, people_hz=10.0, replan_hz=2.0),
                    description="benchmark: 20 people crossing a 30 m hall")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="thesis-initial,ros-proxemic,none")
    ap.add_argument("--trrt", action="store_true", help="also time the T-RRT planner")
    ap.add_argument("--quick", action="store_true", help="a 15 s episode instead of 60 s")
    args = ap.parse_args()
    torch.set_num_threads(1)
    scenario = hall()
    if args.quick:
        scenario = replace(scenario, crowd=replace(scenario.crowd, duration_s=15.0))
    robot = RobotModel(dtype=torch.float64)
    warm = replace(scenario, crowd=CrowdSettings(duration_s=1.0))  # imports (socialforce, the robot) untimed
    planners = ("grid", "trrt") if args.trrt else ("grid",)
    print(f"{scenario.description}: {len(scenario.people)} people, {scenario.grid().shape} cells; one torch thread")
    print(f"{'model':<16}{'planner':<9}{'end':<10}{'sim s':>7}{'wall s':>8}{'x real time':>13}{'replans':>9}")
    for spec in (m for m in args.models.split(",") if m):
        name, model = cost_model(spec)
        for planner in planners:
            run_episode(warm, model, name=name, seed=0, planner=planner, robot=robot)
            t0 = time.perf_counter()
            ep = run_episode(scenario, model, name=name, seed=0, planner=planner, robot=robot)
            wall = time.perf_counter() - t0
            sim = float(ep.times[-1])
            r = ep.record
            print(f"{name:<16}{planner:<9}{r['end']:<10}{sim:>7.1f}{wall:>8.2f}{sim / wall:>12.1f}x{r['replans']:>9}")


if __name__ == "__main__":
    main()
