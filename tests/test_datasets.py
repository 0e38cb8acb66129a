"""The bundled data (labkit.datasets, data/), the free-swing importer, notebook 01's checks."""

import json
import math
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from uncertainties import ufloat

from labkit import checks, datasets, fitting
from labkit.data import RecordingError, import_free_swing_txt, load_recording
from labkit.rig import hidden_truth

DATA = datasets.DATA_DIR
RAW = DATA / datasets.REAL_FREE_SWING_RAW


# ------------------------------------------------------------------------------ the files


def test_make_data_regenerates_every_file_bit_for_bit(tmp_path):
    written = datasets.regenerate(tmp_path, raw_from=DATA)
    expected = [c.file for c in datasets.captures()] + [
        datasets.REAL_FREE_SWING, datasets.IDENTIFIED_JSON]
    assert sorted(written) == sorted(expected)
    for name in expected:  # the recordings byte for byte, the fitted numbers to 1e-5
        assert datasets.same_content(name, (DATA / name).read_bytes(),
                                     (tmp_path / name).read_bytes()), (
            f"data/{name} is not what `make data` makes: run it and commit the result")
    assert datasets.regenerate(tmp_path, raw_from=DATA) == []  # nothing changes a second time
    # a damaged file is found by --check and repaired by a rewrite
    victim = tmp_path / datasets.names("identification")[4]
    victim.write_bytes(victim.read_bytes().replace(b"\n0.01,", b"\n0.0100,", 1))
    assert datasets.regenerate(tmp_path, raw_from=DATA, check=True) == [victim.name]
    edited = victim.read_bytes()
    # ... but a rewrite refuses a file changed by hand, unless forced (after a backup)
    with pytest.raises(datasets.EditedDataError, match=victim.name) as info:
        datasets.regenerate(tmp_path, raw_from=DATA)
    assert info.value.names == [victim.name] and victim.read_bytes() == edited
    assert datasets.regenerate(tmp_path, raw_from=DATA, force=True) == [victim.name]
    assert victim.read_bytes() == (DATA / victim.name).read_bytes()
    assert [p.read_bytes() for p in (tmp_path / ".backup").iterdir()] == [edited]


def test_check_mode_of_the_command_line(tmp_path, capsys):
    for name in datasets.names() + [datasets.IDENTIFIED_JSON, datasets.REAL_FREE_SWING_RAW]:
        shutil.copy(DATA / name, tmp_path / name)
    assert datasets.main(["--check", "--folder", str(tmp_path)]) == 0
    (tmp_path / datasets.IDENTIFIED_JSON).unlink()
    assert datasets.main(["--check", "--folder", str(tmp_path)]) == 1
    assert f"stale: {datasets.IDENTIFIED_JSON}" in capsys.readouterr().out
    assert not (tmp_path / datasets.IDENTIFIED_JSON).exists()  # --check writes nothing


def test_every_recording_in_data_is_listed_documented_and_small():
    on_disk = sorted(p.name for p in DATA.glob("*.csv"))
    assert on_disk == sorted(datasets.names())
    readme = (DATA / "README.md").read_text(encoding="utf-8")
    ident = set(datasets.names("identification"))
    for name in [n for n in on_disk if n not in ident] + [
            datasets.IDENTIFIED_JSON, datasets.REAL_FREE_SWING_RAW, "LICENSE-free-swing"]:
        assert name in readme, f"data/README.md does not describe {name}"
    # the 18 arm runs are described by one brace pattern
    kp = ",".join(f"{k:g}" for k in datasets.IDENTIFICATION_KP1)
    m0 = ",".join(f"{m:g}" for m in datasets.IDENTIFICATION_M0)
    trials = ",".join(str(i) for i in range(1, datasets.IDENTIFICATION_TRIALS + 1))
    assert f"arm_oscillation_Kp1-{{{kp}}}_m0-{{{m0}}}_trial0{{{trials}}}.csv" in readme
    assert ident == {f"arm_oscillation_Kp1-{a:g}_m0-{b:g}_trial{c:02d}.csv"
                     for a in datasets.IDENTIFICATION_KP1 for b in datasets.IDENTIFICATION_M0
                     for c in range(1, datasets.IDENTIFICATION_TRIALS + 1)}
    total = sum(p.stat().st_size for p in DATA.iterdir() if p.is_file())
    assert total < 4e6, f"data/ holds {total / 1e6:.1f} MB; keep it to a few MB"


