"""How long a run will take, said before it starts: :func:`run_seconds`, :func:`describe`.

Long commands (``learn``, ``compare``) print what they will run and this estimate at their start;
their progress bars then show the time left as measured. The estimate is the run's iterations
times a per-iteration cost measured on a reference machine (:data:`STEP_SECONDS`), which scales
with the people an iteration asks under noise. It is an order of magnitude, not a promise: a
busy machine takes 1.5-2x longer, a faster one less.

The costs were measured on one torch thread of this project's 2-core x86 build machine, on
the default ``learning`` scenario (five people), with ``.venv/bin/python
experiments/bench_steps.py`` (which prints the same table from a fresh measurement).
"""

from __future__ import annotations

__all__ = ["STEP_SECONDS", "describe", "run_seconds"]

#: learner -> (seconds per iteration with noise-free people and a warm reward cache, seconds per
#: iteration *per person asked* under noise). An RL iteration under noise is one episode with
#: every person of the task; a gradient iteration is always one (its fit grows with the answers:
#: the figure is the mean over its default 20-episode run); the oracle asks nobody. Measured
#: 2026-12-22 (``experiments/bench_steps.py --cache-dir tests/data``); the RL learners' noisy
#: costs again after the noisy step was made about 3.7x cheaper (windowed L_opt).
STEP_SECONDS: dict[str, tuple[float, float]] = {
    "q": (0.006, 0.020),
    "r": (0.006, 0.018),
    "dqn": (0.018, 0.018),
    "ac": (0.011, 0.020),
    "gradient": (0.76, 0.13),
    # the learners that set method apart from signal, measured the same way while three other
    # jobs shared the two cores (so their estimates err long)
    "q-answers": (0.011, 0.003),
    "dqn-answers": (0.022, 0.004),
    "gradient-reward": (0.021, 0.036),
    "oracle": (0.013, 0.013),
}


def run_seconds(trainer: str, iterations: int, *, people: int, noisy: bool) -> float:
    """The estimated wall time (s) of ``iterations`` iterations of ``trainer`` on a task with
    ``people`` people, under noise or not (:data:`STEP_SECONDS`; an unknown learner costs as
    ``q``). Set-up, the final evaluation and the figures add some 10-20 s a run."""
    free, per_person = STEP_SECONDS.get(trainer, STEP_SECONDS["q"])
    if trainer == "gradient":
        per = free if not noisy else per_person * people
        return iterations * per
    return iterations * (per_person * people if noisy and trainer != "oracle" else free)


def describe(seconds: float) -> str:
    """``"about 40 s"``, ``"about 12 min"``, ``"about 2.5 h"``."""
    if seconds < 90:
        return f"about {max(1, round(seconds))} s"
    if seconds < 90 * 60:
        return f"about {round(seconds / 60)} min"
    return f"about {seconds / 3600:.1f} h"
