"""Tests of labkit.data: the recording format, its validation, the writer and the listing."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from datetime import datetime

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from labkit import data
from labkit.data import (
    COLUMNS,
    EXPERIMENTS,
    Recording,
    RecordingError,
    RecordingWriter,
    columns_for,
    format_recording,
    list_recordings,
    load_recording,
    make_meta,
    parse_recording,
    save_recording,
)

NAME = "trial-07.csv"  # a file name to look for in error messages


def frame_for(pendulum: bool, n: int = 6, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    cols = columns_for(pendulum)
    values = rng.normal(size=(n, len(cols)))
    values[:, 0] = np.arange(n) / 500.0
    return pd.DataFrame(values, columns=list(cols))


def meta_for(pendulum: bool, **extra) -> dict:
    return {"experiment": "free_response", "rate": 500.0, "pendulum": pendulum,
            "source": "unit test", **extra}


def rec_for(pendulum: bool = True, n: int = 6, seed: int = 0, **extra) -> Recording:
    return Recording(frame_for(pendulum, n, seed), meta_for(pendulum, **extra))


def same_bits(a: pd.DataFrame, b: pd.DataFrame) -> bool:
    """Frames equal bit for bit (distinguishes -0.0 from 0.0), same columns and dtypes."""
    return (
        list(a.columns) == list(b.columns)
        and (a.dtypes == np.float64).all()
        and (b.dtypes == np.float64).all()
        and np.array_equal(a.to_numpy().view(np.int64), b.to_numpy().view(np.int64))
    )


def _parse_only_recording_error(blob: bytes, **kw) -> Recording | None:
    """parse_recording(blob); None if it raised RecordingError (whose message names NAME).

    Any other exception propagates and fails the test.
    """
    message = None
    try:
        return parse_recording(blob, name=NAME, **kw)
    except RecordingError as exc:
        message = str(exc)
    assert message.startswith(NAME + ": "), message
    return None


def raises_here(text: str | bytes, match: str, *, line: int | None = None, **kw):
    """parse_recording(text) raises a RecordingError naming NAME (and the line) and `match`."""
    with pytest.raises(RecordingError, match=match) as info:
        parse_recording(text, name=NAME, **kw)
    assert NAME in str(info.value)
    assert info.value.path == NAME
    if line is not None:
        assert info.value.line == line, str(info.value)
        assert f"line {line}:" in str(info.value)
    return info.value


GOOD = textwrap.dedent("""\
    # experiment: arm_oscillation
    # rate: 500 Hz
    # pendulum: false
    # source: typed by a TA
    # Kp1: 2.0 V/rad
    # Kd1: 0.1 V s/rad
    # m0: 0.05 kg
    t,theta1,theta1_dot,u
    0.000,0.50,0.0,-1.0
    0.002,0.49,-5.0,-0.98
    0.004,0.47,-9.0,-0.94
    """)
# line numbers in GOOD: metadata 1-7, header 8, rows 9-11


# ------------------------------------------------------------------------- Recording object


def test_recording_normalizes_frame_and_meta():
    frame = frame_for(True)[["u", "theta2_dot", "t", "theta1", "theta2", "theta1_dot"]]
    frame.index = range(10, 16)
    meta = meta_for(True, rate=500, controller="on", Kp1=2, trial=3)
    rec = Recording(frame, meta)
    assert list(rec.frame.columns) == list(COLUMNS)
    assert isinstance(rec.frame.index, pd.RangeIndex) and rec.frame.index[0] == 0
    assert (rec.frame.dtypes == np.float64).all()
    assert rec.meta["rate"] == 500.0 and isinstance(rec.meta["rate"], float)
    assert rec.meta["controller"] is True
    assert rec.meta["Kp1"] == 2.0 and isinstance(rec.meta["Kp1"], float)
    assert rec.meta["trial"] == 3
    # a copy: changing the caller's frame or dict does not change the recording
    frame.loc[10, "theta1"] = 99.0
    meta["rate"] = 1.0
    assert rec.frame["theta1"].iloc[0] != 99.0 and rec.rate == 500.0


def test_recording_convenience_properties():
    rec = rec_for(True, n=5)
    np.testing.assert_array_equal(rec.t, np.arange(5) / 500.0)
    assert rec.kind == "free_response" and rec.pendulum and rec.rate == 500.0
    assert rec.duration == pytest.approx(4 / 500.0)
    x = rec.state()
    assert x.shape == (5, 4)
    np.testing.assert_array_equal(x[:, 1], rec.frame["theta2"])
    np.testing.assert_array_equal(x[:, 2], rec.frame["theta1_dot"])
    np.testing.assert_array_equal(rec.u, rec.frame["u"])
    assert len(rec) == 5 and not rec.incomplete
    assert "free_response" in repr(rec) and "5 rows" in repr(rec)
    arm = rec_for(False)
    assert arm.arm_state().shape == (6, 2)
    with pytest.raises(RecordingError, match="arm_state"):
        arm.state()


def test_recording_equality():
    assert rec_for(True) == rec_for(True)
    assert rec_for(True) != rec_for(True, seed=1)
    assert rec_for(True) != rec_for(True, notes="x")
    with pytest.raises(TypeError):
        hash(rec_for(True))


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda f: f.drop(columns="theta2"), "missing column.*theta2"),
        (lambda f: f.assign(theta3=0.0), "unknown column.*'theta3'"),
        (lambda f: f.assign(u=["a"] * len(f)), "column u must hold numbers"),
        (lambda f: f.assign(u=True), "column u must hold numbers"),
        (lambda f: f.iloc[:1], "at least 2 rows"),
        (lambda f: f.assign(theta1=[0, np.nan, 0, 0, 0, 0]), r"row 1: theta1 is nan"),
        (lambda f: f.assign(u=[0, 0, 0, np.inf, 0, 0]), r"row 3: u is inf"),
        (lambda f: f.assign(t=[0, 1, 1, 2, 3, 4]), r"row 2: time must strictly increase"),
        (lambda f: f.assign(t=[0, 1, 2, 3, 5, 4]), r"row 5: time must strictly increase"),
    ],
)
def test_recording_rejects_bad_frames(change, match):
    with pytest.raises(RecordingError, match=match):
        Recording(change(frame_for(True)), meta_for(True))


def test_recording_columns_follow_pendulum():
    with pytest.raises(RecordingError, match="unknown column.*theta2.*removed"):
        Recording(frame_for(True), meta_for(False))
    with pytest.raises(RecordingError, match="missing column.*theta2, theta2_dot"):
        Recording(frame_for(False), meta_for(True))
    with pytest.raises(RecordingError, match="pandas DataFrame"):
        Recording(frame_for(True).to_numpy(), meta_for(True))
    dup = pd.concat([frame_for(True), frame_for(True)[["u"]]], axis=1)
    with pytest.raises(RecordingError, match="duplicate column.*u"):
        Recording(dup, meta_for(True))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"rate": "500"}, "rate must be a real number in Hz"),
        ({"rate": 0.0}, "rate must be > 0 Hz"),
        ({"m0": -0.01}, "m0 must be >= 0 kg"),
        ({"Kp1": float("nan")}, "Kp1 must be a finite number in V/rad"),
        ({"Kd2": True}, "Kd2 must be a real number in V s/rad"),
        ({"pendulum": "yes"}, "pendulum must be True or False"),
        ({"controller": "maybe"}, "controller must be True or False"),
        ({"experiment": "swing"}, "experiment must be one of arm_oscillation"),
        ({"theta2_reference": "upright"}, 'theta2_reference must be "down" or "up"'),
        ({"rig": "class-2026"}, 'rig must be of the form "kind:id"'),
        ({"created": "yesterday"}, "created must be an ISO 8601"),
        ({"trial": 1.5}, "trial must be a whole number"),
        ({"trial": True}, "trial must be a whole number"),
        ({"frames_lost": -1}, "frames_lost must be >= 0"),
        ({"source": "  "}, "source must not be empty"),
        ({"notes": "two\nlines"}, "notes must be a single line"),
        ({"my_key": 3.0}, "my_key must be text"),
        ({"rows": 3}, "reserved for the file format"),
        ({"bad key": "x"}, "not valid"),
    ],
)
def test_recording_rejects_bad_meta(changes, match):
    with pytest.raises(RecordingError, match=match):
        Recording(frame_for(True), {**meta_for(True), **changes})


def test_recording_requires_the_small_set_of_keys():
    for key in ("experiment", "rate", "pendulum", "source"):
        meta = meta_for(True)
        del meta[key]
        with pytest.raises(RecordingError, match=f"missing required key.*{key}"):
            Recording(frame_for(True), meta)


def test_make_meta_fills_created_and_version():
    meta = make_meta("closed_loop", rate=500, pendulum=True, source="sim", Kp1=-3.0)
    assert datetime.fromisoformat(meta["created"]).tzinfo is not None
    assert meta["labkit_version"] and meta["Kp1"] == -3.0
    with pytest.raises(RecordingError, match="experiment"):
        make_meta("nope", rate=500, pendulum=True, source="sim")


# ------------------------------------------------------------------------------ file format


def test_docstring_example_is_a_valid_file():
    """The example in the module docstring (the TA's reference) is itself loadable."""
    doc = data.__doc__
    block = doc.split("::\n\n", 1)[1].split("\nRules\n", 1)[0]
    text = textwrap.dedent(block).strip() + "\n"
    rec = parse_recording(text, name="docstring")
    assert rec.kind == "arm_oscillation" and not rec.pendulum and len(rec) == 3
    assert rec.meta["m0"] == 0.05 and rec.meta["Kd1"] == 0.0 and rec.meta["controller"]


def test_hand_written_file_loads():
    rec = parse_recording(GOOD, name=NAME)
    assert rec.meta == {"experiment": "arm_oscillation", "rate": 500.0, "pendulum": False,
                        "source": "typed by a TA", "Kp1": 2.0, "Kd1": 0.1, "m0": 0.05}
    np.testing.assert_array_equal(rec.frame["theta1"], [0.5, 0.49, 0.47])
    # also without the final line break, with CRLF line ends and a byte-order mark
    assert parse_recording(GOOD.rstrip("\n"), name=NAME) == rec
    assert parse_recording(b"\xef\xbb\xbf" + GOOD.replace("\n", "\r\n").encode(), name=NAME) == rec


def test_spreadsheet_padding_and_quoting_is_undone():
    """A spreadsheet pads metadata lines with commas and quotes cells that hold commas."""
    lines = GOOD.splitlines()
    padded = [ln + ",,," if ln.startswith("#") else ln for ln in lines]
    padded.insert(4, '"# notes: swept Kp1, then m0",,,')
    rec = parse_recording("\n".join(padded) + "\n", name=NAME)
    assert rec.meta["notes"] == "swept Kp1, then m0"
    assert rec.meta["source"] == "typed by a TA"


def test_columns_in_any_order_and_spaces_in_header():
    text = GOOD.replace("t,theta1,theta1_dot,u", "t , u,theta1_dot,  theta1")
    rec = parse_recording(text, name=NAME)
    assert list(rec.frame.columns) == ["t", "theta1", "theta1_dot", "u"]
    assert rec.frame["u"].tolist() == [0.5, 0.49, 0.47]
    assert rec.frame["theta1"].tolist() == [-1.0, -0.98, -0.94]


def test_opens_in_pandas(tmp_path):
    rec = rec_for(True, n=50)
    path = save_recording(rec, tmp_path / "r.csv")
    frame = pd.read_csv(path, comment="#")  # pandas >= 3 parses floats exactly by default
    assert same_bits(frame, rec.frame)


def test_save_refuses_to_overwrite(tmp_path):
    path = tmp_path / "r.csv"
    save_recording(rec_for(True), path)
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite=True"):
        save_recording(rec_for(True, seed=5), path)
    assert path.read_bytes() == before
    save_recording(rec_for(True, seed=5), path, overwrite=True)
    assert load_recording(path) == rec_for(True, seed=5)
    assert os.listdir(tmp_path) == ["r.csv"]  # no temporary file left behind


def test_metadata_units_are_checked():
    raises_here(GOOD.replace("0.05 kg", "50 g"), r"m0 must be in kg, got '50 g'", line=7)
    raises_here(GOOD.replace("0.05 kg", "0.05"), r"m0 must be in kg: write the unit", line=7)
    raises_here(GOOD.replace("500 Hz", "2 ms"), r"rate must be in Hz", line=2)
    raises_here(GOOD.replace("0.1 V s/rad", "0.1 V/rad"), r"Kd1 must be in V s/rad", line=6)
    raises_here(GOOD.replace("2.0 V/rad", "two V/rad"), r"Kp1 must be a number", line=5)
    raises_here(GOOD.replace("2.0 V/rad", "nan V/rad"), r"Kp1 must be a number", line=5)
    # unit spelling variants that mean the same
    for unit in ("V*s/rad", "V\u00b7s/rad", "V  s/rad"):
        assert parse_recording(GOOD.replace("V s/rad", unit), name=NAME).meta["Kd1"] == 0.1


@pytest.mark.parametrize(
    ("old", "new", "match", "line"),
    [
        ("0.002,0.49,-5.0,-0.98", "0.002,0.49,abc,-0.98", "theta1_dot: 'abc' is not a number", 10),
        ("0.002,0.49,-5.0,-0.98", "0.002,0.49,,-0.98", "column theta1_dot is empty", 10),
        ("0.002,0.49,-5.0,-0.98", "0.002,0.49,-5.0", "has 3 cells, expected 4", 10),
        ("0.002,0.49,-5.0,-0.98", "0.002,0.49,-5.0,-0.98,7", "has 5 cells, expected 4", 10),
        ("0.002,0.49,-5.0,-0.98", "0.002,0.49,1_000,-0.98", "'1_000' is not a number", 10),
        ("0.002,0.49,-5.0,-0.98", "0.002,0.49,\u0665,-0.98", "'\u0665' is not a number", 10),
        ("0.002,0.49,-5.0,-0.98", "0.002,0.49,NaN,-0.98", "theta1_dot is nan", 10),
        ("0.002,0.49,-5.0,-0.98", "0.002,0.49,-inf,-0.98", "theta1_dot is -inf", 10),
        ("0.004,0.47", "0.002,0.47", r"t = 0.002 s follows t = 0.002 s", 11),
        ("0.004,0.47", "0.001,0.47", r"time must strictly increase", 11),
        ("t,theta1,theta1_dot,u", "t,theta1,theta1_dot", "missing column.*u", 8),
        ("t,theta1,theta1_dot,u", "t,theta1,theta2,theta1_dot,u", "unknown column.*'theta2'", 8),
        ("t,theta1,theta1_dot,u", "t,theta1,theta1,theta1_dot,u", "duplicate column.*theta1", 8),
        ("# pendulum: false", "# pendulum: true", "missing column.*theta2", 8),
        ("# pendulum: false", "# pendulum: perhaps", "pendulum must be true or false", 3),
        ("# experiment: arm_oscillation", "# experiment: arm oscillation", "experiment must", 1),
        ("# Kp1: 2.0 V/rad", "# Kp1 2.0 V/rad", "expected a metadata line", 5),
        ("# Kp1: 2.0 V/rad", "# K p1: 2.0 V/rad", "key 'K p1' is not valid", 5),
        ("# Kp1: 2.0 V/rad", "# m0: 0.06 kg", r"m0 appears twice \(first on line 5\)", 7),
        ("# Kp1: 2.0 V/rad", "# format: labkit-recording 2", "format must be", 5),
        ("# Kp1: 2.0 V/rad", "# rows: 2", "declares rows: 2 but has 3", None),
        ("# Kp1: 2.0 V/rad", "# rows: many", "rows must be a whole number", 5),
        ("# Kp1: 2.0 V/rad", "# trial: 1.0", "trial must be a whole number", 5),
        ("# Kp1: 2.0 V/rad", "# trial: " + "9" * 50, "trial must be a whole number", 5),
        ("# Kp1: 2.0 V/rad", "# created: 14/09/2026", "created must be an ISO 8601", 5),
    ],
)
def test_bad_files_name_file_line_and_problem(old, new, match, line):
    assert old in GOOD
    raises_here(GOOD.replace(old, new), match, line=line)


def test_empty_and_headless_files():
    raises_here(b"", "the file is empty")
    raises_here(b" \n\n", "the file is empty")
    raises_here(GOOD.split("t,theta1")[0], "no column header")
    raises_here(GOOD.split("0.000,")[0], "at least 2 data rows, the file has 0")
    raises_here("".join(GOOD.splitlines(keepends=True)[:9]), "at least 2 data rows, the file has 1")
    raises_here(GOOD.replace("# source: typed by a TA\n", ""), "missing required key.*source")
    raises_here(b"\xff\xfe# experiment\n" + GOOD.encode(), "not UTF-8 text", line=1)


def test_load_recording_names_the_file(tmp_path):
    path = tmp_path / "bad-file-name.csv"
    path.write_text(GOOD.replace("0.05 kg", "50 g"))
    with pytest.raises(RecordingError, match=r"bad-file-name\.csv: line 7: m0 must be in kg"):
        load_recording(path)
    with pytest.raises(FileNotFoundError):
        load_recording(tmp_path / "missing.csv")


# -------------------------------------------------------------------------------- truncation


def test_truncated_file_gives_a_clear_choice():
    full = format_recording(rec_for(True, n=8)).encode()
    cut = full[: full.rindex(b"\n", 0, len(full) - 1) + 5]  # 4 bytes into the last row
    n_lines = cut.count(b"\n") + 1
    err = raises_here(cut, "ends in the middle of this line.*allow_incomplete=True.*7 complete",
                      line=n_lines)
    assert "truncated" in str(err)
    rec = parse_recording(cut, name=NAME, allow_incomplete=True)
    assert rec.incomplete and len(rec) == 7
    assert same_bits(rec.frame, rec_for(True, n=8).frame.iloc[:7].reset_index(drop=True))
    # cut exactly at a line end: the rows line shows what is missing
    cut = full[: full.rindex(b"\n", 0, len(full) - 1) + 1]
    raises_here(cut, "declares rows: 8 but has only 7 data rows.*truncated")
    assert len(parse_recording(cut, name=NAME, allow_incomplete=True)) == 7


def _check_every_cut(full: bytes, original: Recording, partial: bool) -> None:
    """Cut ``full`` at every byte: strict and lenient loading behave as documented."""
    body_start = full.index(b"\n", full.index(b"\nt,") + 1) + 1  # first data byte
    line_ends = {i + 1 for i in range(len(full)) if full[i : i + 1] == b"\n"}
    for k in range(len(full)):
        cut = full[:k]
        strict = _parse_only_recording_error(cut)
        lenient = _parse_only_recording_error(cut, allow_incomplete=True)
        n_rows = full[body_start:k].count(b"\n") if k >= body_start else 0
        if k < body_start or n_rows < 2 and k in line_ends or n_rows < 1:
            assert strict is None and lenient is None, k
            continue
        if partial and k in line_ends:
            # a partial file cut between lines is a valid (incomplete) recording as it is
            assert strict is not None and strict.incomplete and len(strict) == n_rows, k
        else:
            assert strict is None, k  # a cut file is never silently accepted
        if n_rows >= 2:
            assert lenient is not None and lenient.incomplete and len(lenient) == n_rows, k
            expected = original.frame.iloc[:n_rows].reset_index(drop=True)
            assert same_bits(lenient.frame, expected), k
            assert {**lenient.meta, "incomplete": False} == {**original.meta, "incomplete": False}
        else:
            assert lenient is None, k


def test_complete_file_cut_at_every_byte():
    original = rec_for(True, n=5, Kp1=1.5, notes="cut me")
    _check_every_cut(format_recording(original).encode(), original, partial=False)


def test_partial_writer_file_cut_at_every_byte(tmp_path):
    original = rec_for(False, n=5, trial=2)
    path = tmp_path / "partial.csv"
    writer = RecordingWriter(path, original.meta)
    writer.extend(original.frame.to_numpy())
    writer.abort()
    full = path.read_bytes()
    assert b"# incomplete: true\n" in full and b"# rows:" not in full
    _check_every_cut(full, original, partial=True)


# ---------------------------------------------------------------------------------- writer


def test_writer_happy_path(tmp_path):
    original = rec_for(True, n=20, Kp1=2.0, m0=0.05, rig="serial:/dev/ttyACM0")
    path = tmp_path / "w.csv"
    with RecordingWriter(path, original.meta) as w:
        assert w.columns == tuple(COLUMNS)
        values = original.frame.to_numpy()
        w.append(values[0])
        w.append(dict(zip(w.columns, values[1], strict=True)))
        mid = load_recording(path)  # already a valid partial recording
        assert mid.incomplete and len(mid) == 2
        w.extend(values[2:])
        w.update_meta(frames_lost=2, notes="two frames lost")
        assert w.rows == 20
    final = load_recording(path)
    assert not final.incomplete and "incomplete" not in final.meta
    assert final.meta == {**original.meta, "frames_lost": 2, "notes": "two frames lost"}
    assert same_bits(final.frame, original.frame)
    assert b"# rows: 20\n" in path.read_bytes()
    assert os.listdir(tmp_path) == ["w.csv"]


def test_writer_keeps_partial_file_on_exception(tmp_path):
    path = tmp_path / "w.csv"
    def record():
        with RecordingWriter(path, meta_for(False)) as w:
            w.extend(frame_for(False, n=4).to_numpy())
            raise ConnectionError("rig unplugged")

    with pytest.raises(ConnectionError):
        record()
    rec = load_recording(path)
    assert rec.incomplete and len(rec) == 4


def test_writer_never_overwrites(tmp_path):
    path = tmp_path / "w.csv"
    path.write_text("precious")
    with pytest.raises(FileExistsError, match="never overwrites"):
        RecordingWriter(path, meta_for(True))
    assert path.read_text() == "precious"


def test_writer_refuses_bad_samples_and_writes_nothing(tmp_path):
    path = tmp_path / "w.csv"
    w = RecordingWriter(path, meta_for(False))
    w.append([0.0, 0.1, 0.2, 0.3])
    size = path.stat().st_size
    with pytest.raises(RecordingError, match=r"sample 1: time must strictly increase"):
        w.append([0.0, 0.1, 0.2, 0.3])
    with pytest.raises(RecordingError, match=r"sample 2: theta1_dot is nan"):
        w.extend([[0.1, 0, 0, 0], [0.2, 0, np.nan, 0]])
    with pytest.raises(RecordingError, match=r"shape \(k, 4\)"):
        w.append([0.1, 0.2])
    with pytest.raises(RecordingError, match="missing"):
        w.append({"t": 1.0})
    with pytest.raises(RecordingError, match="must be numbers"):
        w.append(["a", 0, 0, 0])
    with pytest.raises(RecordingError, match="pendulum cannot change"):
        w.update_meta(pendulum=True)
    with pytest.raises(RecordingError, match="Kp1"):
        w.update_meta(Kp1="high")
    assert path.stat().st_size == size and w.rows == 1
    with pytest.raises(RecordingError, match="only 1 sample"):
        w.close()
    assert b"# incomplete: true" in path.read_bytes()  # the partial file is kept
    with pytest.raises(RecordingError, match="closed"):
        w.append([1.0, 0, 0, 0])


def test_writer_file_survives_a_killed_process(tmp_path):
    """SIGKILL while recording (a kernel restart) leaves a loadable partial recording."""
    path = tmp_path / "killed.csv"
    ready = tmp_path / "ready"
    script = textwrap.dedent(f"""
        import pathlib, time
        from labkit.data import RecordingWriter
        w = RecordingWriter({str(path)!r}, dict(experiment="free_swing", rate=500.0,
                            pendulum=False, source="kill test"), sync_interval=10.0)
        k = 0
        while True:
            w.append([k / 500.0, 0.1, 0.2, 0.3]); k += 1
            if k == 300:
                pathlib.Path({str(ready)!r}).touch()
            time.sleep(0.0005)
        """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 30
        while not ready.exists():
            assert proc.poll() is None, "writer process died"
            assert time.monotonic() < deadline, "writer process too slow"
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    rec = load_recording(path, allow_incomplete=True)  # may be cut mid-line by the kill
    assert rec.incomplete and len(rec) >= 300
    np.testing.assert_array_equal(rec.t, np.arange(len(rec)) / 500.0)


# ---------------------------------------------------------------------------------- listing


def test_list_recordings(tmp_path):
    save_recording(rec_for(False, Kp1=2.0, m0=0.05, trial=1, experiment="arm_oscillation"),
                   tmp_path / "b.csv")
    save_recording(rec_for(True, n=11), tmp_path / "a.csv")
    full = format_recording(rec_for(True, n=9)).encode()
    (tmp_path / "c.csv").write_bytes(full[:-3])  # truncated
    (tmp_path / "notes.txt").write_text("not a recording")
    table = list_recordings(tmp_path)
    assert table["file"].tolist() == ["a.csv", "b.csv", "c.csv"]
    assert list(table.columns) == ["file", "experiment", "pendulum", "Kp1", "m0", "trial",
                                   "rows", "duration", "rate", "incomplete"]
    assert table["rows"].tolist() == [11, 6, 8]
    assert table["incomplete"].tolist() == [False, False, True]
    b = table.set_index("file").loc["b.csv"]
    assert b["Kp1"] == 2.0 and b["m0"] == 0.05 and b["trial"] == 1
    assert b["experiment"] == "arm_oscillation"
    assert np.isnan(table.set_index("file").loc["a.csv", "Kp1"])
    assert table["duration"].iloc[0] == pytest.approx(10 / 500)

    (tmp_path / "d.csv").write_text(GOOD.replace("0.05 kg", "50 g"))
    with pytest.raises(RecordingError, match=r"d\.csv: line 7"):
        list_recordings(tmp_path)
    report = list_recordings(tmp_path, errors="report")
    assert report["file"].tolist() == ["a.csv", "b.csv", "c.csv", "d.csv"]
    assert "m0 must be in kg" in report["error"].iloc[3] and report["error"].iloc[0] == ""
    assert len(list_recordings(tmp_path, pattern="*.none")) == 0
    with pytest.raises(NotADirectoryError):
        list_recordings(tmp_path / "a.csv")


# ------------------------------------------------------------------------- property tests

_texts = st.text(
    alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\n\r"),
    max_size=30,
)
_nonempty = _texts.filter(lambda s: data._check_text("x", s) != "")  # as the loader cleans it
_finite = st.floats(allow_nan=False, allow_infinity=False)
_keys = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True).filter(
    lambda k: k not in data._KINDS and k not in ("format", "rows")
)
_whole = st.integers(0, data.INT_MAX - 1)  # trial, seed, frames_lost: the whole range


def _in(lo, hi, **kw):
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False, **kw)


