"""Exports read back by their real consumers: torchprox (JSON), pyfuzzylite (FLL), fuzzylite 6.0's
FCL importer (Debian package), onnxruntime (ONNX)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

import torchprox as tp
from torchprox.fis import _Centroid


def _eval(fis, g, d, r):
    with torch.no_grad():
        return fis(torch.tensor(g), torch.tensor(d), torch.tensor(r)).double().numpy()


@pytest.mark.parametrize("cls", ["SocialFIS", "SocialModel"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_json_round_trip_is_exact(tmp_path, cls, dtype):
    model = tp.SocialModel.from_preset("thesis-truth", dtype=dtype, sigma_f0=0.3, f_f=1.3, amplitude=2.0)
    with torch.no_grad():  # a learned-looking model: every raw parameter off its preset
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.01)
    model = model.fis if cls == "SocialFIS" else model
    path = tp.export_model(model, str(tmp_path / "m.json"))
    again = tp.load_model(path)
    assert type(again).__name__ == type(model).__name__
    sd, sd2 = model.state_dict(), again.state_dict()
    assert sd.keys() == sd2.keys()
    assert all(torch.equal(sd[k], sd2[k]) and sd[k].dtype == sd2[k].dtype for k in sd)
    assert again.spec() == model.spec()
    assert [f.name for f in tmp_path.iterdir()] == ["m.json"]  # no temporary left behind


def test_json_refuses_bad_documents(tmp_path):
    good = tmp_path / "m.json"
    tp.export_model(tp.SocialModel(), good)
    text = good.read_text()
    cases = {
        "truncated.json": (text[: len(text) // 2], "truncated"),
        "other.json": (json.dumps({"name": "not a model"}), "not a torchprox model document"),
        "list.json": ("[1, 2]", "not a torchprox model document"),
        "future.json": (text.replace('"version": 1', '"version": 99'), "unknown torchprox model version 99"),
        "class.json": (text.replace('"class": "SocialModel"', '"class": "Robot"'), "unknown model class"),
        "state.json": (text.replace('"state": {', '"state": {"extra": 1.0, '), "state: unknown parameter 'extra'"),
        "binary.json": (None, "not UTF-8"),
    }
    for name, (content, match) in cases.items():
        p = tmp_path / name
        if content is None:
            p.write_bytes(b"\xff\xfe\x00\x81")
        else:
            p.write_text(content)
        with pytest.raises(tp.ModelFormatError, match=match):
            tp.load_model(p)


def test_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "m.json"
    tp.export_model(tp.SocialFIS(), path)
    before = path.read_bytes()
    from torchprox import export

    def boom(*_a, **_k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(export.json, "dumps", boom)
    with pytest.raises(RuntimeError):
        tp.export_model(tp.SocialFIS(), path)
    assert path.read_bytes() == before
    assert [f.name for f in tmp_path.iterdir()] == ["m.json"]


def test_suffix_errors(tmp_path):
    with pytest.raises(tp.ModelFormatError, match="unknown suffix '.yaml'"):
        tp.export_model(tp.SocialFIS(), tmp_path / "m.yaml")
    with pytest.raises(tp.ModelFormatError, match="needs a SocialModel"):
        tp.export_model(tp.SocialFIS(), tmp_path / "m.onnx")
    with pytest.raises(tp.InvalidInputError, match="must be a SocialFIS or SocialModel"):
        tp.export_model(torch.nn.Linear(2, 2), tmp_path / "m.json")


def test_fll_evaluates_the_same_in_pyfuzzylite(tmp_path, fis64, inputs64):
    import fuzzylite as fl

    path = tp.export_model(fis64, tmp_path / "m.fll")
    text = path.read_text()
    assert "defuzzifier: Centroid 1000" in text
    names = [line.split(": ")[1] for line in text.splitlines() if line.startswith("InputVariable")]
    assert names == ["gender", "distance", "relationship"]
    assert "range: 0.0 20.0" in text  # distance: [0, D_MAX]
    engine = fl.FllImporter().from_file(str(path))
    g, d, r = inputs64
    for name, v in zip(names, (g, d, r), strict=False):
        engine.input_variable(name).value = v
    engine.process()
    np.testing.assert_allclose(engine.output_variable("lateral_spread").value, _eval(fis64, g, d, r),
                               rtol=0, atol=1e-12)


def test_fll_float32_model(tmp_path, inputs64):
    import fuzzylite as fl

    fis = tp.SocialFIS.from_preset("thesis-initial")  # float32: written values are its float32 ones
    engine = fl.FllImporter().from_file(str(tp.export_model(fis, tmp_path / "m.fll")))
    g, d, r = inputs64
    for name, v in zip(("gender", "distance", "relationship"), (g, d, r), strict=False):
        engine.input_variable(name).value = v
    engine.process()
    np.testing.assert_allclose(engine.output_variable("lateral_spread").value, _eval(fis, g, d, r), atol=2e-6)


def test_fll_default_matches(tmp_path):
    import fuzzylite as fl

    fis = tp.SocialFIS(dtype=torch.float64)
    engine = fl.FllImporter().from_file(str(tp.export_model(fis, tmp_path / "m.fll")))
    assert engine.output_variable("lateral_spread").default_value == fis.default


FUZZYLITE = shutil.which("fuzzylite")


@pytest.mark.skipif(FUZZYLITE is None, reason="fuzzylite 6.0 CLI absent (Debian package `fuzzylite`; `make test` "
                    "installs it where it runs as root with apt)")
def test_fcl_evaluates_the_same_in_fuzzylite_6(tmp_path, fis64, inputs64):
    path = tp.export_model(fis64, tmp_path / "m.fcl")
    text = path.read_text()
    assert "RULE 1 : if gender is M and distance is Near and relationship is Fam then lateral_spread is NPA;" in text
    g, d, r = inputs64
    data = tmp_path / "in.fld"
    np.savetxt(data, np.stack([g, d, r], 1), fmt="%.17g")
    out = tmp_path / "out.fld"
    subprocess.run([FUZZYLITE, "-i", str(path), "-if", "fcl", "-o", str(out), "-of", "fld", "-d", str(data),
                    "-decimals", "15", "-dheader", "false"], check=True, capture_output=True)
    # fuzzylite exits 0 on a syntax error after printing it: check it really evaluated every row
    res = np.loadtxt(out, ndmin=2)
    assert res.shape == (len(g), 4)
    # its echo of the inputs is what we sent
    np.testing.assert_allclose(res[:, :3], np.stack([g, d, r], 1), atol=1e-14)
    # fuzzylite 6.0 reads METHOD : COG as Centroid 100 and skips rules whose firing strength is at
    # most its macheps 1e-6; emulating both reproduces it exactly ...
    fis100 = tp.SocialFIS.from_spec({**fis64.spec(), "resolution": 100}, dtype=torch.float64)
    xs = [torch.tensor(v) for v in (g, d, r)]
    with torch.no_grad():
        s = fis100.firing_strengths(*xs)
        s = torch.where(s > 1e-6, s, torch.zeros_like(s))
        grid = fis100.grid()
        emulated = _Centroid(fis100.output_sets(grid), grid, fis100.default, "dense")(fis100.levels(s)).numpy()
    np.testing.assert_allclose(res[:, 3], emulated, rtol=0, atol=1e-12)
    # ... and it is within 5e-6 m of our own 100-point evaluation (2.2e-6 m seen on 20,000 random
    # inputs, docs/model.md), within 1e-3 m of the 1000-point one
    np.testing.assert_allclose(res[:, 3], _eval(fis100, g, d, r), atol=5e-6)
    np.testing.assert_allclose(res[:, 3], _eval(fis64, g, d, r), atol=1e-3)


def test_fcl_dialect(tmp_path):
    text = tp.export_model(tp.SocialFIS(), tmp_path / "m.fcl").read_text()
    assert "IF " not in text and " THEN " not in text  # upper-case rules are dropped by fuzzylite 6.0
    assert "(*" not in text  # fuzzylite 6.0 rejects IEC comments outside blocks
    assert "METHOD : COG;" in text and "centroid resolution 1000" in text
    assert text.index("FUZZIFY gender") < text.index("FUZZIFY distance") < text.index("FUZZIFY relationship")
    assert "RANGE := (0.0 .. 20.0);" in text


def test_onnx_runs_in_onnxruntime_with_dynamic_sizes(tmp_path):
    import onnx
    import onnxruntime as ort

    model = tp.SocialModel.from_preset("thesis-truth")
    path = tp.export_model(model, os.fspath(tmp_path / "m.onnx"))
    graph = onnx.load(str(path)).graph
    assert [i.name for i in graph.input] == ["people", "points", "robot"]
    assert [o.name for o in graph.output] == ["cost"]
    assert all(i.type.tensor_type.elem_type == onnx.TensorProto.FLOAT for i in graph.input)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    gen = torch.Generator().manual_seed(0)
    for n, m in ((1, 1), (4, 300), (9, 17)):
        people = torch.rand(n, 7, generator=gen)
        people[:, :4] = (people[:, :4] - 0.5) * 8
        points = (torch.rand(m, 2, generator=gen) - 0.5) * 8
        robot = torch.tensor([0.3, -0.2])
        (cost,) = session.run(None, {"people": people.numpy(), "points": points.numpy(), "robot": robot.numpy()})
        assert cost.dtype == np.float32 and cost.shape == (m,)
        np.testing.assert_allclose(cost, model(people, points, robot).detach().numpy(), rtol=1e-5, atol=1e-6)
    assert sorted(f.name for f in tmp_path.iterdir()) == ["m.onnx"]  # one file, no external data


def test_onnx_graphs_of_one_structure_are_traced_once(tmp_path, monkeypatch):
    """a second model of the same structure gets the traced graph with its own values (the
    same bytes torch.onnx.export would write), a model of another structure a trace of its own."""
    import onnxruntime as ort

    import torchprox.export as ex

    initial = tp.SocialModel.from_preset("thesis-initial")
    moved = tp.SocialModel.from_preset("thesis-initial")
    with torch.no_grad():
        for p in moved.parameters():
            p.mul_(1.07)  # every parameter: MFs, output sets, sigma_f0, f_f, amplitude
    coarse = tp.SocialModel(tp.SocialFIS(resolution=200))
    people = torch.tensor([[1.0, 1.0, 0.4, 0.1, 0.3, 0.0, 0.3], [2.5, 0.5, 0.0, 0.0, 2.0, 1.0, 0.8]])
    points = torch.rand(50, 2, generator=torch.Generator().manual_seed(1)) * 4
    robot = torch.tensor([0.2, 0.1])

    def check(name, model):
        path = tp.export_model(model, tmp_path / f"{name}.onnx")
        (cost,) = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(
            None, {"people": people.numpy(), "points": points.numpy(), "robot": robot.numpy()})
        np.testing.assert_allclose(cost, model(people, points, robot).detach().numpy(), rtol=1e-5, atol=1e-6)

    monkeypatch.setattr(ex, "_ONNX_GRAPHS", {})  # this process's earlier exports do not count
    traces = []
    real = ex._trace_onnx
    monkeypatch.setattr(ex, "_trace_onnx", lambda m: traces.append(m) or real(m))
    check("a", initial)
    assert len(traces) == 1
    assert ex._onnx_structure(moved.float()) == ex._onnx_structure(initial.float())
    check("b", moved)  # the template with the moved values: no new trace
    assert len(traces) == 1
    check("c", coarse)  # another resolution: another graph
    assert len(traces) == 2
    assert (tmp_path / "a.onnx").read_bytes() != (tmp_path / "b.onnx").read_bytes()


def test_pathlike_and_str(tmp_path):
    p1 = tp.export_model(tp.SocialFIS(), tmp_path / "a.fll")
    p2 = tp.export_model(tp.SocialFIS(), str(tmp_path / "b.fll"))
    assert isinstance(p1, Path) and p1.read_text() == p2.read_text()


def test_load_refuses_non_finite_state_and_unreadable_paths(tmp_path):
    path = tp.export_model(tp.SocialFIS(), tmp_path / "m.json")
    doc = json.loads(path.read_text())
    key = next(iter(doc["state"]))
    doc["state"][key] = float("nan")
    (tmp_path / "nan.json").write_text(json.dumps(doc))
    with pytest.raises(tp.ModelFormatError, match="nan.json: non-standard JSON constant NaN"):
        tp.load_model(tmp_path / "nan.json")
    (tmp_path / "huge.json").write_text(json.dumps(doc).replace("NaN", "1e999"))  # json reads 1e999 as inf
    with pytest.raises(tp.ModelFormatError, match=rf"huge.json: state\['{key}'\]: must be a finite number"):
        tp.load_model(tmp_path / "huge.json")
    from torchprox.export import model_from_document
    with pytest.raises(tp.ModelFormatError, match=rf"doc: state\['{key}'\]: must be a finite number"):
        model_from_document(doc, source="doc")  # a Python document may hold a real NaN
    doc["state"] = [1, 2]
    (tmp_path / "list.json").write_text(json.dumps(doc))
    with pytest.raises(tp.ModelFormatError, match="list.json: state: must be an object"):
        tp.load_model(tmp_path / "list.json")
    with pytest.raises(tp.ModelFormatError, match="cannot read"):
        tp.load_model(tmp_path)
    with pytest.raises(tp.ModelFormatError, match="cannot read"):
        tp.load_model(tmp_path / "missing.json")
    with pytest.raises(tp.InvalidInputError, match="cannot write"):
        tp.export_model(tp.SocialFIS(), path / "under-a-file.json")


def test_to_skfuzzy_checks_its_step_and_names_the_variables():
    from torchprox.export import to_skfuzzy

    system = to_skfuzzy(tp.SocialFIS(), input_step=0.01)
    names = {v.label for v in system.antecedents} | {v.label for v in system.consequents}
    assert names == {"gender", "distance", "relationship", "lateral_spread"}
    assert len(list(system.rules)) == 12  # Table 3.1
    for bad in (0.0, float("inf"), "0.1", True):
        with pytest.raises(tp.InvalidInputError, match="input_step"):
            to_skfuzzy(tp.SocialFIS(), input_step=bad)
    with pytest.raises(tp.InvalidInputError, match="MamdaniFIS"):
        to_skfuzzy(tp.SocialModel())


def test_model_documents_cross_processes_bit_exactly():
    import pickle

    from torchprox.export import model_from_document, model_to_document

    m = tp.SocialModel.from_preset("thesis-truth", dtype=torch.float64)
    doc = pickle.loads(pickle.dumps(model_to_document(m)))
    back = model_from_document(doc)
    for (k, a), (_, b) in zip(m.state_dict().items(), back.state_dict().items(), strict=False):
        assert torch.equal(a, b), k
    with pytest.raises(tp.ModelFormatError, match="not a torchprox model"):
        model_from_document({"format": "other"}, source="x")
    with pytest.raises(tp.ModelFormatError, match="SocialFIS or SocialModel"):
        model_to_document(torch.nn.Linear(1, 1))


def test_written_files_get_the_usual_mode_not_mkstemps_0600(tmp_path):
    import os
    import stat

    mask = os.umask(0o022)
    try:
        path = tp.export_model(tp.SocialFIS(), tmp_path / "m.json")
    finally:
        os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


# ---- the model loader lets no malformed document through


def _doc(cls="SocialModel", dtype=torch.float32):
    from torchprox.export import model_to_document

    model = tp.SocialModel(dtype=dtype)
    return json.loads(json.dumps(model_to_document(model if cls == "SocialModel" else model.fis)))


def _refused(doc, match, tmp_path):
    path = tmp_path / "model.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(tp.ModelFormatError, match="model.json: " + match):
        tp.load_model(path)


def test_terms_as_a_list_is_a_format_error_not_an_attribute_error(tmp_path):
    doc = _doc()
    doc["spec"]["fis"]["inputs"][1]["terms"] = [{"type": "sigmoid", "center": 3.0, "slope": -35.0}]
    _refused(doc, r"spec.fis.inputs\[1\].terms: must be an object of term name -> parameters", tmp_path)


@pytest.mark.parametrize("sign", [5.0, 0, 0.0, 1.0, -0.5])
def test_sigmoid_sign_must_be_the_terms_fixed_direction(tmp_path, sign):
    doc = _doc()
    doc["state"]["fis.inputs.gender.M.sign"] = sign  # M falls: -1, and nothing else
    _refused(doc, r"state\['fis.inputs.gender.M.sign'\]: must be -1.0 \(M is a falling sigmoid", tmp_path)
    doc = _doc()
    doc["state"]["fis.inputs.distance.Far.sign"] = -1.0  # Far rises
    _refused(doc, r"state\['fis.inputs.distance.Far.sign'\]: must be 1.0 \(Far is a rising sigmoid", tmp_path)


def test_flipped_slope_in_spec_is_refused(tmp_path):
    doc = _doc()
    doc["spec"]["fis"]["inputs"][0]["terms"]["M"]["slope"] = 10.0
    doc["state"]["fis.inputs.gender.M.sign"] = 1.0
    _refused(doc, r"spec.fis.inputs\[0\].terms.M.slope: must be < 0 \(M is a falling sigmoid", tmp_path)
    with pytest.raises(tp.InvalidInputError, match="M' must be falling"):  # and the API agrees
        tp.SocialFIS(gender={"M": tp.SigmoidMF(0.5, 10.0), "Fe": tp.SigmoidMF(0.5, 10.0)})
    with pytest.raises(tp.InvalidInputError, match="must be a gaussian membership function"):
        tp.SocialFIS(relationship={k: tp.SigmoidMF(0.5, 10.0) for k in ("Fam", "Acq", "Str")})


def test_spec_and_state_must_describe_the_same_model(tmp_path):
    doc = _doc()
    doc["spec"]["fis"]["inputs"][2]["terms"]["Acq"]["mean"] = 0.3  # the state says 0.5
    _refused(doc, r"spec.fis.inputs\[2\].terms.Acq.mean: 0.3 disagrees with the value the state gives", tmp_path)
    doc = _doc()
    doc["spec"]["amplitude"] = 2.0
    _refused(doc, "spec.amplitude: 2.0 disagrees", tmp_path)
    doc = _doc()
    doc["state"]["parametrizations.f_f.original"] = 3.0  # f_f = 9 in the state, 0.8 in the spec
    _refused(doc, "spec.f_f: 0.7999999523162842 disagrees", tmp_path)
    doc = _doc()
    doc["state"]["fis.inputs.gender.M.center"] = 1e39  # beyond float32
    _refused(doc, r"state\['fis.inputs.gender.M.center'\]: 1e\+39 does not fit float32", tmp_path)
    doc = _doc()
    del doc["state"]["fis.outputs.PA.mean"]
    _refused(doc, r"state\['fis.outputs.PA.mean'\]: missing", tmp_path)
    doc = _doc()
    doc["state"]["fis.outputs.PA.mean"] = [1.0]
    _refused(doc, r"state\['fis.outputs.PA.mean'\]: must be a finite number, got a list", tmp_path)


def test_rules_and_ranges_must_be_the_ones_the_library_builds(tmp_path):
    doc = _doc()
    doc["spec"]["fis"]["rules"][5]["then"] = "NPA"
    _refused(doc, r"spec.fis.rules\[5\]: must be \{'if': \['M', 'Far', 'Str'\], 'then': 'PA'\} \(rule 6 of Table 3.1",
             tmp_path)
    doc = _doc()
    doc["spec"]["fis"]["rules"] = doc["spec"]["fis"]["rules"][:3]
    _refused(doc, "spec.fis.rules: a SocialFIS has the 12 rules of Table 3.1", tmp_path)
    doc = _doc()
    doc["spec"]["fis"]["inputs"][1]["range"] = [0.0, 20.0]
    _refused(doc, r"spec.fis.inputs\[1\].range: must be \[0.0, None\]", tmp_path)
    doc = _doc()
    doc["spec"]["fis"]["output"]["range"] = [0.0, 3.0]
    _refused(doc, r"spec.fis.output.range: must be \[0.0, 1.5\]", tmp_path)
    doc = _doc()
    doc["spec"]["fis"]["inputs"][0]["range"] = [False, True]  # true is not 1
    _refused(doc, r"spec.fis.inputs\[0\].range: must be \[0.0, 1.0\]", tmp_path)


@pytest.mark.parametrize("res, match", [(10**12, "must be an integer from 2 to 1,000,000"),
                                        (1000.0, "must be an integer"), (1, "must be an integer"),
                                        (True, "must be an integer")])
def test_resolution_is_an_int_within_the_limit(tmp_path, res, match):
    doc = _doc("SocialFIS", torch.float64)
    doc["spec"]["resolution"] = res
    _refused(doc, "spec.resolution: " + match, tmp_path)
    from torchprox.fis import MAX_RESOLUTION

    with pytest.raises(tp.InvalidInputError, match="1,000,000-sample limit"):
        tp.SocialFIS(resolution=MAX_RESOLUTION + 1)


@pytest.mark.parametrize("change, match", [
    (lambda d: d.update(extra=1), "unknown field 'extra'"),
    (lambda d: d.update(version=True), "unknown torchprox model version True"),
    (lambda d: d.update(dtype="float16"), "dtype: must be one of"),
    (lambda d: d.pop("state"), "state: missing"),
    (lambda d: d["spec"].update(sigma_f0="0.45"), "spec.sigma_f0: must be a finite number, got a string"),
    (lambda d: d["spec"].update(f_f=-1.0), "spec.f_f: must be >= 0.0"),
    (lambda d: d["spec"]["fis"].update(default=None), "spec.fis.default: must be a finite number, got null"),
    (lambda d: d["spec"]["fis"]["inputs"].reverse(), r"spec.fis.inputs\[0\].name: must be 'gender'"),
    (lambda d: d["spec"]["fis"]["inputs"][2]["terms"]["Fam"].update(sd=0.0),
     r"spec.fis.inputs\[2\].terms.Fam.sd: must be > 0.0001"),
    (lambda d: d["spec"]["fis"]["inputs"][0]["terms"]["M"].update(slope=10**400),
     r"spec.fis.inputs\[0\].terms.M.slope: must be a finite"),
    (lambda d: d["spec"]["fis"]["output"]["terms"].pop("SA"), r"spec.fis.output.terms: must name the terms"),
])
def test_malformed_fields_are_named(tmp_path, change, match):
    doc = _doc()
    change(doc)
    _refused(doc, match, tmp_path)


def test_both_classes_and_dtypes_still_load(tmp_path):
    for cls in ("SocialFIS", "SocialModel"):
        for dtype in (torch.float32, torch.float64):
            path = tmp_path / "ok.json"
            path.write_text(json.dumps(_doc(cls, dtype)))
            assert isinstance(tp.load_model(path), getattr(tp, cls))


def test_a_model_with_non_finite_parameters_is_not_exported(tmp_path):
    """Exporting it would write a file no loader reads back (JSON has no NaN): refuse, write nothing."""
    model = tp.SocialModel.from_preset("thesis-initial")
    with torch.no_grad():
        model.fis.inputs["relationship"]["Fam"].mean.fill_(float("nan"))
    for suffix in (".json", ".fll"):
        with pytest.raises(tp.InvalidInputError, match="non-finite parameters"):
            tp.export_model(model, tmp_path / f"m{suffix}")
    assert not list(tmp_path.iterdir())
