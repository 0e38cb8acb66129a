"""Tests of labkit.data: the recording format, its validation, the writer and the listing."""

from __future__ import annotations

import errno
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


def frame_for(pendulum: bool, n: int = 6, seed: int = 0, links: int = 1) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    cols = columns_for(pendulum, links)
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
    assert list(table.columns) == ["file", "experiment", "pendulum", "links", "Kp1", "m0",
                                   "trial", "rows", "duration", "rate", "incomplete"]
    assert table["links"].tolist() == [1, 1, 1]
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
    # links absent (a single-pendulum file as before), 1, or 2 (the double pendulum)
    links = draw(st.sampled_from([None, None, 1, 2]))
    pendulum = True if links == 2 else draw(st.booleans())
    rate = draw(st.one_of(_in(1e-300, data.META_MAX["rate"], exclude_min=True),
                          st.sampled_from([100.0, 500.0, 1000.0, data.META_MAX["rate"]])))
    n = draw(st.integers(2, max_rows))
    t = draw(time_stamps(rate, n))
    names = columns_for(pendulum, links or 1)
    values = draw(arrays(np.float64, (n, len(names) - 1), elements=_finite))
    frame = pd.DataFrame(np.column_stack([t, values]), columns=list(names))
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
    if links == 2:
        optional.update({"Kp3": _finite, "Kd3": _finite,
                         "reference": st.sampled_from(data.DOUBLE_REFERENCES)})
    meta = draw(st.fixed_dictionaries(
        {"experiment": st.sampled_from(EXPERIMENTS), "rate": st.just(rate),
         "source": _nonempty},
        optional=optional,
    ))
    meta["pendulum"] = pendulum
    if links is not None:
        meta["links"] = links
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


# ------------------------------------------------- issue 16: pandas' C reader, same messages

_cells = st.one_of(
    _finite.map(repr),  # what labkit writes
    st.sampled_from(["0", "-0", "1.", ".5", "+1e3", "00012", "1E-5", "1e400", "-1e400",
                     "5e-324", "9007199254740993", "0.1000000000000000055511151231257827"]),
    st.sampled_from([" 1", "1 ", "\t1", "1\t", "+94E\t6", "1_0", "nan", "inf", "-Infinity",
                     "NaN", "", " ", '"1"', "1e", ".", "-", "e5", "0x10", "1d5", "\u0665",
                     "1.5\x00", "1\r2", "\x0b1"]),
)


@st.composite
def data_bodies(draw):
    """Data rows over the characters labkit writes and the ones it must refuse."""
    ncol = 4
    n = draw(st.integers(0, 40))
    lines = []
    for k in range(n):
        kind = draw(st.sampled_from(["row"] * 8 + ["short", "long", "blank", "spaces"]))
        if kind == "blank":
            lines.append("")
            continue
        if kind == "spaces":
            lines.append(draw(st.sampled_from([" ", "\t", " \t "])))
            continue
        width = {"row": ncol, "short": ncol - 1, "long": ncol + 1}[kind]
        t = repr(k / 500.0) if draw(st.integers(0, 9)) else draw(_cells)
        lines.append(",".join([t] + [draw(_cells) for _ in range(width - 1)]))
    ending = draw(st.sampled_from(["\n", "\r\n"]))
    text = ending.join(lines) + (ending if draw(st.booleans()) else "")
    return text


def _expected(header_lines: int, body: str):
    """What the format's rules say about ``body``: (rows, None) or (None, bad line)."""
    names = ["t", "theta1", "theta1_dot", "u"]
    rows, where = [], []
    pieces = body.split("\n")
    for i, piece in enumerate(pieces):
        line = header_lines + 1 + i
        text = piece.removesuffix("\r")
        if not text.strip():
            continue
        cells = text.split(",")
        if len(cells) != len(names):
            return None, line
        try:
            if "_" in text or not text.isascii():
                raise ValueError
            rows.append([float(c) for c in cells])
        except ValueError:
            return None, line
        where.append(line)
    values = np.array(rows, dtype=np.float64).reshape(-1, 4)
    if len(values) < 2:
        return None, None
    bad = ~np.isfinite(values)
    if bad.any():
        return None, where[int(np.argwhere(bad)[0][0])]
    steps = np.diff(values[:, 0])
    if not (steps > 0).all():
        return None, where[int(np.argmax(~(steps > 0))) + 1]
    return values, None


