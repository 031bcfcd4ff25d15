"""Learners on top of :mod:`torchprox` (thesis ch. 4).

This package depends on torchprox's public names only, never the reverse. The tabular
Q-/R-learning, TorchRL DQN/actor-critic and gradient trainers land with the learning issue.
"""

__all__: list[str] = []
