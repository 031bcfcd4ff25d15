"""Argument checks shared by the public entry points (private).

Each check raises :class:`~torchprox.errors.InvalidInputError` naming the argument. Checks are
skipped while tracing (ONNX export, ``torch.compile``), where data-dependent Python branches are
not allowed; the traced graph is only ever fed through the validated eager API or by a consumer
that owns its inputs.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .errors import InvalidInputError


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
    if t.dim() < 1 or t.shape[-1] != size:
        raise InvalidInputError(f"{name} must have shape (..., {size}) [{what}], got {tuple(t.shape)}")


def broadcast(names: tuple[str, ...], *tensors: torch.Tensor) -> list[torch.Tensor]:
    try:
        return list(torch.broadcast_tensors(*tensors))
    except RuntimeError:
        shapes = ", ".join(f"{n}{tuple(t.shape)}" for n, t in zip(names, tensors))
        raise InvalidInputError(f"shapes do not broadcast: {shapes}") from None


def as_number(name: str, value, *, lo: float | None = None, strict: bool = False) -> float:
    """A finite real number (bool refused), optionally ``> lo`` (``strict``) or ``>= lo``."""
    if isinstance(value, bool):
        raise InvalidInputError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (lo is not None and (v <= lo if strict else v < lo)):
        bound = "" if lo is None else f" {'>' if strict else '>='} {lo:g}"
        raise InvalidInputError(f"{name} must be a finite number{bound}, got {value!r}")
    return v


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
