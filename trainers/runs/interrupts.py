"""Signals as exceptions and flags, for commands that must stop cleanly in every phase.

SIGINT (Ctrl-C) and SIGTERM end a long command in one of two ways. Where work can stop at a
safe point (between two iterations of a training loop), :func:`signals_to_flag` records the
signal and the loop checkpoints and stops there. Anywhere else, :func:`interrupts_raise` turns
the signal into a :class:`Stop` exception at once (every file torchprox writes is written
atomically, so nothing is left half-written), which the command reports as
:class:`~torchprox.errors.Interrupted`, saying what it kept. The command line exits with
``128 + signum``: 130 for SIGINT, 143 for SIGTERM.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from contextlib import contextmanager
from types import FrameType
from typing import Any

__all__ = ["Stop", "interrupts_raise", "raise_stop", "signal_name", "signals_to_flag"]

# what signal.signal takes and returns: a function, SIG_DFL/SIG_IGN, or None (set outside Python)
_Handler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None


def signal_name(signum: int) -> str:
    """``"SIGINT"``, ``"SIGTERM"``, ... for a signal number."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class Stop(BaseException):
    """Raised by :func:`raise_stop` (the handler :func:`interrupts_raise` installs): a
    BaseException, like KeyboardInterrupt, so that no ``except Exception`` on the way swallows
    it. ``signum`` is the signal that arrived."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def raise_stop(signum: int, _frame=None) -> None:
    """A signal handler that raises :class:`Stop`."""
    raise Stop(signum)


@contextmanager
def _installed(handler: _Handler, old: dict[int, _Handler]):
    """Install ``handler`` for SIGINT and SIGTERM on the main thread, recording in ``old`` each
    handler it replaces as it goes (so that a signal meanwhile, and the handler itself, find every
    one to put back), and restore them on exit. Does nothing off the main thread."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextmanager
def interrupts_raise():
    """Within the block, SIGINT and SIGTERM raise an internal exception (as SIGINT raises
    KeyboardInterrupt by default, and SIGTERM too instead of killing the process), so that the
    phase they stop can be named and what was kept reported: the caller catches :class:`Stop`
    and raises :class:`~torchprox.errors.Interrupted`. No-op off the main thread."""
    with _installed(raise_stop, {}):
        yield


@contextmanager
def signals_to_flag(flag: dict[str, int]):
    """The first SIGINT/SIGTERM sets ``flag["signal"]`` instead of stopping the run; the loop then
    checkpoints and stops after the current iteration. The previous handlers come back on that
    first signal and on exit, so a second signal stops at once (Ctrl-C twice). (Signals can only
    be handled on the main thread: elsewhere the run has no handler.)"""
    old: dict[int, _Handler] = {}

    def handler(signum, _frame):
        flag["signal"] = signum
        for s, h in old.items():
            signal.signal(s, h)

    with _installed(handler, old):
        yield
