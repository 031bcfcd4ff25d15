"""The exported ROS 2 social-map node, live: how many maps a second it publishes and how long a map
takes to follow the people, for 20 people on a 10 x 10 m map at 0.05 m (200 x 200 cells), the node
pinned to one core.

    .venv/bin/python experiments/bench_ros_node.py [--people 20] [--seconds 5]

Needs the ROS 2 wheels (``pip install 'torchprox[ros]'``). The node runs as its own process with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a domain of its own (decision 22), pinned with
``taskset -c 0`` where taskset exists, and one onnxruntime thread (``OMP_NUM_THREADS=1``).

* **Rate**: people are published at ``--hz`` (default 20) for ``--seconds``; the node publishes a
  map for each message (and at least at its ``publish_rate_hz``); the figure is maps received
  per second.
* **Latency**: every 0.5 s the people switch between two scenes whose costs peak in different
  cells; the latency is the time from publishing the new scene to receiving the first map that
  peaks where it should (median and max over the switches). It includes the DDS transport of
  the people in and of the 40,000-cell map out, both on the loopback.
* **Compute**: ``SocialMap.occupancy`` alone in this process (median of 20), for reference.

Targets (docs/deploy.md): at least 10 maps a second, at most 50 ms from people in to map out.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _people(n: int, rng: np.random.Generator, side: float) -> np.ndarray:
    """``n`` people in the room's left (or right, ``side`` 1) half, standing."""
    xs = rng.uniform(1.0, 4.0, n) + 5.0 * side
    ys = rng.uniform(1.0, 9.0, n)
    rows = np.zeros((n, 7), dtype=np.float32)
    rows[:, 0], rows[:, 1] = xs, ys
    rows[:, 4] = rng.uniform(-3.1, 3.1, n)
    rows[:, 5] = rng.integers(0, 2, n)
    rows[:, 6] = rng.uniform(0, 1, n)
    return rows


def _write_map(folder: Path, size_m: float, resolution: float) -> Path:
    from torchprox.ros.export import FREE_THRESH, MAP_MODE, OCCUPIED_THRESH, write_pgm

    cells = round(size_m / resolution)
    write_pgm(folder / "room.pgm", np.zeros((cells, cells), dtype=np.uint8))
    (folder / "room.yaml").write_text(f"image: room.pgm\nresolution: {resolution}\norigin: [0.0, 0.0, 0.0]\n"
                                      f"negate: 1\noccupied_thresh: {OCCUPIED_THRESH}\nfree_thresh: {FREE_THRESH}\n"
                                      f"mode: {MAP_MODE}\n")
    return folder / "room.yaml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--people", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--hz", type=float, default=20.0, help="rate of the people messages")
    args = ap.parse_args()
    try:
        import rclpy
        from nav_msgs.msg import OccupancyGrid
        from std_msgs.msg import Float32MultiArray
    except ImportError as exc:
        sys.exit(f"the ROS 2 wheels are not installed ({exc}): pip install 'torchprox[ros]'")
    import torchprox as tp
    from torchprox.ros.export import export_ros

    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(1 + os.getpid() % 100),
           "OMP_NUM_THREADS": "1"}
    os.environ.update(env)
    rng = np.random.default_rng(0)
    scenes = [_people(args.people, rng, 0), _people(args.people, rng, 1)]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        export_ros(tp.SocialModel.from_preset("thesis-initial"), tp.builtin_scenario("learning"), out)
        map_yaml = _write_map(out, 10.0, 0.05)
        node_file = out / "model_social_map_node.py"
        sys.path.insert(0, str(out))
        import model_social_map_node as node_module

        social = node_module.SocialMap(str(out / "model.onnx"), str(map_yaml), 1.0)
        compute = []
        for _ in range(20):
            t = time.perf_counter()
            social.occupancy(scenes[0], np.array([1.0, 1.0]))
            compute.append(time.perf_counter() - t)
        pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
        cmd = [*pin, sys.executable, str(node_file), "--ros-args", "--params-file", str(out / "model_nav2.yaml"),
               "-p", f"map_yaml:={map_yaml}", "-p", "head_xy:=[1.0, 1.0]", "-p", "publish_rate_hz:=2.0"]
        proc = subprocess.Popen(cmd, cwd=out, env={**os.environ, **env}, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        rclpy.init()
        probe = rclpy.create_node(f"bench_probe_{os.getpid()}")
        pub = probe.create_publisher(Float32MultiArray, "people_array", 10)
        arrivals: list[tuple[float, int]] = []  # (time, the half of the room the costs peak in)

        def on_map(msg) -> None:
            grid = np.asarray(msg.data, dtype=np.int8).reshape(msg.info.height, msg.info.width)
            col = int(np.argmax(grid.max(axis=0)))
            arrivals.append((time.perf_counter(), int(col >= msg.info.width // 2) if grid.max() > 0 else -1))

        probe.create_subscription(OccupancyGrid, "/torchprox/social_map", on_map, 10)

        def send(rows: np.ndarray) -> float:
            msg = Float32MultiArray()
            msg.data = rows.ravel().tolist()
            pub.publish(msg)
            return time.perf_counter()

        try:
            deadline = time.perf_counter() + 30.0  # the node's start-up (rclpy, onnxruntime)
            while not any(side == 0 for _, side in arrivals):
                if proc.poll() is not None or time.perf_counter() > deadline:
                    sys.exit("the node did not publish a map")
                send(scenes[0])
                rclpy.spin_once(probe, timeout_sec=0.1)
            arrivals.clear()
            switches: list[tuple[float, int]] = []
            t0 = time.perf_counter()
            k, side, next_switch = 0, 0, t0 + 0.5
            while time.perf_counter() - t0 < args.seconds:
                now = time.perf_counter()
                if now >= next_switch:
                    side, next_switch = 1 - side, now + 0.5
                    switches.append((send(scenes[side]), side))
                else:
                    send(scenes[side])
                k += 1
                end = t0 + k / args.hz
                while time.perf_counter() < end:
                    rclpy.spin_once(probe, timeout_sec=max(0.0, end - time.perf_counter()))
            elapsed = time.perf_counter() - t0
            rate = len(arrivals) / elapsed
            lat = []
            for t_sw, want in switches:
                got = [t for t, s in arrivals if t >= t_sw and s == want]
                if got:
                    lat.append(got[0] - t_sw)
        finally:
            probe.destroy_node()
            rclpy.shutdown()
            proc.terminate()
            proc.wait(timeout=10)
    print(f"{args.people} people, {social.width} x {social.height} cells at {social.resolution} m, node on one core "
          f"({'taskset -c 0' if pin else 'not pinned: no taskset'})")
    print(f"compute (SocialMap.occupancy, in process): median {1e3 * statistics.median(compute):.1f} ms")
    print(f"rate: {rate:.1f} maps/s with people at {args.hz:g} Hz (target >= 10)")
    if lat:
        print(f"latency people in -> map out: median {1e3 * statistics.median(lat):.1f} ms, max "
              f"{1e3 * max(lat):.1f} ms over {len(lat)} scene switches (target <= 50)")
    else:
        print("latency: no switch was followed by its map")


if __name__ == "__main__":
    main()