_HEAD = "# experiment: other\n# rate: 500 Hz\n# pendulum: false\n# source: oracle\n"
_PAD = 1000  # valid rows before the drawn ones: files above 64 KiB go to the C reader
_PADDING = "".join(f"{(k - _PAD) / 500.0!r},0.12345678901234566,-2.5000000000000004e-07,"
                   f"1.2345678901234567e+89\n" for k in range(_PAD))


@settings(max_examples=100, deadline=None)
@given(data_bodies())
def test_the_c_reader_takes_exactly_what_the_format_allows(body):
    """Against an oracle of the format's rules: the same values bit for bit, or an error
    naming the same bad line (the C reader never accepts or changes what the rules do not)."""
    body = _PADDING + body
    assert len(body) > 2**16
    text = _HEAD + "t,theta1,theta1_dot,u\n" + body
    values, line = _expected(5, body)
    error = None
    try:
        rec = parse_recording(text, name=NAME)
    except RecordingError as exc:
        error = exc
    if error is not None:
        message = str(error)
        assert values is None or "rate" in message, (message, body)
        if line is not None and "rate" not in message:
            assert error.line == line, (message, line, body)
        return
    assert values is not None, body
    assert np.array_equal(rec.frame.to_numpy().view(np.int64), values.view(np.int64))


def test_small_and_large_files_give_the_same_values():
    """Below 64 KiB of rows the line-by-line pass reads the rows, above it the C reader."""
    big = _big(n=4000)
    text = format_recording(big).encode()
    assert len(text) > 2**16
    for n in (3, 100, 1000, 4000):
        part = Recording(big.frame.iloc[:n], big.meta)
        assert parse_recording(format_recording(part), name=NAME) == part


def _big(n=20_000, pendulum=True):
    rng = np.random.default_rng(3)
    cols = columns_for(pendulum)
    values = rng.normal(size=(n, len(cols))) * 10.0 ** rng.integers(-8, 8, (n, len(cols)))
    values[:, 0] = np.arange(n) / 500.0
    return Recording(pd.DataFrame(values, columns=list(cols)), meta_for(pendulum, Kp1=1.0))


def test_large_files_load_exactly_and_name_a_bad_line_deep_inside(tmp_path):
    rec = _big()
    path = save_recording(rec, tmp_path / "big.csv")
    back = load_recording(path)
    assert back == rec and same_bits(back.frame, rec.frame)
    text = path.read_bytes()
    lines = text.split(b"\n")
    header = next(i for i, ln in enumerate(lines) if ln.startswith(b"t,"))
    for k, bad, match in ((15_000, b"0.1 ", None), (17_321, b"nan", "theta1 is nan"),
                          (19_000, b"x", r"theta1: 'x' is not a number")):
        edited = list(lines)
        cells = edited[header + 1 + k].split(b",")
        cells[1] = bad  # b"0.1 ": a space is legal, but not what the C reader is given
        edited[header + 1 + k] = b",".join(cells)
        blob = b"\n".join(edited)
        if match is None:  # the line-by-line pass takes it, with the same values
            got = parse_recording(blob, name=NAME)
            assert got.frame["theta1"].iloc[k] == 0.1 and len(got) == len(rec)
        else:
            raises_here(blob, match, line=header + 2 + k)
    # CR LF line ends, cut in the middle of the last line
    crlf = text.replace(b"\n", b"\r\n")
    assert same_bits(parse_recording(crlf, name=NAME).frame, rec.frame)
    cut = crlf[:-7]
    raises_here(cut, "ends in the middle of this line", line=cut.count(b"\n") + 1)
    partial = parse_recording(cut, name=NAME, allow_incomplete=True)
    assert len(partial) == len(rec) - 1 and partial.incomplete
    # a lone CR inside a row is not a line break (the C reader would take it for one)
    row = lines[header + 5]
    lone = text.replace(row + b"\n", row.replace(b",", b"\r", 1) + b"\n", 1)
    raises_here(lone, "has 5 cells, expected 6", line=header + 6)


