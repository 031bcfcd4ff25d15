"""The model core works without the optional extras, and a feature that needs one says which.

Each check runs in a fresh interpreter in which the extras' packages cannot be imported
(``sys.modules[name] = None`` makes ``import name`` raise ImportError, as an absent package does).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

_BLOCK = ("import sys\n"
          "for name in ('torchrl', 'tensordict', 'tensorboard', 'socialforce', 'onnx', 'onnxscript', 'onnxruntime',\n"
          "             'rosbags'):\n"
          "    sys.modules[name] = None\n")


def _run(code: str, tmp_path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _BLOCK + code], capture_output=True, text=True, cwd=tmp_path,
                          check=False, timeout=300)


def test_the_model_core_needs_no_extra(tmp_path):
    res = _run("import torch, torchprox as tp\n"
               "m = tp.SocialModel.from_preset('thesis-initial')\n"
               "people = torch.tensor([[2.0, 1.0, 0.0, 0.0, 1.57, 0.0, 0.1]])\n"
               "grid = tp.Grid.from_size(origin=(0.0, 0.0), size=(4.0, 3.0), resolution=0.1)\n"
               "c = tp.social_cost_map(m, people, torch.tensor([0.0, 0.0]), grid)\n"
               "assert c.shape == (30, 40) and bool(torch.isfinite(c).all())\n"
               "for suffix in ('json', 'fll', 'fcl'):\n"
               "    tp.export_model(m, 'model.' + suffix)\n"
               "assert tp.load_model('model.json').fis.relationship_means.shape == (3,)\n"
               "res = tp.plan_scenario(tp.builtin_scenario('demo'), m, planner='grid')\n"
               "assert res.success\n", tmp_path)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize(("code", "extra", "package"), [
    ("import torchprox as tp\ntp.export_model(tp.SocialModel.from_preset('thesis-initial'), 'm.onnx')", "onnx", "onnx"),
    ("from trainers import LEARNERS\nLEARNERS['dqn']", "learn", "tensordict"),
    ("from trainers import LEARNERS\nLEARNERS['q']", "learn", "tensordict"),
    (("import torchprox as tp\nfrom torchprox.crowd import run_episode, cost_model\nname, model = cost_model('none')\n"
      "run_episode(tp.builtin_scenario('crowd-group'), model, name=name, seed=0)"), "crowd", "socialforce"),
    (("import torchprox as tp\nfrom torchprox.ros.bag import write_bag\n"
      "write_bag('b', tp.builtin_scenario('demo').grid())"), "bag", "rosbags"),
])
def test_a_feature_without_its_extra_names_the_extra(tmp_path, code, extra, package):
    res = _run("from torchprox.errors import MissingExtraError\n"
               f"try:\n    exec({code!r})\nexcept MissingExtraError as e:\n    print(e)\n    sys.exit(3)\n", tmp_path)
    assert res.returncode == 3, res.stdout + res.stderr
    assert f"torchprox[{extra}]" in res.stdout and repr(package) in res.stdout, res.stdout
