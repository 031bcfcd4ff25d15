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

from .errors import FileFormatError, InvalidInputError, ModelFormatError, TorchproxError, require_extra
from .fis import MAX_RESOLUTION, MamdaniFIS
from .io import atomic_write_text, atomic_write_with, read_json
from .membership import MF_KINDS, check_mf_spec
from .social import D_MAX, SocialFIS, SocialModel
from .validate import brief, check_instance, check_number, finite_real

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
        InvalidInputError: ``model`` is neither a SocialFIS nor a SocialModel, or one of its
            parameters is NaN or infinite (the file could not be read back).

    Examples:
        >>> import json, tempfile
        >>> from pathlib import Path
        >>> from torchprox import SocialModel, export_model
        >>> model = SocialModel.from_preset("thesis-initial")
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     path = export_model(model, Path(folder) / "model.json")
        ...     doc = json.loads(path.read_text())
        >>> path.name, doc["format"], doc["class"], doc["dtype"]
        ('model.json', 'torchprox.model', 'SocialModel', 'float32')
    """
    check_instance("model", model, (SocialFIS, SocialModel))
    bad = [k for k, v in model.state_dict().items() if v.is_floating_point() and not bool(v.isfinite().all())]
    if bad:
        raise InvalidInputError(f"model has non-finite parameters ({', '.join(bad)}): nothing was exported")
    path = Path(os.fspath(path))
    suffix = path.suffix.lower()
    fis = model.fis if isinstance(model, SocialModel) else model
    if suffix == ".json":
        return atomic_write_text(path, json.dumps(_to_document(model), indent=1, allow_nan=False) + "\n")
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


def _to_document(model: SocialFIS | SocialModel) -> dict[str, Any]:
    if isinstance(model, SocialModel) and model.spread_scale is not None:
        raise ModelFormatError("a model made by SocialModel.with_spread_scale (a simulated person's noisy trial) "
                               "is not exported: export the model it was made from")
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

    The file is read strictly (:func:`torchprox.io.read_json`: UTF-8, standard JSON without
    ``NaN``/``Infinity``, at most 64 MiB) and checked field by field (:func:`model_from_document`).

    Raises:
        ModelFormatError: the file cannot be read, is truncated or not JSON, is not a torchprox
            model document, has an unknown version or class, or a field that does not fit the
            model; the message names the file and the field (e.g.
            ``model.json: spec.fis.inputs[1].terms: must be an object of term name -> parameters``).
        InvalidInputError: ``path`` is not a path.

    Examples:
        >>> import tempfile
        >>> from pathlib import Path
        >>> from torchprox import SocialModel, export_model, load_model
        >>> model = SocialModel.from_preset("thesis-initial")
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     back = load_model(export_model(model, Path(folder) / "model.json"))
        >>> isinstance(back, SocialModel), back.spec() == model.spec()  # bit-exact
        (True, True)
        >>> round(back.spec()["sigma_f0"], 2)  # the rear/standing spread sigma_f0 (m)
        0.45
    """
    try:
        path = Path(os.fspath(path))
    except TypeError:
        raise InvalidInputError(f"path must be a str or os.PathLike, got {type(path).__name__}") from None
    try:
        doc = read_json(path, "model file")
    except ModelFormatError:
        raise
    except FileFormatError as exc:
        raise ModelFormatError(str(exc)) from None
    except ValueError as exc:  # open() refuses a path with a NUL byte
        raise ModelFormatError(f"{path}: cannot read the model file: {exc}") from None
    return model_from_document(doc, source=str(path))


def model_to_document(model: SocialFIS | SocialModel) -> dict[str, Any]:
    """The JSON-ready document ``export_model(model, "....json")`` writes (plain data: also how
    a model crosses to another process, since parametrized modules do not pickle)."""
    if not isinstance(model, (SocialFIS, SocialModel)):
        raise ModelFormatError(f"expected a SocialFIS or SocialModel, got {type(model).__name__}")
    return _to_document(model)


