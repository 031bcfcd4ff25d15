"""Exceptions raised by torchprox.

Every error caused by bad input is a :class:`ValueError` subclass whose message names the
argument and the problem, so callers can catch ``ValueError`` without knowing torchprox.
"""

from __future__ import annotations

__all__ = ["InvalidInputError", "ModelFormatError", "TorchproxError"]


class TorchproxError(Exception):
    """Base class of every exception torchprox raises on purpose."""


class InvalidInputError(TorchproxError, ValueError):
    """An argument has the wrong shape, dtype, range, or contains NaN/inf."""


class ModelFormatError(TorchproxError, ValueError):
    """A model file is truncated, is not a torchprox document, has an unknown version, or an
    unsupported suffix was asked for."""
