"""The reward cache of torchprox.feedback.tuning: a strict loader that refuses
any malformed file whole, naming the file and the field, and a fingerprint over every input the
reward depends on. The records here are built by hand: nothing is planned."""

from __future__ import annotations

import functools
import json
import math
import re

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import torchprox as tp
from torchprox import costmap, metrics
from torchprox.feedback.tuning import _CACHE_VERSION, FeedbackReward, RewardRecord, means_of, parse_reward_cache
from torchprox.planning import grid_planner, tasks, trrt
from torchprox.robot import Footprint, RobotModel
from torchprox.scenarios import visit_group

SCENARIO = visit_group(2, "inward")
STATES = (0, 17, 162, 665, 1330)


def _records() -> dict[int, RewardRecord]:
    """Five records as evaluate_model makes them; 1330 is a failed plan (UD, dL = inf, R = 0)."""
    out = {}
    for i, s in enumerate(STATES):
        m = tuple(float(v) for v in means_of(s))
        if s == 1330:
            out[s] = RewardRecord(m, 0.0, 0.5, math.inf, math.inf, 3e-4, False)
        else:
            out[s] = RewardRecord(m, 10.0 * i + 0.25, 1.5, 0.01 * i, -0.02 + 0.01 * i, 1e-4 * i, True)
    return out


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """(FeedbackReward without a cache, path, bytes) of a valid five-record cache written by save()."""
    d = tmp_path_factory.mktemp("cache")
    fr = FeedbackReward(SCENARIO, cache_dir=d)
    fr._records.update(_records())
    path = fr.save()
    return fr, path, path.read_bytes()


def _write(fr: FeedbackReward, doc) -> None:
    fr.cache_path.write_text(doc if isinstance(doc, str) else json.dumps(doc), encoding="utf-8")


@pytest.fixture
def problem(tmp_path, cache):
    """(a fresh cache folder's FeedbackReward, the valid document as Python data)."""
    return FeedbackReward(SCENARIO, cache_dir=tmp_path), json.loads(cache[2])


def _refused(fr: FeedbackReward, match: str) -> str:
    with pytest.raises(tp.FileFormatError, match=match) as info:
        FeedbackReward(SCENARIO, cache_dir=fr.cache_dir)
    msg = str(info.value)
    assert str(fr.cache_path) in msg and "delete the file" in msg, msg
    return msg


# ---------------------------------------------------------------------------------- round trip
def test_save_and_load_round_trip_including_a_failed_plan(cache):
    fr, path, data = cache
    doc = json.loads(data)
    assert doc["version"] == _CACHE_VERSION == 2 and doc["fingerprint"] == fr.fingerprint
    assert doc["records"]["1330"]["unacceptable_degree"] is None and doc["records"]["1330"]["dl"] is None
    again = FeedbackReward(SCENARIO, cache_dir=path.parent)
    assert again._records == _records()
    assert parse_reward_cache(data, path, fr.fingerprint) == _records()


# ------------------------------------------------------------- the cases the issue names
def test_a_json_list_at_top_level_is_refused(problem):
    fr, doc = problem
    _write(fr, [doc])
    assert "top level: must be a JSON object" in _refused(fr, r"top level")


def test_records_as_a_list_is_refused(problem):
    fr, doc = problem
    doc["records"] = list(doc["records"].values())
    _write(fr, doc)
    _refused(fr, r"records: must be an object \{state: record\}, got list")


def test_a_null_reward_is_refused_not_loaded_as_inf(problem):
    fr, doc = problem
    doc["records"]["162"]["reward"] = None
    _write(fr, doc)
    _refused(fr, r"records\['162'\]\.reward: must be a finite number >= 0, got None")


