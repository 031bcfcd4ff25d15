"""torchprox: learned proxemics for human-aware robot navigation (PyTorch).

The public API; implementation lives in the submodules. ``import torchprox`` needs only torch
and numpy (never TorchRL or ``trainers``).
"""

from ._io import atomic_path, atomic_write_text, read_json
from .costmap import Grid, merge_static, social_cost_map, to_ros_costmap
from .errors import (
    FileFormatError,
    Interrupted,
    InvalidInputError,
    ModelFormatError,
    OutputExistsError,
    TorchproxError,
)
from .export import export_model, load_model
from .fis import MamdaniFIS, Rule, discrete_centroid
from .membership import GaussianMF, MembershipFunction, SigmoidMF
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
    "TABLE_3_1", "FileFormatError", "GaussianMF", "Grid", "Interrupted", "InvalidInputError", "MamdaniFIS",
    "MembershipFunction", "ModelFormatError", "OutputExistsError", "People", "PersonTerms", "Rule", "SigmoidMF",
    "SocialFIS", "SocialModel", "TorchproxError", "atomic_path", "atomic_write_text", "discrete_centroid",
    "export_model", "load_model", "merge_static", "private_boundary", "read_json", "social_cost_map", "to_ros_costmap",
]