# ----------------------------------------------------- issue 11: rate against time stamps


def test_rate_is_checked_against_the_time_stamps(tmp_path):
    frame = frame_for(True, n=50)  # 2 ms apart
    with pytest.raises(RecordingError, match=r"rate is 50 Hz \(samples 0\.02 s apart\), but "
                       r"the time stamps t are 0\.002 s apart.*500 Hz"):
        Recording(frame, meta_for(True, rate=50.0))
    # the same in a file: the message names the file
    text = format_recording(rec_for(True, n=50)).replace("# rate: 500.0 Hz", "# rate: 50.0 Hz")
    err = raises_here(text, r"rate is 50 Hz.*0\.002 s apart")
    assert err.line is None
    # unit slips are named
    ms = frame.assign(t=frame["t"] * 1000.0)
    with pytest.raises(RecordingError, match="t looks like it is in milliseconds"):
        Recording(ms, meta_for(True))
    with pytest.raises(RecordingError, match="rate looks like it is in kHz"):
        Recording(frame, meta_for(True, rate=0.5))
    decimated = frame.assign(t=frame["t"] * 5)
    with pytest.raises(RecordingError, match=r"5 nominal steps apart.*100 Hz"):
        Recording(decimated, meta_for(True))
    stamps = frame.assign(t=pd.to_timedelta(frame["t"], unit="s"))
    with pytest.raises(RecordingError, match=r"column t must hold seconds.*timedelta64"):
        Recording(stamps, meta_for(True))
    # jitter, rounded time stamps and lost frames are not a mismatch
    rng = np.random.default_rng(0)
    jitter = frame.assign(t=frame["t"] + rng.uniform(-4e-5, 4e-5, 50))
    Recording(jitter, meta_for(True))
    Recording(frame.assign(t=np.round(np.arange(50) / 300.0, 3)), meta_for(True, rate=300.0))
    lost = frame.drop(index=[5, 9, 20, 33]).reset_index(drop=True)
    Recording(lost, meta_for(True))


def test_writer_says_at_close_when_the_rate_does_not_match(tmp_path):
    path = tmp_path / "w.csv"
    w = RecordingWriter(path, meta_for(False, rate=50.0))
    w.extend(frame_for(False, n=20).to_numpy())  # 2 ms apart
    with pytest.raises(RecordingError, match=r"w\.csv: the partial file is kept.*rate is 50 Hz"
                       r".*0\.002 s apart.*'# rate:'"):
        w.close()
    assert b"# incomplete: true" in path.read_bytes()
    assert len(parse_recording(path.read_bytes().replace(b"50.0 Hz", b"500.0 Hz"),
                               allow_incomplete=True)) == 20
    with pytest.raises(RecordingError, match="rate cannot change"):
        with RecordingWriter(tmp_path / "v.csv", meta_for(False)) as v:
            v.update_meta(rate=100.0)


# ------------------------------------------------------ issue 11: labkit reads what it writes


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rec=recordings(max_rows=6), seed=_whole, trial=_whole)
def test_make_meta_save_load_round_trip(tmp_path, rec, seed, trial):
    extra = {k: v for k, v in rec.meta.items()
             if k not in ("experiment", "rate", "pendulum", "source", "created")}
    meta = make_meta(rec.kind, rate=rec.rate, pendulum=rec.pendulum, source=rec.meta["source"],
                     created=rec.meta.get("created"), **{**extra, "seed": seed, "trial": trial})
    made = Recording(rec.frame, meta)
    path = tmp_path / "rt.csv"
    save_recording(made, path, overwrite=True)
    back = load_recording(path)
    assert back == made and [type(v) for v in back.meta.values()] == [
        type(made.meta[k]) for k in back.meta]


