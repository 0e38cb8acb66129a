"""A small client for a JupyterHub on loopback, for tests/test_hub.py: log a student in, start
their server, run a notebook's code cells in a kernel of that server (Jupyter's REST and
websocket APIs), and stop everything that was started. Test support, not part of labkit."""

from __future__ import annotations

import http.cookiejar
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
import uuid
from pathlib import Path

import nbformat
import websocket

CHP_VERSION = "5.3.0"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def find_proxy(cache: Path) -> str | None:
    """configurable-http-proxy: on PATH, in ``cache``, or installed there from the npm registry
    (returns None when npm is missing or the install fails)."""
    found = shutil.which("configurable-http-proxy")
    if found:
        return found
    local = cache / "node_modules" / ".bin" / "configurable-http-proxy"
    if local.exists():
        return str(local)
    npm = shutil.which("npm")
    if npm is None:
        return None
    cache.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        [npm, "install", "--no-audit", "--no-fund", "--prefix", str(cache),
         f"configurable-http-proxy@{CHP_VERSION}"],
        capture_output=True, text=True, timeout=300, check=False,
    )
    return str(local) if done.returncode == 0 and local.exists() else None


class Hub:
    """A running hub (``base``: its public URL) with a service ``token`` of admin scopes."""

    def __init__(self, base: str, token: str, proc: subprocess.Popen, log: Path):
        self.base, self.token, self.proc, self.log = base, token, proc, log

    def api(self, method: str, path: str, body=None, timeout: float = 30.0):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(
            self.base + path, data=data, method=method,
            headers={"Authorization": f"token {self.token}", "Content-Type": "application/json"},
        )
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            text = resp.read().decode()
        return json.loads(text) if text else None

    def login(self, user: str) -> int:
        """Log ``user`` in through the hub's login form, as a browser does; returns the status
        of the page the login lands on."""
        jar = http.cookiejar.CookieJar()
        opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(jar))
        opener.open(self.base + "/hub/login", timeout=30).read()
        xsrf = next(c.value for c in jar if c.name == "_xsrf")
        form = urllib.parse.urlencode({"username": user, "password": "", "_xsrf": xsrf}).encode()
        with opener.open(self.base + "/hub/login?next=/hub/home", form, timeout=60) as resp:
            resp.read()
            return resp.status

    def start_server(self, user: str, timeout: float = 180.0) -> None:
        try:
            self.api("POST", f"/hub/api/users/{user}/server")
        except urllib.error.HTTPError as exc:  # 400: already running
            if exc.code != 400:
                raise
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            info = self.api("GET", f"/hub/api/users/{user}")
            server = info.get("servers", {}).get("", {})
            if server.get("ready"):
                return
            if self.proc.poll() is not None:
                raise RuntimeError(f"the hub exited; its log: {self.log}")
            time.sleep(0.5)
        raise TimeoutError(f"{user}'s server did not start in {timeout:.0f} s; hub log: {self.log}")

    def run_notebook(self, user: str, path: str, timeout: float = 300.0) -> list[str]:
        """Run every code cell of ``path`` (relative to the user's home) in a new kernel of the
        user's server, the notebook's folder as its working directory; returns the error
        messages (``ename: evalue`` of each failed cell, empty when all ran)."""
        session = self.api("POST", f"/user/{user}/api/sessions",
                           {"path": path, "type": "notebook", "name": Path(path).name,
                            "kernel": {"name": "python3"}})
        kernel = session["kernel"]["id"]
        nb_json = self.api("GET", f"/user/{user}/api/contents/{urllib.parse.quote(path)}")
        nb = nbformat.from_dict(nb_json["content"])
        ws_url = self.base.replace("http", "ws", 1) + f"/user/{user}/api/kernels/{kernel}/channels"
        ws = websocket.create_connection(ws_url, header=[f"Authorization: token {self.token}"],
                                         timeout=timeout)
        errors = []
        try:
            for index, cell in enumerate(nb.cells):
                if cell.cell_type != "code" or not cell.source.strip():
                    continue
                msg_id = uuid.uuid4().hex
                ws.send(json.dumps({
                    "header": {"msg_id": msg_id, "msg_type": "execute_request", "username": user,
                               "session": uuid.uuid4().hex, "version": "5.3"},
                    "parent_header": {}, "metadata": {}, "channel": "shell",
                    "content": {"code": cell.source, "silent": False, "store_history": True,
                                "user_expressions": {}, "allow_stdin": False,
                                "stop_on_error": True},
                }))
                while True:
                    msg = json.loads(ws.recv())
                    if msg.get("parent_header", {}).get("msg_id") != msg_id:
                        continue
                    if msg["msg_type"] == "error":
                        c = msg["content"]
                        errors.append(f"cell {index}: {c['ename']}: {c['evalue']}")
                    if msg["channel"] == "shell" and msg["msg_type"] == "execute_reply":
                        break
                if errors:
                    break
        finally:
            ws.close()
            self.api("DELETE", f"/user/{user}/api/sessions/{session['id']}")
        return errors

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()  # the hub stops the proxy and (cleanup_servers) every server
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


def start_hub(config: Path, state: Path, proxy: str, env: dict | None = None,
              timeout: float = 60.0) -> Hub:
    port, api_port, proxy_port = free_port(), free_port(), free_port()
    token = uuid.uuid4().hex
    environ = dict(os.environ, **(env or {}))
    environ.update(LABKIT_HUB_STATE=str(state), LABKIT_HUB_PORT=str(port),
                   LABKIT_HUB_API_PORT=str(api_port), LABKIT_HUB_PROXY=proxy,
                   LABKIT_HUB_PROXY_API_PORT=str(proxy_port),
                   LABKIT_HUB_SERVICE_TOKEN=token)
    log = state / "hub.log"
    state.mkdir(parents=True, exist_ok=True)
    hub_bin = Path(sys.executable).with_name("jupyterhub")
    with open(log, "wb") as out:
        proc = subprocess.Popen([str(hub_bin), "-f", str(config)], cwd=state, env=environ,
                                stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    hub = Hub(f"http://127.0.0.1:{port}", token, proc, log)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(
                f"the hub exited at start ({proc.returncode}); log:\n{log.read_text()}"
            )
        try:
            hub.api("GET", "/hub/api/", timeout=2)
            return hub
        except (OSError, urllib.error.URLError):
            time.sleep(0.3)
    hub.stop()
    raise TimeoutError(f"the hub did not answer in {timeout:.0f} s; log:\n{log.read_text()}")