@st.composite
def time_stamps(draw, rate, n):
    """n time stamps (s) 1/rate apart: jitter, a lost frame now and then, any offset."""
    steps = np.array(draw(st.lists(
        st.one_of(_in(1 - data.RATE_TOLERANCE / 2, 1 + data.RATE_TOLERANCE / 2), st.just(1.0)),
        min_size=n - 1, max_size=n - 1)))
    lost = draw(st.lists(st.integers(0, n - 2), max_size=(n - 1) // 3, unique=True))
    steps[lost] += 1.0  # a lost frame: twice the step
    k = np.concatenate([[0.0], np.cumsum(steps)])
    offset = draw(_in(-1e3, 1e3))
    t = (k + offset) / rate
    assume(np.isfinite(t).all() and (np.diff(t) > 0).all())
    return t


@st.composite
def recordings(draw, max_rows=25):
    pendulum = draw(st.booleans())
    rate = draw(st.one_of(_in(1e-300, data.META_MAX["rate"], exclude_min=True),
                          st.sampled_from([100.0, 500.0, 1000.0, data.META_MAX["rate"]])))
    n = draw(st.integers(2, max_rows))
    t = draw(time_stamps(rate, n))
    ncol = len(columns_for(pendulum))
    values = draw(arrays(np.float64, (n, ncol - 1), elements=_finite))
    frame = pd.DataFrame(np.column_stack([t, values]), columns=list(columns_for(pendulum)))
    optional = {
        "Kp1": _finite, "Kp2": _finite, "Kd1": _finite, "Kd2": _finite,
        "theta2_reference": st.sampled_from(["down", "up"]), "controller": st.booleans(),
        "m0": _in(0.0, data.META_MAX["m0"]), "r0": _in(0.0, data.META_MAX["r0"]),
        "l1": _in(0.0, data.META_MAX["l1"], exclude_min=True),
        "rig": st.tuples(st.from_regex(r"[A-Za-z][A-Za-z0-9_-]{0,10}", fullmatch=True),
                         _nonempty).map(lambda p: f"{p[0]}:{data._check_text('x', p[1])}"),
        "created": st.one_of(st.datetimes(timezones=st.none() | st.timezones()),
                             st.datetimes().map(datetime.isoformat)),
        "labkit_version": _nonempty,
        "trial": _whole, "seed": _whole, "frames_lost": _whole,
        "incomplete": st.booleans(), "notes": _texts,
    }
    meta = draw(st.fixed_dictionaries(
        {"experiment": st.sampled_from(EXPERIMENTS), "rate": st.just(rate),
         "source": _nonempty},
        optional=optional,
    ))
    meta["pendulum"] = pendulum
    meta.update(draw(st.dictionaries(_keys, _texts, max_size=3)))
    return Recording(frame, meta)


@settings(max_examples=150, deadline=None)
@given(recordings())
def test_round_trip_is_exact(rec):
    back = parse_recording(format_recording(rec), name=NAME)
    assert back == rec
    assert back.meta == rec.meta and same_bits(back.frame, rec.frame)
    assert [type(v) for v in back.meta.values()] == [type(rec.meta[k]) for k in back.meta]


@settings(max_examples=20, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rec=recordings())
def test_round_trip_through_files(tmp_path, rec):
    path = tmp_path / "rt.csv"
    save_recording(rec, path, overwrite=True)
    back = load_recording(path)
    assert back == rec and same_bits(back.frame, rec.frame)




@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes_never_crash(blob):
    _parse_only_recording_error(blob)


_csvish = st.text(alphabet="#:, \t.-+e0123456789tahu_dnifxkgHzVs/r\r\n\"", max_size=300)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["", GOOD, format_recording(rec_for(True, n=3))]), _csvish)
def test_csv_like_garbage_never_crashes(prefix, junk):
    _parse_only_recording_error((prefix + junk).encode())
    _parse_only_recording_error((junk + prefix).encode())


