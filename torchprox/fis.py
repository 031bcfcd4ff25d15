"""A differentiable Mamdani fuzzy inference system (thesis §2.2, eqs. 2.3-2.4).

Inference (decision 10): a rule's firing strength is the ``min`` of its antecedent
memberships (AND); each rule clips its output set at that strength (``min`` implication); the
clipped sets are aggregated by ``max``; the crisp output is the centroid (eq. 2.4) of the
aggregate, computed on the midpoint grid ``y_j = lo + (j + 1/2) (hi - lo) / J``, ``j = 0..J-1``,
exactly as fuzzylite's ``Centroid(J)`` integrates.

Two routes give that same discrete centroid:

* ``"dense"`` builds the aggregate on the grid, an ``(..., K, J)`` tensor for ``K`` output sets:
  the literal formula, used as the reference and for ONNX export.
* ``"sorted"`` (default) never builds it. With rule-consequent strengths ``w_k`` and output-set
  values ``G_kj``, the max-min inclusion-exclusion identity
  ``max_k a_k = sum_{S != {}} (-1)^{|S|+1} min_{k in S} a_k`` and
  ``min_{k in S} min(w_k, G_kj) = min(c_S, H_Sj)`` with ``c_S = min_{k in S} w_k`` and
  ``H_Sj = min_{k in S} G_kj`` turn both centroid sums into sums of ``sum_j min(c, H_Sj)`` and
  ``sum_j y_j min(c, H_Sj)``. Those are piecewise-linear in ``c``; with ``H_S`` sorted once per
  forward they are read off prefix sums after a binary search, so one evaluation costs
  ``(2^K - 1) log2 J`` steps instead of ``K J``, with the same value and the same (sub)gradients.
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple, cast

import torch
from torch import nn

from .errors import InvalidInputError
from .membership import MembershipFunction
from .validate import as_float_tensor, broadcast, check_int, check_range, tracing

__all__ = ["MAX_RESOLUTION", "MamdaniFIS", "Rule", "Variable", "discrete_centroid", "midpoint_grid"]

#: The largest centroid resolution ``J`` (output-universe samples) a :class:`MamdaniFIS` takes:
#: each output set is a (J,) tensor and the dense route builds (batch, K, J) ones, so a model
#: file asking for 1e12 samples must fail at load, not at the first evaluation. A million is
#: 1000 times the default (the docs' convergence study goes to 200,000).
MAX_RESOLUTION = 1_000_000

_METHODS = ("sorted", "dense", "compiled")
# "compiled": the dense route through torch.compile, one compiled function per module, kept here
# (not on the module) so that deepcopy/pickle of the module never carries a stale binding.
_COMPILED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
# FIS -> (key, grid, sets, _Centroid) of its last no-grad call: the output sets and the centroid's
# sorted tables depend on the output MFs alone, which do not change between a planner's calls
_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_CHUNK = 1 << 15  # evaluations per block in forward
# 2^K - 1 subsets are enumerated by the "sorted" route; past this many output sets it falls back.
_MAX_SORTED_SETS = 10


class Rule(NamedTuple):
    """``if in_1 is antecedents[0] and ... then output is consequent`` (term names)."""

    antecedents: tuple[str, ...]
    consequent: str


class Variable(NamedTuple):
    """A linguistic variable's name, valid range ``[lo, hi]`` and unit (for messages)."""

    name: str
    lo: float
    hi: float | None  # None: unbounded above (validated as >= lo only)
    unit: str


def midpoint_grid(lo: float, hi: float, resolution: int, dtype: torch.dtype, device) -> torch.Tensor:
    """The ``resolution`` midpoints of ``[lo, hi]`` (fuzzylite's Centroid sampling), shape (J,)."""
    dx = (hi - lo) / resolution
    return lo + (torch.arange(resolution, dtype=dtype, device=device) + 0.5) * dx


