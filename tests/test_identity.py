"""labkit.identity: who the student is, ids normalized, the roster's clear errors."""

import pytest

from labkit import datasets, identity
from labkit.identity import IdentityError, current_student, load_roster, normalize_id


def test_order_labkit_student_then_hub_user_then_class_rig():
    both = {"LABKIT_STUDENT": "jdoe", "JUPYTERHUB_USER": "asmith"}
    assert current_student(environ=both) == identity.Student("jdoe", "LABKIT_STUDENT")
    hub = current_student(environ={"JUPYTERHUB_USER": "ASmith"})
    assert (hub.id, hub.source, hub.live) == ("asmith", "JUPYTERHUB_USER", True)
    nobody = current_student(environ={"LABKIT_STUDENT": "  "})
    assert nobody.is_class_rig and not nobody.live and nobody.id == datasets.CLASS_RIG
    assert "class rig" in nobody.describe() and "not on your own rig" in nobody.describe()
    assert current_student("bchen", environ=both).id == "bchen"  # an explicit id wins


def test_describe_says_mode_and_rig():
    s = current_student(environ={"LABKIT_STUDENT": "jdoe"})
    assert "live mode" in s.describe() and "sim://?student=jdoe" in s.describe()
    assert "LIVE = False" in s.describe(live=False)


@pytest.mark.parametrize("raw", [" JDoe ", "jdoe", "J Doe", "JDOE\n"])
def test_ids_are_normalized(raw):
    assert normalize_id(raw) == "jdoe"


@pytest.mark.parametrize("raw", ["", "   ", "j/doe", "-jdoe", "x" * 65, 3, None])
def test_bad_ids_are_refused_with_the_value(raw):
    with pytest.raises(IdentityError, match="student id|empty|must be text"):
        normalize_id(raw)


def test_environment_id_error_names_the_variable():
    with pytest.raises(IdentityError, match="LABKIT_STUDENT"):
        current_student(environ={"LABKIT_STUDENT": "j;doe"})


def test_rig_url_is_quoted_and_opens_the_same_rig():
    from labkit.rig import open_rig

    assert identity.rig_url(" JDoe") == "sim://?student=jdoe"
    assert identity.rig_url("a+b") == "sim://?student=a%2Bb"
    with open_rig(identity.rig_url("a+b")) as rig:
        assert rig.name == "sim:a+b"


def test_roster_text_and_csv(tmp_path):
    text = tmp_path / "roster.txt"
    text.write_text("# section 2\njdoe\n ASmith \n\nbchen\n", encoding="utf-8")
    assert load_roster(text) == ("jdoe", "asmith", "bchen")
    table = tmp_path / "students.csv"
    table.write_text("first_name,Id,email\nJane,JDoe,j@x\nAl,asmith,a@x\n", encoding="utf-8")
    assert load_roster(table) == ("jdoe", "asmith")


def test_unknown_id_lists_the_closest_matches(tmp_path):
    roster = tmp_path / "roster.txt"
    roster.write_text("jdoe\nasmith\nbchen\n", encoding="utf-8")
    env = {"LABKIT_STUDENT": "jdeo", "LABKIT_ROSTER": str(roster)}
    with pytest.raises(IdentityError, match=r"'jdeo' is not on the roster .*closest: jdoe"):
        current_student(environ=env)
    ok = current_student(environ={**env, "LABKIT_STUDENT": "JDoe"})
    assert ok.id == "jdoe" and ok.roster == str(roster)
    with pytest.raises(IdentityError, match="no id there is close"):
        current_student("zzzzzz", environ={}, roster=["jdoe", "asmith"])
    # no id set: the class rig, never checked against the roster
    assert current_student(environ={"LABKIT_ROSTER": str(roster)}).is_class_rig


@pytest.mark.parametrize(("content", "message"), [
    ("", "holds no student ids"),
    ("name,email\nJane,j@x\n", r"line 1: a CSV roster needs a header with one of the columns"),
    ("id,email\n,j@x\n", "line 2: no value in column 'id'"),
    ("jdoe\nJDOE\n", r"line 2: 'jdoe' appears twice \(first on line 1"),
    ("jdoe\nj doe!\n", "line 2"),
    ("id\n", "header but no student rows"),
])
def test_bad_rosters_name_file_and_line(tmp_path, content, message):
    roster = tmp_path / "r.csv"
    roster.write_text(content, encoding="utf-8")
    with pytest.raises(IdentityError, match=message):
        load_roster(roster)


def test_missing_roster_is_a_clear_error(tmp_path):
    with pytest.raises(IdentityError, match="no such file"):
        current_student(environ={"LABKIT_STUDENT": "jdoe",
                                 "LABKIT_ROSTER": str(tmp_path / "nope.csv")})


def test_roster_from_course_config(tmp_path):
    (tmp_path / "roster.txt").write_text("jdoe\n", encoding="utf-8")
    (tmp_path / "labkit_course.toml").write_text('roster = "roster.txt"\n', encoding="utf-8")
    sub = tmp_path / "notebooks"
    sub.mkdir()
    assert identity.roster_path({}, cwd=sub) == tmp_path / "roster.txt"
    with pytest.raises(IdentityError, match="closest: jdoe"):
        current_student(environ={"LABKIT_STUDENT": "jdo"}, cwd=sub)
    bad = tmp_path / "bad.toml"
    bad.write_text("roster = [1\n", encoding="utf-8")
    with pytest.raises(IdentityError, match="does not parse as TOML"):
        identity.roster_path({"LABKIT_COURSE_CONFIG": str(bad)})
    with pytest.raises(IdentityError, match="no such course configuration"):
        identity.roster_path({"LABKIT_COURSE_CONFIG": str(tmp_path / "none.toml")})


def test_class_rig_id_is_the_datasets_one():
    assert identity.CLASS_RIG == datasets.CLASS_RIG


def test_errors_render_as_one_line_in_a_notebook():
    from labkit.results import ResultsError

    for exc in (IdentityError("student id 'x' is not on the roster"), ResultsError("f: bad")):
        lines = exc._render_traceback_()
        assert len(lines) == 1 and str(exc) in lines[0]