def test_a_seed_sequence_entropy_round_trips_and_the_limits_are_said(tmp_path):
    entropy = np.random.SeedSequence().entropy
    for seed in (entropy, data.INT_MAX - 1, 10**37):
        rec = rec_for(True, seed=seed, trial=seed, frames_lost=seed)
        assert load_recording(save_recording(rec, tmp_path / f"{seed}.csv")) == rec
    with pytest.raises(RecordingError, match=r"seed must be below 2\*\*128 \(39 digits\), "
                       "got a number of 39 digits"):
        make_meta("other", rate=500, pendulum=True, source="s", seed=data.INT_MAX)
    raises_here(GOOD.replace("# Kp1: 2.0 V/rad", f"# seed: {data.INT_MAX}"), "below 2\\*\\*128",
                line=5)


def test_a_lone_surrogate_is_named_before_anything_is_written(tmp_path):
    bad = "swept Kp1 \udcff by hand"
    with pytest.raises(RecordingError, match=r"metadata notes holds '\\udcff' at position 10, "
                       "a lone surrogate"):
        make_meta("other", rate=500, pendulum=True, source="s", notes=bad)
    rec = rec_for(True)
    rec.meta["notes"] = bad
    with pytest.raises(RecordingError, match="notes holds"):
        save_recording(rec, tmp_path / "a.csv")
    with pytest.raises(RecordingError, match="my_key holds"):
        RecordingWriter(tmp_path / "w.csv", meta_for(True, my_key="\ud800"))
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"m0": 50.0}, r"m0 must be at most 10 kg, got 50\.0 kg: a mass in g instead of kg"),
        ({"l1": 85.0}, r"l1 must be at most 10 m.*in mm or cm"),
        ({"r0": 8.5e3}, r"r0 must be at most 10 m"),
        ({"rate": 1e7}, r"rate must be at most 1e\+06 Hz"),
        ({"Kp1": 10**400}, r"Kp1 must be a finite number"),
        ({"notes": "x" * (data.TEXT_MAX + 1)}, r"notes is 100001 characters long"),
    ],
)
def test_absurd_metadata_values_are_refused(changes, match):
    with pytest.raises(RecordingError, match=match):
        Recording(frame_for(True), {**meta_for(True), **changes})


def test_absurd_sizes_in_a_file_are_refused():
    raises_here(GOOD.replace("0.05 kg", "50 kg"), "g instead of kg", line=7)
    long_line = "# notes: " + "x" * (data._MAX_LINE + 10) + "\n"
    raises_here(long_line + GOOD, "longer than 1048576 bytes", line=None)
    raises_here("x" * (data._MAX_LINE + 10), "longer than")
    with pytest.raises(RecordingError, match="sync_interval"):
        RecordingWriter("never-made.csv", meta_for(True), sync_interval=float("nan"))
    assert not os.path.exists("never-made.csv")


# ------------------------------------------------------------- issue 11: overwriting files


