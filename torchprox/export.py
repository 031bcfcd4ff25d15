"""Export and load models: JSON (exact), FLL and FCL (fuzzylite), ONNX (the cost function).

``export_model(model, path)`` picks the format from the suffix; ``load_model(path)`` reads JSON.
Every file is written atomically (a temporary file beside the target, fsynced, then renamed).
"""

from __future__ import annotations

import copy
import json
import logging
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ._io import atomic_write_text, atomic_write_with
from .errors import InvalidInputError, ModelFormatError
from .fis import MamdaniFIS
from .social import D_MAX, SocialFIS, SocialModel

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "SUFFIXES", "export_model", "load_model", "model_from_document",
           "model_to_document", "to_fcl", "to_fll", "to_skfuzzy"]

FORMAT_NAME = "torchprox.model"
FORMAT_VERSION = 1
SUFFIXES = (".json", ".fll", ".fcl", ".onnx")
_DTYPES = {"float32": torch.float32, "float64": torch.float64}


def export_model(model: SocialFIS | SocialModel, path: str | os.PathLike) -> Path:
    """Write ``model`` to ``path`` in the format named by its suffix; returns the path.

    ``.json``: versioned document that :func:`load_model` rebuilds bit-exactly. ``.fll``: the FIS
    as a fuzzylite engine (same centroid resolution). ``.fcl``: the FIS in fuzzylite's FCL dialect
    (see :func:`to_fcl`). ``.onnx``: a :class:`SocialModel`'s ``cost = model(people, points,
    robot)`` with dynamic N and M, float32 in and out.

    Raises:
        ModelFormatError: unknown suffix, or ``.onnx`` asked of a bare ``SocialFIS``.
        TypeError: ``model`` is neither a SocialFIS nor a SocialModel.
    """
    if not isinstance(model, (SocialFIS, SocialModel)):
        raise TypeError(f"model must be a SocialFIS or SocialModel, got {type(model).__name__}")
    path = Path(os.fspath(path))
    suffix = path.suffix.lower()
    fis = model.fis if isinstance(model, SocialModel) else model
    if suffix == ".json":
        return atomic_write_text(path, json.dumps(_to_document(model), indent=1) + "\n")
    if suffix == ".fll":
        return atomic_write_text(path, to_fll(fis))
    if suffix == ".fcl":
        return atomic_write_text(path, to_fcl(fis))
    if suffix == ".onnx":
        if not isinstance(model, SocialModel):
            raise ModelFormatError(".onnx exports the cost function, which needs a SocialModel, not a SocialFIS")
        return _export_onnx(model, path)
    raise ModelFormatError(f"unknown suffix {path.suffix!r} in {str(path)!r}; known: {', '.join(SUFFIXES)}")


# --------------------------------------------------------------------------- JSON


def _to_document(model: nn.Module) -> dict[str, Any]:
    dtype = {v: k for k, v in _DTYPES.items()}.get(model.fis.dtype if isinstance(model, SocialModel) else model.dtype)
    if dtype is None:
        raise ModelFormatError("only float32 and float64 models can be exported")
    state = {k: v.detach().cpu().double().tolist() for k, v in model.state_dict().items()}
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "class": "SocialModel" if isinstance(model, SocialModel) else "SocialFIS",
        "dtype": dtype,
        "spec": model.spec(),
        # raw (unconstrained) parameters and buffers: loading them restores the model bit-exactly,
        # where rebuilding from the constrained values in "spec" could differ in the last ulp
        "state": state,
    }