def discrete_centroid(
    levels: torch.Tensor, sets: torch.Tensor, grid: torch.Tensor, default: float, method: str = "sorted"
) -> torch.Tensor:
    """Centroid of ``B(y_j) = max_k min(levels_k, sets_kj)`` on ``grid`` (eqs. 2.3-2.4).

    Args:
        levels: (..., K) clip level of each output set, in [0, 1].
        sets: (K, J) output-set memberships on the grid.
        grid: (J,) output universe sample points (output units).
        default: value returned where the aggregate is identically zero (no rule fires).
        method: ``"sorted"`` or ``"dense"`` (see the module docstring); equal results.

    Returns:
        (...,) crisp output, same dtype as ``levels``.
    """
    if method not in ("sorted", "dense"):
        raise InvalidInputError(f"method must be 'sorted' or 'dense', got {method!r}")
    return _Centroid(sets, grid, default, method)(levels)


@functools.cache
def _subsets(k: int) -> tuple[tuple[int, ...], ...]:
    """Non-empty subsets of range(k), each listed after the subset without its last member."""
    order = sorted(range(1, 1 << k), key=lambda b: (b.bit_count(), b))
    return tuple(tuple(i for i in range(k) if b >> i & 1) for b in order)


def _subset_min(x: torch.Tensor, subsets) -> torch.Tensor:
    """Stack over subsets S of ``min_{k in S} x[k]``, x indexed on dim 0 -> (S, ...)."""
    done: dict[tuple[int, ...], torch.Tensor] = {}
    for sub in subsets:
        done[sub] = x[sub[0]] if len(sub) == 1 else torch.minimum(done[sub[:-1]], x[sub[-1]])
    return torch.stack([done[sub] for sub in subsets])


class _Centroid:
    """Centroid of clipped, max-aggregated output sets; tables built once, applied per block."""

    def __init__(self, sets: torch.Tensor, grid: torch.Tensor, default: float, method: str) -> None:
        self.default = default
        self.grid = grid
        self.sets = sets
        self.sorted = method == "sorted" and sets.shape[0] <= _MAX_SORTED_SETS
        if self.sorted:
            k, self.j = sets.shape
            self.subsets = _subsets(k)
            self.sign = torch.tensor(
                [1.0 if len(sub) % 2 else -1.0 for sub in self.subsets], dtype=sets.dtype, device=sets.device
            )
            h_sorted, order = torch.sort(_subset_min(sets, self.subsets), dim=-1)  # (S, J)
            y_sorted = grid[order]
            zero = h_sorted.new_zeros(h_sorted.shape[0], 1)
            # prefix sums over the idx smallest H_Sj: of H, of y*H, and of y
            self.p_h = torch.cat([zero, h_sorted.cumsum(-1)], -1)
            self.p_yh = torch.cat([zero, (y_sorted * h_sorted).cumsum(-1)], -1)
            self.p_y = torch.cat([zero, y_sorted.cumsum(-1)], -1)
            self.h_search = h_sorted.detach().contiguous()

    def __call__(self, levels: torch.Tensor) -> torch.Tensor:
        # A level below the smallest normal float has lost its precision (5e-324 is one bit), and
        # the two routes' cancellations then disagree arbitrarily: such a rule has not fired.
        # NaN stays NaN (a broken parameter must show, not read as "no rule fired")
        keep = (levels >= torch.finfo(levels.dtype).tiny) | torch.isnan(levels)
        levels = torch.where(keep, levels, torch.zeros_like(levels))
        if self.sorted:
            lead = levels.shape[:-1]
            c = _subset_min(levels.reshape(-1, levels.shape[-1]).t(), self.subsets)  # (S, B): min_{k in S} w_k
            idx = torch.searchsorted(self.h_search, c.detach())  # how many H_Sj lie below c_S
            den = self.sign @ (self.p_h.gather(1, idx) + c * (self.j - idx))
            num = self.sign @ (self.p_yh.gather(1, idx) + c * (self.p_y[:, -1:] - self.p_y.gather(1, idx)))
            num, den = num.reshape(lead), den.reshape(lead)
        else:
            agg = torch.minimum(levels[..., :, None], self.sets).amax(dim=-2)  # (..., J)
            den = agg.sum(-1)
            num = (agg * self.grid).sum(-1)
        fired = (den > 0) | torch.isnan(den)  # NaN propagates (it is not "no rule fired")
        safe = torch.where(fired, den, torch.ones_like(den))
        return torch.where(fired, num / safe, torch.full_like(num, self.default))