def test_simulated_files_say_how_they_were_made():
    for c in datasets.captures():
        rec = datasets.load(c.file)
        m = rec.meta
        assert m["simulated"] == "true" and m["dataset"] == datasets.DATASET_ID
        assert m["source"].startswith("simulated: labkit sim rig, student 'class-rig'")
        assert "python -m labkit.datasets" in m["source"]
        assert m["seed"] == c.seed and m["rig"] == "sim:class-rig" and m["trial"] == c.trial
        assert "created" not in m and "labkit_version" not in m  # no clock in the bytes
        assert m["rate"] == c.rate and rec.duration == pytest.approx(c.duration)
    seeds = [c.seed for c in datasets.captures()]
    assert len(set(seeds)) == len(seeds)  # independent noise in every file


def test_identification_set_covers_the_protocol():
    recs = datasets.load_group("identification")
    settings = {(r.meta["Kp1"], r.meta["m0"]) for r in recs}
    assert settings == {(k, m) for k in datasets.IDENTIFICATION_KP1
                        for m in datasets.IDENTIFICATION_M0}
    assert len(recs) == len(settings) * datasets.IDENTIFICATION_TRIALS
    starts = [r.frame["theta1"].iloc[0] for r in recs]
    assert len(set(starts)) > 3  # the "hand" releases from different angles
    assert all(math.radians(39) < s < math.radians(51) for s in starts)
    assert all(np.abs(r.u).max() < 10.0 for r in recs)  # no saturation


def test_verification_set_for_issue_6():
    recs = {n: datasets.load(n) for n in datasets.names("verification")}
    assert all(r.pendulum and r.kind == "free_response" for r in recs.values())
    th2_start = [abs(r.frame["theta2"].iloc[0]) for r in recs.values()]
    assert min(th2_start) < 0.05 and max(th2_start) > 1.5  # hanging, small and large swings
    on = [r for r in recs.values() if r.meta["controller"]]
    assert {r.meta["Kp1"] for r in on} == {2.0, 4.0}
    swing = datasets.load("free_swing_sim_trial01.csv")
    assert swing.kind == "free_swing"
    assert np.abs(swing.frame["theta1"]).max() <= 2 * math.pi / 2048  # held: encoder jitter only


def test_names_and_errors():
    assert datasets.names("real") == [datasets.REAL_FREE_SWING]
    with pytest.raises(ValueError, match="group must be one of"):
        datasets.names("bogus")
    with pytest.raises(FileNotFoundError, match="make data"):
        datasets.path("nothing_here.csv")


# ------------------------------------------------------------------ identified parameters


def test_identified_json_matches_the_recordings_and_the_hidden_truth():
    stored = datasets.load_identified()
    recs = datasets.load_group("identification")
    l1 = recs[0].meta["l1"]
    arm = fitting.identify_arm(recs, l1=l1)
    for key in ("m1", "b1", "Km"):
        assert stored.params.to_dict()[key] == pytest.approx(getattr(arm, key).n, rel=1e-10)
        assert stored.std[key] == pytest.approx(getattr(arm, key).s, rel=1e-9)
    # fitting's accuracy requirement: within 3 reported sigma of the rig's equivalent values.
    # The fit finds J_arm = m1 l1^2 with the measured l1 (1 mm ruler), so m1 is J_arm / l1^2.
    truth, eq = hidden_truth(datasets.CLASS_RIG)
    for key, want in (("m1", truth.J_arm / l1**2), ("b1", eq.b1), ("Km", eq.Km),
                      ("b2", eq.b2)):
        got, std = stored.params.to_dict()[key], stored.std[key]
        assert abs(got - want) < 3 * std, f"{key}: {got:.6g} +- {std:.2g}, truth {want:.6g}"
    u = stored.ufloats()
    assert u["m1"].s == pytest.approx(stored.std["m1"])
    assert u["b2"].s == pytest.approx(stored.std["b2"])
    assert u["g"] == 9.81  # no uncertainty: a plain float
    from uncertainties import covariance_matrix

    assert np.allclose(covariance_matrix([u["m1"], u["b1"], u["Km"]]), stored.covariance)