def load_model(path: str | os.PathLike) -> SocialFIS | SocialModel:
    """Rebuild a model written by ``export_model(model, "....json")``, bit-exactly.

    Raises:
        ModelFormatError: the file is truncated or not JSON, is not a torchprox model document,
            has an unknown version or class, or its contents do not fit the model.
    """
    path = Path(os.fspath(path))
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ModelFormatError(f"{path}: cannot read the model file: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ModelFormatError(f"{path}: not a complete JSON document (truncated or not JSON): {exc}") from None
    except UnicodeDecodeError:
        raise ModelFormatError(f"{path}: not a text file") from None
    return model_from_document(doc, source=str(path))


def model_to_document(model: SocialFIS | SocialModel) -> dict[str, Any]:
    """The JSON-ready document ``export_model(model, "....json")`` writes (plain data: also how
    a model crosses to another process, since parametrized modules do not pickle)."""
    if not isinstance(model, (SocialFIS, SocialModel)):
        raise ModelFormatError(f"expected a SocialFIS or SocialModel, got {type(model).__name__}")
    return _to_document(model)


def model_from_document(doc: Any, source: str = "document") -> SocialFIS | SocialModel:
    """Rebuild a model, bit-exactly, from :func:`model_to_document`'s output; ``source`` names it
    in error messages. Raises :class:`ModelFormatError` as :func:`load_model` does."""
    path = source
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME:
        raise ModelFormatError(f"{path}: not a torchprox model document (expected format {FORMAT_NAME!r})")
    if doc.get("version") != FORMAT_VERSION:
        raise ModelFormatError(f"{path}: unknown torchprox model version {doc.get('version')!r} "
                               f"(this torchprox reads version {FORMAT_VERSION})")
    try:
        dtype = _DTYPES[doc["dtype"]]
        spec = doc["spec"]
        if doc["class"] == "SocialFIS":
            model: nn.Module = SocialFIS.from_spec(spec, dtype=dtype)
        elif doc["class"] == "SocialModel":
            model = SocialModel(SocialFIS.from_spec(spec["fis"], dtype=dtype), sigma_f0=spec["sigma_f0"],
                                f_f=spec["f_f"], amplitude=spec["amplitude"])
        else:
            raise ModelFormatError(f"{path}: unknown model class {doc['class']!r}")
        if not isinstance(doc["state"], dict):
            raise ModelFormatError(f"{path}: 'state' must be an object of parameter values")
        state = {k: torch.tensor(v, dtype=dtype) for k, v in doc["state"].items()}
        bad = [k for k, v in state.items() if not bool(torch.isfinite(v).all())]
        if bad:
            raise ModelFormatError(f"{path}: non-finite parameter values in {bad}")
        model.load_state_dict(state, strict=True)
    except ModelFormatError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ModelFormatError(f"{path}: malformed torchprox model document: {exc}") from None
    return model


# --------------------------------------------------------------------------- fuzzylite


def _num(x: float) -> str:
    return repr(float(x))


_FL_TERMS = {"sigmoid": ("Sigmoid", ("center", "slope")), "gaussian": ("Gaussian", ("mean", "sd"))}


def _fl_term(spec: dict[str, Any]) -> str:
    name, fields = _FL_TERMS[spec["type"]]
    return name + " " + " ".join(_num(spec[f]) for f in fields)


def _ranges(fis: MamdaniFIS) -> list[tuple[str, float, float]]:
    return [(v.name, v.lo, D_MAX if v.hi is None else v.hi) for v in fis.input_variables]


def _rule_text(fis: MamdaniFIS, rule) -> str:
    cond = " and ".join(f"{n} is {t}" for n, t in zip(fis.input_names, rule.antecedents))
    return f"if {cond} then {fis.output_variable.name} is {rule.consequent}"


def to_fll(fis: MamdaniFIS) -> str:
    """The FIS as a fuzzylite FLL engine: min AND and implication, max aggregation,
    ``Centroid <resolution>``, the FIS default as the output default; the unbounded ``distance``
    input gets the range ``[0, D_MAX]`` (fuzzylite does not lock inputs to their range)."""
    spec = fis.spec()
    lines = ["Engine: torchprox_social", "  description: torchprox SocialFIS (thesis Table 3.1)"]
    for (name, lo, hi), var in zip(_ranges(fis), spec["inputs"]):
        lines += [f"InputVariable: {name}", "  enabled: true", f"  range: {_num(lo)} {_num(hi)}",
                  "  lock-range: false"]
        lines += [f"  term: {t} {_fl_term(s)}" for t, s in var["terms"].items()]
    o = spec["output"]
    lines += [
        f"OutputVariable: {o['name']}", "  enabled: true", f"  range: {_num(o['range'][0])} {_num(o['range'][1])}",
        "  lock-range: false", "  aggregation: Maximum", f"  defuzzifier: Centroid {spec['resolution']}",
        f"  default: {_num(spec['default'])}", "  lock-previous: false",
    ]
    lines += [f"  term: {t} {_fl_term(s)}" for t, s in o["terms"].items()]
    lines += ["RuleBlock: rules", "  enabled: true", "  conjunction: Minimum", "  disjunction: Maximum",
              "  implication: Minimum", "  activation: General"]
    lines += [f"  rule: {_rule_text(fis, r)}" for r in fis.rules]
    return "\n".join(lines) + "\n"


def to_skfuzzy(fis: MamdaniFIS, *, input_step: float = 5e-4):
    """The FIS as a scikit-fuzzy ``skfuzzy.control.ControlSystem`` (scikit-fuzzy is imported here:
    ``pip install scikit-fuzzy``; the test extra has it).

    Inputs are sampled every ``input_step`` units over their ranges (the unbounded ``distance``
    over ``[0, D_MAX]`` m), the output over the FIS's own midpoint grid, so skfuzzy's centroid
    (trapezoids) differs from ours (midpoint sums) by O(step^2) only. Sigmoid and Gaussian terms
    map to ``skfuzzy.sigmf`` and ``skfuzzy.gaussmf``; rules are min-AND, defuzzification
    ``centroid``. Use it through ``skfuzzy.control.ControlSystemSimulation(system)``; input and
    output names are the FIS's variable names.

    Raises:
        InvalidInputError: ``fis`` not a MamdaniFIS, or ``input_step`` not a finite number > 0.
        ModelFormatError: a membership-function type scikit-fuzzy has no counterpart for.
    """
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    if not isinstance(fis, MamdaniFIS):
        raise InvalidInputError(f"fis must be a MamdaniFIS (e.g. a SocialFIS), got {type(fis).__name__}")
    if isinstance(input_step, (bool, np.bool_)) or not isinstance(input_step, (int, float, np.floating, np.integer)) \
            or not 0 < float(input_step) < float("inf"):
        raise InvalidInputError(f"input_step must be a finite number > 0, got {input_step!r}")
    input_step = float(input_step)
    spec = fis.spec()

    def mf(x: np.ndarray, term: dict[str, Any]) -> np.ndarray:
        if term["type"] == "sigmoid":
            return fuzz.sigmf(x, term["center"], term["slope"])
        if term["type"] == "gaussian":
            return fuzz.gaussmf(x, term["mean"], term["sd"])
        raise ModelFormatError(f"scikit-fuzzy export: unsupported membership function {term['type']!r}")

    antecedents = []
    for (name, lo, hi), var in zip(_ranges(fis), spec["inputs"]):
        a = ctrl.Antecedent(np.linspace(lo, hi, max(2, int(round((hi - lo) / input_step)) + 1)), name)
        for term, s in var["terms"].items():
            a[term] = mf(a.universe, s)
        antecedents.append(a)
    out = spec["output"]
    consequent = ctrl.Consequent(fis.grid().detach().cpu().double().numpy(), out["name"], defuzzify_method="centroid")
    for term, s in out["terms"].items():
        consequent[term] = mf(consequent.universe, s)
    rules = []
    for r in spec["rules"]:
        cond = antecedents[0][r["if"][0]]
        for a, term in zip(antecedents[1:], r["if"][1:]):
            cond = cond & a[term]
        rules.append(ctrl.Rule(cond, consequent[r["then"]]))
    return ctrl.ControlSystem(rules)


def to_fcl(fis: MamdaniFIS) -> str:
    """The FIS in Fuzzy Control Language, in the dialect fuzzylite 6.0's importer reads.

    IEC 61131-7 itself only knows piecewise-linear terms; this writes fuzzylite's extension
    ``TERM name := Sigmoid inflection slope;`` / ``Gaussian mean sd;``. Rules are lower-case
    ``if ... is ... and ... then ...``: fuzzylite 6.0 accepts upper-case ``IF/IS/THEN`` but then
    drops the rules silently, so every output would be the default. ``METHOD : COG;`` has no
    standard way to carry the centroid resolution and fuzzylite 6.0 reads it as ``Centroid 100``;
    the intended resolution is written in a comment, and an FCL consumer evaluates the FIS at its
    own resolution (fuzzylite: 100 samples). Comments are ``//`` lines: fuzzylite 6.0 rejects the
    standard's ``(* ... *)`` outside a block.
    """
    spec = fis.spec()
    o = spec["output"]
    out = ["// torchprox SocialFIS (thesis Table 3.1): min AND/ACT, max ACCU, centroid",
           f"// centroid resolution {spec['resolution']}; fuzzylite 6.0 evaluates METHOD : COG with 100 samples",
           "FUNCTION_BLOCK torchprox_social", "", "VAR_INPUT"]
    out += [f"  {v.name} : REAL;" for v in fis.input_variables]
    out += ["END_VAR", "", "VAR_OUTPUT", f"  {o['name']} : REAL;", "END_VAR", ""]
    for (name, lo, hi), var in zip(_ranges(fis), spec["inputs"]):
        out += [f"FUZZIFY {name}", f"  RANGE := ({_num(lo)} .. {_num(hi)});"]
        out += [f"  TERM {t} := {_fl_term(s)};" for t, s in var["terms"].items()]
        out += ["END_FUZZIFY", ""]
    out += [f"DEFUZZIFY {o['name']}", f"  RANGE := ({_num(o['range'][0])} .. {_num(o['range'][1])});"]
    out += [f"  TERM {t} := {_fl_term(s)};" for t, s in o["terms"].items()]
    out += ["  METHOD : COG;", "  ACCU : MAX;", f"  DEFAULT := {_num(spec['default'])};", "END_DEFUZZIFY", "",
            "RULEBLOCK rules", "  AND : MIN;", "  OR : MAX;", "  ACT : MIN;"]
    out += [f"  RULE {i} : {_rule_text(fis, r)};" for i, r in enumerate(fis.rules, 1)]
    out += ["END_RULEBLOCK", "", "END_FUNCTION_BLOCK"]
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- ONNX


class _CostFunction(nn.Module):
    def __init__(self, model: SocialModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, people: torch.Tensor, points: torch.Tensor, robot: torch.Tensor) -> torch.Tensor:
        return self.model(people, points, robot)


def _export_onnx(model: SocialModel, path: Path) -> Path:
    # float32 graph with the dense centroid (ONNX has no searchsorted; N is small there anyway)
    m = copy.deepcopy(model).float().cpu().eval()
    m.fis.method = "dense"
    example = (torch.rand(3, 7), torch.rand(5, 2), torch.zeros(2))
    n, mm = torch.export.Dim("N", min=1), torch.export.Dim("M", min=1)

    def write(tmp: Path) -> None:
        tmp.unlink(missing_ok=True)
        # the exporter logs that torchvision's ops are unavailable and warns about pytree
        # internals: nothing a user of this graph can act on
        registration = logging.getLogger("torch.onnx._internal.exporter._registration")
        level = registration.level
        registration.setLevel(logging.ERROR)
        try:
            with torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)
                torch.onnx.export(
                    _CostFunction(m).eval(), example, str(tmp), input_names=["people", "points", "robot"],
                    output_names=["cost"], dynamic_shapes=({0: n}, {0: mm}, None), dynamo=True,
                    external_data=False, verbose=False,
                )
        finally:
            registration.setLevel(level)

    return atomic_write_with(path, write)
