"""TensorBoard for the runs: one place that asks for the ``[learn]`` extra (TensorBoard itself)."""

from __future__ import annotations

import os
from typing import Any

from torchprox.errors import require_extra

__all__ = ["summary_writer"]


def summary_writer(logdir: str | os.PathLike, **kwargs: Any) -> Any:
    """A ``torch.utils.tensorboard.SummaryWriter`` on ``logdir`` (``kwargs`` passed on, e.g.
    ``purge_step``), or :class:`~torchprox.errors.MissingExtraError` naming the ``[learn]`` extra
    when TensorBoard is not installed."""
    module = require_extra("torch.utils.tensorboard", "learn", "TensorBoard logging", "tensorboard")
    return module.SummaryWriter(str(logdir), **kwargs)
