# JupyterHub configuration for a labkit course: one hub, each student a hub user, each with
# their own simulated rig (from the hub user name) and their own copy of the notebooks.
#
# Start it from the course repository (the folder with notebooks/ and data/), with labkit
# installed in the same environment as JupyterHub:
#
#     jupyterhub -f docs/hub/jupyterhub_config.py
#
# What this example sets (docs/hub.md explains each and what to change for a real course):
# - who logs in: DummyAuthenticator (any name, no password) for a trial run on one machine;
#   replace it with your institution's authenticator (e.g. oauthenticator, ltiauthenticator).
# - where students work: SimpleLocalProcessSpawner, one home folder per student under
#   LABKIT_HUB_HOMES, all as the hub's own system user (no isolation between students: for a
#   trial or a small class on a shared machine only; use system users, DockerSpawner or Zero
#   to JupyterHub on Kubernetes for a real course).
# - what a home gets: labkit.hub.pre_spawn_hook copies notebooks/ (as labkit-lab/) and data/
#   on first login and never replaces a file the student has.
# - the student's identity: the spawner sets JUPYTERHUB_USER; labkit.identity reads it.
import os
import sys
from pathlib import Path

from labkit.hub import pre_spawn_hook

c = get_config()  # noqa: F821 - provided by JupyterHub when it loads this file

repo = Path(os.environ.get("LABKIT_REPO", Path(__file__).resolve().parents[2]))
os.environ["LABKIT_REPO"] = str(repo)  # read by the pre-spawn hook
state = Path(os.environ.get("LABKIT_HUB_STATE", repo / ".hub"))
state.mkdir(parents=True, exist_ok=True)

c.JupyterHub.ip = os.environ.get("LABKIT_HUB_IP", "127.0.0.1")
c.JupyterHub.port = int(os.environ.get("LABKIT_HUB_PORT", "8000"))
c.JupyterHub.hub_ip = "127.0.0.1"
c.JupyterHub.hub_port = int(os.environ.get("LABKIT_HUB_API_PORT", "8081"))
c.JupyterHub.db_url = f"sqlite:///{state / 'jupyterhub.sqlite'}"
c.JupyterHub.cookie_secret_file = str(state / "jupyterhub_cookie_secret")
c.ConfigurableHTTPProxy.pid_file = str(state / "jupyterhub-proxy.pid")
if os.environ.get("LABKIT_HUB_PROXY"):  # the configurable-http-proxy command, if not on PATH
    c.ConfigurableHTTPProxy.command = [os.environ["LABKIT_HUB_PROXY"]]
    c.ConfigurableHTTPProxy.api_url = (
        f"http://127.0.0.1:{os.environ.get('LABKIT_HUB_PROXY_API_PORT', '8001')}"
    )

c.JupyterHub.authenticator_class = "dummy"
c.Authenticator.allow_all = True
c.Authenticator.admin_users = set(filter(None, os.environ.get("LABKIT_HUB_ADMINS", "").split(",")))

c.JupyterHub.spawner_class = "simple"
c.SimpleLocalProcessSpawner.home_dir_template = os.environ.get(
    "LABKIT_HUB_HOMES", str(state / "homes" / "{username}")
)
c.Spawner.pre_spawn_hook = pre_spawn_hook
c.Spawner.default_url = "/lab/tree/labkit-lab"
c.Spawner.notebook_dir = "~"
# the single-user server from this environment (the one labkit is installed in)
c.Spawner.cmd = [str(Path(sys.executable).with_name("jupyterhub-singleuser"))]
if os.geteuid() == 0:  # JupyterLab refuses to run as root without it (a trial hub as root)
    c.Spawner.args = ["--allow-root"]
c.Spawner.environment = {
    # a TA-owned lab configuration and roster reach every student's kernel (docs/ta-guide.md)
    key: os.environ[key]
    for key in ("LABKIT_LAB_CONFIG", "LABKIT_ROSTER")
    if key in os.environ
}
c.Spawner.start_timeout = 120
c.Spawner.http_timeout = 120

# a service token for scripted checks (tests/test_hub.py); unset in a real course
if os.environ.get("LABKIT_HUB_SERVICE_TOKEN"):
    c.JupyterHub.services = [
        {"name": "labkit-check", "api_token": os.environ["LABKIT_HUB_SERVICE_TOKEN"]}
    ]
    c.JupyterHub.load_roles = [
        {
            "name": "labkit-check",
            "scopes": ["admin:users", "admin:servers", "access:servers", "list:users"],
            "services": ["labkit-check"],
        }
    ]
