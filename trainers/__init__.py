"""Learners on top of :mod:`torchprox` (thesis ch. 4).

This package depends on torchprox's public names only, never the reverse:

* :mod:`trainers.learner`: the learner protocol (:class:`Learner`) and the registry of learners
  by name (:data:`LEARNERS`), which every command reads;
* :mod:`trainers.config`: the learners' settings (TorchRL-free);
* :mod:`trainers.env`: the tuning problem as a TorchRL environment (``TuningEnv``);
* :mod:`trainers.tabular`: tabular Q-learning and R-learning (Algorithms 4, 5);
* :mod:`trainers.deep`: DQN and actor-critic built from TorchRL (Algorithms 7, 6);
* :mod:`trainers.gradient`: the maximum-likelihood fit of people's answers (the default learner);
* :mod:`trainers.oracle`: gradient descent on a surrogate that reads the hidden model (a
  white-box upper bound, impossible with real people);
* :mod:`trainers.approach_study`: the approach study (thesis §5.2), ``torchprox approach``;
* :mod:`trainers.run`: one learning run as ``torchprox learn`` runs it (TensorBoard,
  checkpoints, resume);
* :mod:`trainers.compare`: every learner on the same people over seeds and noise levels,
  ``torchprox compare`` (and Table 4.1 in the thesis' protocol);
* :mod:`trainers.fit`: a model from a feedback log alone, ``torchprox fit``;
* :mod:`trainers.survey`: a simulated data collection, ``torchprox survey``.

Every learner is given a feedback source (:mod:`torchprox.feedback`) and never the people's
hidden model (SPEC decision 19, docs/model.md §6).
"""

from .learner import LEARNERS, Learner

__all__ = ["LEARNERS", "Learner"]
