"""Serving the lab to a class with JupyterHub: what a student's home gets on first login.

One job: prepare a student's home folder for the course (the student notebooks and the
shipped data, copied from the course repository once), for use as JupyterHub's
``Spawner.pre_spawn_hook`` (``docs/hub/jupyterhub_config.py``). Nothing a student has saved is
ever replaced: a file that already exists in the home is left as it is, and a later release
of the course only adds the notebooks the student does not have yet.

Who the student is comes from the hub itself: the spawner sets ``JUPYTERHUB_USER`` in the
single-user server's environment, and :mod:`labkit.identity` reads it, so every student gets
their own simulated rig without typing an id.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable
from pathlib import Path

__all__ = ["COURSE_FOLDERS", "provision_home", "pre_spawn_hook"]

#: What a student's home gets from the course repository: (source folder, destination name).
COURSE_FOLDERS: tuple[tuple[str, str], ...] = (("notebooks", "labkit-lab"), ("data", "data"))

_SKIP = {".ipynb_checkpoints", ".backup", "__pycache__"}


def _files(folder: Path) -> Iterable[Path]:
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not _SKIP.intersection(path.relative_to(folder).parts):
            yield path


def provision_home(home: str | os.PathLike, repo: str | os.PathLike) -> list[Path]:
    """Copy the course's student notebooks and data into ``home``, never overwriting.

    Parameters
    ----------
    home : path
        The student's home folder (created when missing).
    repo : path
        The course repository (the folder holding ``notebooks/`` and ``data/``).

    Returns
    -------
    list of Path
        The files copied this time (empty on a later login when nothing is new).

    Raises
    ------
    FileNotFoundError
        If ``repo`` has no ``notebooks/`` folder (not a labkit course repository).
    """
    repo = Path(repo)
    home = Path(home)
    if not (repo / "notebooks").is_dir():
        raise FileNotFoundError(
            f"{repo} is not a labkit course repository: it has no notebooks/ folder "
            "(set LABKIT_REPO to the folder that holds notebooks/ and data/)"
        )
    copied = []
    for source, dest in COURSE_FOLDERS:
        src = repo / source
        if not src.is_dir():
            continue
        for path in _files(src):
            target = home / dest / path.relative_to(src)
            if target.exists() or target.is_symlink():
                continue  # the student's copy, possibly edited: never replaced
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target)
            copied.append(target)
    return copied


def pre_spawn_hook(spawner) -> None:
    """JupyterHub ``Spawner.pre_spawn_hook``: provision the student's home before it starts.

    The repository is ``LABKIT_REPO`` from the hub's environment, else the folder this labkit
    is installed from; the home is the spawner's ``home_dir`` (SimpleLocalProcessSpawner) or
    the user's home directory (LocalProcessSpawner with system users)."""
    repo = os.environ.get("LABKIT_REPO") or str(Path(__file__).resolve().parents[1])
    home = getattr(spawner, "home_dir", None) or os.path.expanduser(f"~{spawner.user.name}")
    copied = provision_home(home, repo)
    spawner.log.info("labkit: %d course file(s) copied into %s", len(copied), home)
