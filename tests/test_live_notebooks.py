"""The solution notebooks 01-03 run live, end to end, for two students (as a hub runs them).

``LABKIT_STUDENT=ID jupyter nbconvert --execute`` on a temporary copy of solutions/: notebook
01 captures the student's identification set and saves ``identified_ID.json``, 02 and 03 load
it and capture from the same rig, every assertion holds on these data, and every graded cell
gives full points. The two students run at the same time (one per core).
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from uncertainties import ufloat

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ("01_system_identification.ipynb", "02_model_verification.ipynb",
             "03_controller_design.ipynb")
# jdoe stopped notebook 01 at its spread assertion, bchen with a FitError of the log decrement
STUDENTS = ("jdoe", "bchen")


def _outputs(cell) -> str:
    text = []
    for out in cell.get("outputs", []):
        if "text" in out:
            text.append("".join(out["text"]))
        elif "text/plain" in out.get("data", {}):
            text.append("".join(out["data"]["text/plain"]))
    return "\n".join(text)


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    runs = {}
    for sid in STUDENTS:
        folder = tmp_path_factory.mktemp(f"live-{sid}")
        for name in NOTEBOOKS:
            shutil.copy(ROOT / "solutions" / name, folder / name)
        env = {**os.environ, "LABKIT_STUDENT": sid, "PYTHONPATH": str(ROOT)}
        env.pop("JUPYTERHUB_USER", None)
        cmd = [sys.executable, "-m", "jupyter", "nbconvert", "--to", "notebook", "--execute",
               "--inplace", "--ExecutePreprocessor.timeout=600", *NOTEBOOKS]
        runs[sid] = (folder, subprocess.Popen(cmd, cwd=folder, env=env, stdout=subprocess.PIPE,
                                              stderr=subprocess.STDOUT, text=True))
    out = {}
    for sid, (folder, proc) in runs.items():
        log, _ = proc.communicate(timeout=900)
        out[sid] = (folder, proc.returncode, log)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("sid", STUDENTS)
def test_solutions_run_live_for_the_student(executed, sid):
    folder, rc, log = executed[sid]
    assert rc == 0, log[-3000:]
    saved = json.loads((folder / f"identified_{sid}.json").read_text())
    assert saved["student"] == sid and saved["format"] == "labkit-identified 1"
    for name in NOTEBOOKS:
        nb = json.loads((folder / name).read_text())
        first = _outputs(next(c for c in nb["cells"] if c["cell_type"] == "code"))
        assert f"student {sid!r} (from LABKIT_STUDENT): live mode" in first, name
        for cell in nb["cells"]:
            grading = cell.get("metadata", {}).get("nbgrader", {})
            if grading.get("grade") and cell["cell_type"] == "code":
                text = _outputs(cell)
                assert "[ok]" in text or text.strip() == str(grading["points"]), (name, text)
        if name != NOTEBOOKS[0]:
            loaded = "\n".join(_outputs(c) for c in nb["cells"])
            assert f"parameters: your own identified parameters (identified_{sid}.json" in loaded


@pytest.mark.slow
def test_the_students_own_values_reach_the_final_table(executed):
    values = {}
    for sid in STUDENTS:
        folder = executed[sid][0]
        nb = json.loads((folder / NOTEBOOKS[0]).read_text())
        final = _outputs(nb["cells"][-2])
        values[sid] = final
        saved = json.loads((folder / f"identified_{sid}.json").read_text())
        for name in ("m1", "b1", "Km", "b2"):  # as the table formats them
            shown = f"{ufloat(saved['params'][name], saved['std'][name]):.2u}"
            assert shown in final, (name, shown, final)
    shipped = json.loads((ROOT / "data" / "identified_class_rig.json").read_text())
    for sid in STUDENTS:
        assert f"{ufloat(shipped['params']['m1'], shipped['std']['m1']):.2u}" not in values[sid]


def test_no_solution_notebook_uses_a_rigs_hidden_truth():
    for path in sorted((ROOT / "solutions").glob("0*.ipynb")):
        assert "hidden_truth" not in path.read_text(), path.name
