"""The learners (thesis ch. 4, §5.2) and the registry every command reads.

* :mod:`~trainers.learners.base`: the :class:`Learner` protocol, :data:`LEARNERS` (imports a
  learner's module only when it is looked up) and helpers every learner shares;
* :mod:`~trainers.learners.config`: the learners' settings, one dataclass each (TorchRL-free);
* :mod:`~trainers.learners.env`: the tuning problem as a TorchRL environment (``TuningEnv``);
* :mod:`~trainers.learners.tabular`: tabular Q-learning and R-learning (Algorithms 4, 5);
* :mod:`~trainers.learners.deep`: DQN and actor-critic built from TorchRL (Algorithms 7, 6);
* :mod:`~trainers.learners.gradient`: the maximum-likelihood fit of people's answers (the default);
* :mod:`~trainers.learners.approach`: the approach study's gradient learner (one participant);
* :mod:`~trainers.learners.oracle`: gradient descent on a surrogate that reads the hidden model
  (a white-box upper bound, impossible with real people, labelled so everywhere).
"""

from trainers.learners.base import LEARNERS, Learner, build_learner

__all__ = ["LEARNERS", "Learner", "build_learner"]