def model_from_document(doc: Any, source: str = "document") -> SocialFIS | SocialModel:
    """Rebuild a model, bit-exactly, from :func:`model_to_document`'s output; ``source`` names it
    in error messages.

    What is checked (docs/model.md §10 "The model file"): the top level has exactly the fields
    ``format, version, class, dtype, spec, state``; ``spec`` has the structure a
    :class:`SocialFIS` (or :class:`SocialModel`) has, every number finite and within its
    constraint, every sigmoid's slope of its term's fixed sign (:attr:`SocialFIS.SIGMOID_SIGNS`);
    ``rules``, the variable names, ranges and units must be those this library builds (a
    SocialFIS's rules are Table 3.1, fixed: a document with other rules is refused, not
    silently re-ruled); ``resolution`` is an int in 2 .. :data:`torchprox.fis.MAX_RESOLUTION`.
    ``state`` must hold exactly the model's parameters and buffers, each a finite number that
    fits the dtype, each sigmoid ``sign`` buffer exactly its term's sign; the model is built from
    ``state`` (bit-exact) and the constrained values it gives must agree with ``spec`` (relative
    tolerance 1e-5 in float32, 1e-12 in float64: a document whose two halves describe different
    models is refused).

    Raises:
        ModelFormatError: any of the above fails; the message names ``source`` and the field.
    """
    src = str(source)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME:
        raise ModelFormatError(f"{src}: not a torchprox model document (expected format {FORMAT_NAME!r})")
    version = doc.get("version")
    if isinstance(version, bool) or version != FORMAT_VERSION:
        raise ModelFormatError(f"{src}: unknown torchprox model version {brief(version)} "
                               f"(this torchprox reads version {FORMAT_VERSION})")
    _keys(src, "", doc, _TOP_FIELDS)
    cls = doc["class"]
    if cls not in ("SocialFIS", "SocialModel"):
        raise ModelFormatError(f"{src}: class: unknown model class {brief(cls)} (known: SocialFIS, SocialModel)")
    if not isinstance(doc["dtype"], str) or doc["dtype"] not in _DTYPES:
        raise ModelFormatError(f"{src}: dtype: must be one of {sorted(_DTYPES)}, got {brief(doc['dtype'])}")
    dtype = _DTYPES[doc["dtype"]]
    spec = doc["spec"]
    if cls == "SocialModel":
        _keys(src, "spec", spec, ("fis", "sigma_f0", "f_f", "amplitude"))
        fis_path, fis_spec = "spec.fis", spec["fis"]
    else:
        fis_path, fis_spec = "spec", spec
    fis_spec = _check_fis_spec(src, fis_path, fis_spec)
    try:
        fis = SocialFIS.from_spec(fis_spec, dtype=dtype)
    except (TorchproxError, ValueError, TypeError, KeyError, RuntimeError, OverflowError) as exc:  # checked above
        raise ModelFormatError(f"{src}: {fis_path}: does not build a SocialFIS: {exc}") from None
    _same_structure(src, fis_path, fis_spec, fis.spec())
    model: SocialFIS | SocialModel = fis
    if cls == "SocialModel":
        values: dict[str, Any] = {name: _number(src, f"spec.{name}", spec[name], lo=lo, strict=strict)
                  for name, lo, strict in _SOCIAL_MODEL_FIELDS}
        try:
            model = SocialModel(fis, **values)
        except (TorchproxError, ValueError, TypeError, RuntimeError, OverflowError) as exc:  # checked above
            raise ModelFormatError(f"{src}: spec: does not build a SocialModel: {exc}") from None
    _load_state(src, model, doc["state"], dtype)
    _spec_matches_state(src, "spec", spec, model.spec(), _SPEC_RTOL[dtype])
    return model


_MF_FIELDS = {kind: fields for kind, (_, fields) in MF_KINDS.items()}
_TOP_FIELDS = ("format", "version", "class", "dtype", "spec", "state")
_FIS_FIELDS = ("inputs", "output", "rules", "resolution", "default")
_VARIABLE_FIELDS = ("name", "range", "unit", "terms")
# SocialModel scalars: (name, lower bound, strict); the bounds of SocialModel.__init__
_SOCIAL_MODEL_FIELDS = (("sigma_f0", 1e-3, True), ("f_f", 0.0, False), ("amplitude", 1e-6, True))
# how far spec's constrained values may be from those the state gives: a GPU's softplus may
# round differently from the CPU's in the last few ulps; on one machine they agree exactly
_SPEC_RTOL = {torch.float32: 1e-5, torch.float64: 1e-12}


