"""Device and dtype handling: everything follows the module's device; CUDA where present."""

from __future__ import annotations

import pytest
import torch

import torchprox as tp
from torchprox.costmap import Grid, social_cost_map

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_model_runs_on_device(device, dtype):
    model = tp.SocialModel.from_preset("thesis-truth", dtype=dtype, device=device)
    assert model.device.type == device and model.dtype == dtype
    people = torch.tensor([[1.0, 1.0, 0.3, 0.0, 0.0, 1.0, 0.2], [3.0, 2.0, 0.0, 0.0, 2.0, 0.0, 0.9]])
    cost = social_cost_map(model, people, torch.zeros(2), Grid((0, 0), (20, 30), 0.2))  # CPU inputs are moved
    assert cost.device.type == device and cost.dtype == dtype
    cost.sum().backward()
    assert all(p.grad is not None and p.grad.device.type == device for p in model.parameters())


def test_cuda_matches_cpu():
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device on this machine")
    cpu = tp.SocialFIS.from_preset("thesis-initial", dtype=torch.float64)
    gpu = tp.SocialFIS.from_preset("thesis-initial", dtype=torch.float64, device="cuda")
    x = [torch.rand(1000, dtype=torch.float64) * s for s in (1, 8, 1)]
    torch.testing.assert_close(gpu(*x).cpu(), cpu(*x), atol=1e-12, rtol=0)
