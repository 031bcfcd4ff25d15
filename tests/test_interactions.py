"""Feedback logs (torchprox.feedback.log, docs/feedback_log.md): the row and log checks, the exact
round trip through a CSV file, the atomic write, and the strict all-or-nothing reader (every
refusal names the file, the row as a spreadsheet numbers it and the field), fuzzed with hypothesis."""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import pathlib
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchprox.errors import FileFormatError, InvalidInputError
from torchprox.feedback import log as ti
from torchprox.feedback.log import (
    ANSWERS,
    COLUMNS,
    LOG_VERSION,
    MAX_LOG_BYTES,
    Interaction,
    InteractionLog,
    parse_interactions,
    read_interactions,
    write_interactions,
)

DOCS = Path(__file__).resolve().parent.parent / "docs" / "feedback_log.md"
HEADER = ",".join(COLUMNS)


def row(**changes) -> Interaction:
    """A valid interaction (the person at (6, 4) m, the head 1.5 m away), with ``changes``."""
    values: dict[str, Any] = {
        "episode": 0, "person": "p1", "x": 6.0, "y": 4.0, "vx": 0.1, "vy": -0.2, "heading": -2.25, "gender": 1.0,
        "relationship": 0.6, "stop_x": 4.54, "stop_y": 4.0, "stop_yaw": 0.0, "head_x": 4.5, "head_y": 4.0,
        "answer": "comfortable", "reward": None, "robot_state": None}
    values.update(changes)
    return Interaction(**values)


def sample_log() -> InteractionLog:
    """Three episodes, four rows: floats that need all 17 digits, a person id with a comma and a
    quote, a non-ASCII id, a reward and state in episode 0, both empty in episodes 1 and 2."""
    return InteractionLog([
        row(episode=0, person="p1", x=0.1 + 0.2, heading=1 / 3, answer="too_far", reward=0.30000000000000004,
            robot_state=65),
        row(episode=0, person='Smith, "Ann"', x=-0.0, y=1e-300, vx=9.999999999999998, gender=0.0, stop_x=2.54,
            stop_y=0.0, head_x=2.5, head_y=-1e-16, answer="too_close", reward=0.30000000000000004, robot_state=65),
        row(episode=1, person="p1", stop_yaw=-7.5, answer="comfortable"),
        row(episode=4, person="José", relationship=1.0, answer="comfortable"),
    ])


def csv_rows(text: str) -> list[list[str]]:
    return list(csv.reader(io.StringIO(text, newline="")))


