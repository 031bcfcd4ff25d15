"""Social-navigation measures of a path against the people's hidden true model (the simulation
protocol"; thesis §4.1.3, Figs. 4.6-4.8; Hall's zones, §2.1.1).

Every measure is defined once, in ``docs/metrics.md``; the docstrings below use the same symbols.

* Person ``i``'s own true cost ``f_i(x) = A exp(-(beta_fr + beta_la))`` (eq. 3.2, one person,
  not the sum of eq. 3.1), with the spreads of the true :class:`~torchprox.social.SocialModel`
  and the perception range measured from ``robot_start`` (decision 14).
* Normalised distance ``r_i(x) = sqrt(-2 ln(f_i(x) / A))``: the distance from the person in
  units of their own spreads, ``r_i^2 = (d_front / sigma_f)^2 + (d_side / sigma_s)^2``
  (``sigma_f`` the front or back spread by the side of the person ``x`` is on). Computed from
  the spreads directly (no ``log`` of an underflowed ``exp`` far away).
* Thresholds, fractions of ``A``: private ``tau_p = PRIVATE_THRESHOLD = exp(-2)``, quality
  interaction ``tau_i = INTERACTION_THRESHOLD = exp(-4.5)``. The private area is
  ``f_i >= tau_p A``, i.e. ``r_i <= r_p = sqrt(-2 ln tau_p) = 2`` (boundary ``B_p``); the
  interaction area is ``f_i >= tau_i A``, ``r_i <= r_q = sqrt(-2 ln tau_i) = 3`` (``B_i``).
* Interaction degree ``ID = sum_i ID_i``, ``ID_i = clip((r_q - min_s r_i(s)) / (r_q - r_p), 0, 1)``.
* Unacceptable degree ``UD = sum_i UD_i``, ``UD_i = integral_path max(0, r_p - r_i(s)) ds``.
* ``dL = L_est - L_opt``; reward ``R = k1 ID / (k2 UD + k3 |dL| + eps)`` (eq. 4.4, decision 9).
* Social-map error ``E = mean over cells (C_est - C_true)^2`` (Fig. 4.6a).
* Clearance ``min_s min_i |p(s) - c_i| - (rho_person + rho_robot)``.
* The field's common set (Francis et al. 2023, "Principles and Guidelines for Evaluating Social
  Robot Navigation Algorithms"; HuNavSim; SocNavBench): ``spl``, ``min_person_distance_m``,
  ``min_body_clearance_m``, ``space_compliance``, the intimate/personal/social band fractions
  (HuNavSim's 0.45, 1.2, 3.6 m) and ``heading_change_rad``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from .errors import InvalidInputError
from .planning.objective import midpoint_samples
from .social import INTERACTION_THRESHOLD, PRIVATE_THRESHOLD, People, PersonTerms, SocialModel, validate_people
from .validate import as_array, as_number, as_path, as_point, check_instance

__all__ = [
    "COMPLIANCE_RADIUS",
    "DEFAULT_STEP",
    "INTIMATE_BAND",
    "PERSONAL_BAND",
    "PERSON_RADIUS",
    "PRIVATE_THRESHOLD",
    "REWARD_EPS",
    "ROBOT_RADIUS",
    "SOCIAL_BAND",
    "PathMetrics",
    "body_clearance",
    "evaluate_path",
    "evaluate_paths",
    "heading_change",
    "interaction_degree",
    "min_centre_distance",
    "normalised_distance",
    "path_degrees",
    "path_length_difference",
    "reward",
    "social_map_error",
    "spl",
    "trajectory_normalised_distance",
    "unacceptable_degree",
    "zone_fraction",
]

#: Body radius ``rho_person`` of a person (m): half a typical adult shoulder width (~0.4 m).
PERSON_RADIUS = 0.2
#: Body radius ``rho_robot`` of the robot (m): a small indoor service base (e.g. Pioneer 3-DX,
#: about 0.26 m; TurtleBot 2, 0.18 m).
ROBOT_RADIUS = 0.25
#: Longest sub-segment ``h`` (m) of the midpoint rule for path integrals (UD, intrusion length).
DEFAULT_STEP = 0.01
#: Default ``eps`` of the reward (decision 9).
REWARD_EPS = 1e-3
#: Outer radii (m, from a person's centre) of HuNavSim's proxemic bands: intimate below 0.45 m,
#: personal 0.45-1.2 m, social 1.2-3.6 m (Hall's zones as HuNavSim's evaluator rounds them).
INTIMATE_BAND = 0.45
PERSONAL_BAND = 1.2
SOCIAL_BAND = 3.6
#: Radius (m) of ``space_compliance``: the fraction of the path within 0.5 m of a person's centre.
COMPLIANCE_RADIUS = 0.5


@dataclass(frozen=True)
class PathMetrics:
    """Measures of one path (``docs/metrics.md``); per-person arrays have shape (N,).

    Attributes:
        interaction_degree: ``ID = sum_i ID_i`` (0..N).
        unacceptable_degree: ``UD = sum_i UD_i`` (m times spreads).
        length_m: path length ``L`` (m).
        min_distance_m: clearance, ``min_centre_distance_m - person_radius - robot_radius`` (m;
            negative means the bodies overlap; ``inf`` with no people).
        min_centre_distance_m: smallest distance from the path to a person's centre (m).
        intimate_fraction: fraction of ``L`` whose nearest person's centre is closer than
            :data:`INTIMATE_BAND` (0.45 m).
        personal_fraction: the fraction whose nearest person is 0.45-1.2 m away (the band alone,
            :data:`PERSONAL_BAND`).
        social_fraction: the same for 1.2-3.6 m (:data:`SOCIAL_BAND`).
        space_compliance: fraction of ``L`` within :data:`COMPLIANCE_RADIUS` (0.5 m) of a person's
            centre (0 is compliant).
        min_body_clearance_m: smallest distance from the robot's footprint (its rectangle, heading
            along each segment; :func:`body_clearance`) to a person's centre (m; 0 when a centre
            lies under the footprint).
        heading_change_rad: total absolute turning along the path (:func:`heading_change`).
        interaction_degrees: ``ID_i``.
        unacceptable_degrees: ``UD_i``.
        min_normalised_distances: ``min_s r_i(s)``.
        min_centre_distances: ``min_s |p(s) - c_i|`` (m).
        intrusion_lengths_m: length of path inside person i's private area ``r_i < r_p`` (m).
        intimate_fractions, personal_fractions: per person, the fraction of ``L`` closer than
            0.45 m to them, and 0.45-1.2 m from them.
    """

    interaction_degree: float
    unacceptable_degree: float
    length_m: float
    min_distance_m: float
    min_centre_distance_m: float
    intimate_fraction: float
    personal_fraction: float
    social_fraction: float
    space_compliance: float
    min_body_clearance_m: float
    heading_change_rad: float
    interaction_degrees: np.ndarray
    unacceptable_degrees: np.ndarray
    min_normalised_distances: np.ndarray
    min_centre_distances: np.ndarray
    intrusion_lengths_m: np.ndarray
    intimate_fractions: np.ndarray
    personal_fractions: np.ndarray


# ----------------------------------------------------------------------------------------------
# input conversion


def _people(people) -> torch.Tensor:
    if isinstance(people, People):
        people = people.tensor()
    t = torch.as_tensor(as_array("people", people), dtype=torch.float64)
    if t.dim() != 2:
        raise InvalidInputError(f"people must have shape (N, 7), got {tuple(t.shape)}")
    validate_people(t)
    return t


def _positive(name: str, value, *, allow_zero: bool = False) -> float:
    return as_number(name, value, lo=0.0, strict=not allow_zero)


def _radius(name: str, tau, n: int) -> np.ndarray:
    """(N,) ``sqrt(-2 ln tau)`` from a scalar or (N,) threshold in (0, 1)."""
    t = as_array(name, tau)
    if t.shape not in ((), (n,)):
        raise InvalidInputError(f"{name} must be a number or an (N={n},) array, got shape {t.shape}")
    if not (np.isfinite(t).all() and (t > 0).all() and (t < 1).all()):
        raise InvalidInputError(f"{name} must be in (0, 1) (a fraction of the amplitude A), got {tau!r}")
    return np.broadcast_to(np.sqrt(-2.0 * np.log(t)), (n,))


def _radii(n: int, private_threshold, interaction_threshold) -> tuple[np.ndarray, np.ndarray]:
    """Per-person (N,) ``r_p`` and ``r_q``; ``tau_i < tau_p`` (``B_i`` outside ``B_p``)."""
    r_p = _radius("private_threshold", private_threshold, n)
    r_q = _radius("interaction_threshold", interaction_threshold, n)
    if not (r_q > r_p).all():
        raise InvalidInputError("interaction_threshold must be smaller than private_threshold "
                                "(the interaction boundary B_i lies outside the private boundary B_p)")
    return r_p, r_q


def _model(true_model) -> SocialModel:
    return check_instance("true_model", true_model, SocialModel, what="a torchprox.SocialModel")


# ----------------------------------------------------------------------------------------------
# geometry


def _terms(people: torch.Tensor, robot_start: np.ndarray, model: SocialModel) -> PersonTerms:
    """Per-person (N,) terms of the true model (perception range from ``robot_start``, decision
    14): a :class:`~torchprox.social.PersonTerms` whose fields are float64 numpy arrays."""
    with torch.no_grad():
        t = model.person_terms(people, torch.as_tensor(robot_start, dtype=torch.float64))
    # PersonTerms is annotated for tensors; this copy carries numpy arrays (docstring above)
    return PersonTerms(*(v.detach().cpu().double().numpy() for v in t))  # type: ignore[arg-type]


def _frame(points: np.ndarray, t: PersonTerms) -> tuple[np.ndarray, np.ndarray]:
    """Front and side offsets (..., N) of points (..., 2) in each person's frame (eqs. 3.3-3.4)."""
    dx = points[..., None, 0] - t.x
    dy = points[..., None, 1] - t.y
    return dx * t.cos + dy * t.sin, dy * t.cos - dx * t.sin