def _err(src: str, field: str, message: str) -> ModelFormatError:
    return ModelFormatError(f"{src}: {field}: {message}" if field else f"{src}: {message}")


def _keys(src: str, field: str, value: Any, fields: tuple[str, ...]) -> None:
    """``value`` must be an object with exactly ``fields``."""
    if not isinstance(value, dict):
        raise _err(src, field, f"must be an object with fields {list(fields)}, got {_kind(value)}")
    missing = [f for f in fields if f not in value]
    if missing:
        raise _err(src, f"{field}.{missing[0]}" if field else missing[0], "missing")
    extra = [k for k in value if k not in fields]
    if extra:
        raise _err(src, field, f"unknown field {brief(extra[0])} (expected exactly {list(fields)})")


def _kind(value: Any) -> str:
    """The JSON kind of ``value`` with a short repr, for messages."""
    if value is None:
        return "null"
    names = {dict: "an object", list: "a list", str: "a string", bool: "a boolean"}
    return f"{names.get(type(value), 'a number')} {brief(value)}"


def _number(src: str, field: str, value: Any, *, lo: float | None = None, strict: bool = False) -> float:
    x = finite_real(value)
    if x is None:
        raise _err(src, field, f"must be a finite number, got {_kind(value)}")
    if lo is not None and (x <= lo if strict else x < lo):
        raise _err(src, field, f"must be {'>' if strict else '>='} {lo}, got {x!r}")
    return x


def _check_fis_spec(src: str, path: str, spec: Any) -> dict[str, Any]:
    """Check a SocialFIS spec's structure and values; returns it with numbers as floats."""
    _keys(src, path, spec, _FIS_FIELDS)
    inputs = spec["inputs"]
    names = list(SocialFIS.TERM_NAMES)[:-1]  # gender, distance, relationship
    if not isinstance(inputs, list) or len(inputs) != len(names):
        raise _err(src, f"{path}.inputs", f"must be a list of the {len(names)} input variables {names}, "
                                          f"got {_kind(inputs)}")
    out_inputs = []
    for i, (var, name) in enumerate(zip(inputs, names, strict=False)):
        field = f"{path}.inputs[{i}]"
        _keys(src, field, var, _VARIABLE_FIELDS)
        if var["name"] != name:
            raise _err(src, f"{field}.name", f"must be {name!r} (a SocialFIS's inputs are {names}, in this "
                                             f"order), got {brief(var['name'])}")
        out_inputs.append({**var, "terms": _check_terms(src, f"{field}.terms", name, var["terms"])})
    out = spec["output"]
    _keys(src, f"{path}.output", out, _VARIABLE_FIELDS)
    if out["name"] != "lateral_spread":
        raise _err(src, f"{path}.output.name", f"must be 'lateral_spread', got {brief(out['name'])}")
    output = {**out, "terms": _check_terms(src, f"{path}.output.terms", "lateral_spread", out["terms"])}
    res = spec["resolution"]
    if isinstance(res, bool) or not isinstance(res, int) or not 2 <= res <= MAX_RESOLUTION:
        raise _err(src, f"{path}.resolution", f"must be an integer from 2 to {MAX_RESOLUTION:,} (the "
                                              f"torchprox.fis.MAX_RESOLUTION limit), got {_kind(res)}")
    default = _number(src, f"{path}.default", spec["default"])
    if not isinstance(spec["rules"], list):
        raise _err(src, f"{path}.rules", f"must be a list of rules, got {_kind(spec['rules'])}")
    return {**spec, "inputs": out_inputs, "output": output, "default": default}