def test_load_identified_refuses_other_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"params": {"m1": 1.0}}))
    with pytest.raises(ValueError, match="bad.json"):
        datasets.load_identified(bad)
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not an identified-parameters file"):
        datasets.load_identified(bad)


# ---------------------------------------------------------------------------- the importer


def raw_lines():
    return RAW.read_text(encoding="utf-8").split("\n")


def test_importer_on_the_shipped_real_file():
    rec = import_free_swing_txt(RAW, source="test")
    angles = np.array([float(x) for x in raw_lines()[2:] if x.strip()])
    assert len(rec) == 5000 == angles.size and rec.rate == 1000.0
    assert rec.kind == "free_swing" and rec.pendulum and rec.meta["controller"] is False
    assert np.array_equal(rec.t, np.arange(5000) / 1000.0)
    assert np.array_equal(rec.frame["theta2"], np.deg2rad(angles))  # encoder zero and sign kept
    for col in ("theta1", "theta1_dot", "u"):
        assert not rec.frame[col].any(), col
    assert np.array_equal(rec.frame["theta2_dot"], np.gradient(rec.frame["theta2"], rec.t))
    m = rec.meta
    assert "theta2" in m["measured"] and "theta1 = 0" in m["assumed"] and "u = 0" in m["assumed"]
    assert "theta2_dot" in m["derived"] and "not measured" in m["derived"]
    assert m["encoder_sign"] == "+1" and m["encoder_zero"].startswith("0.0 deg")
    flipped = import_free_swing_txt(RAW, source="test", zero_deg=2.5, sign=-1)
    assert np.allclose(flipped.frame["theta2"], -np.deg2rad(angles - 2.5), rtol=0, atol=1e-15)
    assert flipped.meta["encoder_sign"] == "-1" and flipped.meta["encoder_zero"].startswith("2.5")


def test_shipped_conversion_keeps_the_attribution():
    rec = datasets.load(datasets.REAL_FREE_SWING)
    assert rec == datasets.import_real_free_swing()
    m = rec.meta
    assert m["licence"] == "MIT"
    assert m["origin_commit"] == "1f3bb8046d5af4cc32c2965cad34336f1e13e43a"
    assert "jensen-benard/rotary-inverted-pendulum" in m["source"]
    licence = (DATA / "LICENSE-free-swing").read_text(encoding="utf-8")
    assert "MIT License" in licence and "Copyright (c) 2025 jensen-benard" in licence


def test_real_swing_facts():
    rec = datasets.load(datasets.REAL_FREE_SWING)
    swing = fitting.identify_pendulum_damping(rec, m2=0.012, l2=0.082)
    assert swing.friction.best == "combined"
    assert swing.omega0.n == pytest.approx(10.96, abs=0.1)
    assert swing.dropped >= 1  # the release transient
    assert math.degrees(swing.amplitude_range[1]) > 30  # no small-amplitude tail


def write(tmp_path, lines, name="swing.txt", ending="\n"):
    p = tmp_path / name
    p.write_text(ending.join(lines) + ending, encoding="utf-8", newline="")
    return p