def to_text(rows: list[list[str]]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    return buf.getvalue()


def with_cell(text: str, row_number: int, column: str, value: str) -> str:
    """``text`` with the cell of spreadsheet row ``row_number`` (the header is row 1) in ``column`` set."""
    rows = csv_rows(text)
    rows[row_number - 1][COLUMNS.index(column)] = value
    return to_text(rows)


def refusal(text: str | bytes, source: str = "runs/x/feedback.csv") -> str:
    with pytest.raises(FileFormatError) as info:
        parse_interactions(text, source)
    assert type(info.value) is FileFormatError
    message = str(info.value)
    assert message.startswith(source + ": "), message
    return message


# ------------------------------------------------------------------ Interaction


def test_interaction_stores_plain_types_and_observed():
    r = row(episode=np.int64(3), x=np.float32(0.5), y=2, gender=np.float64(0.25), robot_state=np.uint16(7),
            reward=1, answer=np.str_("too_far"))
    assert type(r.episode) is int and r.episode == 3
    assert type(r.robot_state) is int and r.robot_state == 7
    assert type(r.x) is float and r.x == 0.5 and type(r.y) is float and r.y == 2.0
    assert type(r.reward) is float and r.reward == 1.0
    assert type(r.answer) is str and r.answer == "too_far" and r.answer_code == 2
    assert r.observed() == (0.5, 2.0, 0.1, -0.2, -2.25, 0.25, 0.6)
    assert [row(answer=a).answer_code for a in ANSWERS] == [0, 1, 2]
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.x = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(("field", "value"), [
    ("episode", -1), ("episode", 1.0), ("episode", True), ("episode", "0"), ("episode", None),
    ("person", ""), ("person", " p"), ("person", "p\t"), ("person", "a\nb"), ("person", "a\x00b"),
    ("person", "x" * 65), ("person", 7), ("person", "a\u2028b"),
    ("x", math.nan), ("y", math.inf), ("vx", -math.inf), ("vy", "1.0"), ("heading", True), ("heading", None),
    ("x", 10**400),
    ("gender", 1.5), ("gender", -0.01), ("relationship", 1.0000001), ("relationship", np.nan),
    ("stop_x", math.nan), ("stop_y", math.inf), ("stop_yaw", math.nan), ("head_x", math.inf), ("head_y", "4"),
    ("answer", "close"), ("answer", "too close"), ("answer", 0), ("answer", None),
    ("reward", -1e-9), ("reward", math.inf), ("reward", math.nan), ("reward", True), ("reward", "0.5"),
    ("robot_state", 1331), ("robot_state", -1), ("robot_state", 5.0), ("robot_state", False),
])
def test_interaction_refuses_a_bad_field(field, value):
    with pytest.raises(InvalidInputError) as info:
        row(**{field: value})
    assert type(info.value) is InvalidInputError
    message = str(info.value)
    assert message.startswith(f"Interaction.{field} must be "), message
    assert message.endswith(repr(value)) if len(repr(value)) < 40 else "got " in message


def test_interaction_accepts_the_edges():
    assert row(person="x" * 64, gender=0, relationship=1, reward=0.0, robot_state=0).robot_state == 0
    assert row(robot_state=1330, heading=1000.0, stop_yaw=-1000.0, vx=10.0, vy=-10.0).robot_state == 1330
    assert row(x=6.0, head_x=6.0 - 20.0, stop_x=6.0 - 20.0).head_x == -14.0  # exactly the farthest head point
    assert row(person="a b,c\"d é").person == "a b,c\"d é"
    assert row(head_x=6.0 + 1e-6, head_y=4.0).head_x == 6.0 + 1e-6  # exactly the smallest distance


@pytest.mark.parametrize(("hx", "hy"), [(6.0, 4.0), (6.0 + 5e-7, 4.0), (6.0, 4.0 - 9e-7)])
def test_interaction_refuses_a_head_on_the_person(hx, hy):
    with pytest.raises(InvalidInputError, match=r"Interaction\.head_x, head_y: .*at least 1e-06 m"):
        row(head_x=hx, head_y=hy)


@pytest.mark.parametrize(("changes", "field", "words"), [
    ({"x": 1e200}, "x", "expected a number in [-1000, 1000] (m), got '1e+200'"),
    ({"stop_y": -1e308}, "stop_y", "expected a number in [-1000, 1000] (m)"),
    ({"vx": 55.0}, "vx", "expected a number in [-10, 10] (m/s)"),
    ({"heading": 1e300}, "heading", "expected a number in [-1000, 1000] (rad)"),
    ({"head_x": 6.0 + 1e6}, "head_x", "expected a number in [-1000, 1000] (m)"),
    ({"head_x": 6.0 + 25.0, "stop_x": 6.0 + 25.0}, "head_x", "at most 20 m from the person's (x, y)"),
    ({"head_x": 4.5, "stop_x": 1.0}, "head_x", "at most 2 m from the robot's base"),
])
def test_read_refuses_numbers_no_room_holds(changes, field, words):
    """Finite but absurd: a coordinate past 1 km, a sprint's speed exceeded, a head point far from the
    person or from the robot's base. Refused by file, row and field, before any fit."""
    good = InteractionLog([row(), row(episode=1)]).to_csv()
    rows = csv_rows(good)
    for k, v in changes.items():
        rows[2][COLUMNS.index(k)] = repr(v)
    message = refusal(to_text(rows))
    assert message.startswith(f"runs/x/feedback.csv: row 3, field {field!r}: "), message
    assert words in message, message


# ------------------------------------------------------------------ InteractionLog


def test_log_access_and_tensors():
    log = sample_log()
    assert len(log) == 4 and list(log)[2] == log[2] and log[-1].person == "José"
    assert isinstance(log[1:3], InteractionLog) and list(log[1:3]) == list(log)[1:3]
    assert [[r.person for r in e] for e in log.episodes()] == [["p1", 'Smith, "Ann"'], ["p1"], ["José"]]
    assert (log.count("too_far"), log.count("too_close"), log.count("comfortable")) == (1, 1, 2)
    with pytest.raises(InvalidInputError, match="answer must be one of"):
        log.count("close")
    people = log.people()
    assert people.shape == (4, 7) and people.dtype == torch.float64
    assert people[1].tolist() == list(log[1].observed())
    assert log.people(torch.float32).dtype == torch.float32
    heads = log.heads()
    assert heads.shape == (4, 2) and heads.dtype == torch.float64 and heads[1].tolist() == [2.5, -1e-16]
    codes = log.answer_codes()
    assert codes.dtype == torch.int64 and codes.tolist() == [2, 0, 1, 1]
    with pytest.raises(InvalidInputError, match="dtype"):
        log.people(torch.int64)
    assert log == sample_log() and log != log[:3] and log != list(log)


def test_empty_log():
    log = InteractionLog()
    assert len(log) == 0 and log.episodes() == [] and log.count("comfortable") == 0
    assert log.people().shape == (0, 7) and log.heads().shape == (0, 2) and log.answer_codes().shape == (0,)
    assert log.to_csv() == HEADER + "\n"


@pytest.mark.parametrize(("rows", "field", "match"), [
    ([row(episode=2), row(episode=1, person="p2")], "episode", "non-decreasing"),
    ([row(episode=1), row(episode=1, person="p2"), row(episode=1)], "person", "already appears in episode 1"),
    ([row(reward=0.5), row(person="p2", reward=0.25)], "reward", "same on every row of episode 0"),
    ([row(reward=0.5), row(person="p2")], "reward", "interaction 0 has 0.5, this row has empty"),
    ([row(), row(person="p2", robot_state=3)], "robot_state", "interaction 0 has empty, this row has 3"),
    ([row(robot_state=3), row(person="p2", robot_state=4)], "robot_state", "same on every row"),
])
def test_log_refuses_a_broken_rule(rows, field, match):
    with pytest.raises(InvalidInputError, match=re.escape(f"field {field!r}: ") + ".*" + re.escape(match)):
        InteractionLog(rows)
    log = InteractionLog(rows[:-1])
    before = list(log)
    with pytest.raises(InvalidInputError):
        log.append(rows[-1])
    assert list(log) == before  # nothing added


def test_log_accepts_what_the_rules_allow():
    log = InteractionLog([row(episode=0, reward=0.5, robot_state=2), row(episode=0, person="p2", reward=0.5,
                                                                         robot_state=2),
                          row(episode=1, reward=0.0), row(episode=1, person="p2", reward=0.0),
                          row(episode=3, robot_state=2)])
    assert len(log) == 5 and len(log.episodes()) == 3


def test_extend_is_all_or_nothing():
    log = InteractionLog([row(episode=0)])
    with pytest.raises(InvalidInputError, match="interaction 3 .*field 'person'"):
        log.extend([row(episode=1), row(episode=1, person="p2"), row(episode=1, person="p2")])
    assert list(log) == [row(episode=0)]
    with pytest.raises(InvalidInputError, match=r"interactions\[1\] must be a Interaction"):
        log.extend([row(episode=1), "not a row"])  # type: ignore[list-item]
    assert len(log) == 1
    with pytest.raises(InvalidInputError, match="iterable of Interaction"):
        log.extend(row(episode=1))  # type: ignore[arg-type]
    log.extend([row(episode=1), row(episode=1, person="p2")])
    assert len(log) == 3
    with pytest.raises(InvalidInputError, match="interaction must be a Interaction"):
        log.append(None)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="non-decreasing"):  # a reversed slice is not chronological
        log[::-1]