def test_a_string_reward_is_refused(problem):
    fr, doc = problem
    doc["records"]["17"]["reward"] = "abc"
    _write(fr, doc)
    _refused(fr, r"records\['17'\]\.reward: must be a finite number >= 0, got 'abc'")


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["records"].__setitem__("1331", d["records"].pop("1330")), r"records\['1331'\]: the key"),
    (lambda d: d["records"].__setitem__("017", d["records"].pop("17")), r"records\['017'\]: the key"),
    (lambda d: d["records"].__setitem__("x", d["records"].pop("17")), r"records\['x'\]: the key"),
    (lambda d: d["records"].__setitem__("163", d["records"].pop("162")), r"records\['163'\]\.means: must be state 163"),
    (lambda d: d["records"]["17"].__setitem__("means", [0.0, 0.1]), r"records\['17'\]\.means: must be three"),
    (lambda d: d["records"]["17"].__setitem__("means", [0.0, 0.1, "0.6"]), r"records\['17'\]\.means"),
    (lambda d: d["records"]["17"]["means"].__setitem__(0, True), r"records\['17'\]\.means"),
    (lambda d: d["records"]["17"].__setitem__("interaction_degree", -1.0), r"\.interaction_degree: must be a finite"),
    (lambda d: d["records"]["17"].__setitem__("social_map_error", 10**400), r"\.social_map_error: must be a finite"),
    (lambda d: d["records"]["17"].__setitem__("unacceptable_degree", None), r"\.unacceptable_degree: is null"),
    (lambda d: d["records"]["17"].__setitem__("dl", [1]), r"records\['17'\]\.dl: must be a finite number or null"),
    (lambda d: d["records"]["17"].__setitem__("success", 1), r"records\['17'\]\.success: must be true or false"),
    (lambda d: d["records"]["1330"].__setitem__("reward", 3.0), r"records\['1330'\]\.reward: must be 0 for a failed"),
    (lambda d: d["records"]["1330"].__setitem__("dl", 1.0), r"records\['1330'\]: a failed plan"),
    (lambda d: d["records"]["17"].pop("dl"), r"records\['17'\]\.dl: missing"),
    (lambda d: d["records"]["17"].__setitem__("extra", 1), r"records\['17'\]\.'extra': unknown field"),
    (lambda d: d["records"].__setitem__("18", 5), r"records\['18'\]: must be an object \(a record\), got int"),
    (lambda d: d.__setitem__("version", 1), r"version: must be 2"),
    (lambda d: d.__setitem__("version", True), r"version: must be 2"),
    (lambda d: d.__setitem__("format", "x"), r"format: must be 'torchprox.reward-cache'"),
    (lambda d: d.__setitem__("fingerprint", "0" * 16), r"fingerprint: must be .*\(not a reward cache of this problem"),
    (lambda d: d.pop("records"), r"records: must be an object \{state: record\}, got nothing"),
    (lambda d: d.__setitem__("config", []), r"config: must be an object"),
    (lambda d: d.__setitem__("more", {}), r"'more': unknown field"),
])
def test_each_malformed_field_is_named(problem, edit, match):
    fr, doc = problem
    edit(doc)
    _write(fr, doc)
    _refused(fr, match)