class MamdaniFIS(nn.Module):
    """A Mamdani FIS with one output, rules held as data (eqs. 2.3-2.4, decision 10).

    Args:
        inputs: ordered mapping ``input name -> (Variable, {term name: MF})``.
        output: ``(name, lo, hi, unit)`` of the output universe.
        output_terms: ``{term name: MF}`` over the output universe.
        rules: sequence of :class:`Rule`; antecedents in the order of ``inputs``.
        resolution: number ``J`` of midpoint samples of the output universe (2 ..
            :data:`MAX_RESOLUTION`).
        default: output where no rule fires (aggregate identically zero).
        method: centroid route: ``"sorted"`` (default, eager, never builds the (batch, K, J)
            aggregate), ``"dense"`` (the literal formula; ONNX export uses it) or ``"compiled"``
            (the dense route fused by ``torch.compile``: fastest for large batches, a few
            seconds to compile on first call). All three give the same value.

    Call: ``fis(*xs)`` with one broadcastable float tensor per input (any float dtype; cast to
    the module's), returns the crisp output with the broadcast shape, in the module's dtype.
    """

    def __init__(
        self,
        inputs: Mapping[str, tuple[Variable, Mapping[str, MembershipFunction]]],
        output: tuple[str, float, float, str],
        output_terms: Mapping[str, MembershipFunction],
        rules: Sequence[Rule],
        *,
        resolution: int = 1000,
        default: float,
        method: str = "sorted",
    ) -> None:
        super().__init__()
        resolution = check_int("resolution", resolution, at_least=2)
        if resolution > MAX_RESOLUTION:
            raise InvalidInputError(f"resolution {resolution} is more than the {MAX_RESOLUTION:,}-sample limit "
                                    "(torchprox.fis.MAX_RESOLUTION)")
        if method not in _METHODS:
            raise InvalidInputError(f"method must be one of {_METHODS}, got {method!r}")
        name, lo, hi, unit = output
        if not hi > lo:
            raise InvalidInputError(f"output range must have hi > lo, got [{lo}, {hi}]")
        self.input_variables: tuple[Variable, ...] = tuple(v for v, _ in inputs.values())
        self.input_names = tuple(inputs)
        self.inputs = nn.ModuleDict({n: nn.ModuleDict(dict(terms)) for n, (_, terms) in inputs.items()})
        self.output_variable = Variable(name, float(lo), float(hi), unit)
        self.outputs = nn.ModuleDict(dict(output_terms))
        self.resolution = resolution
        self.default = float(default)
        self.method = method
        self.rules = tuple(Rule(tuple(r.antecedents), r.consequent) for r in rules)
        ante = []
        for r in self.rules:
            if len(r.antecedents) != len(self.input_names):
                raise InvalidInputError(f"rule {r} must name one term per input {self.input_names}")
            row = []
            for var, term in zip(self.input_names, r.antecedents, strict=False):
                terms = list(self._terms(var))
                if term not in terms:
                    raise InvalidInputError(f"rule {r}: {var!r} has no term {term!r} (terms: {terms})")
                row.append(terms.index(term))
            if r.consequent not in self.outputs:
                raise InvalidInputError(f"rule {r}: output has no term {r.consequent!r}")
            ante.append(row)
        self._antecedent_rows = tuple(tuple(row) for row in ante)
        # rule indices per output set, as Python data so that export traces no data-dependent op
        self._rule_groups = tuple(
            [i for i, r in enumerate(self.rules) if r.consequent == t] for t in self.outputs
        )

    def _terms(self, name: str) -> nn.ModuleDict:
        """Term name -> MF of input ``name`` (indexing an nn.ModuleDict is typed as a plain Module)."""
        return cast(nn.ModuleDict, self.inputs[name])

    @property
    def dtype(self) -> torch.dtype:
        return next(self.parameters()).dtype

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def grid(self) -> torch.Tensor:
        """(J,) output-universe sample points."""
        o = self.output_variable
        assert o.hi is not None  # the output range is bounded (checked in __init__)
        return midpoint_grid(o.lo, o.hi, self.resolution, self.dtype, self.device)

    def output_sets(self, grid: torch.Tensor | None = None) -> torch.Tensor:
        """(K, J) output-set memberships on the grid, in term order."""
        y = self.grid() if grid is None else grid
        return torch.stack([mf(y) for mf in self.outputs.values()])

    def memberships(self, *xs: torch.Tensor) -> list[torch.Tensor]:
        """Per input, the (..., T_v) memberships of its terms (after validation and casting)."""
        return [torch.stack([mf(x) for mf in self._terms(n).values()], -1)
                for n, x in zip(self.input_names, self._prepare(xs), strict=False)]

    def firing_strengths(self, *xs: torch.Tensor) -> torch.Tensor:
        """(..., R) rule firing strengths: min of antecedent memberships (eq. 2.3)."""
        return torch.stack(self._rule_strengths(self._prepare(xs)), -1)

    def levels(self, strengths: torch.Tensor) -> torch.Tensor:
        """(..., K) clip level of each output set: max over the rules that conclude it."""
        return self._clip_levels(list(strengths.unbind(-1)))

    def from_memberships(self, *mus: torch.Tensor) -> torch.Tensor:
        """The crisp output from given term memberships: the rule, aggregation and centroid
        stages of :meth:`forward` (eqs. 2.3-2.4) without the membership stage.

        Args:
            mus: one tensor per input, (..., T_v) memberships in [0, 1] of that input's terms in
                term order (as :meth:`memberships` returns them); the leading dims broadcast.

        Returns:
            (...) the crisp output (the output variable's unit), as ``forward`` would give for
            inputs with those memberships. Lets a caller evaluate the system under many settings of
            one input's membership functions without recomputing the others (a grid over the
            relationship means: :func:`torchprox.feedback.means_posterior`).

        Raises:
            InvalidInputError: the wrong number of tensors, a wrong last dim, non-broadcasting
                leading dims or values outside [0, 1].
        """
        if len(mus) != len(self.input_names):
            raise InvalidInputError(f"expected memberships for {len(self.input_names)} inputs {self.input_names}, "
                                    f"got {len(mus)}")
        cols = []
        for name, mu in zip(self.input_names, mus, strict=False):
            t = as_float_tensor(f"memberships of {name}", mu, self.dtype, self.device)
            n_terms = len(self._terms(name))
            if t.dim() < 1 or t.shape[-1] != n_terms:
                raise InvalidInputError(f"memberships of {name} must have shape (..., {n_terms}), got {tuple(t.shape)}")
            check_range(f"memberships of {name}", t, 0.0, 1.0, "")
            cols.append(t)
        try:
            shape = torch.broadcast_shapes(*(t.shape[:-1] for t in cols))
        except RuntimeError as e:
            raise InvalidInputError(f"the memberships' leading dims do not broadcast: "
                                    f"{[tuple(t.shape) for t in cols]}") from e
        flat = [list(t.expand(*shape, t.shape[-1]).reshape(-1, t.shape[-1]).unbind(-1)) for t in cols]
        _, _, centroid = self._tables()
        n = flat[0][0].numel()
        out = [centroid(self._clip_levels(self._strengths([[m[i:i + _CHUNK] for m in v] for v in flat])))
               for i in range(0, max(n, 1), _CHUNK)]
        return torch.cat(out).reshape(shape)

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        prepared = self._prepare(xs)
        shape = prepared[0].shape
        flat = [x.reshape(-1) for x in prepared]
        grid, sets, centroid = self._tables()
        if self.method == "compiled" and not tracing():
            levels_fn, centroid_fn = self._compiled()
            return centroid_fn(levels_fn(*flat), sets, grid).reshape(shape)
        if tracing() or flat[0].numel() <= _CHUNK:
            return centroid(self._levels(*flat)).reshape(shape)
        # Blocks keep every (block, ...) temporary cache-resident (experiments/bench_fis.py).
        blocks = zip(*(x.split(_CHUNK) for x in flat), strict=False)
        return torch.cat([centroid(self._levels(*b)) for b in blocks]).reshape(shape)

    def _tables(self) -> tuple[torch.Tensor, torch.Tensor, _Centroid]:
        """The output grid (J,), the output sets (K, J) and the centroid's tables. Without autograd
        (``torch.no_grad``, inference mode) they are kept between calls while everything they are
        made of is unchanged: the output range, the resolution, the method, the default and the
        output MFs' parameter *values* (compared exactly, so a write through ``.data`` counts too),
        which saves about a millisecond per call: most of a small batch's time. With autograd they
        are rebuilt, so that gradients reach the output MFs."""
        cacheable = not torch.is_grad_enabled() and not tracing()
        key = None
        if cacheable:
            o = self.output_variable
            values = tuple((p.dtype, p.device, tuple(p.detach().reshape(-1).tolist()))
                           for p in self.outputs.parameters())
            key = (self.resolution, self.method, self.default, o.lo, o.hi, torch.is_inference_mode_enabled(), values)
            hit = _TABLES.get(self)
            if hit is not None and hit[0] == key:
                return hit[1], hit[2], hit[3]
        grid = self.grid()
        sets = self.output_sets(grid)
        centroid = _Centroid(sets, grid, self.default, self.method)
        if key is not None:
            _TABLES[self] = (key, grid, sets, centroid)
        return grid, sets, centroid

    # The rule stage is elementwise throughout (no stacking or gathers until the end), so that
    # torch.compile fuses memberships, rules and aggregation into one pass.

    def _levels(self, *xs: torch.Tensor) -> torch.Tensor:
        """(..., K) clip levels from validated inputs."""
        return self._clip_levels(self._rule_strengths(xs))

    def _rule_strengths(self, xs) -> list[torch.Tensor]:
        return self._strengths([[mf(x) for mf in self._terms(n).values()] for n, x in zip(self.input_names, xs,
                                                                                          strict=False)])

    def _strengths(self, mus: list[list[torch.Tensor]]) -> list[torch.Tensor]:
        """Rule firing strengths (min of antecedents, eq. 2.3) from per-input lists of term memberships."""
        strengths = []
        for row in self._antecedent_rows:
            w = mus[0][row[0]]
            for v in range(1, len(row)):
                w = torch.minimum(w, mus[v][row[v]])
            strengths.append(w)
        return strengths

    def _clip_levels(self, strengths: list[torch.Tensor]) -> torch.Tensor:
        cols = []
        for group in self._rule_groups:
            if not group:
                cols.append(torch.zeros_like(strengths[0]))
                continue
            w = strengths[group[0]]
            for r in group[1:]:
                w = torch.maximum(w, strengths[r])
            cols.append(w)
        return torch.stack(cols, -1)

    def _dense_centroid(self, levels: torch.Tensor, sets: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
        return _Centroid(sets, grid, self.default, "dense")(levels)

    def _compiled(self):
        # Two graphs, and the output sets computed outside both: fused into one, inductor inlines
        # the memberships (and the sets' exp) into the (batch x grid) reduction and recomputes
        # them for every grid point, which made it 1.6x slower (experiments/bench_fis.py).
        fns = _COMPILED.get(self)
        if fns is None:
            fns = _COMPILED[self] = (torch.compile(self._levels),
                                     torch.compile(self._dense_centroid))
        return fns

    def _prepare(self, xs) -> list[torch.Tensor]:
        if len(xs) != len(self.input_names):
            raise InvalidInputError(f"expected {len(self.input_names)} inputs {self.input_names}, got {len(xs)}")
        dtype, device = self.dtype, self.device
        out = []
        for var, x in zip(self.input_variables, xs, strict=False):
            t = as_float_tensor(var.name, x, dtype, device)
            check_range(var.name, t, var.lo, var.hi, var.unit)
            out.append(t)
        return broadcast(self.input_names, *out)

    def spec(self) -> dict[str, Any]:
        """Plain-data description (names, ranges, MF parameters, rules, resolution, default)."""
        o = self.output_variable
        return {
            "inputs": [
                {
                    "name": v.name,
                    "range": [v.lo, v.hi],
                    "unit": v.unit,
                    "terms": {t: cast(MembershipFunction, mf).spec() for t, mf in self._terms(v.name).items()},
                }
                for v in self.input_variables
            ],
            "output": {
                "name": o.name,
                "range": [o.lo, o.hi],
                "unit": o.unit,
                "terms": {t: cast(MembershipFunction, mf).spec() for t, mf in self.outputs.items()},
            },
            "rules": [{"if": list(r.antecedents), "then": r.consequent} for r in self.rules],
            "resolution": self.resolution,
            "default": self.default,
        }