# ------------------------------------------------------------------ writing and the round trip


def test_round_trip_is_exact(tmp_path):
    log = sample_log()
    path = write_interactions(log, tmp_path / "runs" / "feedback.csv")
    assert path == tmp_path / "runs" / "feedback.csv"
    back = read_interactions(path)
    assert back == log
    for a, b in zip(back, log, strict=False):
        for f in dataclasses.fields(Interaction):
            va, vb = getattr(a, f.name), getattr(b, f.name)
            assert type(va) is type(vb) and va == vb, f.name
            if isinstance(va, float):
                assert math.copysign(1.0, va) == math.copysign(1.0, vb), f.name  # -0.0 stays -0.0
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    assert lines[0] == HEADER and lines[-1] == "" and "\r" not in text
    assert lines[2].startswith('1,0,"Smith, ""Ann""",-0.0,1e-300,9.999999999999998,')
    assert lines[1].split(",")[16:] == ["0.30000000000000004", "65"]
    assert lines[3].endswith(",comfortable,,")  # empty reward and robot_state cells
    assert back[2].reward is None and back[2].robot_state is None
    assert path.read_bytes().decode("utf-8") == log.to_csv() and "José" in text


def test_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "feedback.csv"
    write_interactions(sample_log(), path)
    short = sample_log()[:1]
    write_interactions(short, path)
    assert path.read_text(encoding="utf-8") == short.to_csv()  # replaced whole, no tail of the longer file
    assert sorted(os.listdir(tmp_path)) == ["feedback.csv"]  # no temporary file left

    def half_then_fail(self, data, *args, **kwargs):
        with open(self, "w", encoding="utf-8") as fh:
            fh.write(data[: len(data) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pathlib.Path, "write_text", half_then_fail)
    with pytest.raises(OSError):
        write_interactions(sample_log(), path)
    with pytest.raises(OSError):
        write_interactions(sample_log(), tmp_path / "new.csv")
    monkeypatch.undo()
    assert path.read_text(encoding="utf-8") == short.to_csv()  # the old file, untouched
    assert sorted(os.listdir(tmp_path)) == ["feedback.csv"]  # no new file, no temporary file


def test_write_refuses_what_is_not_a_log(tmp_path):
    with pytest.raises(InvalidInputError, match="log must be a InteractionLog"):
        write_interactions([row()], tmp_path / "f.csv")  # type: ignore[arg-type]
    assert not (tmp_path / "f.csv").exists()


def test_empty_log_round_trip(tmp_path):
    path = write_interactions(InteractionLog(), tmp_path / "empty.csv")
    assert path.read_text(encoding="utf-8") == HEADER + "\n"
    assert read_interactions(path) == InteractionLog()
    assert len(parse_interactions(HEADER)) == 0  # no final line end


def test_bom_and_crlf_files_read(tmp_path):
    log = sample_log()
    crlf = log.to_csv().replace("\n", "\r\n")
    (tmp_path / "excel.csv").write_bytes(b"\xef\xbb\xbf" + crlf.encode("utf-8"))
    assert read_interactions(tmp_path / "excel.csv") == log
    assert parse_interactions(crlf) == log
    assert parse_interactions("\ufeff" + log.to_csv()) == log
    assert parse_interactions(log.to_csv().encode("utf-8")) == log


def test_the_docs_example_reads():
    text = DOCS.read_text(encoding="utf-8")
    example = re.search(r"```csv\n(.*?)```", text, re.DOTALL)
    assert example is not None
    log = parse_interactions(example.group(1), "docs example")
    assert len(log) == 4 and [r.answer for r in log] == ["too_far", "too_close", "comfortable", "too_far"]
    assert log[3].person == "guest 7, lobby" and log[3].reward is None and log[3].robot_state is None
    assert [round(math.hypot(r.head_x - r.x, r.head_y - r.y), 2) for r in log] == [2.21, 1.18, 1.51, 2.21]
    assert HEADER in text


# ------------------------------------------------------------------ reading: every refusal


GOOD = sample_log().to_csv()  # rows 2-5; row 3 is 'Smith, "Ann"'


@pytest.mark.parametrize(("row_number", "column", "value", "expected"), [
    (3, "answer", "close", "expected one of too_close, comfortable, too_far, got 'close'"),
    (2, "answer", "", "expected one of too_close, comfortable, too_far, got ''"),
    (2, "version", "2", "unsupported log version '2'"),
    (2, "version", "1.0", "expected the log version 1"),
    (4, "version", "", "expected the log version 1"),
    (2, "episode", "-1", "expected an int >= 0, got '-1'"),
    (2, "episode", "0.0", "expected an int >= 0, got '0.0'"),
    (2, "episode", "", "expected an int >= 0"),
    (2, "episode", " 0", "expected an int >= 0"),
    (2, "person", "", "expected a text id of 1 to 64 characters"),
    (2, "person", " p1", "expected a text id"),
    (2, "person", "p\x07", "expected a text id"),
    (2, "person", "p" * 65, "expected a text id"),
    (2, "x", "nan", "expected a number in [-1000, 1000] (m), got 'nan'"),
    (2, "x", "NaN", "expected a number in [-1000, 1000] (m)"),
    (2, "y", "inf", "expected a number in [-1000, 1000] (m)"),
    (2, "y", "-Infinity", "expected a number in [-1000, 1000] (m)"),
    (2, "vx", "1e999", "expected a number in [-10, 10] (m/s), got '1e999'"),
    (2, "vy", "", "expected a number in [-10, 10] (m/s), got ''"),
    (2, "heading", "1_0", "expected a number in [-1000, 1000] (rad)"),
    (2, "heading", "0x10", "expected a number in [-1000, 1000] (rad)"),
    (2, "heading", "١", "expected a number in [-1000, 1000] (rad)"),  # an Arabic-Indic digit, which float() reads
    (2, "gender", "1.5", "expected a finite number in [0, 1], got '1.5'"),
    (2, "relationship", "-0.1", "expected a finite number in [0, 1]"),
    (2, "stop_x", "abc", "expected a number in [-1000, 1000] (m)"),
    (2, "stop_yaw", "nan", "expected a number in [-1000, 1000] (rad)"),
    (2, "head_y", "", "expected a number in [-1000, 1000] (m)"),
    (5, "reward", "-1", "expected empty or a finite number >= 0, got '-1'"),
    (5, "reward", "nan", "expected empty or a finite number >= 0"),
    (5, "reward", " ", "expected empty or a finite number >= 0"),
    (5, "robot_state", "1331", "expected empty or an int in [0, 1331), got '1331'"),
    (5, "robot_state", "-1", "expected empty or an int in [0, 1331)"),
    (5, "robot_state", "3.0", "expected empty or an int in [0, 1331)"),
    (5, "robot_state", "9" * 5000, "expected empty or an int in [0, 1331)"),
])
def test_read_refuses_a_bad_cell(row_number, column, value, expected):
    message = refusal(with_cell(GOOD, row_number, column, value))
    assert message.startswith(f"runs/x/feedback.csv: row {row_number}, field {column!r}: {expected}"), message


def test_read_refuses_the_head_on_the_person():
    text = with_cell(with_cell(GOOD, 4, "head_x", "6.0"), 4, "head_y", "4")
    message = refusal(text)
    assert message.startswith("runs/x/feedback.csv: row 4, field 'head_x': the head point"), message
    assert "at least 1e-06 m" in message


@pytest.mark.parametrize(("row_number", "changes", "field", "match"), [
    (5, {"episode": "-0"}, "episode", "episode 0 comes after episode 1 (row 4)"),
    (5, {"episode": "0"}, "episode", "episodes must be non-decreasing (a log is chronological)"),
    (4, {"episode": "0"}, "person", "person 'p1' already appears in episode 0 (row 2)"),
    (3, {"reward": "0.5"}, "reward", "row 2 has 0.30000000000000004, this row has 0.5"),
    (3, {"reward": ""}, "reward", "row 2 has 0.30000000000000004, this row has empty"),
    (3, {"robot_state": ""}, "robot_state", "row 2 has 65, this row has empty"),
    (3, {"robot_state": "66"}, "robot_state", "same on every row of episode 0"),
])
def test_read_refuses_a_broken_rule(row_number, changes, field, match):
    text = GOOD
    for column, value in changes.items():
        text = with_cell(text, row_number, column, value)
    message = refusal(text)
    assert message.startswith(f"runs/x/feedback.csv: row {row_number}, field {field!r}: "), message
    assert match in message, message


def test_read_accepts_a_person_again_in_a_later_episode():
    log = parse_interactions(GOOD)
    assert [r.person for r in log].count("p1") == 2


@pytest.mark.parametrize(("text", "expected"), [
    ("", "empty file"),
    ("\ufeff", "empty file"),
    ("\n", "row 1: the header must be"),
    (GOOD.replace("robot_state\n", "\n", 1), "missing columns ['robot_state']"),
    (GOOD.replace(",heading,", ",heading,extra,", 1), "unknown columns ['extra']"),
    (GOOD.replace(",vx,vy,", ",vy,vx,", 1), "columns out of order: got version,episode,person,x,y,vy,vx"),
    (GOOD.replace(",vx,", ",x,", 1), "missing columns ['vx']; repeated columns ['x']"),
    (GOOD.replace("version,", "Version,", 1), "missing columns ['version']; unknown columns ['Version']"),
    (GOOD.replace("version,", " version,", 1), "unknown columns [' version']"),
])
def test_read_refuses_a_bad_header_or_empty_text(text, expected):
    message = refusal(text)
    assert expected in message, message
    if "header" in expected or "columns" in expected:
        assert message.startswith("runs/x/feedback.csv: row 1: the header must be the 18 columns " + HEADER)


def test_read_refuses_a_row_with_the_wrong_number_of_cells():
    lines = GOOD.split("\n")
    short = "\n".join(lines[:3] + [lines[3].rsplit(",", 1)[0]] + lines[4:])
    assert refusal(short) == "runs/x/feedback.csv: row 4: expected 18 cells, got 17"
    long = "\n".join(lines[:4] + [lines[4] + ",x"] + lines[5:])
    assert refusal(long) == "runs/x/feedback.csv: row 5: expected 18 cells, got 19"
    blank = "\n".join(lines[:2] + [""] + lines[2:])
    assert refusal(blank) == "runs/x/feedback.csv: row 3: expected 18 cells, got 0 (a blank line)"
    assert refusal(GOOD + "\n") == "runs/x/feedback.csv: row 6: expected 18 cells, got 0 (a blank line)"


def test_read_refuses_bad_csv_and_bad_text():
    lines = GOOD.split("\n")
    bad_quote = "\n".join(lines[:3] + ['1,1,"p1"x' + lines[3][6:]] + lines[4:])
    message = refusal(bad_quote)
    assert message.startswith("runs/x/feedback.csv: row 4: not valid CSV"), message
    message = refusal(GOOD.encode("utf-8") + b"1,9,\xff")
    assert message == f"runs/x/feedback.csv: not UTF-8 text (byte {len(GOOD.encode('utf-8')) + 4})"
    assert refusal(GOOD.encode("utf-16")).startswith("runs/x/feedback.csv: not UTF-8 text")
    with pytest.raises(InvalidInputError, match="text must be str or bytes"):
        parse_interactions(None)  # type: ignore[arg-type]


def test_read_refuses_a_path_that_is_not_a_log_file(tmp_path):
    missing = tmp_path / "nope.csv"
    with pytest.raises(FileFormatError, match=re.escape(f"{missing}: cannot read the feedback log: No such file")):
        read_interactions(missing)
    with pytest.raises(FileFormatError, match=re.escape(f"{tmp_path}: cannot read the feedback log: Is a directory")):
        read_interactions(tmp_path)
    with pytest.raises(FileFormatError, match="cannot read the feedback log"):
        read_interactions(str(tmp_path / "a\x00b.csv"))
    with pytest.raises(FileFormatError, match="not a readable path"):
        read_interactions(None)  # type: ignore[arg-type]
    bad = tmp_path / "bad.csv"
    bad.write_text(with_cell(GOOD, 5, "answer", "close"), encoding="utf-8")
    with pytest.raises(FileFormatError, match=re.escape(f"{bad}: row 5, field 'answer': expected one of")):
        read_interactions(bad)


def test_read_refuses_a_file_over_the_size_limit(tmp_path, monkeypatch):
    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:  # sparse: nothing is written, and the reader refuses it unread
        fh.write(GOOD.encode("utf-8"))
        fh.truncate(MAX_LOG_BYTES + 1)
    with pytest.raises(FileFormatError, match=re.escape(f"{big}: the feedback log is larger than the "
                                                        f"{MAX_LOG_BYTES:,}-byte limit")):
        read_interactions(big)
    ok = tmp_path / "ok.csv"
    ok.write_text(GOOD, encoding="utf-8")
    size = len(GOOD.encode("utf-8"))
    monkeypatch.setattr(ti, "MAX_LOG_BYTES", size)
    assert len(read_interactions(ok)) == 4  # exactly at the limit
    monkeypatch.setattr(ti, "MAX_LOG_BYTES", size - 1)
    with pytest.raises(FileFormatError, match="larger than the"):
        read_interactions(ok)


def test_constants():
    assert LOG_VERSION == 1 and MAX_LOG_BYTES == 256 * 2**20 and ANSWERS == ("too_close", "comfortable", "too_far")
    assert COLUMNS == ("version", "episode", "person", "x", "y", "vx", "vy", "heading", "gender", "relationship",
                       "stop_x", "stop_y", "stop_yaw", "head_x", "head_y", "answer", "reward", "robot_state")


# ------------------------------------------------------------------ reading: fuzzed

#: Cell values a reader must treat with care, beside arbitrary text.
SPECIAL_CELLS = ("", " ", "0", "-0", "1", "-1", "1331", "1330", "65", "0.5", "1e-6", "1e999", "-1e999", "nan",
                 "inf", "-inf", "NaN", "1.0", "1e308", "2e308", "9" * 400, "too_close", "comfortable", "too_far",
                 "p1", 'Smith, "Ann"', "\x00", "a\nb", "\r", '"', ",", "\ufeff", "6.0", "4.0")


def test_mutating_one_cell_reads_a_valid_log_or_raises_file_format_error():
    base = csv_rows(GOOD)
    outcomes = {"read": 0, "refused": 0}

    @settings(max_examples=200, deadline=None, database=None, derandomize=True)
    @given(row_index=st.integers(0, len(base) - 1), column=st.integers(0, len(COLUMNS) - 1),
           value=st.one_of(st.text(max_size=20), st.sampled_from(SPECIAL_CELLS)), quoted=st.booleans(),
           as_bytes=st.booleans())
    def check(row_index, column, value, quoted, as_bytes):
        rows = [list(r) for r in base]
        rows[row_index][column] = value
        if quoted:  # the cell written as a CSV writer would, quoted where it must be
            text = to_text(rows)
        else:  # spliced in raw: a comma, quote or line end in it breaks the row's structure
            text = "".join(",".join(r) + "\n" for r in rows)
        try:
            log = parse_interactions(text.encode("utf-8") if as_bytes else text, "fuzz.csv")
        except FileFormatError as exc:
            assert str(exc).startswith("fuzz.csv: "), str(exc)
            outcomes["refused"] += 1
            return
        assert isinstance(log, InteractionLog)
        assert len(log) == len(base) - 1
        assert all(isinstance(r, Interaction) for r in log)
        assert parse_interactions(log.to_csv()) == log  # a valid log: it writes and reads back
        InteractionLog(list(log))  # and passes the rules again
        outcomes["read"] += 1

    check()
    assert outcomes["read"] > 0 and outcomes["refused"] > 0, outcomes  # the strategy exercises both outcomes
