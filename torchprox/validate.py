"""Argument checks: the one validation vocabulary of torchprox and the trainers built on it.

Every check raises :class:`~torchprox.errors.InvalidInputError` (a ``ValueError``) whose message
reads ``"<name> must be <what>, got <value>"``. Scalars: :func:`check_number`, :func:`check_int`,
:func:`check_bool`, :func:`check_choice`, :func:`check_instance`, and :class:`FieldChecks` for a
dataclass's ``__post_init__`` (it names the field ``Class.field``). Tensors and arrays:
:func:`as_float_tensor`, :func:`check_finite`, :func:`check_range`, :func:`check_last_dim`,
:func:`broadcast`, :func:`as_array`, :func:`as_point`, :func:`as_path`.

Tensor checks are skipped while tracing (ONNX export, ``torch.compile``), where data-dependent
Python branches are not allowed; the traced graph is only ever fed through the validated eager API
or by a consumer that owns its inputs.
"""

from __future__ import annotations

import math
import numbers
import reprlib
from collections.abc import Iterable
from typing import Any

import numpy as np
import torch

from .errors import InvalidInputError

__all__ = ["FieldChecks", "as_array", "as_float_tensor", "as_number", "as_path", "as_point", "brief", "broadcast",
           "check_bool", "check_choice", "check_finite", "check_instance", "check_int", "check_last_dim", "check_names",
           "check_number", "check_range", "check_text", "finite_real", "is_int", "is_real", "tracing"]