@pytest.mark.parametrize(
    ("edit", "line", "message"),
    [
        (lambda L: ["angle, rate, t"] + L[1:], 1, "expected the header"),
        (lambda L: L[:1] + ["90, 1000"] + L[2:], 2, "3 comma-separated values"),
        (lambda L: L[:1] + ["90, fast, 5"] + L[2:], 2, "sample_rate must be a decimal number"),
        (lambda L: L[:1] + ["90, 0, 5"] + L[2:], 2, "must be > 0"),
        (lambda L: L[:9] + ["-91.4x"] + L[10:], 10, "must be a decimal number"),
        (lambda L: L[:9] + ["nan"] + L[10:], 10, "must be a decimal number"),
        (lambda L: L[:9] + ["-91.4, -91.5"] + L[10:], 10, "must be a decimal number"),
        (lambda L: L[:9] + [""] + L[10:], 10, "blank line among the angles"),
        (lambda L: L + ["12.5"], 5003, "more angles than"),
        (lambda L: L[:-40], None, "it is truncated"),
    ],
)
def test_importer_refuses_malformed_copies(tmp_path, edit, line, message):
    lines = [x for x in raw_lines() if x != ""]
    p = write(tmp_path, edit(lines))
    with pytest.raises(RecordingError, match=message) as info:
        import_free_swing_txt(p, source="test")
    assert str(p) in str(info.value)
    if line is not None:
        assert info.value.line == line and f"line {line}:" in str(info.value)


def test_importer_edge_cases(tmp_path):
    lines = [x for x in raw_lines() if x != ""]
    crlf = import_free_swing_txt(write(tmp_path, lines, "crlf.txt", "\r\n"), source="t")
    assert crlf.frame.equals(import_free_swing_txt(RAW, source="t").frame)
    padded = import_free_swing_txt(write(tmp_path, lines + ["", " "], "pad.txt"), source="t")
    assert len(padded) == 5000
    short = import_free_swing_txt(write(tmp_path, lines[:-40], "short.txt"), source="t",
                                  allow_incomplete=True)
    assert len(short) == 4960 and short.incomplete
    empty = tmp_path / "empty.txt"
    empty.write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        import_free_swing_txt(empty, source="t")
    binary = tmp_path / "bin.txt"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(RecordingError, match="not a UTF-8 text file"):
        import_free_swing_txt(binary, source="t")
    with pytest.raises(FileNotFoundError):
        import_free_swing_txt(tmp_path / "missing.txt", source="t")
    with pytest.raises(ValueError, match="sign must be"):
        import_free_swing_txt(RAW, source="t", sign=2)
    with pytest.raises(RecordingError, match="source"):
        import_free_swing_txt(RAW, source="")
    out = tmp_path / "converted.csv"
    from labkit.data import save_recording

    save_recording(import_free_swing_txt(RAW, source="t"), out)
    assert load_recording(out) == import_free_swing_txt(RAW, source="t")


# ------------------------------------------------------------------ checks of notebook 01


def closed_form_inputs():
    # runs computed from known parameters: m1 = 0.03 kg, Km = 0.005 N m/V, b1 = 3e-4
    l1, r0, m0, kp = 0.085, 0.085, 0.05, 2.0
    ja, jb = 0.03 * l1**2, 0.03 * l1**2 + m0 * r0**2
    return dict(omega_a=math.sqrt(0.005 * kp / ja), omega_b=math.sqrt(0.005 * kp / jb),
                sigma_a=3e-4 / (2 * ja), sigma_b=3e-4 / (2 * jb), Kp=kp, m0=m0, r0=r0, l1=l1)


def test_check_closed_form_identification():
    k = closed_form_inputs()
    assert not checks.closed_form_identification(..., ..., ..., **k)
    ok = checks.closed_form_identification(0.03, 0.005, 3e-4, **k)
    assert ok and "[ok]" in repr(ok)
    with_errors = {key: ufloat(v, 0.01 * v) for key, v in k.items()
                   if key.startswith(("omega", "sigma"))}
    assert checks.closed_form_identification(ufloat(0.03, 1e-4), 0.005, 3e-4, **(k | with_errors))
    cases = [
        ((-0.03 * 1.3, 0.005, 3e-4), "swapped"),
        ((0.03 * 0.085**2, 0.005, 3e-4), "factor l1"),
        ((0.03, -0.005, 3e-4), "wrong sign"),
        ((0.03, 0.0051, 3e-4), "Km_cf does not follow"),
        ((0.03, 0.005, float("nan")), "division by zero"),
    ]
    for args, message in cases:
        with pytest.raises(checks.AnswerError, match=message):
            checks.closed_form_identification(*args, **k)
    # the damped frequencies instead of the natural ones
    wa_d = math.sqrt(k["omega_a"] ** 2 - k["sigma_a"] ** 2)
    wb_d = math.sqrt(k["omega_b"] ** 2 - k["sigma_b"] ** 2)
    m1_d = k["m0"] * k["r0"] ** 2 * wb_d**2 / (k["l1"] ** 2 * (wa_d**2 - wb_d**2))
    with pytest.raises(checks.AnswerError, match="damped frequencies"):
        checks.closed_form_identification(m1_d, 0.005, 3e-4, **k)


