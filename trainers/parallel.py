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
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from torchprox.errors import InvalidInputError

__all__ = ["run_jobs"]

T = TypeVar("T")


def run_jobs(fn: Callable[[Any], T], jobs: Sequence[Any], *, workers: int = 1, ray: str | None = None,
             runtime_env: dict[str, Any] | None = None) -> list[T]:
    """``[fn(job) for job in jobs]``, computed in parallel.

    Args:
        fn: a module-level function (picklable by reference), one job's work.
        jobs: the jobs' arguments.
        workers: local processes (spawned) when ``ray`` is None; 1 runs in this process.
        ray: a Ray address (module docstring), or None for the local pool.
        runtime_env: Ray's ``runtime_env`` for ``ray.init`` (with ``ray`` only).

    Returns the results in the order of ``jobs``.
    """
    jobs = list(jobs)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be an int >= 1, got {workers!r}")
    if ray is None:
        if runtime_env is not None:
            raise InvalidInputError("runtime_env applies to Ray only (give ray=ADDRESS)")
        if workers == 1 or len(jobs) <= 1:
            return [fn(j) for j in jobs]
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            return pool.map(fn, jobs, chunksize=1)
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
        return list(ray_mod.get([remote.remote(j) for j in jobs]))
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
