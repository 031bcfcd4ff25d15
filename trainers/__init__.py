"""Learners on top of :mod:`torchprox` (thesis ch. 4).

This package depends on torchprox's public names only, never the reverse:

* :mod:`trainers.learner`: the learner protocol (:class:`Learner`) and the registry of learners
  by name (:data:`LEARNERS`), which every command reads;
* :mod:`trainers.config`: the learners' settings (TorchRL-free);
* :mod:`trainers.env`: the tuning problem as a TorchRL environment (``TuningEnv``);
* :mod:`trainers.tabular`: tabular Q-learning and R-learning (Algorithms 4, 5);
* :mod:`trainers.deep`: DQN and actor-critic built from TorchRL (Algorithms 7, 6);
* :mod:`trainers.gradient`: gradient descent on the differentiable feedback surrogate;
* :mod:`trainers.approach_study`: the approach study (thesis §5.2), ``torchprox approach``;
* :mod:`trainers.run`: one learning run as ``torchprox learn`` runs it (TensorBoard,
  checkpoints, resume);
* :mod:`trainers.compare`: every learner over seeds, ``torchprox compare`` (Table 4.1).
"""

from .learner import LEARNERS, Learner

__all__ = ["LEARNERS", "Learner"]
