"""Field checks shared by the trainers' config dataclasses (private)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

from torchprox.errors import InvalidInputError

NUMBER = (int, float)


def check_fields(obj, specs: Iterable[tuple[str, type | tuple[type, ...], Callable[[object], bool], str]]) -> None:
    """For each ``(field, types, ok, what)``: the field's value must be an instance of ``types``
    (never a bool, never NaN) for which ``ok`` holds; else :class:`InvalidInputError`
    ``"<Class>.<field> must be <what>, got <value>"``."""
    name = type(obj).__name__
    for field_name, kind, ok, what in specs:
        v = getattr(obj, field_name)
        if isinstance(v, bool) or not isinstance(v, kind) or (isinstance(v, float) and math.isnan(v)) or not ok(v):
            raise InvalidInputError(f"{name}.{field_name} must be {what}, got {v!r}")
