"""Run independent jobs on a local process pool or on a Ray cluster: :func:`run_jobs`.

``torchprox compare`` and the sweeps in ``experiments/`` hand their (trainer, seed, setting)
jobs to :func:`run_jobs`. Every job is a pure function of its arguments (its seed is among them,
and each job sets one torch thread), so the results do not depend on what runs them: the same
list, in the same order, from one process, a pool or a cluster (``tests/test_parallel.py``
checks it on a local Ray instance).

``ray`` (``pip install 'torchprox[ray]'``) is imported only when an address is given:

* ``"local"`` starts a Ray instance on this machine for the call and stops it afterwards;
* ``"auto"`` joins the cluster this machine is part of (``ray start --head`` / ``--address``);
* ``"ray://HOST:10001"`` connects through Ray Client to a remote cluster's head (``HOST:6379``,
  the head's GCS address, works from inside the cluster). Both are tried with a plain TCP
  connection first, so an unreachable address fails in seconds, naming it.

On a cluster of several machines every node must be able to import ``torchprox`` and
``trainers`` (install the package on each, or pass a ``runtime_env``), and the folders the jobs
write to (run folders, the reward cache) must be on a file system every node sees, as for any
Ray job that writes files.

Interruption (local pool): SIGINT or SIGTERM to the calling process stops the pool cleanly.
The workers live in their own process group, so a terminal's Ctrl-C reaches the caller only;
the caller then sends one SIGINT to each worker, whose job (``torchprox learn``'s loop, say)
checkpoints and returns, starts no further job, and raises
:class:`~torchprox.errors.Interrupted` once the workers are done. No worker prints a traceback.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from torchprox.errors import Interrupted, InvalidInputError

__all__ = ["run_jobs"]

T = TypeVar("T")


def run_jobs(fn: Callable[[Any], T], jobs: Sequence[Any], *, workers: int = 1, ray: str | None = None,
             runtime_env: dict[str, Any] | None = None,
             progress: Callable[[int, int], None] | None = None) -> list[T]:
    """``[fn(job) for job in jobs]``, computed in parallel.

    Args:
        fn: a module-level function (picklable by reference), one job's work.
        jobs: the jobs' arguments.
        workers: local processes (spawned) when ``ray`` is None; 1 runs in this process.
        ray: a Ray address (module docstring), or None for the local pool.
        runtime_env: Ray's ``runtime_env`` for ``ray.init`` (with ``ray`` only).
        progress: called as ``progress(done, total)`` each time a job finishes (local runs).

    Returns the results in the order of ``jobs``.

    Raises:
        Interrupted: SIGINT or SIGTERM arrived (module docstring).
    """
    jobs = list(jobs)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be an int >= 1, got {workers!r}")
    if ray is None:
        if runtime_env is not None:
            raise InvalidInputError("runtime_env applies to Ray only (give ray=ADDRESS)")
        if workers == 1 or len(jobs) <= 1:
            results = []
            for j in jobs:
                results.append(fn(j))
                if progress:
                    progress(len(results), len(jobs))
            return results
        return _pool_map(fn, jobs, min(workers, len(jobs)), progress)
    if not isinstance(ray, str) or not ray:
        raise InvalidInputError(f"ray must be an address such as 'local', 'auto' or 'ray://HOST:10001', got {ray!r}")
    _check_reachable(ray)
    try:
        import ray as ray_mod
    except ImportError:
        raise InvalidInputError("--ray needs the ray package: pip install 'torchprox[ray]'") from None
    started = not ray_mod.is_initialized()
    if started:
        kwargs: dict[str, Any] = {"address": ray, "log_to_driver": False}
        if ray == "local":
            kwargs["include_dashboard"] = False
        if runtime_env is not None:
            kwargs["runtime_env"] = runtime_env
        try:
            ray_mod.init(**kwargs)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise InvalidInputError(f"cannot connect to the Ray cluster at {ray!r}: {exc}") from None
    try:
        remote = ray_mod.remote(num_cpus=1)(fn)
        refs = [remote.remote(j) for j in jobs]
        try:
            return list(ray_mod.get(refs))
        except KeyboardInterrupt:
            for r in refs:
                ray_mod.cancel(r)
            raise Interrupted(f"SIGINT: the jobs on the Ray cluster at {ray!r} were cancelled", signal.SIGINT) from None
    finally:
        if started:
            ray_mod.shutdown()


def _check_reachable(address: str, timeout: float = 10.0) -> None:
    """Fail fast, naming the address, when a ``HOST:PORT`` or ``ray://HOST:PORT`` cluster does
    not answer: ``ray.init`` would otherwise retry for minutes. ``local`` and ``auto`` pass."""
    import socket

    if address in ("local", "auto"):
        return
    hostport = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise InvalidInputError(f"ray must be 'local', 'auto', 'HOST:PORT' or 'ray://HOST:PORT', got {address!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise InvalidInputError(f"no Ray cluster answers at {address!r}: {exc}") from None


# ---------------------------------------------------------------------- the local pool

_STOP = None  # the pool's stop event, in each worker


class _Skipped:
    """What a worker returns for a job it did not start because the pool was stopping."""


def _worker_init(stop) -> None:
    """In each worker: leave the caller's process group (a terminal's Ctrl-C then reaches the
    caller alone, which forwards exactly one signal), and ignore SIGINT between jobs."""
    global _STOP
    _STOP = stop
    os.setpgid(0, 0)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_call(item):
    i, fn, job = item
    return i, _run_one(fn, job)


def _run_one(fn, job):
    if _STOP.is_set():
        return _Skipped()
    from .interrupts import Stop, interrupts_raise

    try:
        with interrupts_raise():  # a signal stops this job (a learn run checkpoints first)
            return fn(job)
    except Interrupted as exc:
        return exc
    except Stop as exc:  # outside any loop that stops by itself
        return Interrupted(f"{signal.Signals(exc.signum).name} during the job", exc.signum)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool_map(fn, jobs: list[Any], workers: int, progress) -> list[Any]:
    import multiprocessing as mp

    from .interrupts import Stop, raise_stop

    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    pool = ctx.Pool(workers, initializer=_worker_init, initargs=(stop,))
    old = {s: signal.signal(s, raise_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    signum = None
    results: dict[int, Any] = {}
    try:
        it = pool.imap_unordered(_worker_call, [(i, fn, j) for i, j in enumerate(jobs)], chunksize=1)
        while len(results) < len(jobs):
            try:
                i, r = it.next(timeout=0.5)
            except mp.TimeoutError:
                continue
            except (Stop, KeyboardInterrupt) as exc:
                if signum is not None:  # a second signal: stop now
                    pool.terminate()
                    raise Interrupted(f"{signal.Signals(signum).name} twice: the workers were killed; what they "
                                      "checkpointed is kept", signum) from None
                signum = exc.signum if isinstance(exc, Stop) else signal.SIGINT
                stop.set()
                for child in mp.active_children():
                    try:
                        os.kill(child.pid, signal.SIGINT)
                    except ProcessLookupError:
                        pass
                continue
            results[i] = r
            if progress and not isinstance(r, (Interrupted, _Skipped)):
                progress(sum(not isinstance(v, (Interrupted, _Skipped)) for v in results.values()), len(jobs))
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        pool.join()
    ordered = [results[i] for i in range(len(jobs))]
    stopped = [r for r in ordered if isinstance(r, (Interrupted, _Skipped))]
    if signum is not None or stopped:
        signum = signum or next(r.signum for r in ordered if isinstance(r, Interrupted))
        raise Interrupted(f"{signal.Signals(signum).name}: {len(ordered) - len(stopped)} of {len(ordered)} jobs "
                          "finished; the others stopped (what they checkpointed is kept) or did not start", signum)
    return ordered