def _r2(front: np.ndarray, side: np.ndarray, t: PersonTerms) -> np.ndarray:
    """``r_i^2 = 2 (beta_fr + beta_la)``, with the model's front/back choice (front > 0)."""
    k_f = np.where(front > 0, t.k_front, t.k_back)
    return 2.0 * (k_f * front * front + t.k_lat * side * side)


def _min_r2_on_segments(p: np.ndarray, t: PersonTerms) -> np.ndarray:
    """(N,) exact ``min_s r_i(s)^2`` over the polyline ``p``.

    On a segment ``a + u d`` (u in [0, 1]) the squared normalised distance is a quadratic in
    ``u`` on each side of the person's lateral axis (front / back spread), so its minimum lies at
    an end point or at either quadratic's vertex. (Both vertices lie on the same side of the
    axis crossing, so the crossing itself is never the strict minimum; it is kept as a
    candidate anyway, which costs nothing and stays right if the model's asymmetry changes.)"""
    if len(p) == 1:
        return _r2(*_frame(p[0], t), t)
    a, b = p[:-1], p[1:]
    fa, sa = _frame(a, t)  # (S, N)
    fb, sb = _frame(b, t)
    fd, sd = fb - fa, sb - sa
    cands = [np.zeros_like(fa), np.ones_like(fa)]
    with np.errstate(divide="ignore", invalid="ignore"):
        cands.append(np.where(fd != 0, -fa / np.where(fd != 0, fd, 1.0), 0.0))  # crosses the lateral axis
        for k in (t.k_front, t.k_back):
            alpha = k * fd * fd + t.k_lat * sd * sd
            beta = k * fa * fd + t.k_lat * sa * sd
            cands.append(np.where(alpha > 0, -beta / np.where(alpha > 0, alpha, 1.0), 0.0))
    u = np.clip(np.stack(cands), 0.0, 1.0)  # (5, S, N)
    r2 = _r2(fa + u * fd, sa + u * sd, t)
    return r2.min(axis=(0, 1))