def test_overwrite_never_replaces_a_read_only_file_or_a_link(tmp_path):
    old, new = rec_for(True), rec_for(True, seed=9)
    ro = save_recording(old, tmp_path / "ro.csv")
    os.chmod(ro, 0o444)
    before = ro.read_bytes()
    with pytest.raises(PermissionError, match=r"read-only \(mode -r--r--r--\).*chmod u\+w"):
        save_recording(new, ro, overwrite=True)
    assert ro.read_bytes() == before
    target = save_recording(old, tmp_path / "target.csv")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    with pytest.raises(FileExistsError, match=r"symbolic link \(to .*target\.csv\).*not links"):
        save_recording(new, link, overwrite=True)
    assert link.is_symlink() and target.read_bytes() == before
    with pytest.raises(FileExistsError, match="overwrite=True"):
        save_recording(new, link)  # without overwrite: the link is an existing file
    dangling = tmp_path / "dangling.csv"
    dangling.symlink_to(tmp_path / "nowhere.csv")
    with pytest.raises(FileExistsError, match="symbolic link"):
        save_recording(new, dangling, overwrite=True)
    with pytest.raises(IsADirectoryError, match="folder"):
        save_recording(new, tmp_path, overwrite=True)
    assert sorted(os.listdir(tmp_path)) == ["dangling.csv", "link.csv", "ro.csv", "target.csv"]


def _full_disk_after(monkeypatch, nbytes):
    """os.write fails with ENOSPC once ``nbytes`` bytes went to files (not stdout/stderr)."""
    real = os.write
    written = [0]

    def write(fd, chunk):
        if fd <= 2:
            return real(fd, chunk)
        if written[0] + len(chunk) > nbytes:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        written[0] += len(chunk)
        return real(fd, chunk)

    monkeypatch.setattr(os, "write", write)


def test_a_full_disk_names_the_file_and_keeps_the_old_one(tmp_path, monkeypatch):
    path = save_recording(rec_for(True), tmp_path / "r.csv")
    before = path.read_bytes()
    _full_disk_after(monkeypatch, 100)
    with pytest.raises(OSError, match=r"No space left on device while writing the file; the "
                       r"file at that path.*unchanged.*r\.csv'") as info:
        save_recording(rec_for(True, seed=2), path, overwrite=True)
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(path)
    assert ".tmp" not in str(info.value)
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["r.csv"]
    with pytest.raises(OSError, match=r"No space left.*nothing was kept.*new\.csv'"):
        save_recording(rec_for(True), tmp_path / "new.csv")
    assert os.listdir(tmp_path) == ["r.csv"]
    monkeypatch.undo()
    with RecordingWriter(tmp_path / "w.csv", meta_for(False)) as w:
        w.append([0.0, 0.0, 0.0, 0.0])
        _full_disk_after(monkeypatch, 0)
        with pytest.raises(OSError, match=r"No space left on device while appending.*w\.csv'"):
            w.append([0.002, 0.0, 0.0, 0.0])
        monkeypatch.undo()
        w.abort()
    assert len(parse_recording((tmp_path / "w.csv").read_bytes() + b"0.002,0,0,0\n")) == 2


# ------------------------------------------------------- issue 11: files that are not text


@pytest.mark.parametrize(
    ("blob", "match"),
    [
        (b"PK\x03\x04\x14\x00\x06\x00" + bytes(200), r"zip archive \(an Excel \.xlsx"),
        (b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1" + bytes(200), r"old Excel \.xls"),
        (GOOD.encode("utf-16-le"), r"UTF-16 text \(little-endian, without a byte-order mark"),
        (GOOD.encode("utf-16"), r"UTF-16 text \(little-endian, with a byte-order mark"),
        (GOOD.encode("utf-16-be"), r"UTF-16 text \(big-endian, without"),
        (GOOD.replace("\n", "\r").encode(), r"end in CR only"),
    ],
)
def test_files_that_are_not_utf8_csv_say_what_they_are(tmp_path, blob, match):
    raises_here(blob, match)
    path = tmp_path / "sheet.csv"
    path.write_bytes(blob)
    with pytest.raises(RecordingError, match=match):
        load_recording(path)


# ------------------------------------------------- issue 11: any input, labkit's own error


def _only_labkit_errors(fn, *args, **kw):
    """fn(...) returns, or raises a RecordingError (or, for the file system, an OSError)
    with a message; anything else fails the test."""
    message = None
    try:
        return fn(*args, **kw)
    except (RecordingError, OSError) as exc:
        message = str(exc)
    assert message.strip()
    return None


_anything = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=8),
    st.binary(max_size=8), st.lists(st.integers(), max_size=3),
    st.sampled_from([np.nan, np.float64(1.0), np.bool_(True), np.array([1.0, 2.0]), object(),
                     pd.DataFrame(), 10**400, "on", "yes", "Hz"]),
)


