"""The ``torchprox`` command's entry point: :func:`trainers.cli.main`, loaded with signals held.

Loading the command line imports torch and numpy, about two seconds on a 2-core machine. A
Ctrl-C in those seconds would raise inside ``import torch`` (a traceback), or inside numpy's C
extension, which then refuses to load again (an ``ImportError`` traceback). Here SIGINT and
SIGTERM only set a flag while the command line loads; once it has, a flagged signal prints one
line and the command exits 130 or 143 (128 + the signal), as when a signal stops a run. After
that :func:`trainers.cli.main`'s own handling applies. Importing this module loads nothing heavy
(:mod:`trainers` loads its registry on first use).

Before torch loads, ``OMP_WAIT_POLICY`` is set to ``PASSIVE`` unless the environment sets it:
OpenMP's default lets idle threads spin, and beside another process that computes on threads of
its own the spinning threads of both take each other's cores (``experiments/bench_costmap.py
--shared`` measures it; docs/deploy.md, "Threads on a shared computer").
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Run ``torchprox`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    if not os.environ.get("OMP_WAIT_POLICY"):  # read by OpenMP when torch loads (module docstring)
        os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    held: list[int] = []

    def hold(signum: int, frame: object) -> None:
        held.append(signum)

    previous = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        from trainers.cli import main as cli_main
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if held:
        print(f"torchprox: interrupted by {signal.Signals(held[0]).name} while starting; nothing was run",
              file=sys.stderr)
        return 128 + held[0]
    try:
        return cli_main(argv)
    except KeyboardInterrupt:  # between the command's own handlers (while parsing, say)
        print("torchprox: interrupted by SIGINT", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
