"""The fuzzy social model of thesis ch. 3: ``SocialFIS`` (§3.3.3) and ``SocialModel`` (§3.2-3.3).

Units are SI (decision 1): metres, seconds, radians. Costs are dimensionless, with the
amplitude ``A`` at a lone person's centre.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, cast

import numpy as np
import torch
from torch import nn
from torch.nn.utils import parametrize

from .errors import InvalidInputError
from .fis import MamdaniFIS, Rule, Variable
from .membership import GaussianMF, MembershipFunction, Positive, SigmoidMF, mf_from_spec, value
from .validate import as_float_tensor, check_finite, check_instance, check_last_dim, check_number, check_range, tracing

__all__ = [
    "D_MAX",
    "HALL_INTIMATE",
    "HALL_PERSONAL",
    "HALL_SOCIAL",
    "INTERACTION_THRESHOLD",
    "PEOPLE_COLUMNS",
    "PRESETS",
    "PRIVATE_THRESHOLD",
    "TABLE_3_1",
    "People",
    "PersonTerms",
    "SocialFIS",
    "SocialModel",
    "private_boundary",
    "threshold_radius",
]

#: Hall's zone borders (thesis §2.1.1), metres from a person's centre.
HALL_INTIMATE = 0.46
HALL_PERSONAL = 1.22
HALL_SOCIAL = 3.70

#: Private threshold of the simulation protocol, as a fraction of the amplitude ``A``: the private
#: boundary ``B_p`` is where a person's true cost falls to ``PRIVATE_THRESHOLD * A``. With
#: ``exp(-2)`` it lies at two standard deviations along each axis (:func:`private_boundary`).
PRIVATE_THRESHOLD = math.exp(-2.0)

#: Quality-interaction threshold ``tau_i`` as a fraction of the amplitude ``A``: the interaction
#: boundary ``B_i`` is where a person's own true cost falls to ``tau_i A``, three spreads out
#: (``sqrt(-2 ln tau_i) = 3``), outside the private boundary ``B_p`` (two spreads, ``tau_p``).
INTERACTION_THRESHOLD = math.exp(-4.5)


def threshold_radius(threshold) -> float | np.ndarray:
    """Normalised distance ``r = sqrt(-2 ln tau)`` at which ``f_i = tau A`` (2 for
    :data:`PRIVATE_THRESHOLD`, 3 for :data:`INTERACTION_THRESHOLD`); ``threshold`` in (0, 1)."""
    t = np.asarray(threshold, dtype=np.float64)
    if not (np.isfinite(t).all() and (t > 0).all() and (t < 1).all()):
        raise InvalidInputError(f"threshold must be in (0, 1) (a fraction of the amplitude A), got {threshold!r}")
    r = np.sqrt(-2.0 * np.log(t))
    return float(r) if r.ndim == 0 else r


#: Documented upper end of the ``distance`` input's range in FLL/FCL exports (metres). The model
#: itself takes any non-negative distance; fuzzylite does not lock inputs to their range either.
D_MAX = 20.0

#: Column order of the ``people`` tensor.
PEOPLE_COLUMNS = ("x", "y", "vx", "vy", "heading", "gender", "relationship")


def private_boundary(sigma, threshold: float = PRIVATE_THRESHOLD):
    """Distance from a person's centre, along an axis of spread ``sigma`` (m), at which a lone
    person's cost ``A exp(-d^2 / (2 sigma^2))`` (eqs. 3.2-3.4) falls to ``threshold * A``:
    ``d = sigma * sqrt(-2 ln threshold)`` (= ``2 sigma`` for the default threshold)."""
    return sigma * math.sqrt(-2.0 * math.log(threshold))


#: Table 3.1: (gender, perception range, relationship) -> lateral interaction area.
TABLE_3_1: tuple[Rule, ...] = tuple(
    Rule(a, c)
    for a, c in [
        (("M", "Near", "Fam"), "NPA"),
        (("M", "Near", "Acq"), "FPA"),
        (("M", "Near", "Str"), "SA"),
        (("M", "Far", "Fam"), "NPA"),
        (("M", "Far", "Acq"), "FPA"),
        (("M", "Far", "Str"), "PA"),
        (("Fe", "Near", "Fam"), "FPA"),
        (("Fe", "Near", "Acq"), "SA"),
        (("Fe", "Near", "Str"), "SA"),
        (("Fe", "Far", "Fam"), "FPA"),
        (("Fe", "Far", "Acq"), "PA"),
        (("Fe", "Far", "Str"), "PA"),
    ]
)

# Output sets (decision 5): each mean is the lateral spread whose private boundary
# (2 sigma, PRIVATE_THRESHOLD) lands on the Hall-derived distance named beside it.
_OUTPUT_BOUNDARIES = {"NPA": HALL_INTIMATE, "FPA": 0.85, "SA": HALL_PERSONAL, "PA": 2.0}
_OUTPUT_SD = 0.06
_OUTPUT_RANGE = (0.0, 1.5)

#: Preset relationship means (Fam, Acq, Str) and sd (decision 7, thesis §4.3.1).
PRESETS: dict[str, dict[str, Any]] = {
    "thesis-initial": {"relationship_means": (0.0, 0.5, 1.0), "relationship_sd": 0.15},
    "thesis-truth": {"relationship_means": (0.1, 0.3, 0.8), "relationship_sd": 0.15},
}


def _check_preset(name: str) -> dict[str, Any]:
    if name not in PRESETS:
        raise InvalidInputError(f"unknown preset {name!r}; known presets: {sorted(PRESETS)}")
    return PRESETS[name]


def _default_terms(relationship_means=PRESETS["thesis-initial"]["relationship_means"],
                   relationship_sd=PRESETS["thesis-initial"]["relationship_sd"]):
    f64 = torch.float64  # cast to the FIS dtype once, after construction
    gender = {"M": SigmoidMF(0.5, -10.0, dtype=f64), "Fe": SigmoidMF(0.5, 10.0, dtype=f64)}
    # decision 1: the thesis' c = 300 cm, a = +-0.35 /cm, in metres.
    distance = {"Near": SigmoidMF(3.0, -35.0, dtype=f64), "Far": SigmoidMF(3.0, 35.0, dtype=f64)}
    relationship = {
        n: GaussianMF(m, relationship_sd, dtype=f64)
        for n, m in zip(("Fam", "Acq", "Str"), relationship_means, strict=False)
    }
    spread = {
        n: GaussianMF(private_boundary_inverse(b), _OUTPUT_SD, dtype=f64) for n, b in _OUTPUT_BOUNDARIES.items()
    }
    return gender, distance, relationship, spread


def private_boundary_inverse(boundary: float, threshold: float = PRIVATE_THRESHOLD) -> float:
    """Spread ``sigma`` (m) whose :func:`private_boundary` is ``boundary`` (m)."""
    return boundary / math.sqrt(-2.0 * math.log(threshold))


_DIRECTION = {-1.0: "falling", 1.0: "rising"}


class SocialFIS(MamdaniFIS):
    """The Mamdani FIS of thesis §3.3.3: lateral spread ``sigma_s`` (m) from social factors.

    Inputs (decision 6, eqs. 3.7-3.9):
        ``gender`` r_g in [0, 1] (0 male, 1 female, or P(female)); sigmoid sets M (falling) and
        Fe (rising) at 0.5. ``distance`` r_d >= 0 m, the perception range (decision 14); sigmoid
        sets Near (falling) and Far (rising) at 3 m, steepness 35 /m (decision 1).
        ``relationship`` r_i in [0, 1] (0 familiar .. 1 stranger); Gaussian sets Fam, Acq, Str.
    Output (eq. 3.10, decision 5): ``lateral_spread`` on [0, 1.5] m, Gaussian sets
        NPA < FPA < SA < PA with means 0.23, 0.425, 0.61, 1.0 m and sd 0.06 m.
    Rules: :data:`TABLE_3_1`. Inference: min/max, centroid on ``resolution`` midpoints.

    Args:
        gender, distance, relationship, spread: optional ``{term: MF}`` overrides (same term
            names, MF types (:attr:`TERM_KINDS`) and sigmoid directions (:attr:`SIGMOID_SIGNS`)
            as above); by default the ``thesis-initial`` sets.
        resolution: output-universe samples ``J`` (default 1000).
        default: output (m) where no rule fires; defaults to the PA mean, the most cautious set.
        method: centroid route, ``"sorted"``, ``"dense"`` or ``"compiled"`` (:mod:`torchprox.fis`).
        dtype, device: of the module (default: torch's default dtype, CPU).

    Call: ``fis(gender, distance, relationship)``, broadcastable float tensors (any float dtype,
    cast to the module's) -> lateral spread (m), broadcast shape.
    """

    TERM_NAMES: ClassVar[dict[str, tuple[str, ...]]] = {
        "gender": ("M", "Fe"),
        "distance": ("Near", "Far"),
        "relationship": ("Fam", "Acq", "Str"),
        "lateral_spread": ("NPA", "FPA", "SA", "PA"),
    }
    #: Membership-function type of each variable's terms (``MembershipFunction.kind``).
    TERM_KINDS: ClassVar[dict[str, str]] = {"gender": "sigmoid", "distance": "sigmoid", "relationship": "gaussian",
                                            "lateral_spread": "gaussian"}
    #: Fixed direction of each sigmoid term, the sign of its slope: -1 falling (M, Near), +1
    #: rising (Fe, Far). Learning changes only the steepness, so a Male set never turns Female.
    SIGMOID_SIGNS: ClassVar[dict[str, float]] = {"M": -1.0, "Fe": 1.0, "Near": -1.0, "Far": 1.0}

    def __init__(
        self,
        *,
        gender: Mapping[str, MembershipFunction] | None = None,
        distance: Mapping[str, MembershipFunction] | None = None,
        relationship: Mapping[str, MembershipFunction] | None = None,
        spread: Mapping[str, MembershipFunction] | None = None,
        resolution: int = 1000,
        default: float | None = None,
        method: str = "sorted",
        dtype: torch.dtype | None = None,
        device: torch.device | str | None = None,
    ) -> None:
        d_g, d_d, d_r, d_s = _default_terms()
        given = {"gender": gender or d_g, "distance": distance or d_d, "relationship": relationship or d_r,
                 "lateral_spread": spread or d_s}
        for var, terms in given.items():
            if tuple(terms) != self.TERM_NAMES[var]:
                raise InvalidInputError(f"{var} terms must be {self.TERM_NAMES[var]}, got {tuple(terms)}")
            for term, mf in terms.items():
                if not isinstance(mf, MembershipFunction) or mf.kind != self.TERM_KINDS[var]:
                    raise InvalidInputError(f"{var} term {term!r} must be a {self.TERM_KINDS[var]} membership "
                                            f"function, got {type(mf).__name__}")
                # kind "sigmoid" (checked above) is the SigmoidMF interface: sign and slope
                if mf.kind == "sigmoid" and float(cast(SigmoidMF, mf).sign) != self.SIGMOID_SIGNS[term]:
                    raise InvalidInputError(
                        f"{var} term {term!r} must be {_DIRECTION[self.SIGMOID_SIGNS[term]]} (slope sign "
                        f"{self.SIGMOID_SIGNS[term]:+.0f}), got slope {float(cast(SigmoidMF, mf).slope.detach()):.6g}")
        if default is None:  # the output terms are Gaussian (TERM_KINDS, checked above)
            default = value(cast(GaussianMF, given["lateral_spread"]["PA"]).mean)
        super().__init__(
            {
                "gender": (Variable("gender", 0.0, 1.0, ""), given["gender"]),
                "distance": (Variable("distance", 0.0, None, " m"), given["distance"]),
                "relationship": (Variable("relationship", 0.0, 1.0, ""), given["relationship"]),
            },
            ("lateral_spread", *_OUTPUT_RANGE, "m"),
            given["lateral_spread"],
            TABLE_3_1,
            resolution=resolution,
            default=default,
            method=method,
        )
        self.to(dtype=dtype or torch.get_default_dtype(), device=device)

    @classmethod
    def from_preset(cls, name: str, **kwargs: Any) -> SocialFIS:
        """``"thesis-initial"`` or ``"thesis-truth"`` (decision 7); kwargs go to ``__init__``."""
        p = _check_preset(name)
        _, _, rel, _ = _default_terms(p["relationship_means"], p["relationship_sd"])
        return cls(relationship=rel, **kwargs)

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any], **kwargs: Any) -> SocialFIS:
        """Rebuild from :meth:`spec` output (parameter values; ``load_model`` restores the exact
        state); kwargs (method, dtype, device) go to ``__init__``. ``spec`` is trusted (only the
        constructor's checks apply): :func:`torchprox.export.model_from_document` checks a
        document field by field before it calls this."""
        f64 = torch.float64
        terms = {v["name"]: {t: mf_from_spec(s, dtype=f64) for t, s in v["terms"].items()} for v in spec["inputs"]}
        out = {t: mf_from_spec(s, dtype=f64) for t, s in spec["output"]["terms"].items()}
        return cls(
            gender=terms["gender"], distance=terms["distance"], relationship=terms["relationship"],
            spread=out, resolution=int(spec["resolution"]), default=float(spec["default"]), **kwargs,
        )

    # The three named inputs narrow the base's ``*xs`` on purpose (the documented call).
    def forward(self, gender, distance, relationship) -> torch.Tensor:  # type: ignore[override]
        return super().forward(gender, distance, relationship)

    @property
    def relationship_means(self) -> torch.Tensor:
        """(3,) the learnable Fam, Acq, Str means (the RL state of eq. 4.2)."""
        return torch.stack([cast(GaussianMF, mf).mean for mf in self._terms("relationship").values()])


class NonNegative(nn.Module):
    """Parametrization ``value = raw^2`` (>= 0, reaches 0; used for f_f)."""

    def forward(self, raw: torch.Tensor) -> torch.Tensor:
        return raw * raw

    def right_inverse(self, value: torch.Tensor) -> torch.Tensor:
        if bool((value < 0).any()):
            raise InvalidInputError(f"value must be >= 0, got {value.min().item():.6g}")
        return value.sqrt()


@dataclass(frozen=True)
class People:
    """People seen by the robot; a friendlier view of the ``(..., N, 7)`` tensor.

    Attributes:
        position: (..., N, 2) x, y in metres (world frame).
        velocity: (..., N, 2) vx, vy in m/s.
        heading: (..., N) body orientation theta_i in rad (eq. 3.3).
        gender: (..., N) r_g in [0, 1], 0 male, 1 female.
        relationship: (..., N) r_i in [0, 1], 0 familiar, 1 stranger.
    """

    position: torch.Tensor
    velocity: torch.Tensor
    heading: torch.Tensor
    gender: torch.Tensor
    relationship: torch.Tensor

    def tensor(self) -> torch.Tensor:
        """(..., N, 7) in :data:`PEOPLE_COLUMNS` order."""
        return torch.cat(
            [self.position, self.velocity, self.heading[..., None], self.gender[..., None],
             self.relationship[..., None]], -1)

    @classmethod
    def from_tensor(cls, t: torch.Tensor) -> People:
        check_last_dim("people", t, 7, ", ".join(PEOPLE_COLUMNS))
        return cls(t[..., 0:2], t[..., 2:4], t[..., 4], t[..., 5], t[..., 6])

    @classmethod
    def from_records(cls, records: Iterable[Mapping[str, float]], dtype=torch.float32) -> People:
        """From dicts with keys ``x, y`` and optional ``vx, vy, heading`` (0), ``gender``,
        ``relationship`` (required)."""
        rows = []
        for i, r in enumerate(records):
            missing = {"x", "y", "gender", "relationship"} - set(r)
            if missing:
                raise InvalidInputError(f"person {i} lacks {sorted(missing)}")
            rows.append([float(r.get(c, 0.0)) for c in PEOPLE_COLUMNS])
        t = torch.tensor(rows, dtype=dtype).reshape(-1, 7)
        validate_people(t)
        return cls.from_tensor(t)

    def __len__(self) -> int:
        return self.heading.shape[-1]


def validate_people(people: torch.Tensor) -> None:
    """Check a ``(..., N, 7)`` people tensor: shape, finiteness, social factors in [0, 1]."""
    if people.dim() < 2:
        raise InvalidInputError(f"people must have shape (..., N, 7), got {tuple(people.shape)}")
    check_last_dim("people", people, 7, ", ".join(PEOPLE_COLUMNS))
    check_finite("people", people)
    check_range("people[..., 5] (gender)", people[..., 5], 0.0, 1.0)
    check_range("people[..., 6] (relationship)", people[..., 6], 0.0, 1.0)


class PersonTerms(NamedTuple):
    """Per-person quantities of the cost (eqs. 3.2-3.6, 3.11), as :meth:`SocialModel.person_terms`
    returns them: every field has the people's shape ``(..., N)``.

    ``k_*`` are the exponent coefficients ``1 / (2 sigma^2)`` (1/m^2): person i's own cost at a
    point ``front`` m ahead of them along their heading and ``side`` m to their left is
    ``A exp(-(k_f front^2 + k_lat side^2))`` with ``k_f = k_front`` where ``front > 0``, else
    ``k_back`` (eqs. 3.2-3.4, decision 3).

    A NamedTuple, so that ``torch.compile`` and the ONNX export trace through it; fields are read
    by name (``terms.sigma_s``) and replaced with ``terms._replace(sigma_s=..., k_lat=...)``.

    Attributes:
        x: (..., N) person's position x_i, m (world frame).
        y: (..., N) person's position y_i, m.
        cos: (..., N) ``cos(theta_i)`` of the heading theta_i (eq. 3.3), dimensionless.
        sin: (..., N) ``sin(theta_i)``, dimensionless.
        k_back: (..., N) ``1 / (2 sigma_f0^2)`` behind the person (eq. 3.6, decision 3), 1/m^2.
        k_front: (..., N) ``1 / (2 sigma_f^2)`` in front, ``sigma_f = sigma_f0 (1 + f_f v_i)``
            (eqs. 3.5-3.6), 1/m^2.
        k_lat: (..., N) ``1 / (2 sigma_s^2)`` laterally (eqs. 3.4, 3.11), 1/m^2.
        sigma_s: (..., N) lateral spread ``sigma_s`` from the FIS (eq. 3.11, decision 14), m.
        sigma_front: (..., N) frontal spread in front of the person ``sigma_f`` (eq. 3.6), m.
    """

    x: torch.Tensor
    y: torch.Tensor
    cos: torch.Tensor
    sin: torch.Tensor
    k_back: torch.Tensor
    k_front: torch.Tensor
    k_lat: torch.Tensor
    sigma_s: torch.Tensor
    sigma_front: torch.Tensor

    def spread_along(self, bearing) -> torch.Tensor:
        """The spread in front of each person along ``bearing`` (eqs. 3.3-3.4):
        ``s(phi) = (cos^2 phi / sigma_front^2 + sin^2 phi / sigma_s^2)^(-1/2)``.

        A point ``d`` m from person i along bearing ``phi`` lies at normalised distance
        ``d / s(phi)`` (``sigma_front`` applies: meant for bearings in front, ``|phi| <= pi/2``).

        Args:
            bearing: ``phi``, rad, relative to each person's heading: a tensor broadcastable to
                (..., N), or one real number for everyone (then ``cos^2`` and ``sin^2`` are taken in
                Python floats).

        Returns:
            (..., N) tensor (broadcast shape), metres; differentiable in the spreads.

        Raises:
            InvalidInputError: ``bearing`` is neither a tensor nor a finite real number.
        """
        c2: torch.Tensor | float
        s2: torch.Tensor | float
        if isinstance(bearing, torch.Tensor):
            c2, s2 = torch.cos(bearing) ** 2, torch.sin(bearing) ** 2
        else:
            phi = check_number("bearing", bearing)
            c2, s2 = math.cos(phi) ** 2, math.sin(phi) ** 2
        return (c2 / self.sigma_front**2 + s2 / self.sigma_s**2).rsqrt()


class SocialModel(nn.Module):
    """Social cost of a group of people at query points (eqs. 3.1-3.6, 3.11).

    For person i at ``(x_i, y_i)`` with heading ``theta_i`` and speed ``v_i = |(vx, vy)|``
    (eq. 3.5), a point at offset ``d`` and bearing ``theta`` costs
    ``f_i = A exp(-(beta_fr + beta_la))`` (eq. 3.2, sum per decision 2) with
    ``beta_fr = (d cos(theta - theta_i))^2 / (2 sigma_f^2)`` (eq. 3.3) and
    ``beta_la = (d sin(theta - theta_i))^2 / (2 sigma_s^2)`` (eqs. 3.4, 3.11);
    ``sigma_f = sigma_f0 (1 + f_f v_i)`` in front, ``sigma_f0`` behind (eq. 3.6, decision 3);
    ``sigma_s = fis(gender, |robot - (x_i, y_i)|, relationship)`` (decision 14). The cost is
    ``F = sum_i f_i`` (eq. 3.1).

    Args:
        fis: the :class:`SocialFIS` (held as ``self.fis``); ``thesis-initial`` when None.
        sigma_f0: rear/standing frontal spread in m (> 0.001; default 0.45, private boundary 0.9 m).
        f_f: speed normalisation factor in s/m (>= 0; default 0.8).
        amplitude: ``A``, the cost at a lone person's centre (> 1e-6; default 1).
        dtype, device: of the module (default: those of ``fis``).

    Raises:
        InvalidInputError: ``fis`` is not a :class:`SocialFIS`, or a number is out of range.

    Call: ``model(people, points, robot, valid=None)`` (:meth:`forward`): ``people`` (..., N, 7)
    ``[x m, y m, vx m/s, vy m/s, heading rad, gender 0..1, relationship 0..1]`` (or
    :class:`People`), ``points`` (..., M, 2) m, ``robot`` (..., 2) m, the floor position of the
    robot's head frame; leading dims broadcast. Returns the cost (..., M), dimensionless.
    ``valid`` (..., N) bool optionally masks padded people.

    Examples:
        >>> import torch
        >>> model = SocialModel.from_preset("thesis-initial")
        >>> man = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])  # at the origin, male stranger
        >>> robot = torch.tensor([5.0, 0.0])  # 5 m away: "Far"
        >>> terms = model.person_terms(man, robot)
        >>> round(terms.sigma_s.item(), 3)  # lateral spread sigma_s (m), the PA set
        0.994
        >>> cost = model(man, torch.tensor([[0.0, 0.0], [0.0, 2 * terms.sigma_s.item()]]), robot)
        >>> [round(c, 4) for c in cost.tolist()]  # A at the centre, exp(-2) A at B_p to the side
        [1.0, 0.1353]
    """

    def __init__(
        self,
        fis: SocialFIS | None = None,
        *,
        sigma_f0: float = 0.45,
        f_f: float = 0.8,
        amplitude: float = 1.0,
        dtype: torch.dtype | None = None,
        device: torch.device | str | None = None,
    ) -> None:
        super().__init__()
        self.fis = check_instance("fis", SocialFIS() if fis is None else fis, SocialFIS)
        target_dtype, target_device = dtype or self.fis.dtype, device or self.fis.device
        sigma_f0 = check_number("sigma_f0", sigma_f0, lo=1e-3, lo_open=True)
        f_f = check_number("f_f", f_f, lo=0.0)
        amplitude = check_number("amplitude", amplitude, lo=1e-6, lo_open=True)
        f64 = torch.float64  # built in float64, cast once to the target dtype below
        self.sigma_f0 = nn.Parameter(torch.tensor(sigma_f0, dtype=f64))
        parametrize.register_parametrization(self, "sigma_f0", Positive(1e-3))
        self.f_f = nn.Parameter(torch.tensor(f_f, dtype=f64))
        parametrize.register_parametrization(self, "f_f", NonNegative())
        self.amplitude = nn.Parameter(torch.tensor(amplitude, dtype=f64))
        parametrize.register_parametrization(self, "amplitude", Positive(1e-6))
        self.spread_scale: torch.Tensor | None = None
        self.to(dtype=target_dtype, device=target_device)

    def with_spread_scale(self, scale, *, share_parameters: bool = False) -> SocialModel:
        """A copy of this model whose every spread of person i (``sigma_s``, ``sigma_f`` in front
        and ``sigma_f0`` behind) is multiplied by ``scale[i]``: both boundaries ``B_p`` and ``B_i``
        (fixed normalised distances, :func:`private_boundary`) move by the same factor.

        The simulated people's trial-to-trial noise (docs/learning.md, "Simulated people"):
        a person whose boundaries are 10 % wider today is this model with ``scale = 1.1``.

        Args:
            scale: (N,) positive factors, one per person of the ``people`` tensors the copy will
                be called with (dimensionless); a scalar scales everyone.
            share_parameters: the new model shares this one's parameters and FIS instead of
                copying them (a shallow copy: about a hundred times cheaper, the same values;
                a later change to either model's parameters shows in both). What a noisy trial
                of a fixed hidden model needs.

        Returns:
            A new :class:`SocialModel` (the parameters copied unless shared); it is a simulation
            device, not a model to ship: :func:`~torchprox.export.export_model` refuses it.

        Raises:
            InvalidInputError: a factor that is not a finite positive real, or a scale of more
                than one dimension.
        """
        s = as_float_tensor("scale", scale, self.dtype, self.device)
        if s.dim() > 1:
            raise InvalidInputError(f"scale must be a number or an (N,) tensor, got shape {tuple(s.shape)}")
        check_finite("scale", s)
        if bool((s <= 0).any()):
            raise InvalidInputError(f"scale must be positive, got {s.tolist()}")
        if share_parameters:  # copy.copy would ask the parametrized class for a state it refuses to give
            out = object.__new__(type(self))
            out.__dict__.update(self.__dict__)  # the same parameter, buffer and module dicts
        else:
            out = copy.deepcopy(self)
        out.spread_scale = s.detach().clone()
        return out

    @classmethod
    def from_preset(
        cls, name: str, *, resolution: int = 1000, method: str = "sorted", dtype=None, device=None, **kwargs: Any
    ) -> SocialModel:
        """A model with the :class:`SocialFIS` of a preset (decision 7, thesis §4.3.1).

        Args:
            name: ``"thesis-initial"`` or ``"thesis-truth"``: the same model but for the
                relationship means.
            resolution, method, dtype, device: go to :class:`SocialFIS`.
            **kwargs: ``sigma_f0``, ``f_f``, ``amplitude``, for ``__init__``.

        Returns:
            The :class:`SocialModel`, in the FIS's dtype and device.

        Raises:
            InvalidInputError: an unknown preset, or a bad argument.
        """
        fis = SocialFIS.from_preset(name, resolution=resolution, method=method, dtype=dtype, device=device)
        return cls(fis, **kwargs)

    @property
    def dtype(self) -> torch.dtype:
        return self.fis.dtype

    @property
    def device(self) -> torch.device:
        return self.fis.device

    def spec(self) -> dict[str, Any]:
        """Plain-data description: the FIS spec plus sigma_f0, f_f, amplitude."""
        return {"fis": self.fis.spec(), "sigma_f0": value(self.sigma_f0), "f_f": value(self.f_f),
                "amplitude": value(self.amplitude)}

    def check_people(self, people) -> torch.Tensor:
        """``people`` as a checked tensor of the model's dtype and device (:func:`validate_people`).

        Args:
            people: (..., N, 7) ``[x m, y m, vx m/s, vy m/s, heading rad, gender 0..1,
                relationship 0..1]`` (:data:`PEOPLE_COLUMNS`), any float tensor or nested
                sequence, or a :class:`People`.

        Returns:
            (..., N, 7) tensor in the model's dtype, on its device.

        Raises:
            InvalidInputError: not a float tensor of shape (..., N, 7), a NaN or infinite value,
                or gender or relationship outside [0, 1].
        """
        if isinstance(people, People):
            people = people.tensor()
        people = as_float_tensor("people", people, self.dtype, self.device)
        validate_people(people)
        return people

    def person_terms(self, people, robot) -> PersonTerms:
        """Per-person quantities that the cost needs (eqs. 3.3-3.6, 3.11).

        Args:
            people: (..., N, 7) people (:meth:`check_people`).
            robot: (..., 2) floor point (x, y) m of the robot's head frame, from which each
                person's perception range ``r_d`` is measured (decision 14).

        Returns:
            :class:`PersonTerms`, every field (..., N): position, heading cosine and sine,
            ``1/(2 sigma^2)`` behind, in front and laterally, and the lateral and frontal spreads.

        Raises:
            InvalidInputError: bad ``people`` or ``robot``, or leading dims that do not broadcast.
        """
        people = self.check_people(people)
        robot = as_float_tensor("robot", robot, self.dtype, self.device)
        check_last_dim("robot", robot, 2, "x m, y m")
        check_finite("robot", robot)
        _check_leading("people", people.shape[:-2], "robot", robot.shape[:-1])
        px, py = people[..., 0], people[..., 1]
        speed = torch.linalg.vector_norm(people[..., 2:4], dim=-1)  # eq. 3.5
        dist = torch.linalg.vector_norm(people[..., 0:2] - robot[..., None, :], dim=-1)  # decision 14
        sigma_s = self.fis(people[..., 5], dist, people[..., 6])
        sigma_front = self.sigma_f0 * (1.0 + self.f_f * speed)  # eq. 3.6, decision 3
        sigma_back = self.sigma_f0 * torch.ones_like(px)
        if self.spread_scale is not None:  # with_spread_scale: a simulated person's noisy trial
            if self.spread_scale.dim() and self.spread_scale.shape[0] != px.shape[-1]:
                raise InvalidInputError(f"this model scales the spreads of {self.spread_scale.shape[0]} people "
                                        f"(with_spread_scale), but was given {px.shape[-1]}")
            sigma_s, sigma_front, sigma_back = (v * self.spread_scale for v in (sigma_s, sigma_front, sigma_back))
        return PersonTerms(
            x=px, y=py, cos=torch.cos(people[..., 4]), sin=torch.sin(people[..., 4]),
            k_back=0.5 / sigma_back**2, k_front=0.5 / sigma_front**2,
            k_lat=0.5 / sigma_s**2, sigma_s=sigma_s, sigma_front=sigma_front,
        )

    def forward(self, people, points, robot, valid: torch.Tensor | None = None) -> torch.Tensor:
        """The cost ``F = sum_i f_i`` (eqs. 3.1-3.2) at ``points``.

        Args:
            people: (..., N, 7) people (:meth:`check_people`).
            points: (..., M, 2) query points (x, y), m.
            robot: (..., 2) floor point of the robot's head frame, m (perception range, decision 14).
            valid: optional (..., N) bool; False marks a padded person, who costs nothing.

        Returns:
            (..., M) cost, dimensionless (``A`` at a lone person's centre).

        Raises:
            InvalidInputError: a bad argument, or leading dims that do not broadcast.
        """
        terms = self.person_terms(people, robot)
        points = as_float_tensor("points", points, self.dtype, self.device)
        if points.dim() < 2:
            raise InvalidInputError(f"points must have shape (..., M, 2), got {tuple(points.shape)}")
        check_last_dim("points", points, 2, "x m, y m")
        check_finite("points", points)
        _check_leading("people", terms.x.shape[:-1], "points", points.shape[:-2])
        return self.cost_from_terms(terms, points, valid)

    def cost_from_terms(self, terms: PersonTerms, points: torch.Tensor,
                        valid: torch.Tensor | None = None) -> torch.Tensor:
        """The cost ``F = sum_i f_i`` (eqs. 3.1-3.2) at ``points`` from the people's terms: what
        :meth:`forward` computes after :meth:`person_terms`, for a caller that evaluates the same
        people seen from the same head point at several sets of points (the same values).

        Args:
            terms: the :class:`PersonTerms` (..., N) of :meth:`person_terms`.
            points: (..., M, 2) query points (x, y), m, in the model's dtype and device.
            valid: optional (..., N) bool; False marks a padded person, who costs nothing.

        Returns:
            (..., M) cost, dimensionless.
        """
        amp = self.amplitudes(terms, valid)
        n = amp.shape[-1]
        m = points.shape[-2]
        chunk = max(256, _CHUNK_ELEMENTS // max(n, 1))
        if tracing() or m <= chunk:
            return _gaussian_sum(points, terms, amp)
        # Tiles of points keep the (..., m, N) temporaries cache-resident (experiments/bench_costmap.py).
        return torch.cat([_gaussian_sum(p, terms, amp) for p in points.split(chunk, dim=-2)], -1)

    def amplitudes(self, terms: PersonTerms, valid: torch.Tensor | None = None) -> torch.Tensor:
        """Per-person amplitude ``A_i`` of eq. 3.2.

        Args:
            terms: the :class:`PersonTerms` of the people, (..., N).
            valid: optional (..., N) bool mask of real people.

        Returns:
            (..., N): ``A``, or 0 where ``valid`` is False.

        Raises:
            InvalidInputError: ``valid`` is not a bool tensor (..., N), or its leading dims do not
                broadcast with the people's.
        """
        amp = self.amplitude * torch.ones_like(terms.x)
        if valid is None:
            return amp
        if not isinstance(valid, torch.Tensor) or valid.dtype != torch.bool or valid.shape[-1:] != amp.shape[-1:]:
            raise InvalidInputError(f"valid must be a bool tensor (..., N={amp.shape[-1]}), got "
                                    f"{getattr(valid, 'dtype', type(valid))} {tuple(getattr(valid, 'shape', ()))}")
        _check_leading("people", amp.shape[:-1], "valid", valid.shape[:-1])
        return amp * valid.to(device=amp.device, dtype=amp.dtype)


_CHUNK_ELEMENTS = 1 << 16


def _check_leading(name_a: str, a: torch.Size, name_b: str, b: torch.Size) -> None:
    """The leading (batch) dims of two arguments must broadcast."""
    try:
        torch.broadcast_shapes(a, b)
    except RuntimeError:
        raise InvalidInputError(f"leading dims of {name_a} {tuple(a)} and {name_b} {tuple(b)} "
                                "do not broadcast") from None


def grid_gaussian_sum(xs: torch.Tensor, ys: torch.Tensor, t: PersonTerms, amp: torch.Tensor) -> torch.Tensor:
    """The cost ``sum_i amp_i exp(-(beta_fr + beta_la))`` (eqs. 3.1-3.4) on a grid.

    On a grid, ``d cos(theta - theta_i)`` is a column term plus a row term (and so is the
    lateral offset), so no per-cell offsets are formed. Eagerly this materialises (..., N, H, W)
    temporaries; under ``torch.compile`` it fuses into one pass, the fastest route
    (``social_cost_map(..., compiled=True)``).

    Args:
        xs: (W,) the columns' x, m.
        ys: (H,) the rows' y, m.
        t: the people's :class:`PersonTerms`, (..., N).
        amp: (..., N) amplitudes (:meth:`SocialModel.amplitudes`).

    Returns:
        (..., H, W) cost, dimensionless.
    """
    c, s = t.cos[..., :, None], t.sin[..., :, None]
    dx = xs - t.x[..., :, None]  # (..., N, W)
    dy = ys - t.y[..., :, None]  # (..., N, H)
    front = (dy * s)[..., :, :, None] + (dx * c)[..., :, None, :]  # (..., N, H, W)
    side = (dy * c)[..., :, :, None] - (dx * s)[..., :, None, :]
    # exp(-x) as exp2(-x log2 e), the log2 e folded into the per-person coefficients: one multiply
    # fewer per cell-person, about 12 % faster compiled (experiments/bench_costmap.py)
    k_front, k_back, k_lat = (_LOG2E * k[..., :, None, None] for k in (t.k_front, t.k_back, t.k_lat))
    k_f = torch.where(front > 0, k_front, k_back)
    e = torch.exp2(-(k_f * front * front + k_lat * side * side))
    return (amp[..., :, None, None] * e).sum(-3)


_LOG2E = 1.4426950408889634


def _gaussian_sum(points: torch.Tensor, t: PersonTerms, amp: torch.Tensor) -> torch.Tensor:
    """sum_i amp_i exp(-(beta_fr + beta_la)) for points (..., m, 2) -> (..., m)."""
    dx = points[..., :, None, 0] - t.x[..., None, :]  # (..., m, N)
    dy = points[..., :, None, 1] - t.y[..., None, :]
    c, s = t.cos[..., None, :], t.sin[..., None, :]
    front = dx * c + dy * s  # d cos(theta - theta_i)
    side = dy * c - dx * s  # d sin(theta - theta_i)
    k_f = torch.where(front > 0, t.k_front[..., None, :], t.k_back[..., None, :])
    e = torch.exp(-(k_f * front.square() + t.k_lat[..., None, :] * side.square()))
    return torch.matmul(e, amp[..., :, None]).squeeze(-1)