@st.composite
def mutated_files(draw):
    base = bytearray(draw(st.sampled_from([GOOD.encode(), format_recording(rec_for(True, n=4,
                                           Kp1=1.0, m0=0.01, trial=4)).encode()])))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "line"]))
        pos = draw(st.integers(0, max(len(base) - 1, 0)))
        if op == "flip" and base:
            base[pos] = draw(st.integers(0, 255))
        elif op == "insert":
            base[pos:pos] = draw(st.sampled_from([b",", b"\n", b"#", b":", b" ", b"nan", b"-",
                                                  b"e999", b"\xff", b"1", b"\r", b'"']))
        elif op == "delete":
            del base[pos : pos + draw(st.integers(1, 8))]
        else:  # duplicate or drop a whole line
            lines = bytes(base).split(b"\n")
            j = draw(st.integers(0, len(lines) - 1))
            if draw(st.booleans()):
                lines.insert(j, lines[j])
            else:
                del lines[j]
            base = bytearray(b"\n".join(lines))
    return bytes(base)


@settings(max_examples=400, deadline=None)
@given(mutated_files())
def test_mutated_valid_files_never_crash(blob):
    rec = _parse_only_recording_error(blob)
    if rec is not None:  # whatever loads is a valid recording
        assert rec.frame["t"].is_monotonic_increasing and len(rec) >= 2
        assert np.isfinite(rec.frame.to_numpy()).all()
    _parse_only_recording_error(blob, allow_incomplete=True)