def _check_terms(src: str, field: str, var: str, terms: Any) -> dict[str, Any]:
    """A variable's ``{term: MF spec}``: the SocialFIS term names in order, of the variable's MF
    type, each sigmoid of its term's fixed direction; returns the specs with float fields."""
    want = SocialFIS.TERM_NAMES[var]
    if not isinstance(terms, dict):
        raise _err(src, field, f"must be an object of term name -> parameters, got {_kind(terms)}")
    if tuple(terms) != want:
        raise _err(src, field, f"must name the terms {list(want)} in this order, got {brief(list(terms))}")
    kind = SocialFIS.TERM_KINDS[var]
    checked = {}
    for term, spec in terms.items():
        where = f"{src}: {field}.{term}"
        if isinstance(spec, dict) and spec.get("type") != kind:
            raise ModelFormatError(f"{where}.type: must be {kind!r} (the {var} terms of a SocialFIS are "
                                   f"{kind}s), got {brief(spec.get('type'))}")
        _, values = check_mf_spec(spec, where)  # fields, finiteness, floors
        if kind == "sigmoid":
            sign = SocialFIS.SIGMOID_SIGNS[term]
            if (values[1] > 0) != (sign > 0):
                raise ModelFormatError(
                    f"{where}.slope: must be {'> 0' if sign > 0 else '< 0'} ({term} is a "
                    f"{'rising' if sign > 0 else 'falling'} sigmoid; its direction is fixed), got {values[1]!r}")
        checked[term] = {"type": kind, **dict(zip(_MF_FIELDS[kind], values, strict=False))}
    return checked


def _same_structure(src: str, path: str, doc: dict[str, Any], built: dict[str, Any]) -> None:
    """Names, ranges, units and rules of a checked FIS spec must be the ones the built SocialFIS has."""
    pairs = [(f"{path}.inputs[{i}]", d, b)
             for i, (d, b) in enumerate(zip(doc["inputs"], built["inputs"], strict=False))]
    pairs.append((f"{path}.output", doc["output"], built["output"]))
    for field, d, b in pairs:
        for key in ("range", "unit"):
            if not _equal(d[key], b[key]):
                raise _err(src, f"{field}.{key}", f"must be {b[key]!r} (fixed in a SocialFIS), got {brief(d[key])}")
    rules, want = doc["rules"], built["rules"]
    if len(rules) != len(want):
        raise _err(src, f"{path}.rules", f"a SocialFIS has the {len(want)} rules of Table 3.1 "
                                         f"(torchprox.TABLE_3_1), got {len(rules)} rules")
    for i, (r, w) in enumerate(zip(rules, want, strict=False)):
        if not _equal(r, w):
            raise _err(src, f"{path}.rules[{i}]", f"must be {w} (rule {i + 1} of Table 3.1: a SocialFIS's rules "
                                                  f"are fixed, not read from the file), got {brief(r)}")


def _equal(a: Any, b: Any) -> bool:
    """JSON equality that does not let ``true`` equal ``1`` or ``1`` equal ``"1"``."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=False))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b
    return type(a) is type(b) and a == b


def _load_state(src: str, model: nn.Module, state: Any, dtype: torch.dtype) -> None:
    """Load ``state`` (raw parameters and buffers, one number each) into ``model`` bit-exactly."""
    want = model.state_dict()
    if not isinstance(state, dict):
        raise _err(src, "state", f"must be an object of parameter name -> value, got {_kind(state)}")
    missing = [k for k in want if k not in state]
    if missing:
        raise _err(src, f"state[{missing[0]!r}]", f"missing (the state lacks {len(missing)} of the {len(want)} "
                                                  f"parameters and buffers of a {type(model).__name__})")
    extra = [k for k in state if k not in want]
    if extra:
        raise _err(src, "state", f"unknown parameter {brief(extra[0])} (not one of the {len(want)} parameters and "
                                 f"buffers of a {type(model).__name__})")
    tensors = {}
    for key, ref in want.items():
        field = f"state[{key!r}]"
        x = _number(src, field, state[key])
        t = torch.tensor(x, dtype=dtype)
        if not bool(torch.isfinite(t)):
            raise _err(src, field, f"{x!r} does not fit {_dtype_name(dtype)} (non-finite parameter value)")
        if key.endswith(".sign"):  # a sigmoid's fixed direction: exactly the one its term has
            sign = float(ref)
            if x != sign:
                term = key.split(".")[-2]
                raise _err(src, field, f"must be {sign} ({term} is a {'rising' if sign > 0 else 'falling'} "
                                       f"sigmoid; slope = sign * steepness, the sign fixed), got {x!r}")
        tensors[key] = t.reshape(ref.shape)
    try:
        model.load_state_dict(tensors, strict=True)
    except (RuntimeError, ValueError, TypeError) as exc:  # checked above
        raise _err(src, "state", f"does not fit the model: {exc}") from None


def _dtype_name(dtype: torch.dtype) -> str:
    return {v: k for k, v in _DTYPES.items()}.get(dtype, str(dtype))


def _spec_matches_state(src: str, field: str, doc: Any, built: Any, rtol: float) -> None:
    """Every number of the (checked) ``doc`` spec must agree with the loaded model's spec."""
    if isinstance(built, dict):
        for k, v in built.items():
            _spec_matches_state(src, f"{field}.{k}", doc[k], v, rtol)
    elif isinstance(built, list):
        for i, (d, b) in enumerate(zip(doc, built, strict=False)):
            _spec_matches_state(src, f"{field}[{i}]", d, b, rtol)
    elif isinstance(built, float) and not isinstance(doc, bool) and isinstance(doc, (int, float)):
        d = float(doc)
        if not abs(d - built) <= rtol * max(abs(d), abs(built)):
            raise _err(src, field, f"{d!r} disagrees with the value the state gives, {built!r}: spec and state "
                                   "must describe the same model (the state is what is loaded)")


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
    cond = " and ".join(f"{n} is {t}" for n, t in zip(fis.input_names, rule.antecedents, strict=False))
    return f"if {cond} then {fis.output_variable.name} is {rule.consequent}"