def test_check_least_sensitive_m1():
    good, bad = ufloat(0.0338, 0.00005), ufloat(0.0322, 0.0007)
    assert not checks.least_sensitive_m1(..., from_frequencies=good, from_decay_rates=bad)
    assert checks.least_sensitive_m1(good, from_frequencies=good, from_decay_rates=bad)
    with pytest.raises(checks.AnswerError, match="from the decay rates"):
        checks.least_sensitive_m1(bad, from_frequencies=good, from_decay_rates=bad)
    with pytest.raises(checks.AnswerError, match="neither"):
        checks.least_sensitive_m1(0.05, from_frequencies=good, from_decay_rates=bad)
    # the judgement follows the uncertainties, not the names
    assert checks.least_sensitive_m1(bad, from_frequencies=ufloat(0.0338, 0.01),
                                     from_decay_rates=bad)


def test_check_friction_model():
    rec = datasets.load(datasets.REAL_FREE_SWING)
    sel = fitting.identify_pendulum_damping(rec, m2=0.012, l2=0.082).friction
    assert not checks.friction_model(..., sel)
    assert checks.friction_model(sel.best, sel)
    assert checks.friction_model(" Combined ", sel)
    for wrong in ("viscous", "coulomb"):
        with pytest.raises(checks.AnswerError, match="do not support"):
            checks.friction_model(wrong, sel)
    with pytest.raises(checks.AnswerError, match="must be one of"):
        checks.friction_model("stiction", sel)


def test_two_mass_closed_form_recovers_the_parameters():
    # the runs of closed_form_inputs() were made from m1 = 0.03 kg, Km = 0.005, b1 = 3e-4
    k = closed_form_inputs()
    cf = fitting.two_mass_closed_form(**k)
    for got, want in ((cf.m1, 0.03), (cf.Km, 0.005), (cf.b1, 3e-4), (cf.m1_from_decay_rates, 0.03)):
        assert math.isclose(got, want, rel_tol=1e-12)
    # with ufloats the uncertainties propagate: frequencies measured to 0.01 %, decay rates to
    # 1 % (as in notebook 01) make the frequency route the precise one
    u = k | {key: ufloat(v, (1e-4 if key.startswith("omega") else 1e-2) * v)
             for key, v in k.items() if key.startswith(("omega", "sigma"))}
    cf = fitting.two_mass_closed_form(**u)
    assert cf.m1.s / cf.m1.n < cf.m1_from_decay_rates.s / cf.m1_from_decay_rates.n
    with pytest.raises(fitting.FitError, match="swapped"):
        fitting.two_mass_closed_form(**(k | {"omega_a": k["omega_b"], "omega_b": k["omega_a"]}))
    with pytest.raises(fitting.FitError, match="m0 must be positive"):
        fitting.two_mass_closed_form(**(k | {"m0": 0.0}))


# ---------------------------------------------------------- protection of hand-edited files


def _tiny_data(tmp_path, monkeypatch):
    """A two-file data folder made by a stand-in generator whose output can be changed."""
    out = {"a.csv": b"one\n", "b.csv": b"two\n"}
    monkeypatch.setattr(datasets, "_files", lambda raw: {k: (lambda k=k: out[k]) for k in out})
    assert datasets.regenerate(tmp_path) == ["a.csv", "b.csv"]
    return out


