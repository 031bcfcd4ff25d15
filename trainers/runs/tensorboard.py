"""TensorBoard for the runs: one place that asks for the ``[learn]`` extra (TensorBoard itself)."""

from __future__ import annotations

import os
from typing import Any

from torchprox.errors import require_extra
from torchprox.social import SocialModel

__all__ = ["mf_scalars", "summary_writer"]


def summary_writer(logdir: str | os.PathLike, **kwargs: Any) -> Any:
    """A ``torch.utils.tensorboard.SummaryWriter`` on ``logdir`` (``kwargs`` passed on, e.g.
    ``purge_step``), or :class:`~torchprox.errors.MissingExtraError` naming the ``[learn]`` extra
    when TensorBoard is not installed."""
    module = require_extra("torch.utils.tensorboard", "learn", "TensorBoard logging", "tensorboard")
    return module.SummaryWriter(str(logdir), **kwargs)


def mf_scalars(model: SocialModel) -> dict[str, float]:
    """``mf/<input>/<term>/<parameter>`` -> value for every MF parameter of ``model``'s FIS, the
    output's as ``mf/lateral_spread/...``: the scalars ``learn`` and ``fit`` log to TensorBoard."""
    out: dict[str, float] = {}
    spec = model.fis.spec()
    for var in [*spec["inputs"], {**spec["output"], "name": "lateral_spread"}]:
        for term, s in var["terms"].items():
            for k, v in s.items():
                if k != "type":
                    out[f"mf/{var['name']}/{term}/{k}"] = float(v)
    return out
