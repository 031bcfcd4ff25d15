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

Interruption (local pool, ``concurrent.futures`` on spawned processes): SIGINT or SIGTERM to
the calling process stops the pool cleanly. The workers start with both signals blocked and
then live in their own process group, so a terminal's Ctrl-C reaches the caller only, even
while a worker is still importing torch; the caller then sends one SIGINT to each worker, whose
job (``torchprox learn``'s loop, say) checkpoints and returns, starts no further job, and raises
:class:`~torchprox.errors.Interrupted` once the workers are done. A second signal kills the
workers. A job that fails stops the others the same way, and its exception is re-raised. No
worker prints a traceback.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

from torchprox.errors import Interrupted, InvalidInputError
from torchprox.validate import check_int

__all__ = ["run_jobs"]

T = TypeVar("T")


def run_jobs(fn: Callable[[Any], T], jobs: Sequence[Any], *, workers: int = 1, ray: str | None = None,
             runtime_env: dict[str, Any] | None = None,
             progress: Callable[[int, int], None] | None = None,
             on_result: Callable[[int, T], None] | None = None) -> list[T]:
    """``[fn(job) for job in jobs]``, computed in parallel.

    Args:
        fn: a module-level function (picklable by reference), one job's work.
        jobs: the jobs' arguments.
        workers: local processes (spawned) when ``ray`` is None; 1 runs in this process.
        ray: a Ray address (module docstring), or None for the local pool.
        runtime_env: Ray's ``runtime_env`` for ``ray.init`` (with ``ray`` only).
        progress: called as ``progress(done, total)`` each time a job finishes (local runs).
        on_result: called as ``on_result(index, result)`` in this process as soon as job
            ``index`` has finished (local runs), before any later signal can stop the call: a
            caller that keeps each result there loses none of the finished ones to an interrupt.

    Returns:
        The results, in the order of ``jobs``.

    Raises:
        Interrupted: SIGINT or SIGTERM arrived (module docstring).
        InvalidInputError: ``workers`` is not an int >= 1, ``runtime_env`` is given without
            ``ray``, or ``ray`` is not an address, answers nowhere or needs the missing ray package.
    """
    jobs = list(jobs)
    check_int("workers", workers, at_least=1)
    if ray is None:
        if runtime_env is not None:
            raise InvalidInputError("runtime_env applies to Ray only (give ray=ADDRESS)")
        if workers == 1 or len(jobs) <= 1:
            results = []
            for i, j in enumerate(jobs):
                results.append(fn(j))
                if on_result:
                    on_result(i, results[-1])
                if progress:
                    progress(len(results), len(jobs))
            return results
        return _pool_map(fn, jobs, min(workers, len(jobs)), progress, on_result)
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
        except KeyboardInterrupt as exc:  # the command line raises it for SIGTERM too, with the number
            signum = exc.args[0] if exc.args and isinstance(exc.args[0], int) else signal.SIGINT
            for r in refs:
                ray_mod.cancel(r)
            raise Interrupted(f"{signal.Signals(signum).name}: the jobs on the Ray cluster at {ray!r} were "
                              "cancelled", signum) from None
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

if TYPE_CHECKING:
    from multiprocessing.synchronize import Event

_STOP: Event | None = None  # the pool's stop event, in each worker
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _Skipped:
    """What a worker returns for a job it did not start because the pool was stopping."""


def _worker_init(stop) -> None:
    """In each worker: leave the caller's process group (a terminal's Ctrl-C then reaches the
    caller alone, which forwards exactly one signal), ignore SIGINT between jobs, and unblock the
    signals the caller blocked while it started the worker (so that none arrives before this)."""
    global _STOP
    _STOP = stop
    os.setpgid(0, 0)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)


