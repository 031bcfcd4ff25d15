"""Learners and runs on top of :mod:`torchprox` (thesis ch. 4 and 5).

This package depends on torchprox's public names only, never the reverse, and within it runs
import learners, never the other way:

* :mod:`trainers.learners`: the learners and their registry :data:`LEARNERS` (tabular Q and R,
  TorchRL DQN and actor-critic, the gradient learner, the labelled oracle, the approach study's
  gradient learner), their settings and the TorchRL environment;
* :mod:`trainers.runs`: what the commands run (``learn``, ``compare``, ``fit``, ``survey``,
  ``approach``, ``crowd``), the one output-folder protocol, workers and interrupts;
* :mod:`trainers.cli`: the ``torchprox`` command line, above both.

Every learner is given a feedback source (:mod:`torchprox.feedback`) and never the people's
hidden model (decision 19, docs/decisions.md).
"""

from typing import Any

__all__ = ["LEARNERS", "Learner"]


def __getattr__(name: str) -> Any:
    """``LEARNERS`` and ``Learner``, imported on first use (PEP 562), so that importing a module of
    this package (the command's entry point, :mod:`trainers._launch`) does not load torch first."""
    if name in __all__:
        from trainers import learners

        return getattr(learners, name)
    raise AttributeError(f"module 'trainers' has no attribute {name!r}")
