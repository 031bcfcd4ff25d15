"""What the ``torchprox`` commands run; each imports learners, never the other way.

* :mod:`~trainers.runs.learn`: one learning run (``torchprox learn``: TensorBoard, checkpoints,
  resume);
* :mod:`~trainers.runs.compare`: every learner on the same people over seeds and noise levels
  (``torchprox compare``);
* :mod:`~trainers.runs.fit`: a model from a feedback log alone (``torchprox fit``);
* :mod:`~trainers.runs.survey`: a simulated data collection (``torchprox survey``);
* :mod:`~trainers.runs.approach_study`: the approach study, thesis §5.2 (``torchprox approach``);
* :mod:`~trainers.runs.crowd_episodes`: closed-loop episodes among walking people
  (``torchprox crowd``);
* :mod:`~trainers.runs.parallel`, :mod:`~trainers.runs.interrupts`: worker processes and
  SIGINT/SIGTERM handling shared by the runs.
"""