@pytest.mark.parametrize("text, match", [
    (lambda t: t[: len(t) // 2], r"not a complete JSON document"),
    (lambda t: t.replace('"reward": 0.25', '"reward": NaN', 1), r"NaN"),
    (lambda t: t.replace('"reward": 0.25', '"reward": Infinity', 1), r"Infinity"),
    (lambda t: "", r"not a complete JSON document"),
])
def test_unreadable_text_is_refused(problem, cache, text, match):
    fr, _ = problem
    _write(fr, text(cache[2].decode()))
    _refused(fr, match)


def test_not_utf8_is_refused(problem, cache):
    fr, _ = problem
    fr.cache_path.write_bytes(b"\xff" + cache[2])
    _refused(fr, r"not UTF-8")


def test_nothing_is_half_loaded_and_a_bad_file_is_not_overwritten(problem):
    fr, doc = problem
    fr._records[5] = rec = RewardRecord(tuple(float(v) for v in means_of(5)), 1.0, 1.0, 0.0, 0.0, 0.0, True)
    doc["records"]["1330"]["success"] = "no"  # the last record is bad; the four before it are fine
    _write(fr, doc)
    bad = fr.cache_path.read_bytes()
    with pytest.raises(tp.FileFormatError, match=r"records\['1330'\]\.success"):
        fr._load()
    assert fr._records == {5: rec}
    with pytest.raises(tp.FileFormatError, match=r"records\['1330'\]\.success"):
        fr.save()
    assert fr.cache_path.read_bytes() == bad and fr._records == {5: rec}


def test_a_version_1_cache_is_simply_not_found(tmp_path, cache):
    """The fingerprint changed with the version: an old file has another name and is ignored."""
    old = json.loads(cache[2])
    old["version"] = 1
    (tmp_path / "reward-c8e66c3a6af086a4.json").write_text(json.dumps(old))
    fr = FeedbackReward(SCENARIO, cache_dir=tmp_path)
    assert len(fr) == 0 and not fr.cache_path.exists()


# ---------------------------------------------------------------------------------- fingerprint
def _fingerprint(**kwargs) -> str:
    return FeedbackReward(SCENARIO, **kwargs).fingerprint


def _shifted_head(orig):
    def head_floor_position(self, pose):
        return orig(self, pose) + 0.01
    return head_floor_position


CHANGES = {
    # the robot: its URDF text (a comment only: nothing else changes), footprint, head
    "urdf": lambda mp: mp.setattr("torchprox.robot.read_urdf",
                                  lambda urdf=None, _r=tp.robot.read_urdf: _r(urdf).replace("<!--", "<!-- edited", 1)),
    "footprint": lambda mp: mp.setattr(RobotModel, "footprint",
                                       lambda self: Footprint(-0.2125, 0.3, -0.24, 0.24, 1.21)),
    "head floor point": lambda mp: mp.setattr(RobotModel, "head_floor_position",
                                              _shifted_head(RobotModel.head_floor_position)),
    # approach poses
    "approach radius": lambda mp: mp.setattr(tasks, "APPROACH_RADIUS", 2.4),
    "front cone": lambda mp: mp.setattr(tasks, "FRONT_CONE", math.radians(60.0)),
    "fallback threshold": lambda mp: mp.setattr(tasks, "PRIVATE_THRESHOLD", math.exp(-2.5)),
    # ID / UD
    "private threshold": lambda mp: mp.setitem(metrics.evaluate_path.__kwdefaults__, "private_threshold", 0.2),
    "interaction threshold": lambda mp: mp.setitem(metrics.evaluate_path.__kwdefaults__,
                                                   "interaction_threshold", 0.02),
    "UD step": lambda mp: mp.setitem(metrics.evaluate_path.__kwdefaults__, "step", 0.02),
    # the grid planner
    "connectivity": lambda mp: mp.setitem(grid_planner.plan_grid.__kwdefaults__, "connectivity", 8),
    "move set": lambda mp: mp.setitem(grid_planner.CONNECTIVITIES, 16, grid_planner.CONNECTIVITIES[8]),
    # the maps
    "cost cutoff": lambda mp: mp.setitem(costmap.social_cost_map.__kwdefaults__, "cutoff", 0.01),
    "compiled maps": lambda mp: mp.setitem(costmap.social_cost_map.__kwdefaults__, "compiled", True),
    "lethal cost": lambda mp: mp.setitem(costmap.merge_static.__kwdefaults__, "lethal", 1e9),
}


@pytest.mark.parametrize("name", sorted(CHANGES))
def test_changing_any_input_changes_the_fingerprint(monkeypatch, name):
    before = _fingerprint()
    with monkeypatch.context() as mp:
        CHANGES[name](mp)
        after = _fingerprint()
    assert after != before, name
    assert _fingerprint() == before  # and back


@pytest.mark.parametrize("kwargs", [
    {"planner": "trrt"}, {"seed": 1}, {"k1": 2.0}, {"k2": 2.0}, {"k3": 2.0}, {"eps": 1e-2}, {"cost_weight": 2.0},
    {"truth": tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)},
    {"base": tp.SocialModel.from_preset("thesis-initial", f_f=0.5, dtype=torch.float64)},  # not only the means
    {"scenario": visit_group(3, "inward")},
])
def test_changing_any_argument_changes_the_fingerprint(kwargs):
    kwargs = dict(kwargs)
    scenario = kwargs.pop("scenario", SCENARIO)
    assert FeedbackReward(scenario, **kwargs).fingerprint != _fingerprint()


def test_trrt_settings_are_in_the_fingerprint(monkeypatch):
    before = _fingerprint(planner="trrt")
    monkeypatch.setattr(trrt, "MAX_HALF_WIDTH", 3)
    assert _fingerprint(planner="trrt") != before
    assert FeedbackReward(SCENARIO, planner="trrt").config()["trrt"]["config"]["cost_weight"] == 4.0


def test_the_base_means_are_not_in_the_fingerprint():
    from torchprox.feedback.tuning import set_relationship_means

    base = tp.SocialModel.from_preset("thesis-initial", dtype=torch.float64)
    moved = set_relationship_means(base, (0.2, 0.2, 0.2))
    assert _fingerprint(base=moved) == _fingerprint(base=base) == _fingerprint()


def test_config_is_standard_json_and_names_each_input():
    fr = FeedbackReward(SCENARIO)
    cfg = fr.config()
    json.dumps(cfg, allow_nan=False)
    assert re.fullmatch(r"[0-9a-f]{64}", cfg["robot"]["urdf_sha256"])
    assert cfg["robot"]["footprint"] == {"x_min": -0.2125, "x_max": 0.2125, "y_min": -0.24, "y_max": 0.24,
                                         "height": pytest.approx(1.21)}
    assert cfg["approach"] == {"radius": 2.5, "front_cone": math.radians(75.0), "fallback_threshold": math.exp(-2)}
    assert cfg["grid"]["connectivity"] == 16 and len(cfg["grid"]["moves"]) == 16
    assert cfg["metrics"] == {"private_threshold": math.exp(-2), "interaction_threshold": math.exp(-4.5),
                              "step": 0.01}
    assert cfg["maps"] == {"cutoff": None, "compiled": False, "lethal": "inf"}


def test_the_planner_gets_the_hashed_robot_and_settings(monkeypatch):
    """The robot and T-RRT settings in config() are the ones plan_scenario_legs is given."""
    seen = {}

    class Stop(Exception):
        pass

    def spy(*args, **kwargs):
        seen.update(kwargs)
        raise Stop

    monkeypatch.setattr(tasks, "plan_scenario_legs", spy)
    fr = FeedbackReward(SCENARIO, planner="trrt", cost_weight=2.0)
    with pytest.raises(Stop):
        fr(0)
    assert seen["robot"] is fr.robot and seen["config"] == fr._trrt_config()
    assert seen["config"].cost_weight == 2.0 and seen["cost_weight"] == 2.0
    # L_opt is planned once, with the same robot and weight, and handed to every state's plan
    assert seen["true_optimal_length_m"] == fr.true_optimal_length() == tasks.true_optimal_length(
        SCENARIO, fr.truth, robot=fr.robot, cost_weight=2.0)


# ---------------------------------------------------------------------- fuzzing the loader
_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.just(10**400) | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=6),
    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=4), c, max_size=3), max_leaves=5)


