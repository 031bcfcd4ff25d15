"""Membership functions (thesis §2.2.1, eqs. 3.7-3.10) as learnable ``nn.Module`` s.

Constraints are kept by :mod:`torch.nn.utils.parametrize`: a positive quantity (a standard
deviation, a sigmoid's steepness) is stored as an unconstrained raw parameter ``r`` and read as
``softplus(r) + floor``, so every optimiser step leaves it valid and its gradient never vanishes
at the boundary the way clamping would. A sigmoid's direction (rising or falling) is a fixed sign,
so a learned "Male" set cannot silently turn into a "Female" one.

Each MF maps a tensor of any shape to memberships in [0, 1] of the same shape, in the module's
dtype. Parameters are 0-d tensors; ``spec()`` gives plain floats for export and
``from_spec`` rebuilds the module.
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils import parametrize

from .errors import InvalidInputError, ModelFormatError
from .validate import brief, finite_real

__all__ = ["MIN_SD", "MIN_STEEPNESS", "GaussianMF", "MembershipFunction", "Positive", "SigmoidMF", "mf_from_spec"]

#: Default floor of a sigmoid's steepness ``|a|`` (1/input-unit): ``SigmoidMF(min_steepness=)``.
MIN_STEEPNESS = 1e-3
#: Default floor of a Gaussian's standard deviation (input units): ``GaussianMF(min_sd=)``.
MIN_SD = 1e-4


class Positive(nn.Module):
    """Parametrization ``value = softplus(raw) + floor`` (strictly greater than ``floor``).

    ``right_inverse`` maps a value back to its raw parameter and refuses values at or below the
    floor with :class:`~torchprox.errors.InvalidInputError`.
    """

    def __init__(self, floor: float) -> None:
        super().__init__()
        self.floor = float(floor)

    def forward(self, raw: torch.Tensor) -> torch.Tensor:
        return F.softplus(raw) + self.floor

    def right_inverse(self, value: torch.Tensor) -> torch.Tensor:
        v = value - self.floor
        if bool((v <= 0).any()):
            raise InvalidInputError(f"value must be > {self.floor}, got {value.min().item():.6g}")
        # inverse softplus, stable for large and small v: log(expm1(v)) = v + log(-expm1(-v))
        return v + torch.log(-torch.expm1(-v))


def _scalar(name: str, value: Any) -> torch.Tensor:
    # built in float64 and cast once at the end, so a float32 module holds the float32 rounding of
    # the exact value rather than a value that went through softplus in float32
    t = torch.as_tensor(value, dtype=torch.float64).clone()
    if t.dim() != 0:
        raise InvalidInputError(f"{name} must be a scalar, got shape {tuple(t.shape)}")
    if not math.isfinite(float(t)):
        raise InvalidInputError(f"{name} must be finite, got {float(t)}")
    return t


def value(t: torch.Tensor) -> float:
    """A 0-d tensor (parameter or not) as a Python float."""
    return float(t.detach())


class MembershipFunction(nn.Module):
    """Base class: ``forward(x) -> mu(x)``, same shape as ``x``, values in [0, 1]."""

    kind: str = ""

    def spec(self) -> dict[str, Any]:
        """Plain-float description, e.g. ``{"type": "gaussian", "mean": 0.5, "sd": 0.15}``."""
        raise NotImplementedError

    def extra_repr(self) -> str:
        return ", ".join(f"{k}={v:.6g}" for k, v in self.spec().items() if k != "type")


class SigmoidMF(MembershipFunction):
    """Sigmoid MF, eqs. 3.7/3.8: ``mu(x) = 1 / (1 + exp(-a (x - c)))``.

    Args:
        center: inflection point ``c`` (units of the input: 1 for gender, metres for distance).
        slope: steepness ``a`` in 1/input-unit; its sign (rising > 0, falling < 0) is fixed, its
            magnitude is learnable and kept above ``min_steepness`` by :class:`Positive`.
        min_steepness: floor of ``|a|``.
        dtype, device: of the parameters (default: torch's default dtype, CPU).

    Attributes:
        center: learnable 0-d parameter ``c``.
        steepness: ``|a|``, parametrized positive; ``slope`` = ``sign * steepness``.
    """

    kind = "sigmoid"
    sign: torch.Tensor  # a buffer: +1 rising, -1 falling

    def __init__(self, center: float, slope: float, *, min_steepness: float = MIN_STEEPNESS, dtype=None,
                 device=None) -> None:
        super().__init__()
        c = _scalar("center", center)
        a = _scalar("slope", slope)
        if abs(float(a)) <= min_steepness:
            raise InvalidInputError(f"slope must satisfy |slope| > {min_steepness}, got {float(a)}")
        self.center = nn.Parameter(c)
        self.register_buffer("sign", torch.sign(a))
        self.steepness = nn.Parameter(a.abs())
        parametrize.register_parametrization(self, "steepness", Positive(min_steepness))
        self.to(dtype=dtype or torch.get_default_dtype(), device=device)

    @property
    def slope(self) -> torch.Tensor:
        return self.sign * self.steepness

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.slope * (x - self.center))

    def spec(self) -> dict[str, Any]:
        return {"type": self.kind, "center": value(self.center), "slope": value(self.slope)}


class GaussianMF(MembershipFunction):
    """Gaussian MF, eqs. 3.9/3.10: ``mu(x) = exp(-(x - m)^2 / (2 s^2))``.

    Args:
        mean: centre ``m`` (input units), learnable and unconstrained.
        sd: standard deviation ``s`` (input units), learnable, kept above ``min_sd``.
        min_sd: floor of ``s``.
        dtype, device: of the parameters (default: torch's default dtype, CPU).
    """

    kind = "gaussian"

    def __init__(self, mean: float, sd: float, *, min_sd: float = MIN_SD, dtype=None, device=None) -> None:
        super().__init__()
        m = _scalar("mean", mean)
        s = _scalar("sd", sd)
        if float(s) <= min_sd:
            raise InvalidInputError(f"sd must be > {min_sd}, got {float(s)}")
        self.mean = nn.Parameter(m)
        self.sd = nn.Parameter(s)
        parametrize.register_parametrization(self, "sd", Positive(min_sd))
        self.to(dtype=dtype or torch.get_default_dtype(), device=device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = (x - self.mean) / self.sd
        return torch.exp(-0.5 * z * z)

    def spec(self) -> dict[str, Any]:
        return {"type": self.kind, "mean": value(self.mean), "sd": value(self.sd)}


MF_KINDS: dict[str, tuple[type[MembershipFunction], tuple[str, ...]]] = {
    "sigmoid": (SigmoidMF, ("center", "slope")),
    "gaussian": (GaussianMF, ("mean", "sd")),
}


def mf_from_spec(spec: dict[str, Any], *, dtype=None, device=None,
                 source: str = "membership function") -> MembershipFunction:
    """Build an MF from :meth:`MembershipFunction.spec` output; ``source`` names the spec in
    error messages (e.g. ``"model.json: spec.fis.inputs[0].terms.M"``).

    Every field must be a real JSON/Python number (a bool or a numeric string is refused) and
    finite; a Gaussian's ``sd`` must exceed :data:`MIN_SD`, a sigmoid's ``|slope|``
    :data:`MIN_STEEPNESS`.

    Raises:
        ModelFormatError: not an object, unknown ``type``, missing/extra fields, a field that is
            not a finite number or out of its range; the message names ``source`` and the field.
    """
    cls, values = check_mf_spec(spec, source)
    try:
        return cls(*values, dtype=dtype, device=device)
    except InvalidInputError as exc:
        raise ModelFormatError(f"{source}: {exc}") from None


def check_mf_spec(spec: Any, source: str) -> tuple[type[MembershipFunction], list[float]]:
    """The class and float parameters an MF spec describes (:func:`mf_from_spec`'s checks)."""
    if not isinstance(spec, dict):
        raise ModelFormatError(f"{source}: must be an object {{\"type\": ..., <parameters>}}, got {brief(spec)}")
    kind = spec.get("type")
    if not isinstance(kind, str) or kind not in MF_KINDS:
        raise ModelFormatError(f"{source}.type: unknown membership function type {brief(kind)}; "
                               f"known types: {sorted(MF_KINDS)}")
    cls, fields = MF_KINDS[kind]
    keys = set(spec) - {"type"}
    if keys != set(fields):
        raise ModelFormatError(f"{source}: a {kind} MF needs fields {list(fields)}, "
                               f"got {brief(sorted(map(str, keys)))}")
    values = []
    for f in fields:
        x = finite_real(spec[f])
        if x is None:
            raise ModelFormatError(f"{source}.{f}: must be a finite number, got {brief(spec[f])}")
        values.append(x)
    if kind == "gaussian" and not values[1] > MIN_SD:
        raise ModelFormatError(f"{source}.sd: must be > {MIN_SD} (input units), got {values[1]!r}")
    if kind == "sigmoid" and not abs(values[1]) > MIN_STEEPNESS:
        raise ModelFormatError(f"{source}.slope: must satisfy |slope| > {MIN_STEEPNESS}, got {values[1]!r}")
    return cls, values
