"""Imports flow one way: experiments -> trainers -> torchprox; torchprox never needs TorchRL."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_import_torchprox_loads_neither_torchrl_nor_trainers():
    code = ("import sys, torchprox, torchprox.cli, torchprox.export, torchprox.costmap, torchprox.plotting; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torchrl', 'tensordict', 'trainers', "
            "'experiments')); print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_cli_help_loads_no_torchrl():
    code = ("import sys; from torchprox.cli import build_parser; build_parser().format_help(); "
            "sys.exit(1 if 'torchrl' in sys.modules or 'trainers' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_torchprox_source_never_imports_upward():
    for path in (ROOT / "torchprox").rglob("*.py"):
        if path.name == "cli.py":
            continue  # the CLI imports trainers inside the commands that need it (checked above)
        assert not _imports(path) & {"trainers", "experiments", "torchrl", "tensordict"}, path


def test_trainers_never_import_experiments():
    for path in (ROOT / "trainers").rglob("*.py"):
        assert "experiments" not in _imports(path), path
