"""One output-folder protocol for every command that writes a folder (``learn``, ``fit``, ``survey``,
``compare``, ``approach``, ``crowd``, ``render``, ``plan``, ``export``).

A command names what its run writes (:class:`RunFolder`) and claims the folder before any work
(:meth:`RunFolder.claim`):

1. ``overwrite`` and ``resume`` exclude each other;
2. ``--out`` must be a folder (or not exist yet), and one this process can write into: it is
   created and a probe file written and removed, so that a read-only folder fails now, by name,
   not after the first hour of work;
3. a folder that holds any of the run's outputs holds a run: it is refused
   (:class:`~torchprox.errors.OutputExistsError`) unless ``overwrite`` (start afresh) or, for a
   command that can, ``resume`` (go on);
4. ``resume`` needs the run's ``marker`` (``checkpoint.pt``) where the command has one;
5. ``overwrite`` deletes exactly the outputs present (the summary first and the marker last, so
   that a deletion stopped half-way leaves a visibly incomplete run) and nothing else.

The run then writes its files atomically (:mod:`torchprox.io`) and its summary last
(:meth:`RunFolder.mark_incomplete` removes a stale one first): a folder with a summary holds a
finished run, one without it an unfinished one.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from torchprox.errors import InvalidInputError, OutputExistsError

__all__ = ["RunFolder", "check_writable"]


def check_writable(folder: Path, what: str = "--out") -> None:
    """Create ``folder`` (with its parents) and write and remove a probe file in it, or raise an
    :class:`~torchprox.errors.InvalidInputError` that names ``what`` and the folder."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise InvalidInputError(f"cannot write to {what} {str(folder)!r}: {exc.strerror or exc}") from None


def _listed(names: list[str]) -> str:
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


@dataclass(frozen=True)
class RunFolder:
    """The output folder of one command's run (module docstring).

    Attributes:
        path: the folder (``--out``).
        what: what a run of the command is called in messages: ``"a run"``, ``"a fit"``, ...
        outputs: the names (files or folders) a run writes into ``path``: a folder holding any of
            them holds a run, and ``overwrite`` deletes exactly these.
        summary: the file the run writes last (in ``outputs``), or None.
        resumable: whether the command takes ``resume``.
        marker: the file a run must have written for ``resume`` to go on (in ``outputs``), or None
            (a resume of an empty folder then starts the run).
    """

    path: Path
    what: str
    outputs: tuple[str, ...]
    summary: str | None = None
    resumable: bool = False
    marker: str | None = None

    def held(self) -> list[str]:
        """The outputs present in :attr:`path`, in :attr:`outputs`' order."""
        return [n for n in self.outputs if (self.path / n).exists() or (self.path / n).is_symlink()]

    def claim(self, *, overwrite: bool = False, resume: bool = False) -> list[str]:
        """Check and prepare :attr:`path` for a run, before any work (module docstring, steps
        1-5). Returns the outputs that were present.

        Raises:
            InvalidInputError: both flags; ``--out`` is a file or cannot be written; ``resume``
                without the marker.
            OutputExistsError: the folder holds a run and neither flag allows going on.
        """
        if overwrite and resume:
            raise InvalidInputError("resume and overwrite exclude each other")
        if resume and not self.resumable:
            raise InvalidInputError(f"this command cannot resume {self.what}")
        if self.path.exists() and not self.path.is_dir():
            raise InvalidInputError(f"--out {str(self.path)!r} is a file, not a folder")
        held = self.held()
        if held and not (overwrite or resume):
            go_on = "--resume to complete it, --overwrite to start it afresh" if self.resumable else \
                "--overwrite to replace it"
            raise OutputExistsError(f"{self.path} already holds {self.what} ({_listed(held)}): pass {go_on}, or "
                                    "choose another --out")
        if resume and self.marker is not None and not (self.path / self.marker).exists():
            extra = f" (it holds {_listed(held)}: a run that failed before its first {self.marker}; --overwrite " \
                    "starts it afresh)" if held else ""
            raise InvalidInputError(f"--resume: {self.path} holds no {self.marker}{extra}; start the run without "
                                    "--resume")
        check_writable(self.path)
        if overwrite:
            for name in sorted(held, key=lambda n: (n != self.summary, n == self.marker)):
                p = self.path / name
                shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        return held

    def mark_incomplete(self) -> None:
        """Remove the summary of an earlier (or the resumed) run, so that the folder reads as
        unfinished until this run writes its summary, last."""
        if self.summary is not None:
            (self.path / self.summary).unlink(missing_ok=True)