@settings(max_examples=200, deadline=None)
@given(_anything)
def test_columns_for_any_input(value):
    got = _only_labkit_errors(columns_for, value)
    if got is not None:
        assert got == (tuple(COLUMNS) if value else data._NO_PENDULUM)
    got = _only_labkit_errors(columns_for, True, value)
    if got is not None:
        assert value in (1, 2) and got == (tuple(data.DOUBLE_COLUMNS) if value == 2
                                           else tuple(COLUMNS))


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(list(data._KINDS) + ["x", "rows", "bad key"]),
                       _anything, max_size=6), _anything, _anything)
def test_make_meta_and_recording_any_input(extra, rate, pendulum):
    extra.pop("experiment", None)
    for key in ("rate", "pendulum", "source", "created"):
        extra.pop(key, None)
    meta = _only_labkit_errors(make_meta, "other", rate=rate, pendulum=pendulum, source="s",
                               **extra)
    if meta is not None:
        rec = _only_labkit_errors(Recording, frame_for(meta["pendulum"], n=4),
                                  {**meta, "rate": 500.0})
        if rec is not None:
            assert parse_recording(format_recording(rec)) == rec


_frames = st.one_of(
    _anything,
    st.builds(lambda n, k: pd.DataFrame(np.zeros((n, 6)), columns=list(COLUMNS)).assign(
        t=np.arange(n) / k), st.integers(0, 4), st.sampled_from([500.0, 50.0, 5e5, 0.5])),
    st.sampled_from([frame_for(True).astype(object), frame_for(True).astype("float32"),
                     frame_for(True).assign(theta1=pd.array([1, None, 2, 3, 4, 5], dtype="Int64")),
                     frame_for(True).set_index("t"),
                     frame_for(True).assign(t=pd.to_datetime(frame_for(True)["t"], unit="s")),
                     frame_for(True).astype(complex), frame_for(True).rename(columns=str.upper),
                     frame_for(True).assign(u=pd.Categorical([0, 1, 0, 1, 0, 1]))]),
)


@settings(max_examples=200, deadline=None)
@given(_frames, _anything)
def test_recording_and_format_any_input(frame, other):
    rec = _only_labkit_errors(Recording, frame, meta_for(True))
    if rec is not None:
        assert parse_recording(format_recording(rec)) == rec
    _only_labkit_errors(Recording, frame_for(True), other)
    _only_labkit_errors(format_recording, other)


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=_anything, flag=_anything, blob=st.binary(max_size=60))
def test_load_save_parse_list_any_input(tmp_path, path, flag, blob):
    _only_labkit_errors(load_recording, path)
    _only_labkit_errors(parse_recording, path)
    _only_labkit_errors(parse_recording, blob, name=path)
    _only_labkit_errors(parse_recording, blob, allow_incomplete=flag)
    _only_labkit_errors(load_recording, tmp_path / "none.csv", allow_incomplete=flag)
    _only_labkit_errors(save_recording, rec_for(True), tmp_path / "a.csv", overwrite=flag)
    _only_labkit_errors(save_recording, path, tmp_path / "b.csv")
    _only_labkit_errors(list_recordings, tmp_path, pattern=path)
    _only_labkit_errors(list_recordings, tmp_path, errors=path)
    _only_labkit_errors(list_recordings, path)
    (tmp_path / "c.csv").write_bytes(blob)
    table = list_recordings(tmp_path, errors="report")
    assert set(table["file"]) >= {"c.csv"}


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(meta=_anything, interval=_anything, samples=st.lists(_anything, max_size=3),
       mapping=st.dictionaries(st.sampled_from(list(COLUMNS) + ["x"]), _anything, max_size=6))
