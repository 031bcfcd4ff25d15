"""Exceptions raised by torchprox.

Every error caused by bad input is a :class:`ValueError` subclass whose message names the
argument and the problem, so callers can catch ``ValueError`` without knowing torchprox.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["FileFormatError", "Interrupted", "InvalidInputError", "MissingExtraError", "ModelFormatError",
           "OutputExistsError", "TorchproxError", "require_extra"]


class TorchproxError(Exception):
    """Base class of every exception torchprox raises on purpose."""


class InvalidInputError(TorchproxError, ValueError):
    """An argument has the wrong shape, dtype, range, or contains NaN/inf."""


class FileFormatError(TorchproxError, ValueError):
    """A file torchprox reads (model, scenario, reward cache, checkpoint, run config,
    participants) is unreadable, truncated, not standard JSON, of an unknown version, or holds a
    field with a wrong type or value. The message names the file and the field."""


class ModelFormatError(FileFormatError):
    """A model file is truncated, is not a torchprox document, has an unknown version, or an
    unsupported suffix was asked for."""


class OutputExistsError(InvalidInputError):
    """An output (a run folder, an export file) already exists and overwriting it was not asked for."""


class Interrupted(TorchproxError):
    """SIGINT (Ctrl-C) or SIGTERM stopped a command; the message says what was kept and how to
    go on (``--resume``). ``signum`` is the signal's number: the command line exits with
    ``128 + signum`` (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, message: str, signum: int = 2) -> None:
        super().__init__(message)
        self.signum = int(signum)

    def __reduce__(self):  # crosses process boundaries (compare's workers) with its signal
        return (type(self), (str(self), self.signum))


class MissingExtraError(TorchproxError, ImportError):
    """A feature needs an optional dependency that is not installed; the message names the
    feature, the missing package and the extra that installs it (``pip install 'torchprox[X]'``)."""


def require_extra(module: str, extra: str, feature: str, package: str | None = None) -> ModuleType:
    """Import and return ``module``, or raise :class:`MissingExtraError` saying that ``feature``
    needs the optional extra ``extra`` (``[learn]``: TorchRL, tensordict and TensorBoard;
    ``[crowd]``: socialforce; ``[onnx]``: onnx, onnxscript and onnxruntime; ``[bag]``: rosbags;
    ``[all]``: every one).
    ``package``: the PyPI name to report (default: the module's top-level name)."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        name = package or module.split(".")[0]
        raise MissingExtraError(f"{feature} needs the optional package {name!r}, which is not installed: "
                                f"pip install 'torchprox[{extra}]' (or 'torchprox[all]')") from e