def _paths(doc, prefix=()):
    """Every (container path, key) in ``doc``."""
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        yield prefix + (k,)
        yield from _paths(v, prefix + (k,))


@functools.cache
def _valid_paths(valid: bytes) -> tuple[list, list]:
    """The paths of ``valid``'s document outside ``config`` and inside it."""
    doc = json.loads(valid)
    return (list(_paths({k: v for k, v in doc.items() if k != "config"})),
            [("config",) + p for p in _paths(doc["config"])])


@st.composite
def mutated(draw, valid: bytes) -> bytes:
    """The valid cache document with one to three mutations: a key deleted, a value replaced by
    any JSON value, NaN/Infinity written in, a list at the top level or for ``records``; then,
    maybe, its bytes truncated, flipped or added to. Nine mutations in ten are outside ``config``
    (which the loader only needs to be an object)."""
    doc = json.loads(valid)
    paths, config_paths = _valid_paths(valid)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["delete", "replace", "replace", "top list", "records list", "none"]))
        path = draw(st.sampled_from(paths) if draw(st.integers(0, 9)) else st.sampled_from(config_paths))
        parent = doc
        try:
            for k in path[:-1]:
                parent = parent[k]
            parent[path[-1]]
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed it
        if op == "delete":
            del parent[path[-1]]
        elif op == "replace":
            parent[path[-1]] = draw(_JSON)
        elif op == "top list":
            doc = draw(st.sampled_from([[doc], list(doc.values()) if isinstance(doc, dict) else doc, []]))
            break
        elif op == "records list" and isinstance(doc, dict) and isinstance(doc.get("records"), dict):
            doc["records"] = list(doc["records"].values())
    text = json.dumps(doc)
    numbers = [m.span() for m in re.finditer(r"-?\d+(\.\d+)?([eE][-+]?\d+)?", text)]
    if numbers and draw(st.integers(0, 4)) == 0:
        a, b = draw(st.sampled_from(numbers))
        text = text[:a] + draw(st.sampled_from(["NaN", "Infinity", "-Infinity", "1e999"])) + text[b:]
    data = text.encode()
    byte_op = draw(st.sampled_from(["none", "none", "truncate", "flip", "insert"]))
    if byte_op == "truncate":
        data = data[: draw(st.integers(0, len(data)))]
    elif byte_op == "flip" and data:
        i = draw(st.integers(0, len(data) - 1))
        data = data[:i] + bytes([data[i] ^ draw(st.integers(1, 255))]) + data[i + 1:]
    elif byte_op == "insert":
        i = draw(st.integers(0, len(data)))
        data = data[:i] + draw(st.binary(min_size=1, max_size=4)) + data[i:]
    return data


