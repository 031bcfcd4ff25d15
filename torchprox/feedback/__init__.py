"""People and what they say: the answers, simulated people, the feedback log, the sources a
learner is given, the likelihood fit, the approach study's participants and the RL tuning grid.

==================  ================================================================
module              role
==================  ================================================================
``answers``         the one vocabulary of answers, the stop convention, the answer model
``people``          noise, simulated people, the population, the survey design
``log``             the CSV feedback log (imports nothing above :mod:`torchprox.social`)
``sources``         :class:`FeedbackSource`: all a learner is given (decision 19)
``likelihood``      :func:`fit_answers`, :func:`search_means`, :func:`free_parameters`
``posterior``       how sure a fit is: :func:`means_posterior`, :func:`laplace_posterior`
``participants``    the approach study's participants (thesis §5.2)
``tuning``          the RL state grid and the ch. 4 reward with its cache (thesis §4.1)
==================  ================================================================

The names below are the package's public API; each lives in the module the table gives.
"""

from .answers import (
    ANSWER_REWARDS,
    ANSWERS,
    INTERACTION_RADIUS,
    PRIVATE_RADIUS,
    answer_code,
    answer_log_likelihood,
    answer_probabilities,
    answers_reward,
    base_under_head,
    head_offset,
    stop_for,
    stop_normalised_distance,
)
from .likelihood import fit_answers, free_parameters, search_means
from .log import (
    COLUMNS,
    LOG_VERSION,
    Interaction,
    InteractionLog,
    interaction_at_stop,
    parse_interactions,
    read_interactions,
    write_interactions,
)
from .people import (
    DEFAULT_NOISE,
    NOISE_FREE,
    POPULATION,
    Noise,
    SimulatedPeople,
    draw_people,
    held_out_map_error,
    survey,
    survey_bearing,
    survey_step,
)
from .posterior import (
    LaplacePosterior,
    MeansPosterior,
    laplace_posterior,
    means_posterior,
    read_posterior,
    write_posterior,
)
from .sources import REWARD_SIGNALS, FeedbackSource, LogFeedback, SimulatedFeedback, StopChooser

__all__ = [
    "ANSWERS", "ANSWER_REWARDS", "COLUMNS", "DEFAULT_NOISE", "INTERACTION_RADIUS", "LOG_VERSION", "NOISE_FREE",
    "POPULATION", "PRIVATE_RADIUS", "REWARD_SIGNALS", "FeedbackSource", "Interaction", "InteractionLog",
    "LaplacePosterior", "LogFeedback", "MeansPosterior", "Noise", "SimulatedFeedback", "SimulatedPeople",
    "StopChooser", "answer_code", "answer_log_likelihood", "answer_probabilities", "answers_reward",
    "base_under_head", "draw_people", "fit_answers", "free_parameters", "head_offset", "held_out_map_error",
    "interaction_at_stop", "laplace_posterior", "means_posterior", "parse_interactions", "read_interactions",
    "read_posterior", "search_means", "stop_for", "stop_normalised_distance", "survey", "survey_bearing",
    "survey_step", "write_interactions", "write_posterior",
]