def test_out_of_date_files_are_rewritten_but_hand_edits_are_refused(tmp_path, monkeypatch,
                                                                    capsys):
    out = _tiny_data(tmp_path, monkeypatch)
    assert (tmp_path / datasets.MANIFEST).read_text().splitlines() == [
        f"{datasets._sha256(b'one' + bytes([10]))}  a.csv",
        f"{datasets._sha256(b'two' + bytes([10]))}  b.csv"]
    # the code changed: a file as generated is simply rewritten (no force, no backup)
    out["a.csv"] = b"one, revised\n"
    assert datasets.regenerate(tmp_path) == ["a.csv"]
    assert (tmp_path / "a.csv").read_bytes() == b"one, revised\n"
    assert not (tmp_path / ".backup").exists()
    # a hand edit is refused, by the command line too (exit 2, the file named, nothing written)
    (tmp_path / "b.csv").write_bytes(b"two, by hand\n")
    out["a.csv"] = b"one, third\n"
    assert datasets.main(["--folder", str(tmp_path)]) == 2
    assert "b.csv" in capsys.readouterr().err
    assert (tmp_path / "b.csv").read_bytes() == b"two, by hand\n"
    assert (tmp_path / "a.csv").read_bytes() == b"one, revised\n"  # all or nothing
    # two forced runs within the same second keep both backups
    assert datasets.main(["--folder", str(tmp_path), "--force"]) == 0
    (tmp_path / "b.csv").write_bytes(b"two, by hand again\n")
    assert datasets.regenerate(tmp_path, force=True) == ["b.csv"]
    backups = sorted(p.read_bytes() for p in (tmp_path / ".backup").iterdir())
    assert backups == [b"two, by hand\n", b"two, by hand again\n"]
    assert datasets.regenerate(tmp_path) == []


def test_the_shipped_data_folder_records_what_was_generated():
    manifest = datasets._read_manifest(DATA)
    assert sorted(manifest) == sorted(datasets.names() + [datasets.IDENTIFIED_JSON])
    for name, digest in manifest.items():
        assert datasets._sha256((DATA / name).read_bytes()) == digest, name


def test_identified_file_is_up_to_date_within_the_fits_last_digits_only():
    name = datasets.IDENTIFIED_JSON
    stored = (DATA / name).read_bytes()
    doc = json.loads(stored)
    b2 = doc["params"]["b2"]
    near = json.dumps({**doc, "params": {**doc["params"], "b2": b2 * (1 + 3.5e-9)}}).encode()
    assert datasets.same_content(name, stored, near)  # another CPU's last digits
    far = json.dumps({**doc, "params": {**doc["params"], "b2": b2 * (1 + 1e-4)}}).encode()
    assert not datasets.same_content(name, stored, far)  # a real change is stale
    moved = json.dumps({**doc, "student": "someone-else"}).encode()
    assert not datasets.same_content(name, stored, moved)
    assert not datasets.same_content("free_swing_sim_trial01.csv", b"a,b\n1,2\n", b"a,b\n1,3\n")


# ------------------------------------------------ issue 11: the importer's files and bounds


def test_the_importer_is_also_a_name_of_datasets():
    assert datasets.import_free_swing_txt is import_free_swing_txt