def test_error_messages_always_name_the_file():
    """Spot check across all the error kinds above: RecordingError.path is set everywhere."""
    bad = [GOOD.replace("0.05 kg", "50 g"), GOOD.replace("0.49", "x"), "", GOOD[:40],
           GOOD.replace("# source: typed by a TA\n", "")]
    for text in bad:
        with pytest.raises(RecordingError) as info:
            parse_recording(text, name=NAME)
        assert str(info.value).startswith(NAME + ":")
        assert re.match(re.escape(NAME) + r": (line \d+: )?\S", str(info.value))


# ------------------------------------------------------------------ review fixes (area B)


def test_a_recording_changed_after_it_was_made_is_not_saved(tmp_path):
    rec = rec_for(True, m0=0.05)
    rec.meta["m0"] = "50 g"  # meta is a plain dict: it can be changed
    with pytest.raises(RecordingError, match=r"no longer valid.*m0 must be a real number"):
        format_recording(rec)
    with pytest.raises(RecordingError, match="m0"):
        save_recording(rec, tmp_path / "a.csv")
    assert not (tmp_path / "a.csv").exists()
    rec.meta["m0"] = 0.05
    rec.frame.loc[3, "t"] = 0.0  # time no longer increases
    with pytest.raises(RecordingError, match="row 3: time must strictly increase"):
        save_recording(rec, tmp_path / "a.csv", overwrite=True)
    assert os.listdir(tmp_path) == []
    # an int in the meta is written as the float it would be on construction
    rec = rec_for(True)
    rec.meta["m0"] = 0
    path = save_recording(rec, tmp_path / "b.csv")
    assert load_recording(path).meta["m0"] == 0.0


def test_atomic_writes_get_the_permissions_of_a_normal_save(tmp_path):
    old = os.umask(0o022)
    try:
        save_recording(rec_for(True), tmp_path / "plain.csv")
        over = save_recording(rec_for(True), tmp_path / "over.csv")
        save_recording(rec_for(True, seed=1), over, overwrite=True)
        save_recording(rec_for(True), tmp_path / "fresh.csv", overwrite=True)
        with RecordingWriter(tmp_path / "w.csv", meta_for(True)) as w:
            w.append([0.0, 0, 0, 0, 0, 0])
            w.append([0.002, 0, 0, 0, 0, 0])
        kept = save_recording(rec_for(True), tmp_path / "kept.csv")
        os.chmod(kept, 0o640)
        save_recording(rec_for(True, seed=2), kept, overwrite=True)
    finally:
        os.umask(old)
    mode = {p.name: p.stat().st_mode & 0o777 for p in tmp_path.iterdir()}
    assert mode == {"plain.csv": 0o644, "over.csv": 0o644, "fresh.csv": 0o644,
                    "w.csv": 0o644, "kept.csv": 0o640}