def finite_real(v: Any) -> float | None:
    """``v`` as a finite float, or None if it is not a finite real number (bools are not numbers)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        return None
    try:
        x = float(v)
    except OverflowError:  # an int beyond float range
        return None
    return x if math.isfinite(x) else None


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxdict, _SHORT.maxlist, _SHORT.maxstring, _SHORT.maxother = 2, 4, 4, 40, 40


def brief(value: Any) -> str:
    """A short ``repr`` of ``value`` for error messages about untrusted documents (a field may hold
    megabytes, or an int too long to print)."""
    try:
        return _SHORT.repr(value)
    except (ValueError, RecursionError):  # ints past the str-conversion limit
        return f"<{type(value).__name__}>"


def _fail(name: str, what: str, value: Any) -> InvalidInputError:
    return InvalidInputError(f"{name} must be {what}, got {value!r}")


def is_int(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy integer (never a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_real(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy real number (never a bool; NaN and inf included)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _bounds(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f" {'<' if hi_open else '<='} {hi:g}"
    return ""


def check_number(name: str, value: Any, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
                 hi_open: bool = False, finite: bool = True, what: str | None = None) -> float:
    """``value`` as a float: a real number (a bool or NaN is refused), finite unless ``finite`` is
    False, and within ``lo``/``hi`` (open ends with ``lo_open``/``hi_open``; either may be None).

    Args:
        name: what the message calls the value (an argument or ``Class.field``).
        value: the value to check.
        lo, hi: the bounds, or None for none.
        lo_open, hi_open: whether each bound is excluded.
        finite: refuse infinities too.
        what: replaces the generated description in the message (for units: ``"a finite number
            of metres > 0"``).

    Returns:
        The value as a float.

    Raises:
        InvalidInputError: the value is not such a number.
    """
    kind = "a finite number" if finite else "a number"
    desc = what or kind + _bounds(lo, hi, lo_open, hi_open)
    if not is_real(value) or math.isnan(float(value)) or (finite and not math.isfinite(float(value))):
        raise _fail(name, desc, value)
    v = float(value)
    if (lo is not None and (v <= lo if lo_open else v < lo)) or (hi is not None and (v >= hi if hi_open else v > hi)):
        raise _fail(name, desc, value)
    return v


def check_int(name: str, value: Any, *, at_least: int | None = None, at_most: int | None = None,
              what: str | None = None) -> int:
    """``value`` as an int: a Python or numpy integer (a bool or a float is refused) in
    ``[at_least, at_most]`` (either may be None).

    Returns:
        The value as a Python int.

    Raises:
        InvalidInputError: the value is not such an int (``what`` replaces the generated
            description in the message).
    """
    desc = what or "an int" + _bounds(at_least, at_most, False, False)
    if not is_int(value) or (at_least is not None and value < at_least) or (at_most is not None and value > at_most):
        raise _fail(name, desc, value)
    return int(value)


def check_bool(name: str, value: Any) -> bool:
    """``value``, which must be a bool (Python or numpy; 0 and 1 are refused)."""
    if not isinstance(value, (bool, np.bool_)):
        raise _fail(name, "a bool", value)
    return bool(value)


def check_text(name: str, value: Any) -> str:
    """``value``, which must be a non-empty string."""
    if not isinstance(value, str) or not value:
        raise _fail(name, "a non-empty string", value)
    return value


def check_choice(name: str, value: Any, choices: Iterable[Any]) -> Any:
    """``value``, which must be one of ``choices`` (compared with ``==``, bools never match numbers)."""
    options = tuple(choices)
    if isinstance(value, bool) or not any(type(value) is type(c) and value == c for c in options):
        raise _fail(name, f"one of {options}", value)
    return value


def check_names(name: str, values: Iterable[Any], choices: Iterable[Any]) -> tuple[Any, ...]:
    """``values`` as a tuple: one or more distinct members of ``choices`` (a selection of
    learners, say)."""
    got, options = tuple(values), tuple(choices)
    if not got or len(set(got)) != len(got) or any(v not in options for v in got):
        raise _fail(name, f"one or more distinct names from {options}", list(got))
    return got


def check_instance(name: str, value: Any, kind: type | tuple[type, ...], what: str | None = None) -> Any:
    """``value``, which must be an instance of ``kind``; the message names the type it got."""
    if not isinstance(value, kind):
        desc = what or ("a " + (kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)))
        raise InvalidInputError(f"{name} must be {desc}, got {type(value).__name__}")
    return value


class FieldChecks:
    """The checks above for the fields of one object, named ``Class.field`` in messages.

    Args:
        obj: usually a frozen dataclass, from its ``__post_init__``.

    Examples:
        >>> from dataclasses import dataclass
        >>> @dataclass(frozen=True)
        ... class Settings:
        ...     lr: float = 0.01
        ...     def __post_init__(self):
        ...         FieldChecks(self).number("lr", lo=0, lo_open=True)
        >>> Settings(lr=-1.0)
        Traceback (most recent call last):
        ...
        torchprox.errors.InvalidInputError: Settings.lr must be a finite number > 0, got -1.0
    """

    def __init__(self, obj: Any) -> None:
        self.obj, self.prefix = obj, type(obj).__name__ + "."

    def fail(self, field: str, what: str) -> InvalidInputError:
        """The error for ``obj.field`` failing a check the helpers do not express (raise it)."""
        return _fail(self.prefix + field, what, getattr(self.obj, field))

    def number(self, field: str, **bounds: Any) -> float:
        """:func:`check_number` on ``obj.field``."""
        return check_number(self.prefix + field, getattr(self.obj, field), **bounds)

    def int(self, field: str, **bounds: Any) -> int:
        """:func:`check_int` on ``obj.field``."""
        return check_int(self.prefix + field, getattr(self.obj, field), **bounds)

    def bool(self, field: str) -> bool:
        """:func:`check_bool` on ``obj.field``."""
        return check_bool(self.prefix + field, getattr(self.obj, field))

    def text(self, field: str) -> str:
        """:func:`check_text` on ``obj.field``."""
        return check_text(self.prefix + field, getattr(self.obj, field))

    def choice(self, field: str, choices: Iterable[Any]) -> Any:
        """:func:`check_choice` on ``obj.field``."""
        return check_choice(self.prefix + field, getattr(self.obj, field), choices)


def tracing() -> bool:
    """True while torch.onnx, torch.jit or torch.compile is tracing."""
    return (
        torch.jit.is_tracing()
        or torch.onnx.is_in_onnx_export()
        or torch.compiler.is_compiling()
        or torch.compiler.is_exporting()
    )


def as_float_tensor(name: str, value, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Convert ``value`` to a floating tensor of ``dtype`` on ``device``.

    Integer, bool and complex tensors are refused: a social factor given as an int is almost
    always a units or encoding mistake.

    Raises:
        InvalidInputError: ``value`` is a tensor that is not floating-point, or is neither a number
            nor convertible to a tensor (the message names ``name``).
    """
    if isinstance(value, torch.Tensor):
        if not (value.is_floating_point()):
            raise InvalidInputError(f"{name} must be a floating-point tensor, got dtype {value.dtype}")
        return value.to(device=device, dtype=dtype)
    try:
        t = torch.as_tensor(value, dtype=torch.float64)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise InvalidInputError(f"{name} must be a number or a float tensor: {exc}") from None
    return t.to(device=device, dtype=dtype)


def check_finite(name: str, t: torch.Tensor) -> None:
    """Refuse a tensor holding NaN or infinite values (skipped while tracing)."""
    if tracing():
        return
    if not bool(torch.isfinite(t).all()):
        bad = "NaN" if bool(torch.isnan(t).any()) else "infinite values"
        raise InvalidInputError(f"{name} contains {bad}")


def check_range(name: str, t: torch.Tensor, lo: float | None, hi: float | None, unit: str = "") -> None:
    """Check finiteness and ``lo <= t <= hi`` (either bound may be None)."""
    check_finite(name, t)
    if tracing() or t.numel() == 0:
        return
    if lo is not None and bool((t < lo).any()):
        raise InvalidInputError(f"{name} must be >= {lo}{unit}, got a minimum of {t.min().item():.6g}{unit}")
    if hi is not None and bool((t > hi).any()):
        raise InvalidInputError(f"{name} must be <= {hi}{unit}, got a maximum of {t.max().item():.6g}{unit}")


def check_last_dim(name: str, t: torch.Tensor, size: int, what: str) -> None:
    """Refuse a tensor whose last dimension is not ``size`` (``what`` describes it: ``"x, y"``)."""
    if t.dim() < 1 or t.shape[-1] != size:
        raise InvalidInputError(f"{name} must have shape (..., {size}) [{what}], got {tuple(t.shape)}")


def broadcast(names: tuple[str, ...], *tensors: torch.Tensor) -> list[torch.Tensor]:
    """``torch.broadcast_tensors``, refusing shapes that do not broadcast with the names and shapes."""
    try:
        return list(torch.broadcast_tensors(*tensors))
    except RuntimeError:
        shapes = ", ".join(f"{n}{tuple(t.shape)}" for n, t in zip(names, tensors, strict=False))
        raise InvalidInputError(f"shapes do not broadcast: {shapes}") from None


def as_number(name: str, value, *, lo: float | None = None, strict: bool = False) -> float:
    """A finite real number (bool refused; a one-element tensor or array is taken as its value),
    optionally ``> lo`` (``strict``) or ``>= lo``: :func:`check_number`."""
    if isinstance(value, (torch.Tensor, np.ndarray)) and tuple(value.shape) == ():
        value = value.item()
    return check_number(name, value, lo=lo, lo_open=strict)


def as_array(name: str, value) -> np.ndarray:
    """A float64 numpy copy of a real-valued torch tensor, numpy array or nested sequence."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu()
        if not (value.is_floating_point() or value.dtype in (torch.int32, torch.int64)):
            raise InvalidInputError(f"{name} must be a real-valued array, got dtype {value.dtype}")
        value = value.double().numpy()
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a real-valued array, got {type(value).__name__}") from None


def as_point(name: str, value) -> np.ndarray:
    """(2,) float64 ``[x m, y m]``, finite."""
    try:
        p = as_array(name, value)
    except InvalidInputError:
        raise InvalidInputError(f"{name} must be two numbers (x, y) in metres, got {value!r}") from None
    if p.shape != (2,):
        raise InvalidInputError(f"{name} must be two numbers (x, y) in metres, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise InvalidInputError(f"{name} must be finite (no NaN or infinite values), got {p.tolist()}")
    return p


def as_path(name: str, value) -> np.ndarray:
    """(P, 2) float64 polyline ``[x m, y m]`` with P >= 1, finite."""
    p = as_array(name, value)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1:
        raise InvalidInputError(f"{name} must have shape (P, 2) [x m, y m] with P >= 1, got {p.shape}")
    if not np.isfinite(p).all():
        raise InvalidInputError(f"{name} contains NaN or infinite values")
    return p
