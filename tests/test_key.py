"""labkit.key: the solution pipeline of notebooks 01-03 for a class; the `labkit key` command."""

import pytest

from labkit import key, live

# 30 ids: the three the issue names (jdoe, asmith at notebook 01's old spread assertion, bchen
# at its log-decrement FitError) and 27 more
IDS = ["jdoe", "asmith", "bchen"] + [f"student{i:02d}" for i in range(1, 28)]


@pytest.fixture(scope="module")
def table():
    # two worker processes, one per core; its speed is benchmarks/bench_key.py's business
    return key.answer_key(IDS, jobs=2)


@pytest.mark.slow
def test_every_student_finishes(table):
    assert list(table["student"]) == IDS
    assert table["error"].isna().all(), table.loc[table["error"].notna(), ["student", "error"]]


@pytest.mark.slow
def test_identification_within_three_sigma_of_each_rigs_truth(table):
    within = (table[["m1_z", "b1_z", "Km_z"]].abs() < 3).all(axis=1)
    rate = within.mean()
    print(f"identification within 3 sigma of the equivalent truth: {rate:.0%} of {len(IDS)}")
    assert rate >= 0.95, table.loc[~within, ["student", "m1_z", "b1_z", "Km_z"]]
    # and the identified values are the student's own, not the class rig's
    assert table["m1"].nunique() == len(IDS) and table["Km"].std() > 0.02 * table["Km"].mean()


@pytest.mark.slow
def test_the_solution_design_balances_every_students_rig(table):
    assert table["balances_model"].all() and table["balances_truth"].all()
    assert table["balances_rig"].all(), table.loc[~table["balances_rig"].astype(bool), "student"]
    assert (table["rig_peak_u"] <= table["u_max"]).all()
    assert (table["Kp1"] < 0).all() and (table["Kp2"] > 0).all()


def test_one_row_matches_what_the_notebooks_compute():
    from labkit import fitting

    row = key.solve_student(" BChen ")
    assert row["student"] == "bchen" and row["error"] is None
    recs = live.recordings("identification", "bchen")
    assert all(r.meta["student"] == "bchen" and r.meta["rig"] == "sim:bchen" for r in recs)
    arm = fitting.identify_arm(recs, l1=live.measurements("bchen")["l1"])
    assert row["m1"] == arm.m1.n and row["m1_se"] == arm.m1.s and row["Km"] == arm.Km.n


def test_voltage_limit_comes_from_the_rig():
    assert live.voltage_limit("sim://?student=jdoe") == 10.0
    assert live.voltage_limit("sim://?u_max=5") == 5.0

    class Serialish:
        limits = {"voltage_clamp": 5.0, "arm_angle_limit": 3.0}

    assert live.voltage_limit(Serialish()) == 5.0
    with pytest.raises(ValueError, match="give an open rig"):
        live.voltage_limit("serial:///dev/ttyACM0")


@pytest.fixture
def no_course(monkeypatch, tmp_path):
    """No roster from the environment or a course configuration of the checkout."""
    monkeypatch.delenv("LABKIT_ROSTER", raising=False)
    monkeypatch.delenv("LABKIT_COURSE_CONFIG", raising=False)
    monkeypatch.chdir(tmp_path)


def test_cli_table_csv_and_mistakes(tmp_path, capsys, no_course):
    out = tmp_path / "key.csv"
    assert key.main(["jdoe", "--csv", str(out), "--jobs", "1"]) == 0
    printed = capsys.readouterr().out
    assert "jdoe" in printed and "balances_rig" in printed and f"written: {out}" in printed
    text = out.read_text().splitlines()
    assert text[0].split(",")[:3] == ["student", "m1", "m1_se"] and text[1].startswith("jdoe,")
    roster = tmp_path / "roster.txt"
    roster.write_text("jdoe\nasmith\n", encoding="utf-8")
    for argv, message in [
        (["jdeo", "--roster", str(roster)], "'jdeo' is not on the roster .* closest: jdoe"),
        (["--roster", str(tmp_path / "none.txt")], "no such file"),
        (["j/doe"], "not a valid student id"),
        (["jdoe", "--csv", str(tmp_path / "no" / "k.csv")], "does not exist"),
        (["jdoe", "--jobs", "0"], "--jobs must be >= 1"),
    ]:
        capsys.readouterr()
        assert key.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("labkit key: error: ") and err.count("\n") == 1, err
        assert __import__("re").search(message, err), (message, err)


def test_cli_without_students_is_a_one_line_mistake(capsys, no_course):
    assert key.main([]) == 2
    assert "no students" in capsys.readouterr().err


def test_a_failing_student_gets_an_error_row_and_exit_1(monkeypatch, capsys, no_course):
    def boom(student):
        raise RuntimeError("rig on fire")

    monkeypatch.setattr(key, "solve_student", boom)
    assert key.main(["jdoe", "--jobs", "1", "--no-progress"]) == 1
    captured = capsys.readouterr()
    assert "RuntimeError: rig on fire" in captured.out and "1 student(s) failed" in captured.err


def test_cli_roster_gives_every_student_with_a_progress_bar(tmp_path, capsys, no_course):
    roster = tmp_path / "roster.csv"
    roster.write_text("id,email\nJDoe,j@x\nbchen,b@x\n", encoding="utf-8")
    assert key.main(["--roster", str(roster), "--csv", "-", "--jobs", "1"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert lines[0].startswith("student,m1,") and [ln.split(",")[0] for ln in lines[1:]] == [
        "jdoe", "bchen"]
    assert "2/2" in captured.err and "s/student" in captured.err


def test_the_key_solves_exercise_2_as_the_solution_notebook_does():
    import json
    from pathlib import Path

    nb = json.loads((Path(__file__).resolve().parents[1] / "solutions"
                     / "03_controller_design.ipynb").read_text())
    cell = next(c for c in nb["cells"]
                if c.get("metadata", {}).get("nbgrader", {}).get("grade_id") == "ex2-poles")
    zeta, omega = ", ".join(map(str, key.SOLUTION_ZETA)), ", ".join(map(str, key.SOLUTION_OMEGA))
    assert f"my_poles = design.poles_from_specs([{zeta}], [{omega}])" in "".join(cell["source"])
