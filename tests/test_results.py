"""labkit.results: the student's results file, never silently overwritten, clear errors."""

import json

import numpy as np
import pytest

from labkit import datasets, fitting, results
from labkit.results import ResultsError


@pytest.fixture(scope="module")
def doc():
    recs = datasets.load_group("identification")
    arm = fitting.identify_arm(recs, l1=0.083)
    swing = fitting.identify_pendulum_damping(datasets.load("free_swing_sim_trial01.csv"),
                                              m2=0.75 * 0.0243, l2=2 / 3 * 0.148)
    return results.make_document(" JDoe", arm, swing, l1=0.083, pendulum_length=0.148,
                                 pendulum_mass=0.0243)


def test_document_matches_the_shipped_class_rig_layout_and_values(doc):
    shipped = datasets.load_identified()
    assert doc["student"] == "jdoe" and doc["format"] == results.FORMAT
    for key, value in shipped.params.to_dict().items():
        assert doc["params"][key] == pytest.approx(value, rel=1e-9), key
    for key, value in shipped.std.items():
        assert doc["std"][key] == pytest.approx(value, rel=1e-6), key
    np.testing.assert_allclose(doc["covariance_m1_b1_Km"], shipped.covariance, rtol=1e-6)


def test_save_load_roundtrip_and_numbered_backups(tmp_path, doc):
    first = results.save_identified(doc, folder=tmp_path)
    assert first.path == tmp_path / "identified_jdoe.json" and first.backup is None
    ident = results.load_identified(first.path, student="JDOE")
    assert ident.params.m1 == doc["params"]["m1"] and ident.info["student"] == "jdoe"
    assert ident.ufloats()["m1"].s == pytest.approx(doc["std"]["m1"])
    assert results.save_identified(doc, folder=tmp_path).backup is None  # same content
    changed = {**doc, "params": {**doc["params"], "m1": 0.04}}
    second = results.save_identified(changed, folder=tmp_path)
    assert second.backup == tmp_path / "identified_jdoe.1.json"
    assert json.loads(second.backup.read_text())["params"]["m1"] == doc["params"]["m1"]
    third = results.save_identified(doc, folder=tmp_path)
    assert third.backup == tmp_path / "identified_jdoe.2.json"
    assert "kept as" in str(third)
    assert len(list(tmp_path.glob("identified_jdoe*.json"))) == 3


def test_another_students_file_is_never_replaced_or_loaded(tmp_path, doc):
    target = tmp_path / "mine.json"
    results.save_identified(doc, target)
    other = {**doc, "student": "asmith"}
    with pytest.raises(ResultsError, match="holds student 'jdoe'"):
        results.save_identified(other, target)
    with pytest.raises(ResultsError, match="not 'asmith'"):
        results.load_identified(target, student="asmith")


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d.pop("format"), "'format' must be"),
    (lambda d: d["params"].pop("b2"), "params.b2 is missing"),
    (lambda d: d["params"].update(m1=-1.0), "params.m1 must be > 0"),
    (lambda d: d["params"].update(Km="x"), "params.Km must be a number"),
    (lambda d: d["std"].pop("Km"), "std.Km"),
    (lambda d: d.update(covariance_m1_b1_Km=[[1, 2], [3, 4]]), "3x3"),
    (lambda d: d.update(covariance_m1_b1_Km=[[1, 2, 0], [0, 1, 0], [0, 0, 1]]), "symmetric"),
    (lambda d: d.update(covariance_m1_b1_Km=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), "semi-def"),
    (lambda d: d.update(student="a b/c"), "student"),
])
def test_bad_files_name_the_file_and_key(tmp_path, doc, change, message):
    bad = json.loads(json.dumps(doc))
    change(bad)
    path = tmp_path / "identified_jdoe.json"
    path.write_text(json.dumps(bad), encoding="utf-8")
    with pytest.raises(ResultsError, match=message) as info:
        results.load_identified(path)
    assert str(path) in str(info.value)


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(ResultsError, match="no results file; run notebook 01"):
        results.load_identified(tmp_path / "none.json")
    broken = tmp_path / "b.json"
    broken.write_text("{", encoding="utf-8")
    with pytest.raises(ResultsError, match="not a readable JSON"):
        results.load_identified(broken)


def test_load_for_student_falls_back_to_the_class_rig_and_says_so(tmp_path, doc):
    ident, message = results.load_for_student("jdoe", tmp_path)
    assert ident.params == datasets.load_identified().params
    assert "no results file identified_jdoe.json" in message and "class rig" in message
    results.save_identified(doc, folder=tmp_path)
    ident, message = results.load_for_student("JDoe", tmp_path)
    assert message.startswith("your own identified parameters") and ident.info["student"] == "jdoe"
    _, message = results.load_for_student(datasets.CLASS_RIG, tmp_path)
    assert message.startswith("the class rig's")
    (tmp_path / "identified_jdoe.json").write_text("[]", encoding="utf-8")
    with pytest.raises(ResultsError, match="not a results file"):  # never a silent fallback
        results.load_for_student("jdoe", tmp_path)