def _run_one(fn, job):
    from trainers.runs.interrupts import Stop, interrupts_raise

    try:
        with interrupts_raise():  # a signal stops this job (a learn run checkpoints first)
            if _STOP is not None and _STOP.is_set():  # checked with the handler in place: set before signalling
                return _Skipped()
            return fn(job)
    except Interrupted as exc:
        return exc
    except Stop as exc:  # outside any loop that stops by itself
        return Interrupted(f"{signal.Signals(exc.signum).name} during the job", exc.signum)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool_map(fn, jobs: list[Any], workers: int, progress, on_result=None) -> list[Any]:
    """``[fn(j) for j in jobs]`` on ``workers`` spawned processes (module docstring).

    Signals reach this process only (the workers are in their own process group) and are
    recorded by a handler that raises nothing, so no internal exception can escape: the loop
    below polls. On the first signal, or when a job fails, the stop event is set, the jobs not
    yet started are skipped and each worker gets one SIGINT, so that a running ``learn``
    checkpoints; the loop then waits for the running jobs. A second signal kills the workers
    (SIGKILL: a worker that handles SIGTERM would keep a multiprocessing pool waiting for ever;
    ``concurrent.futures`` notices the dead workers and returns)."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    arrived: list[int] = []
    old = {}
    # start the workers with SIGINT and SIGTERM blocked: a worker starts with the caller's mask
    # (it unblocks them in _worker_init, after ignoring SIGINT), and a signal meanwhile waits here
    signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init, initargs=(stop,))
        futures = {pool.submit(_run_one, fn, j): i for i, j in enumerate(jobs)}
        for sig in _SIGNALS:
            old[sig] = signal.signal(sig, lambda signum, _frame: arrived.append(signum))
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)
    results: dict[int, Any] = {}
    failure: BaseException | None = None
    stopping = killed = False

    def signal_workers(sig: signal.Signals) -> None:
        for child in mp.active_children():
            if child.pid is not None:  # None only before it starts
                with contextlib.suppress(ProcessLookupError):
                    os.kill(child.pid, sig)

    def stop_workers() -> None:
        # the jobs not yet started see the event and return at once (no Future.cancel(): after a
        # kill, concurrent.futures' manager thread dies on a cancelled future with a traceback)
        stop.set()
        signal_workers(signal.SIGINT)

    try:
        pending = set(futures)
        while pending:
            if arrived and not stopping:
                stopping = True
                stop_workers()
            if len(arrived) > 1:  # a second signal: stop now, and wait for nothing more
                killed = True
                signal_workers(signal.SIGKILL)
                for f in pending:
                    results[futures[f]] = _Skipped()
                break
            done, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
            for f in done:
                i = futures[f]
                try:
                    results[i] = f.result()
                except BrokenProcessPool:
                    results[i] = _Skipped()
                except Exception as exc:  # noqa: BLE001 - a job failed: stop the others cleanly, then report it
                    results[i] = _Skipped()
                    if failure is None:
                        failure = exc
                    if not stopping:
                        stopping = True
                        stop_workers()
                    continue
                if isinstance(results[i], (Interrupted, _Skipped)):
                    continue
                if on_result:
                    on_result(i, results[i])
                if progress:
                    progress(sum(not isinstance(v, (Interrupted, _Skipped)) for v in results.values()), len(jobs))
    finally:
        # after a kill, concurrent.futures may never settle the killed jobs' futures (its manager
        # thread can die on the cancelled ones): do not wait for them
        pool.shutdown(wait=not killed)
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if failure is not None:
        raise failure
    ordered = [results[i] for i in range(len(jobs))]
    stopped = [r for r in ordered if isinstance(r, (Interrupted, _Skipped))]
    if arrived or stopped:
        signum = arrived[0] if arrived else next((r.signum for r in ordered if isinstance(r, Interrupted)),
                                                 signal.SIGINT)
        how = "the workers were killed (a second signal); " if killed else ""
        raise Interrupted(f"{signal.Signals(signum).name}: {how}{len(ordered) - len(stopped)} of {len(ordered)} "
                          "jobs finished; the others stopped (what they checkpointed is kept) or did not start",
                          signum)
    return ordered

