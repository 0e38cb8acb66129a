"""A class on JupyterHub: a hub on loopback (dummy authenticator, the simple local-process
spawner, configurable-http-proxy from the npm registry when missing) serving three students
from the course's own configuration (docs/hub/jupyterhub_config.py)."""

from __future__ import annotations

import shutil
from pathlib import Path

import hubclient
import pytest

from labkit import results
from labkit.hub import provision_home
from labkit.rig import hidden_truth

pytest.importorskip("jupyterhub", reason="JupyterHub is not installed (pip install jupyterhub)")

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "docs" / "hub" / "jupyterhub_config.py"
STUDENTS = ("ada", "Grace.Hopper", "kjohnson")


def test_provision_home_copies_once_and_never_overwrites(tmp_path):
    home = tmp_path / "home"
    copied = provision_home(home, REPO)
    names = {p.relative_to(home).as_posix() for p in copied}
    assert "labkit-lab/01_system_identification.ipynb" in names
    assert any(n.startswith("data/") and n.endswith(".csv") for n in names)
    assert not any(".ipynb_checkpoints" in n or ".backup" in n for n in names)
    mine = home / "labkit-lab" / "01_system_identification.ipynb"
    mine.write_text("my answers")
    assert provision_home(home, REPO) == []  # a second login copies nothing
    assert mine.read_text() == "my answers"  # and never replaces the student's work


def test_provision_home_names_a_folder_that_is_no_course(tmp_path):
    with pytest.raises(FileNotFoundError, match="no notebooks/ folder"):
        provision_home(tmp_path / "home", tmp_path)


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    proxy = hubclient.find_proxy(REPO / ".venv" / "hub-proxy")
    if proxy is None:
        pytest.skip("configurable-http-proxy is not installed and npm could not install it")
    state = Path(str(tmp_path_factory.mktemp("hub")))
    running = hubclient.start_hub(CONFIG, state, proxy, env={"LABKIT_REPO": str(REPO)})
    try:
        yield running, state
    finally:
        running.stop()
        shutil.rmtree(state / "homes", ignore_errors=True)


@pytest.mark.slow
def test_three_students_each_get_their_own_home_and_rig(hub):
    running, state = hub
    for user in STUDENTS:
        assert running.login(user) == 200
    users = {u["name"] for u in running.api("GET", "/hub/api/users")}
    assert {u.lower() for u in STUDENTS} <= users  # the hub normalises names to lower case
    for user in STUDENTS:
        running.start_server(user.lower())
    identified = {}
    for user in STUDENTS:
        name = user.lower()
        home = state / "homes" / name
        assert (home / "labkit-lab" / "01_system_identification.ipynb").exists()
        errors = running.run_notebook(name, "labkit-lab/01_system_identification.ipynb")
        assert errors == [], f"{name}: {errors}; hub log: {running.log}"
        # live mode from the hub user name alone: the student's own rig and results file
        own = results.load_identified(results.results_path(name, home / "labkit-lab"),
                                      student=name)
        identified[name] = own.params
        assert sorted(p.name for p in (home / "labkit-lab").glob("identified_*.json")) == [
            f"identified_{name}.json"]
    # three rigs, three sets of parameters, each near its own rig's equivalent truth
    assert len({p.m1 for p in identified.values()}) == len(STUDENTS)
    for name, p in identified.items():
        _, truth = hidden_truth(name)
        assert abs(p.Km / truth.Km - 1) < 0.05, name
