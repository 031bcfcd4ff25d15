"""The torchprox command line."""

from __future__ import annotations

import contextlib
import os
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


@pytest.mark.parametrize(("after", "signum"), [(0.1, "SIGINT"), (0.3, "SIGINT"), (0.6, "SIGTERM"), (0.9, "SIGINT"),
                                               (1.6, "SIGINT")])
def test_a_signal_during_start_up_prints_one_line_and_exits_128_plus_it(after, signum):
    """SIGINT or SIGTERM while the command line loads torch and numpy (the entry point,
    trainers._launch) ends it with 128 + the signal and one line, never a traceback; a command
    that finished first exits 0, and one that ended as the interpreter shut down, by the signal."""
    import signal
    import subprocess
    import time

    sig = getattr(signal, signum)
    code = "import sys; from trainers._launch import main; sys.exit(main(['learn', '--help']))"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(after)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert "Traceback" not in err and "Error" not in err, err
    assert proc.returncode in (0, 128 + sig, -sig), (proc.returncode, err)
    if proc.returncode == 128 + sig:
        assert len(err.strip().splitlines()) == 1 and signum in err
    elif proc.returncode == 0:
        assert "usage: torchprox learn" in out


@pytest.mark.parametrize(("before", "after"), [(None, "PASSIVE"), ("", "PASSIVE"), ("ACTIVE", "ACTIVE")])
def test_the_command_asks_openmp_for_passive_waiting_unless_told_otherwise(monkeypatch, before, after):
    """OpenMP's spinning threads fight a neighbour's for the cores (docs/deploy.md): the command
    sets OMP_WAIT_POLICY=PASSIVE before torch loads, and keeps a value the user set."""
    import trainers._launch

    if before is None:
        monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    else:
        monkeypatch.setenv("OMP_WAIT_POLICY", before)
    with contextlib.suppress(SystemExit):
        trainers._launch.main(["--version"])
    assert os.environ["OMP_WAIT_POLICY"] == after
