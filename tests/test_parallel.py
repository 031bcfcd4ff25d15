"""Jobs on a local pool or a Ray cluster give the same results (trainers.runs.parallel)."""

from __future__ import annotations

import builtins
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from trainers.runs.parallel import run_jobs

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"


def _square(x: int) -> int:
    return x * x


def test_pool_matches_sequential_order():
    jobs = list(range(7))
    assert run_jobs(_square, jobs, workers=2) == run_jobs(_square, jobs) == [j * j for j in jobs]


def _slow(x: int) -> int:
    """A job of about 3 s that a signal can stop (sleeps in small steps)."""
    import time

    for _ in range(60):
        time.sleep(0.05)
    return x


def _fails_fast(x: int) -> int:
    if x == 1:
        raise ArithmeticError("job 1 failed")
    return _slow(x)


@pytest.fixture
def watchdog():
    """Fail, instead of hanging the suite, if a pool never returns."""
    import signal

    def fire(signum, frame):
        raise TimeoutError("the pool did not return within 90 s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.alarm(90)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def test_a_failing_job_stops_the_pool_and_is_reported(watchdog):
    with pytest.raises(ArithmeticError, match="job 1 failed"):
        run_jobs(_fails_fast, [0, 1, 2, 3, 4, 5], workers=2)


@pytest.mark.parametrize("signals", [1, 2])
def test_a_signal_stops_the_pool_without_a_traceback(watchdog, capfd, signals):
    """One Ctrl-C: the running jobs stop, the rest never start. Two: the workers are killed.
    Either way one Interrupted, and no worker prints anything (they even start with the
    signals blocked, so a Ctrl-C while they import torch cannot reach them)."""
    import os
    import signal
    import threading
    import time

    import torchprox as tp

    def send():
        for k in range(signals):
            time.sleep(0.3 if k else 0.2)
            os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=send, daemon=True).start()  # arrives while the workers start up
    t0 = time.perf_counter()
    with pytest.raises(tp.Interrupted) as exc:
        run_jobs(_slow, list(range(6)), workers=2)
    assert exc.value.signum == signal.SIGINT and time.perf_counter() - t0 < 60
    assert "of 6 jobs finished" in str(exc.value)
    err = capfd.readouterr().err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


def test_bad_arguments_are_named(monkeypatch):
    with pytest.raises(ValueError, match="workers"):
        run_jobs(_square, [1], workers=0)
    with pytest.raises(ValueError, match="runtime_env"):
        run_jobs(_square, [1], runtime_env={})
    with pytest.raises(ValueError, match="address"):
        run_jobs(_square, [1], ray="")
    with pytest.raises(ValueError, match="HOST:PORT"):
        run_jobs(_square, [1], ray="somewhere")
    with pytest.raises(ValueError, match="no Ray cluster answers"):
        run_jobs(_square, [1], ray="ray://127.0.0.1:1")  # nothing listens on port 1
    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("no ray here")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ValueError, match=r"torchprox\[ray\]"):
        run_jobs(_square, [1], ray="local")


def _strip(runs: list[dict]) -> list[dict]:
    drop = {"wall_seconds", "out", "written", "steps_per_second"}
    return sorted(({k: v for k, v in r.items() if k not in drop} for r in runs),
                  key=lambda r: (r["trainer"], r["seed"]))


@pytest.mark.slow
def test_compare_on_local_ray_equals_local_processes(tmp_path):
    pytest.importorskip("ray")
    from trainers.runs.compare import compare

    cache = tmp_path / "cache"
    shutil.copytree(DATA, cache)
    common = {"trainers": ("q", "dqn", "gradient"), "seeds": 2, "interactions": 300, "noise": ("free",),
              "cache_dir": str(cache)}
    local = compare(out=str(tmp_path / "local"), workers=2, **common)
    on_ray = compare(out=str(tmp_path / "ray"), ray="local", **common)
    assert _strip(local["runs"]) == _strip(on_ray["runs"])
    assert json.loads((tmp_path / "ray" / "compare.json").read_text())["ray"] == "local"


@pytest.mark.slow
def test_sweep_on_local_ray_prints_the_same_table(tmp_path):
    pytest.importorskip("ray")
    cache = tmp_path / "cache"
    shutil.copytree(DATA, cache)
    base = [sys.executable, str(ROOT / "experiments" / "tabular_sweep.py"), "--scenarios", "learning",
            "--iterations", "200", "--seeds", "2", "--alphas", "1.0", "--epsilons", "0.7", "--q-inits", "0",
            "--cache-dir", str(cache)]
    a = subprocess.run(base + ["--workers", "2"], capture_output=True, text=True, cwd=ROOT, check=True)
    b = subprocess.run(base + ["--ray", "local"], capture_output=True, text=True, cwd=ROOT, check=True)
    assert a.stdout == b.stdout and "{'algorithm': 'q'" in a.stdout
