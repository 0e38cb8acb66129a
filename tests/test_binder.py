"""binder/ (what repo2docker builds the class image from) names only what the lab can install.

repo2docker installs the Python of binder/runtime.txt, runs ``pip install -r
binder/requirements.txt`` and then binder/postBuild (which installs labkit with ``-e .``
under constraints.txt). This test resolves that same set, binder/requirements.txt (with its
own ``-c ../constraints.txt``) plus labkit's dependencies from pyproject.toml, for a clean
environment of the lab's Python, with uv's resolver against the package registry's metadata
(nothing is downloaded beyond metadata, nothing installed; a few seconds instead of the
minutes of a full pip install). It fails when binder/ names a package or a version that does
not exist or cannot be installed with the others, or when the image would get a package
that constraints.txt does not pin (an image that is not the lab's environment).

Skipped with one line when the registry cannot be reached.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
import urllib.request
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BINDER = REPO / "binder"
INDEX = "https://pypi.org/simple/"


def _name(requirement: str) -> str:
    """The normalized project name of a requirement line (PEP 503)."""
    return re.sub(r"[-_.]+", "-", re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)",
                                           requirement).group(1)).lower()


def _pins(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            found = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)", line)
            assert found, f"{path.name}: {line!r} is not a 'name==version' pin"
            pins[_name(found[1])] = found[2]
    return pins


def test_runtime_is_the_labs_python():
    runtime = (BINDER / "runtime.txt").read_text().strip()
    found = re.fullmatch(r"python-(\d+)\.(\d+)", runtime)
    assert found, f"binder/runtime.txt: {runtime!r}; repo2docker wants 'python-X.Y'"
    wanted = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["requires-python"]
    minimum = tuple(int(x) for x in re.fullmatch(r">=\s*(\d+)\.(\d+)", wanted).groups())
    version = (int(found[1]), int(found[2]))
    assert version >= minimum, (f"binder/runtime.txt asks for Python {runtime[7:]}; "
                                f"pyproject.toml requires-python is {wanted!r}")


def test_postbuild_installs_labkit_under_the_pins():
    post = (BINDER / "postBuild").read_text()
    installs = [ln for ln in post.splitlines() if re.search(r"\bpip install\b", ln)]
    assert installs, "binder/postBuild installs nothing: labkit would be missing from the image"
    for line in installs:
        assert "-c constraints.txt" in line and "-e ." in line, (
            f"binder/postBuild: {line.strip()!r} should install labkit with "
            "'-c constraints.txt -e .' (the lab's pinned environment)")


@pytest.fixture(scope="module")
def uv():
    try:
        import uv as uv_package
    except ImportError:
        pytest.skip("uv is not installed (it is in labkit's test extras: make test installs it)")
    try:
        with urllib.request.urlopen(INDEX + "pip/", timeout=10):
            pass
    except OSError as exc:
        pytest.skip(f"the package registry ({INDEX}) cannot be reached ({exc}): binder/ "
                    "resolution not checked")
    return uv_package.find_uv_bin()


@pytest.mark.slow
def test_binder_environment_resolves_to_the_pins(uv, tmp_path):
    runtime = (BINDER / "runtime.txt").read_text().strip().removeprefix("python-")
    here = f"{sys.version_info.major}.{sys.version_info.minor}"
    if here != runtime:
        pytest.skip(f"binder/runtime.txt is Python {runtime}, these tests run on {here}: the "
                    "resolution is checked on the lab's Python only")
    deps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    (tmp_path / "labkit-deps.txt").write_text("\n".join(deps) + "\n")
    out = tmp_path / "resolved.txt"
    cmd = [uv, "pip", "compile", "--no-config", "--quiet", "--no-header", "--no-annotate",
           "--python", sys.executable, "--index-url", INDEX,
           str(BINDER / "requirements.txt"), str(tmp_path / "labkit-deps.txt"), "-o", str(out)]
    env = dict(os.environ, UV_CACHE_DIR=str(tmp_path / "cache"), UV_NO_PROGRESS="1")
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert run.returncode == 0, (
        "binder/requirements.txt with labkit's dependencies (binder/postBuild) cannot be "
        f"installed together:\n{run.stderr[-3000:]}")
    resolved = _pins(out)
    pinned = _pins(REPO / "constraints.txt")
    unpinned = sorted(f"{n}=={v}" for n, v in resolved.items() if n not in pinned)
    assert unpinned == [], (f"the binder image would install {unpinned}, which "
                            "constraints.txt does not pin (make lock, then commit it)")
    # binder/requirements.txt's own '-c ../constraints.txt' is what pins the image
    differ = sorted(f"{n}=={v} (constraints.txt: {pinned[n]})"
                    for n, v in resolved.items() if pinned[n] != v)
    assert differ == [], f"the binder image would not get the lab's pins: {differ}"
    missing = sorted(_name(d) for d in deps if _name(d) not in resolved)
    assert missing == [], f"labkit's dependencies {missing} are not in the binder image"
