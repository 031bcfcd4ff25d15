"""torchprox: learned proxemics for human-aware robot navigation (PyTorch).

The public API a user reads: the model, its maps and exports, scenarios, the robot and the
planners; the implementation lives in the submodules, and the feedback side (answers, simulated
people, the log, the fit) in :mod:`torchprox.feedback`. ``import torchprox`` needs torch, numpy,
scipy and pytorch-kinematics only (never TorchRL, socialforce, onnx or the ``trainers`` package);
a feature whose optional extra is missing raises :class:`MissingExtraError` naming it.

Docstrings cite the thesis' equations (``eq. 3.6``) and the project's design decisions by number
(``decision 17``), each written out in docs/decisions.md.
"""

from .costmap import Grid, merge_static, social_cost_map, to_ros_costmap
from .errors import (
    FileFormatError,
    Interrupted,
    InvalidInputError,
    MissingExtraError,
    ModelFormatError,
    OutputExistsError,
    TorchproxError,
)
from .export import export_model, load_model
from .fis import MamdaniFIS, Rule, discrete_centroid
from .membership import GaussianMF, MembershipFunction, SigmoidMF
from .planning import (
    GridPlanResult,
    PlanOutcome,
    TRRTConfig,
    TRRTResult,
    plan_grid,
    plan_scenario,
    plan_trrt,
    plan_trrt_batch,
)
from .robot import Footprint, RobotModel, default_robot
from .scenarios import Scenario, builtin_scenario, load_scenario
from .social import (
    D_MAX,
    HALL_INTIMATE,
    HALL_PERSONAL,
    HALL_SOCIAL,
    PEOPLE_COLUMNS,
    PRESETS,
    PRIVATE_THRESHOLD,
    TABLE_3_1,
    People,
    PersonTerms,
    SocialFIS,
    SocialModel,
    private_boundary,
)

__version__ = "0.1.0"

__all__ = [
    "D_MAX", "HALL_INTIMATE", "HALL_PERSONAL", "HALL_SOCIAL", "PEOPLE_COLUMNS", "PRESETS", "PRIVATE_THRESHOLD",
    "TABLE_3_1", "FileFormatError", "Footprint", "GaussianMF", "Grid", "GridPlanResult", "Interrupted",
    "InvalidInputError", "MamdaniFIS", "MembershipFunction", "MissingExtraError", "ModelFormatError",
    "OutputExistsError", "People", "PersonTerms", "PlanOutcome", "RobotModel", "Rule", "Scenario", "SigmoidMF",
    "SocialFIS", "SocialModel", "TRRTConfig", "TRRTResult", "TorchproxError", "builtin_scenario", "default_robot",
    "discrete_centroid", "export_model", "load_model", "load_scenario", "merge_static", "plan_grid", "plan_scenario",
    "plan_trrt", "plan_trrt_batch", "private_boundary", "social_cost_map", "to_ros_costmap",
]
