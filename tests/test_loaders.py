"""The file loaders refuse every malformed input with a TorchproxError naming the file: hypothesis
over mutated valid documents, for the model, scenario and participants loaders, plus the
participants file's targeted cases.

:func:`mutated_documents` is the reusable part: give it a valid document (plain JSON data, as the
library writes it) and it yields the bytes of broken variants of it.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import re
from collections.abc import Callable
from typing import Any

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import torchprox as tp
from torchprox.feedback.participants import PARTICIPANTS, Participant, load_participants, participants_document
from torchprox.scenarios import Scenario, builtin_scenario, load_scenario

# ------------------------------------------------------------------ the mutation strategy

#: Numbers a loader must treat with care: zero (both signs), signs, the float range's ends, an
#: integer no float holds (json reads ``1e400``-sized ints exactly), ints around 2**31/2**63.
SPECIAL_NUMBERS = (0, -0.0, 0.0, 1, -1, 2, -2, 0.5, -0.5, 5.0, 1e-6, -1e-6, 5e-324, 1e-300, 1e6, -1e6, 1e300,
                   -1e300, 1.7976931348623157e308, -1.7976931348623157e308, 2**31, -(2**31), 2**63, 10**20,
                   10**400, -(10**400))

#: Byte strings spliced into a document's text: non-standard JSON constants, numbers that overflow
#: to infinity or past Python's int-conversion limit, stray syntax, non-UTF-8 bytes.
TOKENS = (b"NaN", b"Infinity", b"-Infinity", b"1e999", b"-1e999", b"1" * 5000, b"null", b"true", b"[]", b"{}",
          b'""', b"{", b"}", b"[", b"]", b",", b":", b'"', b"\\", b"\x00", b"\xff", b"\xc3", b"\xed\xa0\x80")

_scalars = st.one_of(
    st.none(), st.booleans(), st.sampled_from(SPECIAL_NUMBERS), st.integers(),
    st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=12),
)
#: Any JSON value (no NaN/inf: those come in as text, :data:`TOKENS`), nested a few levels.
json_values = st.recursive(
    _scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=8,
)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (tuple of keys and indices) into a JSON value, the root ``()`` last."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, prefix + (i,))
    return out + [prefix]


def _get(node: Any, path: tuple) -> Any:
    for k in path:
        node = node[k]
    return node


def _mutate_tree(draw, doc: Any) -> Any:
    """One structural mutation of ``doc`` (a deep copy is changed and returned)."""
    doc = copy.deepcopy(doc)
    # uniformly over the tree: sampled_from would favour the first paths (the "format" field)
    path = draw(st.randoms(use_true_random=False)).choice(_paths(doc))
    node = _get(doc, path)
    ops = ["replace"]
    if path:
        ops.append("delete")
    if isinstance(node, (dict, list)):
        ops.append("insert")
    if isinstance(node, (int, float)) and not isinstance(node, bool):
        ops.append("scale")
    op = draw(st.sampled_from(ops))
    if op == "replace":
        new = draw(json_values)
    elif op == "scale":  # keep the number but flip its sign, zero it or blow it up
        factor = draw(st.sampled_from((-1, 0, 2, 0.5, 1e-9, 1e9, 1e300)))
        try:
            new = node * factor
        except OverflowError:  # an int too large for a float
            new = -node
    elif op == "insert" and isinstance(node, dict):
        # a new key (sometimes one the document uses elsewhere, to look plausible)
        keys = sorted({str(p[-1]) for p in _paths(doc) if p and isinstance(p[-1], str)})
        key = draw(st.sampled_from(keys) | st.text(max_size=8)) if keys else draw(st.text(max_size=8))
        new = dict(node)
        new[key] = draw(json_values)
    elif op == "insert":  # a list: a random value, or a copy of an element, at a random place
        new = list(node)
        value = draw(st.sampled_from(node)) if node and draw(st.booleans()) else draw(json_values)
        new.insert(draw(st.integers(0, len(node))), copy.deepcopy(value))
    else:  # delete
        parent = _get(doc, path[:-1])
        del parent[path[-1]]
        return doc
    if not path:
        return new
    _get(doc, path[:-1])[path[-1]] = new
    return doc


_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _mutate_bytes(draw, data: bytes) -> bytes:
    """One byte-level mutation: truncate, flip a byte, splice a token in, or swap a number for one."""
    op = draw(st.sampled_from(("truncate", "flip", "insert", "number")))
    if op == "truncate":
        return data[: draw(st.integers(0, max(0, len(data) - 1)))]
    if op == "flip":
        i = draw(st.integers(0, max(0, len(data) - 1)))
        return data[:i] + bytes([data[i] ^ draw(st.integers(1, 255))]) + data[i + 1:] if data else data
    token = draw(st.sampled_from(TOKENS))
    numbers = list(_NUMBER.finditer(data))
    if op == "number" and numbers:
        m = draw(st.sampled_from(numbers))
        return data[: m.start()] + token + data[m.end():]
    i = draw(st.integers(0, len(data)))
    return data[:i] + token + data[i:]


def mutated_documents(valid_doc: Any, *, max_mutations: int = 3) -> st.SearchStrategy[bytes]:
    """A hypothesis strategy of the UTF-8 JSON bytes of broken variants of ``valid_doc``.

    ``valid_doc`` is plain JSON data (dicts, lists, str, finite numbers, bools, None), typically a
    document the library itself wrote, read back with ``json.loads``. Each example applies 1 to
    ``max_mutations`` structural mutations (at a random place in the tree: delete a key or list
    element; replace a value by any JSON value, including huge, negative and zero numbers,
    strings, lists and nested objects; insert a key or element; flip a number's sign, zero it or
    scale it by up to 1e300), then serialises, and may then apply byte-level mutations (truncate
    the bytes, flip a byte, splice in ``NaN``/``Infinity``/``1e999``, a 5000-digit integer, stray
    syntax or non-UTF-8 bytes, or put such a token in place of a number). Some examples are
    byte-level only; a few leave the document valid.

    Use: ``@given(data=mutated_documents(doc))``, write ``data`` to a file and assert that the
    loader either succeeds or raises a :class:`torchprox.TorchproxError` naming the file.
    """
    if max_mutations < 1:
        raise ValueError(f"max_mutations must be >= 1, got {max_mutations}")
    text = json.dumps(valid_doc, allow_nan=False).encode("utf-8")  # refuses a document that is not JSON

    @st.composite
    def strategy(draw) -> bytes:
        mode = draw(st.sampled_from(("tree", "tree", "tree", "both", "bytes")))
        if mode == "bytes":
            data = text
        else:
            doc = valid_doc
            for _ in range(draw(st.integers(1, max_mutations))):
                doc = _mutate_tree(draw, doc)
            data = json.dumps(doc).encode("utf-8")
        if mode != "tree":
            for _ in range(draw(st.integers(1, 2))):
                data = _mutate_bytes(draw, data)
        return data

    return strategy()


# ------------------------------------------------------------------ the loaders under test


def _model_doc() -> dict:
    model = tp.SocialModel.from_preset("thesis-truth", sigma_f0=0.4, f_f=0.9, amplitude=1.5)
    with torch.no_grad():  # a learned-looking model, every raw parameter off its preset
        for p in model.parameters():
            p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(0), dtype=p.dtype) * 0.01)
    from torchprox.export import model_to_document

    return json.loads(json.dumps(model_to_document(model)))


def _scenario_doc() -> dict:
    s = dataclasses.replace(builtin_scenario("demo"), obstacles=(((4.0, 0.0), (4.2, 3.0)),), yaw=0.3)
    return json.loads(json.dumps(s.to_dict()))


def _participants_doc() -> dict:
    return json.loads(json.dumps(participants_document(PARTICIPANTS)))


#: name -> (valid document, loader, file name, type of a successful result)
LOADERS: dict[str, tuple[Any, Callable[[Any], Any], str, type]] = {
    "model": (_model_doc(), tp.load_model, "fuzz-model.json", (tp.SocialModel, tp.SocialFIS)),
    "scenario": (_scenario_doc(), load_scenario, "fuzz-scenario.json", Scenario),
    "participants": (_participants_doc(), load_participants, "fuzz-participants.json", tuple),
}


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _load_or_refuse(loader: str, data: bytes, directory) -> None:
    """Loading ``data`` either succeeds or raises a TorchproxError whose message names the file;
    anything else (AttributeError, KeyError, TypeError, OverflowError, ...) fails the test."""
    _, load, name, result_type = LOADERS[loader]
    path = directory / name
    path.write_bytes(data)
    try:
        out = load(path)
    except tp.TorchproxError as exc:
        assert name in str(exc), f"the message does not name the file: {exc}"
        assert len(str(exc)) < 2000, f"an unbounded message ({len(str(exc))} characters)"
    else:
        assert isinstance(out, result_type)


_FUZZ = {"deadline": None, "database": None,
         "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]}


@pytest.mark.parametrize("loader", list(LOADERS))
@settings(max_examples=500, **_FUZZ)
@given(data=st.data())
def test_loaders_refuse_mutated_documents(fuzz_dir, loader, data):
    _load_or_refuse(loader, data.draw(mutated_documents(LOADERS[loader][0]), label="bytes"), fuzz_dir)


@pytest.mark.slow
@pytest.mark.parametrize("loader", list(LOADERS))
@settings(max_examples=20_000, **_FUZZ)
@given(data=st.data())
def test_loaders_refuse_mutated_documents_long(fuzz_dir, loader, data):
    _load_or_refuse(loader, data.draw(mutated_documents(LOADERS[loader][0]), label="bytes"), fuzz_dir)


def test_the_valid_documents_load(fuzz_dir):
    """The starting points are valid: the fuzz tests start from documents that load."""
    for loader, (doc, load, name, result_type) in LOADERS.items():
        path = fuzz_dir / name
        path.write_text(json.dumps(doc))
        assert isinstance(load(path), result_type), loader


def test_mutated_documents_strategy_mutates():
    """The strategy yields bytes, most of them different from the valid document."""
    doc = {"a": [1, 2.5, {"b": None}], "c": "text"}
    seen = []

    @settings(max_examples=60, deadline=None, database=None)
    @given(mutated_documents(doc))
    def collect(data):
        assert isinstance(data, bytes)
        seen.append(data)

    collect()
    assert sum(d != json.dumps(doc).encode() for d in seen) > len(seen) // 2
    with pytest.raises(ValueError):
        mutated_documents({"x": float("nan")})


# ------------------------------------------------------------------ participants: targeted cases


def _write(tmp_path, doc, name="people.json"):
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


@pytest.mark.parametrize("change, match", [
    (lambda d: d["participants"][1].update(B_p=-1.0), r"participants\[1\]: B_p: must be > 0"),
    (lambda d: d["participants"][0].update(gender="1"), r"participants\[0\]: gender: must be a finite number"),
    (lambda d: d["participants"][0].update(gender=True), r"participants\[0\]: gender: must be a finite number"),
    (lambda d: d["participants"][0].update(relationship=1.5), r"participants\[0\]: relationship: must lie in"),
    (lambda d: d["participants"][2].update(B_i=1.0), r"participants\[2\]: B_i: must be greater than B_p"),
    (lambda d: d["participants"][0].update(B_i=10**400), r"participants\[0\]: B_i: must be a finite number"),
    (lambda d: d["participants"][0].update(name="a" * 65), r"participants\[0\]: name: .*at most 64"),
    (lambda d: d["participants"][0].update(name="pérson"), r"participants\[0\]: name: .*ASCII"),
    (lambda d: d["participants"][0].update(name=7), r"participants\[0\]: name: must be"),
    (lambda d: d["participants"].append([1]), r"participants\[5\]: a participant must be a JSON object"),
    (lambda d: d.update(extra=1), r"expected \{\"participants\": \[ ... \]\} and no other key"),
    (lambda d: d.update(participants=[]), r"participants: must be a list of 1 to 1,000"),
    (lambda d: d.update(participants=[d["participants"][0]] * 1001), r"participants: must be a list of 1 to 1,000"),
])
def test_participants_file_names_file_and_field(tmp_path, change, match):
    doc = participants_document(PARTICIPANTS)
    change(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(tp.FileFormatError, match="people.json: " + match):
        load_participants(path)


def test_participants_file_refuses_non_standard_json(tmp_path):
    text = json.dumps(participants_document(PARTICIPANTS))
    for token in ("NaN", "Infinity", "-Infinity"):
        path = _write(tmp_path, text.replace('"B_p": 1.5', f'"B_p": {token}'))
        with pytest.raises(tp.FileFormatError, match=f"people.json: non-standard JSON constant {token}"):
            load_participants(path)
    path = _write(tmp_path, text.replace('"B_p": 1.5', '"B_p": 1e999'))  # json reads it as inf
    with pytest.raises(tp.FileFormatError, match=r"participants\[0\]: B_p: must be a finite number, got inf"):
        load_participants(path)
    with pytest.raises(tp.FileFormatError, match="people.json: participants file does not exist"):
        load_participants(tmp_path / "nowhere" / "people.json")
    with pytest.raises(tp.FileFormatError, match="participants file"):
        load_participants("bad\0name.json")


def test_participant_from_dict_names_the_source():
    good = PARTICIPANTS[0].to_dict()
    assert Participant.from_dict(good) == PARTICIPANTS[0]
    with pytest.raises(tp.FileFormatError, match=r"p.json: participants\[3\]: B_p: must be a finite number"):
        Participant.from_dict({**good, "B_p": None}, source="p.json: participants[3]")
