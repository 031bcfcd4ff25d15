"""The torchprox command line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from torchprox.ros import read_pgm
from trainers.cli import build_parser, main


def test_every_subcommand_has_help(capsys):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) >= {"render"}
    for name in sub.choices:
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0
        assert "usage: torchprox " + name in capsys.readouterr().out


def test_console_script_help():
    res = subprocess.run([sys.executable, "-m", "trainers.cli", "--help"], capture_output=True, text=True, check=False)
    assert res.returncode == 0 and "render" in res.stdout


def test_render_writes_everything(tmp_path, capsys):
    assert main(["render", "--out", str(tmp_path), "--resolution", "200"]) == 0
    out = capsys.readouterr().out
    names = {"cost_map.png", "memberships.png", "personal_space.png", "cost_map_ros.pgm", "model.json", "model.fll",
             "model.fcl", "model.onnx"}
    assert {p.name for p in tmp_path.iterdir()} == names
    for n in names:
        assert f"wrote {tmp_path / n}" in out
        assert (tmp_path / n).stat().st_size > 0
    pgm = read_pgm(tmp_path / "cost_map_ros.pgm")  # written by torchprox.ros.write_pgm
    assert pgm.shape == (160, 200) and pgm.max() <= 252


def test_bad_arguments_exit_with_a_message(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["render", "--preset", "nope"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["render", "--resolution", "1", "--out", "/tmp/unused-torchprox"])
    assert exc.value.code == 2
    assert "argument --resolution: must be an integer >= 2" in capsys.readouterr().err