def test_writer_any_input(tmp_path, meta, interval, samples, mapping):
    path = tmp_path / "w.csv"
    path.unlink(missing_ok=True)
    _only_labkit_errors(RecordingWriter, path, meta)
    w = _only_labkit_errors(RecordingWriter, path, meta_for(True), sync_interval=interval)
    if w is None:
        w = RecordingWriter(path, meta_for(True))
    for sample in samples:
        _only_labkit_errors(w.append, sample)
    _only_labkit_errors(w.append, mapping)
    _only_labkit_errors(w.extend, samples)
    _only_labkit_errors(w.update_meta, notes=meta)
    _only_labkit_errors(w.close)
    assert _only_labkit_errors(load_recording, path, allow_incomplete=True) is not None or (
        w.rows < 2)


# ------------------------------------------- issue 13: the double pendulum's theta3 columns


def rec2(n: int = 6, **extra) -> Recording:
    return Recording(frame_for(True, n, links=2), meta_for(True, links=2, **extra))


def test_a_double_recording_has_theta3_in_canonical_order_and_six_states():
    rec = rec2(Kp1=1.0, Kp2=2.0, Kp3=3.0, Kd1=0.1, Kd2=0.2, Kd3=0.3, reference="up-up")
    assert list(rec.frame.columns) == ["t", "theta1", "theta2", "theta3", "theta1_dot",
                                       "theta2_dot", "theta3_dot", "u"]
    assert list(data.DOUBLE_COLUMNS) == list(rec.frame.columns)
    assert data.DOUBLE_COLUMNS["theta3"] == "rad" and data.DOUBLE_COLUMNS["theta3_dot"] == "rad/s"
    assert rec.links == 2 and "double pendulum attached" in repr(rec)
    np.testing.assert_array_equal(
        rec.state(), rec.frame[["theta1", "theta2", "theta3", "theta1_dot", "theta2_dot",
                                "theta3_dot"]].to_numpy())
    text = format_recording(rec)
    for line in ("# links: 2\n", "# Kp3: 3.0 V/rad\n", "# Kd3: 0.3 V s/rad\n",
                 "# reference: up-up\n",
                 "t,theta1,theta2,theta3,theta1_dot,theta2_dot,theta3_dot,u\n"):
        assert line in text
    gain_lines = [x.split(":")[0][2:] for x in text.splitlines() if x.startswith("# K")]
    assert tuple(gain_lines) == data.DOUBLE_GAIN_NAMES  # written in the state's order
    shuffled = rec.frame[list(reversed(rec.frame.columns))]
    assert Recording(shuffled, rec.meta) == rec  # any column order, stored canonically
    assert parse_recording(text) == rec


def test_single_pendulum_files_are_unchanged():
    rec = rec_for(True, Kp1=1.0, Kd2=0.5)
    text = format_recording(rec)
    assert "links" not in text and "theta3" not in text and rec.links == 1
    assert rec.state().shape == (6, 4)
    assert data.GAIN_NAMES == ("Kp1", "Kp2", "Kd1", "Kd2")  # the single rig's four gains
    assert data.DOUBLE_GAIN_NAMES == ("Kp1", "Kp2", "Kp3", "Kd1", "Kd2", "Kd3")
    assert Recording(frame_for(True), meta_for(True, links=1)).frame.equals(rec.frame)


def test_the_double_references_are_the_models_equilibria():
    from labkit.systems import double

    assert data.DOUBLE_REFERENCES == tuple(double.EQUILIBRIA)
    assert data.DOUBLE_GAIN_NAMES == double.GAIN_NAMES


