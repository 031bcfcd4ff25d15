"""docs/deploy.md's ONNX example runs as written, with onnxruntime and numpy only, and agrees with torchprox."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import torch

import torchprox as tp

DOC = Path(__file__).resolve().parent.parent / "docs" / "deploy.md"


def _example() -> str:
    text = DOC.read_text(encoding="utf-8")
    match = re.search(r"<!-- example: onnx -->\n```python\n(.*?)```", text, re.DOTALL)
    assert match, "docs/deploy.md lost its tested example"
    return match.group(1)


def test_deploy_example_needs_only_onnxruntime_and_numpy(tmp_path):
    tp.export_model(tp.SocialModel.from_preset("thesis-initial"), tmp_path / "deploy" / "model.onnx")
    code = _example()
    imports = set(re.findall(r"^(?:import|from) (\w+)", code, re.MULTILINE))
    assert imports == {"numpy", "onnxruntime"}
    probe = code + textwrap.dedent("""
        import sys
        assert "torch" not in sys.modules and "torchprox" not in sys.modules, "the example pulled in torch"
        np.save("cost.npy", cost); np.save("costmap.npy", costmap); np.save("occupancy.npy", occupancy)
    """)
    res = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    assert "costmap_2d max" in res.stdout
    cost = np.load(tmp_path / "cost.npy")
    # the same map from torchprox itself: same people, robot and cell centres
    people = torch.tensor([[2.0, 1.0, 0.0, 0.0, 1.57, 0.0, 0.1], [4.0, 3.0, 1.0, 0.0, 0.0, 1.0, 0.9]])
    grid = tp.Grid.from_size(origin=(0.0, 0.0), size=(6.0, 4.0), resolution=0.05)
    with torch.no_grad():
        ref = tp.social_cost_map(tp.SocialModel.from_preset("thesis-initial"), people, torch.zeros(2), grid)
    assert cost.shape == tuple(ref.shape) == (80, 120)
    np.testing.assert_allclose(cost, ref.numpy(), atol=2e-5)
    costmap = np.load(tmp_path / "costmap.npy")
    want = np.minimum(tp.to_ros_costmap(ref, max_cost=1.0).numpy().astype(int), 250)  # the library's, capped
    assert np.abs(costmap.astype(int) - want).max() <= 1 and costmap.max() > 200  # float32 rounding at .5
    # the OccupancyGrid values come back through the static layer within 2 of the costs
    occupancy = np.load(tmp_path / "occupancy.npy").astype(np.float64)
    back = np.floor(254 * occupancy / 100)
    assert np.abs(back - costmap).max() <= 2 and occupancy.max() <= 98  # 99 is newer Nav2's inscribed cost
