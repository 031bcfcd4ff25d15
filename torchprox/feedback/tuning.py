"""The tuning problem of thesis §4.1: the relationship means as a state, people's feedback as reward.

State grid (decisions 8 and 13, docs/decisions.md)
    The state is the three relationship means ``(mu_Fam, mu_Acq, mu_Str)`` of the
    :class:`~torchprox.social.SocialFIS` (eq. 4.2), each on the grid ``0.0, 0.1, ..., 1.0``:
    ``11**3 = 1331`` states, numbered ``i_Fam * 121 + i_Acq * 11 + i_Str``. An action moves every
    mean by -0.1, 0 or +0.1: ``27`` actions, numbered ``(d_Fam + 1) * 9 + (d_Acq + 1) * 3 +
    (d_Str + 1)``; action :data:`STAY` (13) changes nothing. A move that would leave ``[0, 1]``
    leaves that mean at the bound. The grid holds crossed states (``mu_Fam > mu_Str`` has an index
    like any other), but a learner never moves into one (decision 21): an action whose result
    would be crossed leaves the state where it is, as :data:`STAY` does. From an ordered state
    (``mu_Fam <= mu_Acq <= mu_Str``, :func:`is_ordered`) the learners therefore reach only the
    :data:`N_ORDERED_STATES` = 286 ordered ones, ``286 * 27 = 7,722`` state-action pairs (the
    whole grid has ``1331 * 27 = 35,937``; the thesis counts 27,000).

Reward (eq. 4.4, decision 9)
    :class:`FeedbackReward` sets the means into a copy of the robot's model, runs the scenario's
    task with :func:`~torchprox.planning.tasks.plan_scenario` and scores it against the people's
    true model: ``R = k1 ID / (k2 UD + k3 |dL| + eps)`` (:func:`~torchprox.metrics.reward`). The
    robot's planner here is the grid-optimal planner on the estimated map by default
    (``planner="grid"``): it is deterministic, and on the true means it *is* the plan behind
    ``L_opt``, so ``dL = 0`` there. With T-RRT (``planner="trrt"``, seeded per state by
    ``seed * 1331 + state``) the length of a T-RRT path differs from the grid optimum's by 0.1-0.3 m
    even on the true map, and the reward peaks wherever ``|dL|`` happens to cross zero instead
    (docs/learning.md). Each evaluation also records the social-map error (mean squared
    difference of the estimated and true social maps seen from the start, Fig. 4.6a).

Cache
    Rewards depend only on the state, so :class:`FeedbackReward` memoises them, and with
    ``cache_dir`` keeps them in one JSON file per problem, named by a fingerprint of everything
    the reward depends on (:meth:`FeedbackReward.config`: scenario, both models, robot, planner
    and its constants, metrics thresholds, seed, weights, cost weight, this module's format
    version): ``<cache_dir>/reward-<fingerprint>.json``, written atomically. Learners, seeds and
    runs of the same problem share it. :func:`default_cache_dir` is ``$TORCHPROX_CACHE`` or
    ``$XDG_CACHE_HOME/torchprox`` (``~/.cache/torchprox``). A malformed file is refused whole
    (:class:`~torchprox.errors.FileFormatError` naming the file and the field, and saying to
    delete it to recompute), never half-loaded.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import inspect
import itertools
import json
import math
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch

from ..costmap import social_cost_map
from ..errors import FileFormatError, InvalidInputError
from ..export import model_from_document, model_to_document
from ..io import atomic_write_text, parse_json, read_json
from ..metrics import REWARD_EPS, reward, social_map_error
from ..planning.objective import DEFAULT_COST_WEIGHT
from ..planning.planners import PLANNERS
from ..scenarios import Scenario, builtin_scenario
from ..social import PRESETS, PersonTerms, SocialModel
from ..validate import check_choice, check_instance, check_int, check_number, finite_real
from .log import N_STATES

__all__ = ["ACTIONS", "GRID_VALUES", "INITIAL_MEANS", "N_ACTIONS", "N_ORDERED_STATES", "N_STATES",
           "ORDERED_STATES", "RELATIONSHIP_TERMS", "STAY", "TRUE_MEANS", "FeedbackReward", "RewardRecord",
           "approach_errors", "check_state", "default_cache_dir", "fis_gap", "grid_steps", "is_ordered",
           "means_of", "order_means", "order_means_", "parse_reward_cache", "set_relationship_means", "state_of",
           "step"]

#: The relationship terms whose means form the state, in state order (eq. 4.2).
RELATIONSHIP_TERMS = ("Fam", "Acq", "Str")
#: The learners' start (Fam, Acq, Str): the robot's ``thesis-initial`` preset (decision 7).
INITIAL_MEANS: tuple[float, ...] = tuple(PRESETS["thesis-initial"]["relationship_means"])
#: The simulated people's hidden means: the ``thesis-truth`` preset (decision 7).
TRUE_MEANS: tuple[float, ...] = tuple(PRESETS["thesis-truth"]["relationship_means"])
#: The values each mean takes (decision 8).
GRID_VALUES = np.round(np.arange(11) * 0.1, 10)
assert len(GRID_VALUES) ** 3 == N_STATES  # the log's robot_state indexes this grid
#: (27, 3) int: the grid steps (-1, 0, +1) each action applies to (mu_Fam, mu_Acq, mu_Str).
ACTIONS = np.array(list(itertools.product((-1, 0, 1), repeat=3)), dtype=np.int64)
N_ACTIONS = len(ACTIONS)
#: The action that leaves every mean where it is.
STAY = 13
#: The ordered states (``mu_Fam <= mu_Acq <= mu_Str``, decision 21), ascending: the ones a
#: learner starting from an ordered state can reach.
ORDERED_STATES = tuple(f * 121 + a * 11 + r for f in range(11) for a in range(f, 11) for r in range(a, 11))
N_ORDERED_STATES = len(ORDERED_STATES)
assert N_ORDERED_STATES == 286
_CACHE_FORMAT = "torchprox.reward-cache"
#: 2: the fingerprint hashes the robot, the approach, grid and metrics constants too.
_CACHE_VERSION = 2
#: The fields of a cached record, in :class:`RewardRecord`'s order.
_RECORD_FIELDS = ("means", "reward", "interaction_degree", "unacceptable_degree", "dl", "social_map_error",
                  "success")


def check_state(state) -> int:
    """A grid state index, checked (module docstring, State grid).

    Args:
        state: a Python or numpy int in ``[0, N_STATES)`` (a bool is refused).

    Returns:
        The index as a Python int.

    Raises:
        InvalidInputError: ``state`` is not such an int.
    """
    return check_int("state", state, at_least=0, at_most=N_STATES - 1, what=f"an int in [0, {N_STATES})")


def state_of(means) -> int:
    """State index of the means ``(mu_Fam, mu_Acq, mu_Str)``; each must lie on the 0.1 grid
    (within 1e-6) in [0, 1]."""
    m = np.asarray(means.detach().cpu() if hasattr(means, "detach") else means, dtype=np.float64)
    if m.shape != (3,) or not np.isfinite(m).all():
        raise InvalidInputError(f"means must be 3 finite numbers (Fam, Acq, Str), got {means!r}")
    idx = np.round(m * 10.0)
    if not (np.abs(m * 10.0 - idx) < 1e-5).all() or not ((idx >= 0) & (idx <= 10)).all():
        raise InvalidInputError(f"means must lie on the grid 0.0, 0.1, ..., 1.0 (decision 8), got {m.tolist()}")
    i = idx.astype(np.int64)
    return int(i[0] * 121 + i[1] * 11 + i[2])


def means_of(state) -> np.ndarray:
    """(3,) float64 means ``(mu_Fam, mu_Acq, mu_Str)`` of a state index."""
    s = check_state(state)
    return GRID_VALUES[[s // 121, s // 11 % 11, s % 11]].copy()


def grid_steps(a, b) -> int:
    """Chebyshev distance between two states in grid steps: the fewest actions from one to the
    other (each action moves every mean by at most one step)."""
    return round(float(np.abs(means_of(a) - means_of(b)).max()) * 10)


def is_ordered(means) -> bool:
    """Whether relationship means ``(mu_Fam, mu_Acq, mu_Str)`` (3 reals, or a state index) are in
    the order of the relationship axis, ``mu_Fam <= mu_Acq <= mu_Str`` (decision 21; ties are
    ordered)."""
    m = means_of(means) if isinstance(means, (int, np.integer)) else np.asarray(means, dtype=np.float64)
    return bool(m[0] <= m[1] <= m[2])


def order_means(means) -> np.ndarray:
    """(3,) float64: the ordered means in [0, 1] nearest to ``means`` (3 reals) in the Euclidean
    sense: the projection onto ``0 <= mu_Fam <= mu_Acq <= mu_Str <= 1`` (decision 21), by pooling
    adjacent violators (isotonic regression: a crossed pair moves to its average) and then
    clipping to [0, 1], which keeps the order and is the projection onto the bounded set. Ordered
    means in [0, 1] come back unchanged. The gradient learner, ``fit`` and the oracle take this
    step after each optimiser step (projected gradient descent)."""
    m = np.asarray(means, dtype=np.float64).reshape(-1)
    if m.shape != (3,) or not np.isfinite(m).all():
        raise InvalidInputError(f"means must be 3 finite numbers (Fam, Acq, Str), got {means!r}")
    blocks: list[list[float]] = []  # [sum, count] of pooled runs, left to right
    for v in m.tolist():
        blocks.append([v, 1.0])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] > blocks[-1][0] / blocks[-1][1]:
            total, count = blocks.pop()
            blocks[-1][0] += total
            blocks[-1][1] += count
    out = np.concatenate([np.full(int(c), t / c) for t, c in blocks])
    return np.clip(out, 0.0, 1.0)


def order_means_(tensors) -> None:
    """:func:`order_means` in place on the three relationship-mean tensors of a model (Fam, Acq,
    Str; shape () each, as :func:`~torchprox.feedback.likelihood.free_parameters` gives them),
    without recording it in autograd."""
    if len(tensors) != 3:
        raise InvalidInputError(f"order_means_ takes the 3 relationship-mean tensors, got {len(tensors)}")
    with torch.no_grad():
        for t, v in zip(tensors, order_means([float(t) for t in tensors]).tolist(), strict=True):
            t.fill_(v)


def step(state, action) -> int:
    """The state after ``action``: a mean pushed past 0 or 1 stays at the bound (decision 13),
    and a move whose result would be crossed (not :func:`is_ordered`) leaves ``state`` as it is
    (decision 21)."""
    s = check_state(state)
    a = check_int("action", action, at_least=0, at_most=N_ACTIONS - 1, what=f"an int in [0, {N_ACTIONS})")
    i = np.array([s // 121, s // 11 % 11, s % 11]) + ACTIONS[a]
    i = np.clip(i, 0, 10)
    if not is_ordered(i):  # the grid indices order as the means they stand for
        return s
    return int(i[0] * 121 + i[1] * 11 + i[2])


def set_relationship_means(model: SocialModel, means) -> SocialModel:
    """A copy of ``model`` whose relationship means (Fam, Acq, Str) are ``means`` (any reals;
    the grid is the RL learners' business); everything else is kept."""
    check_instance("model", model, SocialModel)
    return _fill_means(copy.deepcopy(model), means)


def _fill_means(model: SocialModel, means) -> SocialModel:
    """``model`` itself with its relationship means set to ``means`` (checked), in place."""
    m = np.asarray(means, dtype=np.float64)
    if m.shape != (3,) or not np.isfinite(m).all():
        raise InvalidInputError(f"means must be 3 finite numbers (Fam, Acq, Str), got {means!r}")
    with torch.no_grad():
        for term, mu in zip(RELATIONSHIP_TERMS, m.tolist(), strict=False):
            model.fis.inputs["relationship"][term].mean.fill_(mu)
    return model


def approach_errors(model: SocialModel, truth: SocialModel, people, robot) -> torch.Tensor:
    """How far, in each person's own true spreads, the robot stops from where it should.

    The robot approaches to the estimated normalised distance
    :data:`~torchprox.planning.tasks.APPROACH_RADIUS` (2.5, between ``B_p`` at 2 and ``B_i`` at 3)
    along a fixed bearing ``phi_i``: the robot's as seen from person ``i`` relative to their
    heading, clipped to the front cone :data:`~torchprox.planning.tasks.FRONT_CONE` (+-75
    degrees) in which approach poses are chosen. With ``s(phi)`` the spread along that bearing
    (eqs. 3.3-3.4, :meth:`~torchprox.social.PersonTerms.spread_along`), the estimated pose lies
    at ``d_i = 2.5 s(phi_i; est)`` and the truth measures it at ``r_i = d_i / s(phi_i; true)``.

    Args:
        model: the robot's estimate; the result is differentiable in its parameters
            (docs/learning.md §5, the oracle).
        truth: the people's true model (evaluated without gradients).
        people: (N, 7) people (:meth:`~torchprox.social.SocialModel.check_people`).
        robot: (2,) m, the viewpoint: it gives the bearings and the perception range.

    Returns:
        (N,) ``r_i - 2.5`` (normalised distance, dimensionless), in ``model``'s dtype.

    Raises:
        InvalidInputError: bad ``people`` or ``robot``.
    """
    from ..planning.tasks import APPROACH_RADIUS, FRONT_CONE

    people = model.check_people(people)
    robot = torch.as_tensor(robot, dtype=model.dtype, device=model.device)
    est = model.person_terms(people, robot)
    with torch.no_grad():
        tru = truth.person_terms(people.to(truth.dtype), robot.to(truth.dtype))
        bearing = torch.atan2(robot[1] - people[:, 1], robot[0] - people[:, 0]) - people[:, 4]
        phi = torch.remainder(bearing + math.pi, 2 * math.pi) - math.pi
        phi = phi.clamp(-FRONT_CONE, FRONT_CONE)  # within the cone: the front spread applies
    d = APPROACH_RADIUS * est.spread_along(phi)
    return d / PersonTerms(*(v.to(d.dtype) for v in tru)).spread_along(phi) - APPROACH_RADIUS


def fis_gap(model: SocialModel, truth: SocialModel, *, samples: int = 100_000, max_distance: float = 8.0,
            seed: int = 1234) -> float:
    """How far ``model``'s FIS is from ``truth``'s over the whole input space, not one scenario:
    the mean ``|sigma_s - sigma_s,true|`` (m) of the lateral spread (eqs. 2.3-2.4) over
    ``samples`` inputs drawn uniformly, gender in [0, 1], distance in [0, ``max_distance``] m and
    relationship in [0, 1], from a generator seeded with ``seed`` (the same inputs on every
    call). The inputs are drawn in float64; each FIS evaluates them in its own dtype, and the
    difference is taken in float64, without gradients. 0 when the two FIS agree everywhere."""
    samples = check_int("samples", samples, at_least=1)
    max_distance = check_number("max_distance", max_distance, lo=0.0, lo_open=True)
    seed = check_int("seed", seed, at_least=0, at_most=2**63 - 1, what="an int in [0, 2**63)")
    check_instance("model", model, SocialModel)
    check_instance("truth", truth, SocialModel)
    g = torch.Generator().manual_seed(seed)
    gender, distance, relation = (torch.rand(samples, generator=g, dtype=torch.float64) for _ in range(3))
    with torch.no_grad():
        a = model.fis(gender, max_distance * distance, relation).to(torch.float64)
        b = truth.fis(gender, max_distance * distance, relation).to(torch.float64)
    return float((a - b).abs().mean())


def default_cache_dir() -> Path:
    """``$TORCHPROX_CACHE``, else ``$XDG_CACHE_HOME/torchprox``, else ``~/.cache/torchprox``."""
    if os.environ.get("TORCHPROX_CACHE"):
        return Path(os.environ["TORCHPROX_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "torchprox"


@dataclass(frozen=True)
class RewardRecord:
    """One reward evaluation.

    Attributes:
        means: (Fam, Acq, Str) relationship means evaluated.
        reward: ``R`` of eq. 4.4 (decision 9, dimensionless); 0 when a leg failed.
        interaction_degree: ID of the planned task against the truth (0..N, dimensionless).
        unacceptable_degree: UD of the planned task against the truth (m times spreads); ``+inf``
            when a leg failed.
        dl: ``L_est - L_opt`` in metres; ``+inf`` when a leg failed (the cache file stores both
            infinities as ``null`` and reads ``null`` back as ``+inf``).
        social_map_error: mean squared difference of the estimated and true social maps
            (Fig. 4.6a; squared cost units).
        success: whether every leg was planned.
    """

    means: tuple[float, float, float]
    reward: float
    interaction_degree: float
    unacceptable_degree: float
    dl: float
    social_map_error: float
    success: bool


class FeedbackReward:
    """The reward of §4.1.3 at any relationship means, memoised per grid state (module docstring).

    Args:
        scenario: the task to simulate (default: the built-in ``learning`` scenario, the
            default learning scenario).
        truth: the people's hidden model (default ``thesis-truth``).
        base: the robot's model whose relationship means are replaced (default ``thesis-initial``;
            every other parameter is kept).
        planner: ``"grid"`` (default) or ``"trrt"``, the robot's planner (module docstring).
        seed: T-RRT seeds are ``seed * 1331 + state`` (unused with the grid planner).
        k1, k2, k3, eps: eq. 4.4's weights and decision 9's ``eps``.
        cost_weight: ``w`` of the planning objective.
        cache_dir: folder of the persistent cache (None: in memory only).

    Attributes:
        robot: the :class:`~torchprox.robot.RobotModel` (float64) that plans the task: the
            shipped URDF (``torchprox/data/robot.urdf``), ``plan_scenario``'s default robot, passed
            to it explicitly so that the fingerprint (:meth:`config`) hashes the robot in use.
        fingerprint: 16 hex digits of the SHA-256 of :meth:`config`; names the cache file.

    Raises:
        FileFormatError: the cache file of this problem exists but is malformed
            (:func:`parse_reward_cache`); nothing of it is loaded.

    Call ``reward(state)`` for a grid state's :class:`RewardRecord` (memoised; persisted with
    :meth:`save`), :meth:`evaluate` for any means (not memoised).
    """

    def __init__(self, scenario: Scenario | None = None, *, truth: SocialModel | None = None,
                 base: SocialModel | None = None, planner: str = "grid", seed: int = 0, k1: float = 1.0,
                 k2: float = 1.0, k3: float = 1.0, eps: float = REWARD_EPS,
                 cost_weight: float = DEFAULT_COST_WEIGHT, cache_dir: str | os.PathLike | None = None) -> None:
        self.scenario = check_instance("scenario", builtin_scenario("learning") if scenario is None else scenario,
                                       Scenario)
        if self.scenario.task == "cross":
            raise InvalidInputError("the tuning reward needs a 'visit' or 'approach' scenario (people to approach)")
        self.truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64) if truth is None else truth
        self.base = SocialModel.from_preset("thesis-initial", dtype=torch.float64) if base is None else base
        check_instance("truth", self.truth, SocialModel)
        check_instance("base", self.base, SocialModel)
        check_choice("planner", planner, tuple(PLANNERS))
        seed = check_int("seed", seed, at_least=0)
        reward(1.0, 0.0, 0.0, k1=k1, k2=k2, k3=k3, eps=eps)  # checks the weights, naming a bad one
        self.planner, self.seed = planner, seed
        self.weights = {"k1": float(k1), "k2": float(k2), "k3": float(k3), "eps": float(eps)}
        self.cost_weight = float(cost_weight)
        self._urdf, self.robot = _default_robot()
        self.cache_dir = None if cache_dir is None else Path(os.fspath(cache_dir))
        self._records: dict[int, RewardRecord] = {}
        self._plans: dict[int, tuple[Any, list[Any]]] = {}
        self._true_map: torch.Tensor | None = None
        self._scratch: SocialModel | None = None  # model_with
        self._true_length: float | None = None
        self.fingerprint = self._fingerprint()
        if self.cache_dir is not None:
            self._load()

    # ------------------------------------------------------------------ identity and cache
    def config(self) -> dict[str, Any]:
        """Everything the reward depends on, as plain JSON data (what the fingerprint hashes):

        * ``scenario``: the scenario's whole document (room and resolution, obstacles, people,
          start, yaw, task);
        * ``truth``, ``base``: both models' whole documents (class, dtype, spec with rules and
          resolution, raw parameters; the base's relationship means, which the state replaces,
          left out);
        * ``robot``: the robot :func:`~torchprox.planning.tasks.plan_scenario` is given
          (:attr:`robot`, the shipped URDF): the SHA-256 of its URDF text, its head and base
          frames, its footprint rectangle (m, base frame) and the circumscribed radius the
          obstacles are inflated by (m), and the head frame's floor point at the zero base pose
          (m; the perception range is measured from it, decision 14);
        * ``approach``: ``APPROACH_RADIUS`` (normalised distance of an approach pose), the front
          cone (rad, half-angle) and the private threshold (fraction of ``A``) of the fallback
          candidates, read from :mod:`torchprox.planning.tasks`;
        * ``grid``: the grid planner's connectivity (``plan_grid``'s default, which
          ``plan_scenario`` uses) and its move set (``(d_row, d_col)`` offsets);
        * ``maps``: ``social_cost_map``'s ``cutoff`` and ``compiled`` defaults and
          ``merge_static``'s lethal cost (``"inf"``), the ones the planning maps are made with;
        * ``metrics``: ``evaluate_path``'s defaults that ID and UD depend on: the private and
          interaction thresholds ``tau_p``, ``tau_i`` (fractions of ``A``) and the midpoint step
          of UD (m);
        * ``planner``, ``trrt`` (the :class:`~torchprox.planning.trrt.TRRTConfig` passed to the
          planner and the perturbation's half-width, T-RRT only), ``seed``, ``weights`` (k1, k2,
          k3, eps of eq. 4.4), ``cost_weight`` (``w`` of the objective, m per unit cost-metre);
        * ``torchprox``'s version and this cache format's name and version.

        The numeric literals inside the planner and the metrics (the approach candidates' 0.05
        cost limit and their count, the objective's quarter-cell sub-segments, the inflation
        tolerance) are not parameters: the library's version stands for them."""
        from .. import __version__, costmap, metrics
        from ..planning import grid_planner, tasks, trrt

        base = model_to_document(self.base)
        base["state"] = {k: v for k, v in base["state"].items()
                         if not (k.startswith("fis.inputs.relationship.") and k.endswith(".mean"))}
        for term in base["spec"]["fis"]["inputs"]:
            if term["name"] == "relationship":
                for t in term["terms"].values():
                    t.pop("mean", None)
        trrt_cfg = None
        if PLANNERS[self.planner].seeded:  # the T-RRT settings and the seeds matter
            trrt_cfg = {"config": {k: _plain(v) for k, v in asdict(self._trrt_config()).items()},
                        "max_half_width": trrt.MAX_HALF_WIDTH}
        connectivity = _kw_default(tasks.plan_grid, "connectivity")
        moves = grid_planner.CONNECTIVITIES.get(connectivity)
        fp = self.robot.footprint()
        head = self.robot.head_floor_position(torch.zeros(3, dtype=torch.float64))
        robot = {"urdf_sha256": hashlib.sha256(self._urdf.encode("utf-8")).hexdigest(),
                 "head_frame": self.robot.head_frame, "base_frame": self.robot.base_frame,
                 "footprint": {k: float(getattr(fp, k)) for k in ("x_min", "x_max", "y_min", "y_max", "height")},
                 "inflation_radius": float(fp.circumscribed_radius),
                 # decision 16: cells as squares, the room's walls inflated like the boxes
                 "inflation": "squares-and-walls",
                 "head_floor_point": [float(v) for v in head.detach().cpu().reshape(-1)]}
        return {"format": _CACHE_FORMAT, "version": _CACHE_VERSION, "torchprox": __version__,
                "scenario": self.scenario.to_dict(), "truth": model_to_document(self.truth), "base": base,
                "robot": robot,
                "approach": {"radius": float(tasks.APPROACH_RADIUS), "front_cone": float(tasks.FRONT_CONE),
                             "fallback_threshold": float(tasks.PRIVATE_THRESHOLD)},
                "grid": {"connectivity": _plain(connectivity),
                         "moves": None if moves is None else [list(m) for m in moves]},
                "maps": {"cutoff": _plain(_kw_default(costmap.social_cost_map, "cutoff")),
                         "compiled": _plain(_kw_default(costmap.social_cost_map, "compiled")),
                         "lethal": _plain(_kw_default(costmap.merge_static, "lethal"))},
                "metrics": {k: _plain(_kw_default(metrics.evaluate_path, k))
                            for k in ("private_threshold", "interaction_threshold", "step")},
                "planner": self.planner, "trrt": trrt_cfg, "seed": self.seed, "weights": self.weights,
                "cost_weight": self.cost_weight}

    def _trrt_config(self):
        """The T-RRT settings the planner is given (defaults, with this problem's cost weight)."""
        from ..planning.trrt import TRRTConfig

        return TRRTConfig(cost_weight=self.cost_weight)

    def _fingerprint(self) -> str:
        text = json.dumps(self.config(), sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def cache_path(self) -> Path | None:
        """The cache file, or None without ``cache_dir``."""
        return None if self.cache_dir is None else self.cache_dir / f"reward-{self.fingerprint}.json"

    def _load(self) -> None:
        """Add the records of the cache file (if any) to the memo; all of them or none."""
        path = self.cache_path
        if path is None or not path.exists():
            return
        try:
            doc = read_json(path, "reward cache")  # strict JSON, at most MAX_JSON_BYTES
        except FileFormatError as exc:
            raise FileFormatError(f"{exc}{_DELETE_HINT}") from None
        records = _cache_records(doc, str(path), self.fingerprint)  # every record checked first
        for s, rec in records.items():
            self._records.setdefault(s, rec)

    def save(self) -> Path | None:
        """Write the cache file atomically (no-op without ``cache_dir`` or records); returns its path.

        Runs of the same problem share the file: under an exclusive lock on ``<file>.lock`` the
        records already on disk are read and merged with this memo's first, so concurrent
        runs add to each other's records instead of overwriting them (a malformed file on disk
        is refused, :meth:`_load`, not overwritten). Non-finite numbers (a failed plan's ``UD``
        and ``dL``, both ``+inf``) are stored as ``null``, read back as ``+inf``: the file stays
        standard JSON."""
        path = self.cache_path
        if path is None or (not self._records and not path.exists()):
            return None  # nothing to keep: no empty cache files (a gradient run memoises nothing)
        path.parent.mkdir(parents=True, exist_ok=True)
        with _locked(path.with_name(path.name + ".lock")):
            if path.exists():
                self._load()  # adds the records other runs saved; ours are the same values
            records = {str(k): {f: (None if isinstance(v, float) and not math.isfinite(v) else v)
                                for f, v in asdict(r).items()} for k, r in sorted(self._records.items())}
            doc = {"format": _CACHE_FORMAT, "version": _CACHE_VERSION, "fingerprint": self.fingerprint,
                   "config": self.config(), "records": records}
            return atomic_write_text(path, json.dumps(doc, allow_nan=False))

    @property
    def bound(self) -> float:
        """The largest reward eq. 4.4 can give on this scenario, ``k1 * N / eps`` (dimensionless):
        each of the N people adds at most 1 to ID, and UD and ``|dL|`` are never negative. RL
        learners divide by it to see rewards in [0, 1] (``trainers.learners.env``'s ``"bound"`` scale)."""
        return self.weights["k1"] * int(self.scenario.people.shape[0]) / self.weights["eps"]

    # ------------------------------------------------------------------ evaluation
    def __len__(self) -> int:
        """Number of grid states evaluated so far (memoised)."""
        return len(self._records)

    def known(self, state) -> bool:
        """Whether ``state``'s reward is already memoised."""
        return check_state(state) in self._records

    def __call__(self, state) -> RewardRecord:
        s = check_state(state)
        rec = self._records.get(s)
        if rec is None:
            rec = self._records[s] = self.evaluate(means_of(s), seed=self.seed * N_STATES + s)
        return rec

    def evaluate(self, means, *, seed: int = 0) -> RewardRecord:
        """Plan the task with ``means`` set into the robot's model and score it (not memoised)."""
        return self.evaluate_model(self.model_with(means), seed=seed)

    def model_with(self, means) -> SocialModel:
        """The base model with the relationship ``means`` (Fam, Acq, Str): the values of
        :func:`set_relationship_means`, in one scratch copy of the base that every call reuses
        (a deep copy per state was a fifth of a state's cost). Use it before the next call, and
        copy it (:func:`set_relationship_means`) to keep it."""
        if self._scratch is None:
            self._scratch = copy.deepcopy(self.base)
        return _fill_means(self._scratch, means)

    def plan(self, state):
        """``(PlanOutcome, scored legs)`` of :func:`~torchprox.planning.tasks.plan_scenario_legs`
        for a grid state, memoised in memory (also memoising the state's record): what a noisy
        trial rescores (:func:`~torchprox.planning.tasks.score_reward_terms`) without planning again."""
        from ..planning.tasks import plan_scenario_legs

        s = check_state(state)
        got = self._plans.get(s)
        if got is None:
            model = self.model_with(means_of(s))
            got = self._plans[s] = plan_scenario_legs(self.scenario, model, truth=self.truth,
                                                      seed=self.seed * N_STATES + s, planner=self.planner,
                                                      cost_weight=self.cost_weight, robot=self.robot,
                                                      config=self._trrt_config(),
                                                      true_optimal_length_m=self.true_optimal_length())
            self._records.setdefault(s, self._record(model, got[0]))
        return got

    def evaluate_model(self, model: SocialModel, *, seed: int = 0) -> RewardRecord:
        """Plan the task with ``model`` as the robot's model and score it (not memoised; for a
        model whose other parameters were learned too, such as the gradient trainer's)."""
        from ..planning.tasks import plan_scenario_legs

        check_instance("model", model, SocialModel)
        out, _ = plan_scenario_legs(self.scenario, model, truth=self.truth, seed=seed, planner=self.planner,
                                    cost_weight=self.cost_weight, robot=self.robot, config=self._trrt_config(),
                                    true_optimal_length_m=self.true_optimal_length())
        return self._record(model, out)

    def answers_reward(self, model: SocialModel) -> float:
        """The noise-free answers' reward of the task with ``model`` as the robot's model (decision
        24, :func:`~torchprox.feedback.answers.answers_reward`): the people's answers, by the hidden
        model, at the approach poses ``model`` gives, averaged. The experimenter's measure of what
        the learners paid by the answers maximise (``q-answers``, ``dqn-answers``), as R is of eq. 4.4's."""
        from ..planning.tasks import approach_stops
        from .answers import answers_reward
        from .people import NOISE_FREE, SimulatedPeople

        check_instance("model", model, SocialModel)
        stops = approach_stops(self.scenario, model, robot=self.robot)
        if not stops:
            return 0.0
        people = self.scenario.people.to(torch.float64)[[p for p, _, _, _ in stops]]
        heads = torch.tensor(np.stack([h for _, _, _, h in stops]), dtype=torch.float64)
        return answers_reward(SimulatedPeople(self.truth, noise=NOISE_FREE).answer(people, heads))

    def true_optimal_length(self) -> float:
        """``L_opt`` of the scenario against the truth (m; :func:`~torchprox.planning.tasks.true_optimal_length`):
        the same for every state, so planned once and kept."""
        from ..planning.tasks import true_optimal_length

        if self._true_length is None:
            self._true_length = true_optimal_length(self.scenario, self.truth, robot=self.robot,
                                                    cost_weight=self.cost_weight)
        return self._true_length

    def _record(self, model: SocialModel, out) -> RewardRecord:
        means = model.fis.relationship_means.detach().cpu().double().numpy()
        r = reward(out.interaction_degree, out.unacceptable_degree, out.dl, **self.weights) if out.success else 0.0
        fam, acq, st = (float(v) for v in np.asarray(means, dtype=np.float64))  # the (3,) relationship means
        return RewardRecord(means=(fam, acq, st), reward=float(r),
                            interaction_degree=float(out.interaction_degree),
                            unacceptable_degree=float(out.unacceptable_degree), dl=float(out.dl),
                            social_map_error=self.social_map_error(model), success=bool(out.success))

    def social_map_error(self, model: SocialModel) -> float:
        """Mean squared difference of ``model``'s and the truth's social maps over the scenario's
        grid, both seen from the robot's start (Fig. 4.6a)."""
        grid = self.scenario.grid()
        robot = torch.tensor(self.scenario.start, dtype=torch.float64)
        people = self.scenario.people.to(torch.float64)
        with torch.no_grad():
            if self._true_map is None:
                self._true_map = social_cost_map(self.truth, people, robot, grid)
            est = social_cost_map(model, people, robot, grid)
        return social_map_error(est, self._true_map)

    def precompute(self, states: Iterable[int] | None = None, *, workers: int = 1, save_every: int = 50,
                   progress: Callable[[int, int], None] | None = None) -> None:
        """Evaluate every state of ``states`` (default all 1331) not yet memoised, in ``workers``
        processes (one torch thread each), saving the cache every ``save_every`` new records
        (so an interrupted sweep resumes where it stopped). ``progress(done, total)`` is called
        as records arrive."""
        todo = [s for s in (range(N_STATES) if states is None else (check_state(s) for s in states))
                if s not in self._records]
        workers = check_int("workers", workers, at_least=1)
        save_every = check_int("save_every", save_every, at_least=1)
        try:
            self._precompute(todo, workers, save_every, progress)
        finally:  # an interrupted sweep keeps what it computed
            self.save()

    def _precompute(self, todo: list[int], workers: int, save_every: int,
                    progress: Callable[[int, int], None] | None) -> None:
        done = 0
        if workers == 1 or len(todo) < 2:
            for s in todo:
                self(s)
                done += 1
                if progress:
                    progress(done, len(todo))
                if done % save_every == 0:
                    self.save()
        else:
            import multiprocessing as mp
            import signal

            spec = self._spec()
            # workers start with the caller's signal mask: with SIGINT and SIGTERM blocked while
            # they start, a Ctrl-C then waits for this process instead of killing a half-started
            # worker with a traceback (each unblocks them in _worker_init, SIGINT ignored)
            signal.pthread_sigmask(signal.SIG_BLOCK, _POOL_SIGNALS)
            try:
                pool = mp.get_context("spawn").Pool(workers, initializer=_worker_init, initargs=(spec,))
            finally:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, _POOL_SIGNALS)
            with pool:
                for s, rec in pool.imap_unordered(_worker_eval, todo, chunksize=4):
                    self._records[s] = rec
                    done += 1
                    if progress:
                        progress(done, len(todo))
                    if done % save_every == 0:
                        self.save()

    def table(self) -> np.ndarray:
        """(1331,) rewards of every grid state (computing the missing ones in this process)."""
        return np.array([self(s).reward for s in range(N_STATES)])

    def _spec(self) -> dict[str, Any]:
        return {"scenario": self.scenario.to_dict(), "truth": model_to_document(self.truth),
                "base": model_to_document(self.base), "planner": self.planner, "seed": self.seed,
                "weights": self.weights, "cost_weight": self.cost_weight}

    @classmethod
    def _from_spec(cls, spec: dict[str, Any]) -> FeedbackReward:
        scenario = Scenario.from_dict(spec["scenario"])
        # _spec wrote both as SocialModel documents (and __init__ checks that they are)
        truth = cast(SocialModel, model_from_document(spec["truth"]))
        base = cast(SocialModel, model_from_document(spec["base"]))
        return cls(scenario, truth=truth, base=base, planner=spec["planner"], seed=spec["seed"],
                   cost_weight=spec["cost_weight"], **spec["weights"])


_WORKER: FeedbackReward | None = None


def _default_robot():
    """(URDF text, RobotModel) of the shipped robot in float64: the robot of the reward's plans
    (``plan_scenario``'s default robot, passed explicitly so that the fingerprint hashes the one
    used)."""
    from ..robot import RobotModel, read_urdf

    text = read_urdf(None)
    return text, RobotModel(text, dtype=torch.float64)


def _kw_default(fn: Callable[..., Any], name: str) -> Any:
    """The current default of ``fn``'s argument ``name`` (read each time: what a call without it uses)."""
    return inspect.signature(fn).parameters[name].default


def _plain(v: Any) -> Any:
    """``v`` as JSON data for the fingerprint: numbers as themselves, non-finite floats as their
    name (``"inf"``), other non-JSON values by ``repr``."""
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else repr(float(v))
    return repr(v)


def _show(v: Any) -> str:
    """A short ``repr`` of a JSON value for an error message."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


_STATE_KEY = re.compile(r"0|[1-9][0-9]{0,3}")
_DELETE_HINT = "; delete the file to recompute it"


def parse_reward_cache(data: bytes | str, path: str | os.PathLike, fingerprint: str) -> dict[int, RewardRecord]:
    """The records of a reward-cache file's bytes ``data`` (read from ``path``, named in errors)
    for the problem ``fingerprint``, as ``{state: RewardRecord}``; every record is checked
    before any is returned.

    The document (written by :meth:`FeedbackReward.save`) is a JSON object: ``format``
    (``"torchprox.reward-cache"``), ``version`` (this module's), ``fingerprint`` (16 hex digits,
    the problem's), ``config`` (an object, informative) and ``records``, an object whose keys
    are state indices (decimal, in ``[0, 1331)``) and whose values hold exactly: ``means`` (the
    state's three means, each in [0, 1]), ``reward``, ``interaction_degree`` and
    ``social_map_error`` (finite numbers >= 0), ``unacceptable_degree`` (a number >= 0, or
    ``null`` = ``+inf`` for a failed plan), ``dl`` (m; a number, or ``null`` = ``+inf``: a failed
    plan's, or a path with no true optimum) and ``success`` (a bool; a failed plan has
    ``reward`` 0 and ``null`` for ``unacceptable_degree`` and ``dl``).

    Raises:
        FileFormatError: naming the file and the field (``records['17'].reward``), for any
            malformed input bytes; the message says to delete the file to recompute.
    """
    source = str(os.fspath(path))
    try:
        doc = parse_json(data, source=source)
    except FileFormatError as exc:
        raise FileFormatError(f"{exc} (reward cache){_DELETE_HINT}") from None
    return _cache_records(doc, source, fingerprint)


def _cache_records(doc: Any, source: str, fingerprint: str) -> dict[int, RewardRecord]:
    """:func:`parse_reward_cache` on a parsed JSON document ``doc`` read from ``source``."""

    def bad(where: str, problem: str) -> FileFormatError:
        return FileFormatError(f"{source}: {where}: {problem}{_DELETE_HINT}")

    if not isinstance(doc, dict):
        raise bad("top level", f"must be a JSON object (a reward cache), got {type(doc).__name__}")
    unknown = sorted(set(doc) - {"format", "version", "fingerprint", "config", "records"})
    if unknown:
        raise bad(_show(unknown[0]), "unknown field of a reward cache")
    if doc.get("format") != _CACHE_FORMAT:
        raise bad("format", f"must be {_CACHE_FORMAT!r}, got {_show(doc.get('format'))}")
    version = doc.get("version")
    if isinstance(version, bool) or version != _CACHE_VERSION:
        raise bad("version", f"must be {_CACHE_VERSION} (this torchprox's reward-cache version), got {_show(version)}")
    if doc.get("fingerprint") != fingerprint:
        raise bad("fingerprint", f"must be {fingerprint!r} (not a reward cache of this problem), "
                                 f"got {_show(doc.get('fingerprint'))}")
    if "config" in doc and not isinstance(doc["config"], dict):
        raise bad("config", f"must be an object, got {type(doc['config']).__name__}")
    records = doc.get("records")
    if not isinstance(records, dict):
        raise bad("records", f"must be an object {{state: record}}, got "
                             f"{'nothing' if 'records' not in doc else type(records).__name__}")
    out: dict[int, RewardRecord] = {}
    for key, rec in records.items():
        where = f"records[{key!r}]" if len(key) <= 40 else f"records[{key[:37]!r}...]"
        if not _STATE_KEY.fullmatch(key) or int(key) >= N_STATES:
            raise bad(where, f"the key must be a state index in [0, {N_STATES}) written in decimal")
        s = int(key)
        if not isinstance(rec, dict):
            raise bad(where, f"must be an object (a record), got {type(rec).__name__}")
        for f in _RECORD_FIELDS:
            if f not in rec:
                raise bad(f"{where}.{f}", "missing")
        extra = sorted(set(rec) - set(_RECORD_FIELDS))
        if extra:
            raise bad(f"{where}.{_show(extra[0])}", "unknown field of a record")
        means = rec["means"]
        if not isinstance(means, list) or len(means) != 3:
            raise bad(f"{where}.means", f"must be three numbers (Fam, Acq, Str), got {_show(means)}")
        m = tuple(finite_real(v) for v in means)
        want = means_of(s)
        if any(v is None or not 0.0 <= v <= 1.0 for v in m) or np.abs(np.asarray(m) - want).max() > 1e-9:
            raise bad(f"{where}.means", f"must be state {s}'s means {want.tolist()}, got {_show(means)}")
        success = rec["success"]
        if not isinstance(success, bool):
            raise bad(f"{where}.success", f"must be true or false, got {_show(success)}")
        vals: dict[str, float] = {}
        for f in ("reward", "interaction_degree", "unacceptable_degree", "dl", "social_map_error"):
            v = rec[f]
            if v is None and f in ("unacceptable_degree", "dl"):
                if f == "unacceptable_degree" and success:
                    raise bad(f"{where}.{f}", "is null (a failed plan) but success is true")
                vals[f] = math.inf
                continue
            x = finite_real(v)
            if x is None or (f != "dl" and x < 0):
                what = "a finite number" if f == "dl" else "a finite number >= 0"
                raise bad(f"{where}.{f}", f"must be {what}{' or null' if f in ('unacceptable_degree', 'dl') else ''}"
                                          f", got {_show(v)}")
            vals[f] = x
        if not success:
            if vals["reward"] != 0.0:
                raise bad(f"{where}.reward", f"must be 0 for a failed plan (success false), got {_show(rec['reward'])}")
            if math.isfinite(vals["unacceptable_degree"]) or math.isfinite(vals["dl"]):
                raise bad(where, "a failed plan (success false) has null unacceptable_degree and dl")
        out[s] = RewardRecord(means=m, success=success, **vals)  # type: ignore[arg-type]
    return out


@contextlib.contextmanager
def _locked(lock: Path):
    """An exclusive advisory lock (``fcntl.flock``) on ``lock``; no lock where fcntl is missing."""
    try:
        import fcntl
    except ImportError:  # not POSIX: atomic replacement still keeps the file whole
        yield
        return
    with open(lock, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


_POOL_SIGNALS = (2, 15)  # SIGINT, SIGTERM


def _worker_init(spec: dict[str, Any]) -> None:
    # Out of the caller's process group and deaf to SIGINT: a terminal's Ctrl-C reaches the
    # caller alone, which stops the pool (and keeps what was computed) without a traceback from
    # every worker.
    import signal

    global _WORKER
    os.setpgid(0, 0)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _POOL_SIGNALS)
    torch.set_num_threads(1)
    _WORKER = FeedbackReward._from_spec(spec)


def _worker_eval(state: int) -> tuple[int, RewardRecord]:
    assert _WORKER is not None
    return state, _WORKER(state)