@pytest.mark.parametrize(("frame_links", "meta", "match"), [
    (2, {}, r"unknown column\(s\) 'theta3', 'theta3_dot'; .*add the metadata line "
            r"'# links: 2'"),
    (1, {"links": 2}, r"missing column\(s\) theta3, theta3_dot; with the pendulum a double "
                      r"pendulum \(links: 2\) the columns are t, theta1, theta2, theta3"),
    (1, {"links": 3}, r"metadata links must be 1 or 2 .*got 3"),
    (1, {"links": True}, r"metadata links must be 1 or 2"),
    (1, {"links": "2"}, r"metadata links must be 1 or 2"),
    (1, {"Kp3": 1.0}, r"metadata Kp3 belong\(s\) to the double pendulum's six-state law and "
                      r"need links: 2 .*\(no links key\)"),
    (1, {"links": 1, "reference": "up-up"}, r"metadata reference .*need links: 2"),
    (2, {"links": 2, "reference": "up"}, r"metadata reference must be one of down-down, up-up, "
                                         r"up-down, down-up"),
    (2, {"links": 2, "Kd3": 1.0 + 0j}, r"metadata Kd3 must be a real number in V s/rad"),
])
def test_bad_double_recordings_say_what_is_wrong(frame_links, meta, match):
    with pytest.raises(RecordingError, match=match):
        Recording(frame_for(True, links=frame_links), meta_for(True, **meta))


def test_links_2_needs_the_pendulum():
    with pytest.raises(RecordingError, match="links is 2 .* but pendulum is false"):
        Recording(frame_for(False), meta_for(False, links=2))
    with pytest.raises(RecordingError, match="links is 2 .* but pendulum is false"):
        columns_for(False, 2)


@pytest.mark.parametrize(("old", "new", "match", "at"), [
    ("# links: 2", "# links: two", "links must be a whole number, got 'two'", "# links"),
    ("# links: 2", "# links: 3", "links must be 1 or 2", None),
    ("# Kp3: 3.0 V/rad", "# Kp3: 3.0 V s/rad", "Kp3 must be in V/rad", "# Kp3"),
    ("# links: 2\n", "", r"metadata Kp3, reference belong\(s\) .* need links: 2", None),
    ("t,theta1,theta2,theta3,", "t,theta1,theta2,", r"missing column\(s\) theta3", "t,"),
])
def test_bad_double_files_name_file_line_and_problem(old, new, match, at):
    text = format_recording(rec2(Kp3=3.0, reference="down-down"))
    assert old in text
    bad = text.replace(old, new)
    with pytest.raises(RecordingError, match=match) as info:
        parse_recording(bad, name=NAME)
    assert NAME in str(info.value)
    if at is not None:  # the line named is the line at fault
        assert info.value.line == 1 + next(
            i for i, x in enumerate(bad.splitlines()) if x.startswith(at))


def test_writer_writes_a_double_recording_and_keeps_its_links(tmp_path):
    rec = rec2(n=5, reference="up-down")
    path = tmp_path / "w2.csv"
    with RecordingWriter(path, {k: v for k, v in rec.meta.items() if k != "reference"}) as w:
        assert w.columns == tuple(data.DOUBLE_COLUMNS)
        with pytest.raises(RecordingError, match="links cannot change while recording"):
            w.update_meta(links=1)
        with pytest.raises(RecordingError, match="metadata reference must be one of"):
            w.update_meta(reference="up")
        w.update_meta(reference="up-down")
        with pytest.raises(RecordingError, match="Kp3 belong"):
            RecordingWriter(tmp_path / "x.csv", meta_for(True, Kp3=1.0))
        w.extend(rec.frame.to_numpy())
    back = load_recording(path)
    assert back == rec and same_bits(back.frame, rec.frame)
    assert not (tmp_path / "x.csv").exists()


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rec=recordings(max_rows=8).filter(lambda r: r.links == 2))
def test_double_round_trip_through_files(tmp_path, rec):
    path = tmp_path / "rt2.csv"
    save_recording(rec, path, overwrite=True)
    back = load_recording(path)
    assert back == rec and same_bits(back.frame, rec.frame) and back.links == 2
    assert [type(v) for v in back.meta.values()] == [type(rec.meta[k]) for k in back.meta]