def test_importer_takes_a_bom_as_load_recording_does(tmp_path):
    lines = [x for x in raw_lines() if x != ""]
    p = tmp_path / "bom.txt"
    p.write_bytes(b"\xef\xbb\xbf" + ("\n".join(lines) + "\n").encode())
    got, want = import_free_swing_txt(p, source="t"), import_free_swing_txt(RAW, source="t")
    assert got.frame.equals(want.frame)
    assert {**got.meta, "imported_from": ""} == {**want.meta, "imported_from": ""}


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda L: "\n".join([L[0] + ",,,", L[1] + ",,,"] + [x + ",,," for x in L[2:]]),
         r"line 1: .*padded with empty cells \(trailing commas"),
        (lambda L: "\r".join(L) + "\r", r"end in CR only.*LF \(Unix\) or CR LF"),
        (lambda L: ("\n".join(L) + "\n").encode("utf-16-le"),
         r"not a UTF-8 text file: this file is UTF-16 text \(little-endian, without a "
         r"byte-order mark\).*save it as UTF-8 text"),
        (lambda L: ("\n".join(L) + "\n").encode("utf-16"), r"UTF-16 text \(little-endian, with "),
        (lambda L: b"PK\x03\x04\x14\x00\x06\x00" + bytes(300),
         r"zip archive \(an Excel \.xlsx or LibreOffice \.ods workbook\?\).*save it as UTF-8"),
        (lambda L: "\n".join(L[:1] + ["90, 1e300, 5"] + L[2:]) + "\n",
         r"line 2: sample_rate must be at most 1e\+06 Hz.*1e\+300 Hz"),
        (lambda L: "\n".join(L[:1] + ["90, 1000, 1e300"] + L[2:]) + "\n",
         r"line 2: .*duration_sec at most 100000 s"),
        (lambda L: "\n".join(L[:3] + ["1" * 400] + L[4:]) + "\n",
         r"line 4: the pendulum angle \(deg\) must be finite"),
        (lambda L: b"\xc3(" + "\n".join(L).encode(), r"not a UTF-8 text file \(invalid .* line 1"),
    ],
)
def test_importer_says_what_a_file_is_and_what_would_be_right(tmp_path, make, message):
    lines = [x for x in raw_lines() if x != ""]
    blob = make(lines)
    p = tmp_path / "swing.txt"
    p.write_bytes(blob if isinstance(blob, bytes) else blob.encode())
    with pytest.raises(RecordingError, match=message) as info:
        import_free_swing_txt(p, source="test")
    assert str(info.value).startswith(str(p) + ": ")
    assert len(str(info.value)) < 600  # never the whole file in the message


def test_importer_arguments_are_checked(tmp_path):
    for kw, match in (({"sign": np.array([1])}, "sign must be"), ({"sign": True}, "sign"),
                      ({"zero_deg": "0"}, "zero_deg"),
                      ({"zero_deg": 1e308}, r"beyond \+-1e\+06 deg"),
                      ({"allow_incomplete": "yes"}, "allow_incomplete must be True or False"),
                      ({"rig": "nowhere"}, "rig must be of the form"),
                      ({"trial": -1}, "trial must be >= 0")):
        with pytest.raises(RecordingError, match=match) as info:
            import_free_swing_txt(RAW, source="t", **kw)
        assert not str(info.value).startswith("Traceback")
    with pytest.raises(RecordingError, match="path must be a file name"):
        import_free_swing_txt(3, source="t")


_swing_head = "trigger_start_deg, sample_rate, duration_sec\n90, 100, 0.05\n"


@st.composite
def swing_files(draw):
    """Small free-swing files, mutated the way hands and tools damage files."""
    base = bytearray((_swing_head + "".join(f"{-90 + k * 0.088:.2f}\n" for k in range(5)))
                     .encode())
    for _ in range(draw(st.integers(0, 4))):
        op = draw(st.sampled_from(["flip", "insert", "delete"]))
        pos = draw(st.integers(0, len(base) - 1))
        if op == "flip":
            base[pos] = draw(st.integers(0, 255))
        elif op == "insert":
            base[pos:pos] = draw(st.sampled_from([b",", b"\n", b"\r", b" ", b"nan", b"-",
                                                  b"e999", b"\xff", b"1", b"\x00",
                                                  b"\xef\xbb\xbf"]))
        else:
            del base[pos : pos + draw(st.integers(1, 6))]
    return bytes(base)


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=st.one_of(swing_files(), st.binary(max_size=200)), incomplete=st.booleans())
def test_importer_any_file_gives_a_recording_or_its_own_error(tmp_path, blob, incomplete):
    p = tmp_path / "any.txt"
    p.write_bytes(blob)
    message = None
    try:
        rec = import_free_swing_txt(p, source="fuzz", allow_incomplete=incomplete)
    except RecordingError as exc:
        message = str(exc)
    if message is None:
        assert rec.kind == "free_swing" and len(rec) >= 2 and np.isfinite(rec.state()).all()
    else:
        assert message.startswith(str(p) + ": ") and len(message) < 600