def to_fll(fis: MamdaniFIS) -> str:
    """The FIS as a fuzzylite FLL engine: min AND and implication, max aggregation,
    ``Centroid <resolution>``, the FIS default as the output default; the unbounded ``distance``
    input gets the range ``[0, D_MAX]`` (fuzzylite does not lock inputs to their range)."""
    spec = fis.spec()
    lines = ["Engine: torchprox_social", "  description: torchprox SocialFIS (thesis Table 3.1)"]
    for (name, lo, hi), var in zip(_ranges(fis), spec["inputs"], strict=False):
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

    check_instance("fis", fis, MamdaniFIS, "a MamdaniFIS (e.g. a SocialFIS)")
    input_step = check_number("input_step", input_step, lo=0, lo_open=True)
    spec = fis.spec()

    def mf(x: np.ndarray, term: dict[str, Any]) -> np.ndarray:
        if term["type"] == "sigmoid":
            return fuzz.sigmf(x, term["center"], term["slope"])
        if term["type"] == "gaussian":
            return fuzz.gaussmf(x, term["mean"], term["sd"])
        raise ModelFormatError(f"scikit-fuzzy export: unsupported membership function {term['type']!r}")

    antecedents = []
    for (name, lo, hi), var in zip(_ranges(fis), spec["inputs"], strict=False):
        a = ctrl.Antecedent(np.linspace(lo, hi, max(2, round((hi - lo) / input_step) + 1)), name)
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
        for a, term in zip(antecedents[1:], r["if"][1:], strict=False):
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
    for (name, lo, hi), var in zip(_ranges(fis), spec["inputs"], strict=False):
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


# structure key -> the unoptimised ONNX graph (bytes) torch.export traced for it: a graph whose
# initializers are exactly the module's parameters and buffers, so that another model of the same
# structure needs new initializer values, not a new trace (about 6 s of torch.export each)
_ONNX_GRAPHS: dict[str, bytes] = {}
_ONNX_CHECK = (torch.tensor([[1.0, 2.0, 0.3, -0.2, 0.5, 0.0, 0.2], [3.0, 1.0, 0.0, 0.0, -2.0, 1.0, 0.9],
                             [0.5, 4.0, 0.0, 0.8, 1.4, 0.3, 0.5], [6.0, 5.5, -0.6, 0.0, 3.0, 0.7, 0.05]]),
               torch.stack(torch.meshgrid(torch.linspace(-1.0, 7.0, 9), torch.linspace(-1.0, 7.0, 9),
                                          indexing="ij"), -1).reshape(-1, 2),
               torch.tensor([0.5, 0.5]))