def _segment_distances(p: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(N,) exact ``min_s |p(s) - c_i|`` over the polyline."""
    if len(p) == 1:
        return np.linalg.norm(p[0] - centres, axis=-1)
    a, d = p[:-1, None, :], np.diff(p, axis=0)[:, None, :]  # (S, 1, 2)
    dd = (d * d).sum(-1)
    u = np.where(dd > 0, ((centres - a) * d).sum(-1) / np.where(dd > 0, dd, 1.0), 0.0)
    q = a + np.clip(u, 0.0, 1.0)[..., None] * d
    return np.linalg.norm(q - centres, axis=-1).min(axis=0)


def _zone_lengths(p: np.ndarray, centres: np.ndarray, radius: float) -> tuple[np.ndarray, float, float]:
    """Exact lengths inside discs of ``radius`` about each centre: per person (N,), of the union
    over people, and the path length. A zero-length path counts 1 (0) if its point is (not)
    inside, the limit of the fraction."""
    n = len(centres)
    if len(p) == 1 or n == 0:
        length = 0.0 if len(p) == 1 else float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
        return np.zeros(n), 0.0, length
    a, d = p[:-1, None, :], np.diff(p, axis=0)[:, None, :]
    seg_len = np.linalg.norm(d[:, 0], axis=-1)  # (S,)
    dd = (d * d).sum(-1)  # (S, 1)
    ac = a - centres  # (S, N, 2)
    bh = (ac * d).sum(-1)
    disc = bh * bh - dd * ((ac * ac).sum(-1) - radius * radius)
    has = (disc > 0) & (dd > 0)
    root = np.sqrt(np.where(has, disc, 0.0))
    safe = np.where(dd > 0, dd, 1.0)
    lo = np.where(has, np.clip((-bh - root) / safe, 0.0, 1.0), 0.0)
    hi = np.where(has, np.clip((-bh + root) / safe, 0.0, 1.0), 0.0)
    per_person = ((hi - lo) * seg_len[:, None]).sum(0)
    # union of the intervals on each segment: sweep in order of start, counting what lies
    # beyond the furthest end so far
    order = np.argsort(lo, axis=1)
    lo, hi = np.take_along_axis(lo, order, 1), np.take_along_axis(hi, order, 1)
    reach = np.concatenate([np.full((len(lo), 1), -np.inf), np.maximum.accumulate(hi, axis=1)[:, :-1]], 1)
    covered = np.maximum(0.0, hi - np.maximum(lo, reach)).sum(1)
    return per_person, float((covered * seg_len).sum()), float(seg_len.sum())


def _fractions(p: np.ndarray, centres: np.ndarray, radius: float) -> tuple[np.ndarray, float]:
    per_person, union, length = _zone_lengths(p, centres, radius)
    if length > 0:
        return per_person / length, union / length
    inside = np.linalg.norm(p[0] - centres, axis=-1) < radius if len(centres) else np.zeros(0, dtype=bool)
    return inside.astype(np.float64), float(inside.any())


# ----------------------------------------------------------------------------------------------
# public measures


def normalised_distance(points, people, robot_start, true_model: SocialModel) -> np.ndarray:
    """``r_i(x) = sqrt(-2 ln(f_i(x) / A))`` (M, N) at ``points`` (M, 2) for each person of
    ``people`` (N, 7), with the perception range measured from ``robot_start`` (2,)."""
    pts = as_array("points", points)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InvalidInputError(f"points must have shape (M, 2) [x m, y m], got {pts.shape}")
    if not np.isfinite(pts).all():
        raise InvalidInputError("points contains NaN or infinite values")
    t = _terms(_people(people), as_point("robot_start", robot_start), _model(true_model))
    return np.sqrt(_r2(*_frame(pts, t), t))


def trajectory_normalised_distance(points, people, references, true_model: SocialModel) -> np.ndarray:
    """``r_i`` (T, N) of the robot at ``points`` (T, 2) to people who move: at step ``t`` the people
    ``people[t]`` ((T, N, 7)) and the perception range measured from ``references[t]`` ((T, 2),
    the floor point under the robot's head then; decision 14). What the closed loop
    (:mod:`torchprox.crowd`) scores its trajectories with; for a fixed scene it equals
    :func:`normalised_distance` one step at a time."""
    pts = as_array("points", points)
    ref = as_array("references", references)
    ppl = torch.as_tensor(as_array("people", people), dtype=torch.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or ref.shape != pts.shape:
        raise InvalidInputError(f"points and references must both have shape (T, 2), got {pts.shape} and {ref.shape}")
    if ppl.dim() != 3 or ppl.shape[0] != len(pts) or ppl.shape[2] != 7:
        raise InvalidInputError(f"people must have shape (T={len(pts)}, N, 7), got {tuple(ppl.shape)}")
    if not (np.isfinite(pts).all() and np.isfinite(ref).all()):
        raise InvalidInputError("points and references must be finite")
    validate_people(ppl)
    if ppl.shape[1] == 0:
        return np.zeros((len(pts), 0))
    t = _terms(ppl, ref, _model(true_model))
    return np.sqrt(_r2(*_frame(pts, t), t))  # points (T, 2) against terms (T, N): (T, N)


def interaction_degree(path, people, robot_start, true_model: SocialModel, *,
                       private_threshold=PRIVATE_THRESHOLD, interaction_threshold=INTERACTION_THRESHOLD) -> float:
    """``ID = sum_i clip((r_q - min_s r_i(s)) / (r_q - r_p), 0, 1)``: each person counts 0 if the
    path never enters their interaction area ``B_i``, 1 if it reaches their private boundary
    ``B_p``, linearly in ``r`` between. The minimum over the polyline is exact."""
    p = as_path("path", path)
    ppl = _people(people)
    r_p, r_q = _radii(len(ppl), private_threshold, interaction_threshold)
    t = _terms(ppl, as_point("robot_start", robot_start), _model(true_model))
    r_min = np.sqrt(_min_r2_on_segments(p, t))
    return float(np.clip((r_q - r_min) / (r_q - r_p), 0.0, 1.0).sum())


def unacceptable_degree(path, people, robot_start, true_model: SocialModel, *, step: float = DEFAULT_STEP,
                        private_threshold=PRIVATE_THRESHOLD) -> float:
    """``UD = sum_i integral_path max(0, r_p - r_i(s)) ds`` (m times spreads): zero while the path
    stays outside every private area, growing with the depth and the length of an intrusion.
    Midpoint rule on sub-segments no longer than ``step`` m."""
    p = as_path("path", path)
    ppl = _people(people)
    h = _positive("step", step)
    r_p = _radius("private_threshold", private_threshold, len(ppl))
    t = _terms(ppl, as_point("robot_start", robot_start), _model(true_model))
    mids, ds = midpoint_samples(p, h)
    r = np.sqrt(_r2(*_frame(mids, t), t))
    return float((np.maximum(0.0, r_p - r) * ds[:, None]).sum())


def min_centre_distance(path, positions) -> float:
    """``min_s min_i |p(s) - c_i|`` (m), exact over the polyline; ``positions`` (N, 2) are the
    people's centres (or the (N, 7) people array); ``inf`` when N = 0."""
    p = as_path("path", path)
    c = _centres_of(positions)
    return float(_segment_distances(p, c).min()) if len(c) else math.inf


def zone_fraction(path, positions, radius: float) -> float:
    """Fraction of the path's length closer than ``radius`` m to any person's centre (exact:
    chord of each disc, union over people). For a zero-length path, 1 if its point is inside."""
    p = as_path("path", path)
    c = _centres_of(positions)
    return _fractions(p, c, _positive("radius", radius))[1]


def body_clearance(path, positions, footprint=None, *, radius: float = ROBOT_RADIUS) -> float:
    """Smallest distance (m) from the robot's footprint to a person's centre along ``path``.

    The footprint is the rectangle ``x_min .. x_max`` (forward) by ``y_min .. y_max`` (left) of
    the base frame, the robot facing along each segment as it drives it; on a segment the
    rectangle sweeps ``[x_min, x_max + length] x [y_min, y_max]`` of the segment's frame, so the
    distance is exact. Turning in place at a vertex is not swept. A one-point path (no heading)
    counts the footprint's circumscribed disc.

    Args:
        path: (P, 2) polyline in metres, P >= 1.
        positions: (N, 2) people's centres (or the (N, 7) people array).
        footprint: a :class:`~torchprox.robot.Footprint`, or ``(x_min, x_max, y_min, y_max)`` m;
            default a disc of ``radius`` (the clearance is then the centre distance minus the
            radius, floored at 0).
        radius: the disc's radius in metres when ``footprint`` is None (default :data:`ROBOT_RADIUS`).

    Returns:
        The clearance in metres, 0 when a centre lies under the footprint, ``inf`` with no people.
    """
    p = as_path("path", path)
    c = _centres_of(positions)
    if not len(c):
        return math.inf
    if footprint is None:
        return max(0.0, float(_segment_distances(p, c).min()) - _positive("radius", radius, allow_zero=True))
    box = tuple(getattr(footprint, k) for k in ("x_min", "x_max", "y_min", "y_max")) \
        if hasattr(footprint, "x_min") else tuple(as_array("footprint", footprint).reshape(-1).tolist())
    if len(box) != 4 or not all(math.isfinite(v) for v in box) or box[0] > box[1] or box[2] > box[3]:
        raise InvalidInputError(f"footprint must be (x_min, x_max, y_min, y_max) with min <= max, got {footprint!r}")
    x_min, x_max, y_min, y_max = box
    seg = np.diff(p, axis=0)
    length = np.linalg.norm(seg, axis=1)
    keep = length > 0
    if not keep.any():  # no heading anywhere: any heading, the circumscribed disc
        radius = math.hypot(max(abs(x_min), abs(x_max)), max(abs(y_min), abs(y_max)))
        return max(0.0, float(np.linalg.norm(p[0] - c, axis=1).min()) - radius)
    a, d, length = p[:-1][keep], seg[keep] / length[keep, None], length[keep]
    rel = c[None, :, :] - a[:, None, :]  # (S, N, 2)
    u = rel[..., 0] * d[:, None, 0] + rel[..., 1] * d[:, None, 1]  # forward
    v = rel[..., 1] * d[:, None, 0] - rel[..., 0] * d[:, None, 1]  # left
    gx = np.maximum.reduce([x_min - u, np.zeros_like(u), u - (x_max + length[:, None])])
    gy = np.maximum.reduce([y_min - v, np.zeros_like(v), v - y_max])
    return float(np.hypot(gx, gy).min())


def heading_change(path) -> float:
    """Total absolute turning ``sum_k |wrap(theta_{k+1} - theta_k)|`` (rad) between consecutive
    segments of ``path`` (P, 2), zero-length segments skipped: a path-irregularity measure (0 for
    a straight line, ``pi`` for one reversal)."""
    p = as_path("path", path)
    seg = np.diff(p, axis=0)
    seg = seg[np.linalg.norm(seg, axis=1) > 0]
    if len(seg) < 2:
        return 0.0
    theta = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.remainder(np.diff(theta) + math.pi, 2 * math.pi) - math.pi
    return float(np.abs(turn).sum())


def spl(success: bool, length_m: float, optimal_length_m: float) -> float:
    """Success weighted by path length, ``S * L_opt / max(L, L_opt)`` (Anderson et al. 2018, as
    Francis et al. 2023 recommend), in [0, 1]; ``L_opt`` is the grid-optimal length on the true
    map (``true_optimal_length_m``). 0 for a failure; NaN where ``L_opt`` is not finite (the truth
    leaves no plan to compare with).

    Raises:
        InvalidInputError: a negative or NaN length.
    """
    for name, v in (("length_m", length_m), ("optimal_length_m", optimal_length_m)):
        if not isinstance(v, (int, float, np.floating, np.integer)) or math.isnan(float(v)) or float(v) < 0:
            raise InvalidInputError(f"{name} must be a length >= 0 (m), got {v!r}")
    if not math.isfinite(float(optimal_length_m)):
        return math.nan
    if not success:
        return 0.0
    longest = max(float(length_m), float(optimal_length_m))
    return 1.0 if longest == 0 else float(optimal_length_m) / longest


def path_length_difference(length_estimated: float, length_optimal: float) -> float:
    """``dL = L_est - L_opt`` (m; eq. 4.4, decision 9): the length of the path planned on
    the estimated map minus that of the grid-optimal path on the true map. ``L_est`` may be
    ``inf`` (no path found), ``L_opt`` must be finite."""
    le = as_array("length_estimated", length_estimated)
    lo = as_array("length_optimal", length_optimal)
    if le.shape != () or math.isnan(float(le)) or float(le) < 0:
        raise InvalidInputError(f"length_estimated must be a non-negative length (m), got {length_estimated!r}")
    if lo.shape != () or not math.isfinite(float(lo)) or float(lo) < 0:
        raise InvalidInputError(f"length_optimal must be a finite non-negative length (m), got {length_optimal!r}")
    return float(le) - float(lo)


def reward(interaction_degree: float, unacceptable_degree: float, dl: float, *, k1: float = 1.0, k2: float = 1.0,
           k3: float = 1.0, eps: float = REWARD_EPS) -> float:
    """``R = k1 ID / (k2 UD + k3 |dL| + eps)`` (eq. 4.4 with decision 9's ``|dL|`` and
    ``eps``). ``UD`` or ``|dL|`` may be ``inf`` (a failed plan: ``R = 0`` unless its weight is 0);
    a zero weight drops its term."""
    vals = {}
    for name, v in (("interaction_degree", interaction_degree), ("unacceptable_degree", unacceptable_degree),
                    ("dl", dl)):
        a = as_array(name, v)
        if a.shape != () or math.isnan(float(a)):
            raise InvalidInputError(f"{name} must be a number, got {v!r}")
        vals[name] = float(a)
    if not (math.isfinite(vals["interaction_degree"]) and vals["interaction_degree"] >= 0):
        raise InvalidInputError(f"interaction_degree must be finite and >= 0, got {interaction_degree!r}")
    if vals["unacceptable_degree"] < 0:
        raise InvalidInputError(f"unacceptable_degree must be >= 0, got {unacceptable_degree!r}")
    k1, k2, k3 = (_positive(n, k, allow_zero=True) for n, k in (("k1", k1), ("k2", k2), ("k3", k3)))
    e = _positive("eps", eps)
    denom = e + (k2 * vals["unacceptable_degree"] if k2 else 0.0) + (k3 * abs(vals["dl"]) if k3 else 0.0)
    return k1 * vals["interaction_degree"] / denom


def social_map_error(estimated, true, *, mask=None) -> float:
    """``E = mean over cells of (C_est - C_true)^2`` for two (H, W) cost maps on the same grid
    (Fig. 4.6a). ``mask`` (H, W) bool restricts the mean to its True cells. The cells used must
    be finite: pass social maps (before ``merge_static``) or mask the lethal cells."""
    e, t = as_array("estimated", estimated), as_array("true", true)
    if e.ndim != 2 or e.shape != t.shape:
        raise InvalidInputError(f"estimated and true must be (H, W) maps of one shape, got {e.shape} and {t.shape}")
    if mask is not None:
        m = mask.detach().cpu().numpy() if isinstance(mask, torch.Tensor) else np.asarray(mask)
        if m.dtype != bool or m.shape != e.shape:
            raise InvalidInputError(f"mask must be a bool array of shape {e.shape}, got {m.dtype} {m.shape}")
        if not m.any():
            raise InvalidInputError("mask selects no cell")
        e, t = e[m], t[m]
    for name, a in (("estimated", e), ("true", t)):
        if not np.isfinite(a).all():
            raise InvalidInputError(f"{name} contains NaN or infinite values in the cells compared "
                                    "(use the social map before merge_static, or a mask)")
    return float(np.mean((e - t) ** 2))


def _centres_of(positions) -> np.ndarray:
    if isinstance(positions, People):
        positions = positions.position
    c = as_array("positions", positions)
    if c.ndim != 2 or c.shape[1] not in (2, 7):
        raise InvalidInputError(f"positions must have shape (N, 2) or (N, 7) (a people array), got {c.shape}")
    if not np.isfinite(c).all():
        raise InvalidInputError("positions contains NaN or infinite values")
    return c[:, :2]


def _degrees(p: np.ndarray, t: PersonTerms, h: float, r_p: np.ndarray, r_q: np.ndarray):
    """``(r_min (N,), ID_i (N,), r (Q, N), ds (Q,), UD_i (N,))`` of the path ``p`` against the
    people's terms ``t`` (numpy fields): eqs. 4.2-4.3 as :func:`evaluate_path` measures them."""
    r_min = np.sqrt(_min_r2_on_segments(p, t))
    ids = np.clip((r_q - r_min) / (r_q - r_p), 0.0, 1.0)
    mids, ds = midpoint_samples(p, h)
    r = np.sqrt(_r2(*_frame(mids, t), t))  # (Q, N)
    uds = (np.maximum(0.0, r_p - r) * ds[:, None]).sum(0)
    return r_min, ids, r, ds, uds


def path_degrees(paths, people, robot_starts, true_model: SocialModel) -> tuple[np.ndarray, list[float]]:
    """The interaction and unacceptable degrees of several paths, as :func:`evaluate_path` gives
    them with its defaults (the same values to the last bit), the true model's terms seen from
    every path's start made in one call: what the RL reward (eq. 4.4) needs, without the other
    measures.

    Args:
        paths: L polylines (P_l, 2) in metres.
        people: (N, 7) people.
        robot_starts: (L, 2) robot position (m) when each path's map was made (decision 14).
        true_model: the people's hidden :class:`~torchprox.social.SocialModel`.

    Returns:
        ``(ids (L, N), uds)``: each path's per-person interaction degrees
        (``PathMetrics.interaction_degrees``) and its unacceptable degree
        (``PathMetrics.unacceptable_degree``).
    """
    ppl, ps, terms = _leg_terms(paths, people, robot_starts, true_model)
    r_p, r_q = _radii(len(ppl), PRIVATE_THRESHOLD, INTERACTION_THRESHOLD)
    ids, uds = np.zeros((len(ps), len(ppl))), []
    for k, (p, t) in enumerate(zip(ps, terms, strict=True)):
        _, ids[k], _, _, ud = _degrees(p, t, DEFAULT_STEP, r_p, r_q)
        uds.append(float(ud.sum()))
    return ids, uds


def evaluate_path(
    path,
    people,
    robot_start,
    true_model: SocialModel,
    *,
    step: float = DEFAULT_STEP,
    person_radius: float = PERSON_RADIUS,
    robot_radius: float = ROBOT_RADIUS,
    private_threshold=PRIVATE_THRESHOLD,
    interaction_threshold=INTERACTION_THRESHOLD,
    footprint=None,
) -> PathMetrics:
    """All measures of ``docs/metrics.md`` for one path.

    Args:
        path: (P, 2) polyline in metres (numpy or torch), P >= 1.
        people: (N, 7) people (numpy, torch or :class:`~torchprox.social.People`).
        robot_start: (2,) robot position when the map was made (start of the plan or leg): the
            true model's perception range is measured from it (decision 14).
        true_model: the people's hidden :class:`~torchprox.social.SocialModel` (typically
            ``SocialModel.from_preset("thesis-truth")``).
        step: longest sub-segment ``h`` of the midpoint rule for UD and intrusion lengths (m).
        person_radius, robot_radius: ``rho_person``, ``rho_robot`` (m) for the clearance.
        private_threshold, interaction_threshold: ``tau_p``, ``tau_i`` (fractions of ``A``;
            numbers, or (N,) arrays for people with their own boundaries, ``tau_i < tau_p``).
        footprint: the robot's footprint for ``min_body_clearance_m`` (:func:`body_clearance`;
            default a disc of ``robot_radius``).
    """
    p = as_path("path", path)
    ppl = _people(people)
    n = len(ppl)
    start = as_point("robot_start", robot_start)
    model = _model(true_model)
    h = _positive("step", step)
    rho = _positive("person_radius", person_radius, allow_zero=True) + _positive("robot_radius", robot_radius,
                                                                                 allow_zero=True)
    r_p, r_q = _radii(n, private_threshold, interaction_threshold)
    return _metrics(p, ppl, _terms(ppl, start, model), h, rho, r_p, r_q, footprint, robot_radius)


def evaluate_paths(paths, people, robot_starts, true_model: SocialModel, *, footprint=None) -> list[PathMetrics]:
    """:func:`evaluate_path` of several paths with its defaults, the true model's terms seen from
    every path's start made in one call of the model: the same values to the last bit, about
    half the time for a task's five legs.

    Args:
        paths: L polylines (P_l, 2) in metres.
        people: (N, 7) people.
        robot_starts: (L, 2) robot position (m) when each path's map was made (decision 14).
        true_model: the people's hidden :class:`~torchprox.social.SocialModel`.
        footprint: as :func:`evaluate_path`.

    Returns:
        One :class:`PathMetrics` per path.
    """
    ppl, ps, terms = _leg_terms(paths, people, robot_starts, true_model)
    r_p, r_q = _radii(len(ppl), PRIVATE_THRESHOLD, INTERACTION_THRESHOLD)
    return [_metrics(p, ppl, t, DEFAULT_STEP, PERSON_RADIUS + ROBOT_RADIUS, r_p, r_q, footprint, ROBOT_RADIUS)
            for p, t in zip(ps, terms, strict=True)]


def _leg_terms(paths, people, robot_starts, true_model) -> tuple[torch.Tensor, list[np.ndarray], list[PersonTerms]]:
    """The checked people, the checked paths, and the true model's numpy terms seen from each
    path's start, made in one call of the model."""
    ppl = _people(people)
    model = _model(true_model)
    starts = np.asarray(robot_starts, dtype=np.float64).reshape(-1, 2)
    ps = [as_path("path", q) for q in paths]
    if len(ps) != len(starts) or not np.isfinite(starts).all():
        raise InvalidInputError(f"paths and robot_starts must have one entry per path (robot_starts finite), got "
                                f"{len(ps)} and {len(starts)}")
    n = len(ppl)
    with torch.no_grad():
        terms = model.person_terms(ppl.expand(len(ps), n, 7), torch.as_tensor(starts, dtype=torch.float64))
    fields = [v.detach().cpu().double().numpy() for v in terms]
    return ppl, ps, [PersonTerms(*(f[k] for f in fields)) for k in range(len(ps))]


def _metrics(p: np.ndarray, ppl: torch.Tensor, t: PersonTerms, h: float, rho: float, r_p: np.ndarray,
             r_q: np.ndarray, footprint, robot_radius: float) -> PathMetrics:
    """:func:`evaluate_path`'s measures from the people's numpy terms ``t``."""
    n = len(ppl)
    r_min, ids, r, ds, uds = _degrees(p, t, h, r_p, r_q)
    intrusion = ((r < r_p) * ds[:, None]).sum(0)
    centres = ppl[:, :2].numpy()
    d_min = _segment_distances(p, centres)
    intimate_i, intimate = _fractions(p, centres, INTIMATE_BAND)
    personal_i, personal = _fractions(p, centres, PERSONAL_BAND)
    _, social = _fractions(p, centres, SOCIAL_BAND)
    _, compliance = _fractions(p, centres, COMPLIANCE_RADIUS)
    centre = float(d_min.min()) if n else math.inf
    return PathMetrics(
        interaction_degree=float(ids.sum()),
        unacceptable_degree=float(uds.sum()),
        length_m=float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()),
        min_distance_m=centre - rho,
        min_centre_distance_m=centre,
        intimate_fraction=intimate,
        personal_fraction=personal - intimate,  # the bands: nearest person 0.45-1.2 m, 1.2-3.6 m
        social_fraction=social - personal,
        space_compliance=compliance,
        min_body_clearance_m=body_clearance(p, centres, footprint, radius=robot_radius),
        heading_change_rad=heading_change(p),
        interaction_degrees=ids,
        unacceptable_degrees=uds,
        min_normalised_distances=r_min,
        min_centre_distances=d_min,
        intrusion_lengths_m=intrusion,
        intimate_fractions=intimate_i,
        personal_fractions=personal_i - intimate_i,
    )