def _check_loader(cache, data: bytes) -> None:
    fr, path, _ = cache
    try:
        records = parse_reward_cache(data, path, fr.fingerprint)
    except tp.TorchproxError as exc:
        assert isinstance(exc, tp.FileFormatError)
        assert str(path) in str(exc) and "delete the file" in str(exc), str(exc)
        return
    for s, rec in records.items():  # what loads is a whole, well-formed record
        assert isinstance(rec, RewardRecord) and 0 <= s < 1331
        assert list(rec.means) == means_of(s).tolist() or max(
            abs(a - b) for a, b in zip(rec.means, means_of(s), strict=True)) < 1e-9
        assert all(isinstance(v, float) for v in (rec.reward, rec.interaction_degree, rec.unacceptable_degree,
                                                  rec.dl, rec.social_map_error))
        assert math.isfinite(rec.reward) and math.isfinite(rec.interaction_degree)
        assert math.isfinite(rec.social_map_error) and isinstance(rec.success, bool)


_FUZZ = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large]}


@settings(max_examples=500, **_FUZZ)
@given(data=st.data())
def test_fuzzed_cache_files_load_or_raise_a_file_format_error(cache, data):
    _check_loader(cache, data.draw(mutated(cache[2])))


@pytest.mark.slow
@settings(max_examples=20_000, **_FUZZ)
@given(data=st.data())
def test_fuzzed_cache_files_load_or_raise_a_file_format_error_slow(cache, data):
    _check_loader(cache, data.draw(mutated(cache[2])))


@settings(max_examples=10, **_FUZZ)
@given(data=st.data())
def test_fuzzed_cache_files_through_feedback_reward(tmp_path_factory, cache, data):
    """The same, through the constructor that reads the file (a few cases: it builds models)."""
    d = tmp_path_factory.mktemp("fuzz")
    fr = FeedbackReward(SCENARIO, cache_dir=d)
    fr.cache_path.write_bytes(data.draw(mutated(cache[2])))
    try:
        FeedbackReward(SCENARIO, cache_dir=d)
    except tp.TorchproxError as exc:
        assert isinstance(exc, tp.FileFormatError) and str(fr.cache_path) in str(exc)