def _onnx_structure(m: SocialModel) -> str:
    """What the traced graph depends on besides parameter values: the class, the FIS's names,
    ranges, MF kinds, rules, resolution and default, the parameters' and buffers' names and shapes,
    and every module's plain attributes (a parametrization's floor, say, is a constant of the graph)."""
    learned = {part for k in m.state_dict() for part in k.split(".")}  # names of parameters and buffers
    spec = m.spec()

    def shape_only(x: Any) -> Any:
        if isinstance(x, dict):
            if "type" in x and x.get("type") in MF_KINDS:
                return {"type": x["type"]}  # an MF's parameters are initializers
            return {k: (None if k in learned and isinstance(v, float) else shape_only(v)) for k, v in x.items()}
        if isinstance(x, list):
            return [shape_only(v) for v in x]
        return x

    state = [(k, tuple(v.shape), str(v.dtype)) for k, v in m.state_dict().items()]
    plain = [(name, type(mod).__name__, sorted((k, repr(v)) for k, v in vars(mod).items()
                                               if isinstance(v, (bool, int, float, str)) and not k.startswith("_")))
             for name, mod in m.named_modules()]
    return json.dumps({"class": type(m).__name__, "spec": shape_only(spec), "state": state, "modules": plain},
                      sort_keys=True, default=str)


def _trace_onnx(m: SocialModel) -> bytes:
    """The unoptimised graph of ``m`` (torch.export, dynamic N and M), serialised."""
    example = (torch.rand(3, 7), torch.rand(5, 2), torch.zeros(2))
    n, mm = torch.export.Dim("N", min=1), torch.export.Dim("M", min=1)
    # the exporter logs that torchvision's ops are unavailable and warns about pytree
    # internals: nothing a user of this graph can act on
    registration = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registration.level
    registration.setLevel(logging.ERROR)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            program = torch.onnx.export(
                _CostFunction(m).eval(), example, input_names=["people", "points", "robot"],
                output_names=["cost"], dynamic_shapes=({0: n}, {0: mm}, None), dynamo=True,
                external_data=False, verbose=False, optimize=False,
            )
    finally:
        registration.setLevel(level)
    if program is None:  # torch.onnx.export returns a program when given no file to write
        raise TorchproxError("torch.onnx.export returned no ONNX program")
    return program.model_proto.SerializeToString()


def _with_values(graph: bytes, m: SocialModel):
    """The graph with ``m``'s parameters and buffers as its initializers, or None when the
    initializers are not exactly the module's state (then the graph must be traced again)."""
    import onnx
    from onnx import numpy_helper

    proto = onnx.load_from_string(graph)
    state = {f"model.{k}": v for k, v in m.state_dict().items()}
    if {t.name for t in proto.graph.initializer} != set(state):
        return None
    for t in proto.graph.initializer:
        t.CopyFrom(numpy_helper.from_array(state[t.name].detach().cpu().numpy(), t.name))
    return proto


def _agrees(proto, m: SocialModel) -> bool:
    """Whether the graph computes ``m``'s cost on a fixed example (onnx's reference evaluator)."""
    from onnx.reference import ReferenceEvaluator

    people, points, robot = _ONNX_CHECK
    with np.errstate(over="ignore", invalid="ignore"):  # its sigmoid computes both branches; np.where keeps one
        outputs: Any = ReferenceEvaluator(proto).run(None, {"people": people.numpy(), "points": points.numpy(),
                                                            "robot": robot.numpy()})
    got = np.asarray(outputs[0])
    with torch.no_grad():
        want = m(people, points, robot).numpy()
    return bool(np.allclose(got, want, rtol=1e-5, atol=1e-6))


def _export_onnx(model: SocialModel, path: Path) -> Path:
    # float32 graph with the dense centroid (ONNX has no searchsorted; N is small there anyway)
    require_extra("onnx", "onnx", "ONNX export")
    optimizer = require_extra("onnxscript.optimizer", "onnx", "ONNX export")

    m = copy.deepcopy(model).float().cpu().eval()
    m.fis.method = "dense"
    key = _onnx_structure(m)
    proto = _with_values(_ONNX_GRAPHS[key], m) if key in _ONNX_GRAPHS else None
    if proto is None or not _agrees(proto, m):  # first of its structure (or a graph that kept a value)
        _ONNX_GRAPHS[key] = _trace_onnx(m)
        proto = _with_values(_ONNX_GRAPHS[key], m)
        if proto is None:  # initializers that are not the module's state: keep the traced graph as it is
            import onnx

            proto = onnx.load_from_string(_ONNX_GRAPHS[key])
            del _ONNX_GRAPHS[key]
    # what torch.onnx.export(optimize=True) runs: constant folding and graph clean-up
    data = optimizer.optimize(proto).SerializeToString()

    def write(tmp: Path) -> None:
        tmp.write_bytes(data)

    return atomic_write_with(path, write)