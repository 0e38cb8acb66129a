"""The recordings bundled in ``data/``: their names, paths, loading, and their regeneration.

Two kinds of file live in ``data/`` (each described in ``data/README.md``):

* **simulated** recordings made with the simulated rig of one fixed "class rig" (student id
  :data:`CLASS_RIG`, hidden truth from :func:`labkit.rig.rig_truth`), each from its own fixed
  noise seed: the identification set of handout section 2.1 (the arm alone at several
  ``Kp1``, with and without an added mass, repeated trials), the pendulum's free swing with
  the arm held, and the model-verification set of section 2.2 (free responses with the
  pendulum attached, and responses with ``Kp1`` on). Their metadata say ``simulated: true``,
  the seed and how the file was made;
* the **real** free swing of a home-built rotary pendulum (MIT licence, see
  ``data/LICENSE-free-swing``), shipped as its original text file and converted into the
  recording format by :func:`labkit.data.import_free_swing_txt`.

``python -m labkit.datasets`` (``make data``) rewrites every one of these files, bit for bit,
from the fixed seeds (and the shipped original of the real file), plus
``data/identified_class_rig.json``: the class rig's parameters identified from the simulated
files with labkit's own fits (see :func:`identify_class_rig`), the input of the later
notebooks (:func:`load_identified`). ``python -m labkit.datasets --check`` writes nothing and
exits 1 if a file differs from what the code makes.

A rewrite never silently replaces a file that was changed by hand: ``data/`` keeps the
SHA-256 of every file as last generated in :data:`MANIFEST` (``sha256sum -c`` format); a
file that differs from both that and what the code makes now is refused (exit 2 naming it)
unless ``--force`` is given, which first copies it to ``data/.backup/``.

Files are written without a ``created`` time stamp or a ``labkit_version`` (they would change
the bytes on every run); the ``dataset`` key names the set instead.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from uncertainties import correlated_values

from . import data as _data
from .data import import_free_swing_txt  # the importer of the real file's layout
from .params import PendulumParams

__all__ = [
    "DATA_DIR",
    "CLASS_RIG",
    "DATASET_ID",
    "IDENTIFICATION_KP1",
    "IDENTIFICATION_M0",
    "IDENTIFICATION_TRIALS",
    "REAL_FREE_SWING",
    "REAL_FREE_SWING_RAW",
    "IDENTIFIED_JSON",
    "Capture",
    "Identified",
    "captures",
    "names",
    "path",
    "load",
    "load_group",
    "make_recording",
    "import_real_free_swing",
    "import_free_swing_txt",
    "identify_class_rig",
    "load_identified",
    "regenerate",
    "MANIFEST",
    "EditedDataError",
    "main",
]

#: The folder of the bundled data (``data/`` beside the package, in the source tree).
DATA_DIR = Path(__file__).resolve().parents[1] / "data"

#: Student id of the class rig: its hidden truth is ``labkit.rig.rig_truth(CLASS_RIG)``.
CLASS_RIG = "class-rig"
#: Text of the ``dataset`` metadata key of every simulated file.
DATASET_ID = "labkit class-rig set v1"

#: Proportional gains of the identification runs, V/rad (good damped oscillations: the
#: largest keeps the 45 deg release below the +-10 V saturation).
IDENTIFICATION_KP1 = (2.0, 4.0, 8.0)
#: Added masses of the identification runs, kg, at the arm tip (r0 = measured l1).
IDENTIFICATION_M0 = (0.0, 0.05)
#: Repeated trials per (Kp1, m0).
IDENTIFICATION_TRIALS = 3
_IDENT_DURATION = 3.0  # s: at least two periods of the slowest run (Kp1 = 2 V/rad with m0)
_BASE_SEED = 2026  # seed of the class set; file i uses seed _BASE_SEED + i

#: File name of the converted real free swing, and of its shipped original.
REAL_FREE_SWING = "free_swing_real_trial01.csv"
REAL_FREE_SWING_RAW = "pendulum_free_swing_data_01.txt"
#: The identified parameters of the class rig (written by :func:`regenerate`).
IDENTIFIED_JSON = "identified_class_rig.json"

_REAL_ORIGIN = (
    "real rotary pendulum, repository jensen-benard/rotary-inverted-pendulum (GitHub), file "
    "software/modelling/experiment/damping_coefficient/pendulum_free_swing_data_01.txt, commit "
    "1f3bb8046d5af4cc32c2965cad34336f1e13e43a; MIT licence, Copyright (c) 2025 jensen-benard "
    "(data/LICENSE-free-swing); converted by labkit.data.import_free_swing_txt"
)


@dataclass(frozen=True)
class Capture:
    """How one simulated file is made: a fresh class rig, one capture.

    Attributes
    ----------
    file : str
        File name in ``data/``.
    group : str
        ``"identification"``, ``"free_swing"`` or ``"verification"``.
    seed : int
        Noise seed of the rig (``open_rig("sim://", student=CLASS_RIG, seed=seed)``).
    duration : float
        Seconds.
    start : tuple of float
        Initial state given to :meth:`labkit.rig.Rig.capture` (rad, rad/s).
    config : dict
        :meth:`labkit.rig.Rig.configure` keywords (``pendulum``, ``m0``, ``arm_held``).
    Kp1 : float
        Proportional arm gain, V/rad; the controller is on when it is nonzero.
    rate : float
        Loop and sample rate, Hz.
    trial : int
        Trial number written to the metadata (repetition of the same settings).
    notes : str
        What the "hand" did, for ``meta["notes"]``.
    """

    file: str
    group: str
    seed: int
    duration: float
    start: tuple
    config: dict = field(default_factory=dict)
    Kp1: float = 0.0
    rate: float = 500.0
    trial: int = 1
    notes: str = ""


def _measured_l1() -> float:
    from .rig import open_rig

    with open_rig("sim://", student=CLASS_RIG) as rig:
        return rig.measurements()["l1"]


def captures() -> list[Capture]:
    """Every simulated file of ``data/`` and how it is made, in a fixed order.

    Returns
    -------
    list of Capture
        The identification set (``Kp1`` in :data:`IDENTIFICATION_KP1` x ``m0`` in
        :data:`IDENTIFICATION_M0` x :data:`IDENTIFICATION_TRIALS` trials, arm released from
        40-50 deg, drawn from a seeded generator like a hand that is never exact), the
        pendulum's free swing with the arm held, and the verification set.
    """
    rng = np.random.default_rng(_BASE_SEED)
    out: list[Capture] = []
    seed = _BASE_SEED
    for kp in IDENTIFICATION_KP1:
        for m0 in IDENTIFICATION_M0:
            for trial in range(1, IDENTIFICATION_TRIALS + 1):
                deg = round(float(rng.uniform(40.0, 50.0)), 1)
                out.append(Capture(
                    file=f"arm_oscillation_Kp1-{kp:g}_m0-{m0:g}_trial{trial:02d}.csv",
                    group="identification", seed=seed, duration=_IDENT_DURATION,
                    start=(math.radians(deg),), config={"pendulum": False, "m0": m0},
                    Kp1=kp, trial=trial,
                    notes=f"pendulum removed, m0 = {m0:g} kg at the arm tip; arm moved to "
                    f"{deg:g} deg by hand, controller on, released at t = 0",
                ))
                seed += 1
    out.append(Capture(
        file="free_swing_sim_trial01.csv", group="free_swing", seed=seed, duration=30.0,
        start=(0.0, 0.5), config={"pendulum": True, "arm_held": True}, rate=100.0,
        notes="arm held still by hand, pendulum released from 0.5 rad at t = 0; sampled at "
        "100 Hz to keep the file small (controller off, so the loop rate does not matter)",
    ))
    seed += 1
    verification = [
        ("small-swing", (0.0, 0.2), 0.0, "pendulum released from 0.2 rad, arm at rest"),
        ("large-swing", (0.0, 1.6), 0.0, "pendulum released from 1.6 rad, arm at rest"),
        ("both-displaced", (0.6, 0.4), 0.0,
         "arm at 0.6 rad and pendulum at 0.4 rad, released together"),
        ("arm-pushed", (0.0, 0.0, 3.0, 0.0), 0.0,
         "pendulum hanging, arm pushed to 3 rad/s at t = 0"),
        ("Kp1-2_arm-displaced", (math.radians(45.0), 0.0), 2.0,
         "controller on (Kp1 = 2 V/rad), arm moved to 45 deg, pendulum hanging, released"),
        ("Kp1-4_both-displaced", (0.5, 0.3), 4.0,
         "controller on (Kp1 = 4 V/rad), arm at 0.5 rad and pendulum at 0.3 rad, released"),
    ]
    for label, start, kp, notes in verification:
        out.append(Capture(
            file=f"free_response_{label}_trial01.csv", group="verification", seed=seed,
            duration=4.0, start=start, config={"pendulum": True}, Kp1=kp, notes=notes,
        ))
        seed += 1
    return out


def names(group: str | None = None) -> list[str]:
    """File names of the bundled recordings, optionally of one group.

    Parameters
    ----------
    group : str, optional
        ``"identification"``, ``"free_swing"``, ``"verification"`` or ``"real"``; None: all.
    """
    groups = ("identification", "free_swing", "verification", "real")
    if group is not None and group not in groups:
        raise ValueError(f"group must be one of {', '.join(groups)} (or None), got {group!r}")
    out = [c.file for c in captures() if group in (None, c.group)]
    if group in (None, "real"):
        out.append(REAL_FREE_SWING)
    return out


def path(name: str, folder: str | Path | None = None) -> Path:
    """Path of a bundled file (``data/<name>``); raises FileNotFoundError naming the folder."""
    p = Path(folder if folder is not None else DATA_DIR) / name
    if not p.is_file():
        raise FileNotFoundError(
            f"{p}: no such bundled file; `python -m labkit.datasets` (make data) regenerates the "
            f"simulated ones, labkit.datasets.names() lists them"
        )
    return p


def load(name: str, folder: str | Path | None = None) -> _data.Recording:
    """Load one bundled recording by file name (see :func:`names`)."""
    return _data.load_recording(path(name, folder))


def load_group(group: str, folder: str | Path | None = None) -> list[_data.Recording]:
    """Load every recording of a group, in the order of :func:`names`."""
    return [load(n, folder) for n in names(group)]


# ---------------------------------------------------------------------------- making files


def make_recording(capture: Capture, *, student: str = CLASS_RIG) -> _data.Recording:
    """Run one :class:`Capture` on a fresh class rig; deterministic (fixed seed, no clock).

    ``student`` (default :data:`CLASS_RIG`) runs the same protocol on another student's
    simulated rig instead, e.g. to capture one's own identification set live.

    Returns
    -------
    Recording
        The rig's recording with ``created``/``labkit_version`` removed and ``trial``,
        ``simulated``, ``dataset``, ``notes`` and a ``source`` saying how it was made.
    """
    from .rig import open_rig

    with open_rig("sim://", student=student, seed=capture.seed, rate=capture.rate) as rig:
        rig.configure(**capture.config)
        if capture.Kp1:
            rig.set_gains(Kp1=capture.Kp1)
            rig.controller_on()
        rec = rig.capture(capture.duration, start=list(capture.start))
    meta = {k: v for k, v in rec.meta.items() if k not in ("created", "labkit_version")}
    meta["source"] = (
        f"simulated: labkit sim rig, student {student!r}, seed {capture.seed}, made by "
        f"python -m labkit.datasets ({capture.group} set); {meta['source']}"
    )
    meta.update(trial=capture.trial, notes=capture.notes, simulated="true", dataset=DATASET_ID)
    return _data.Recording(rec.frame, meta)


def import_real_free_swing(folder: str | Path | None = None) -> _data.Recording:
    """The real free swing, converted from its shipped original in ``data/``.

    The encoder's zero and sign are kept (``zero_deg=0``, ``sign=+1``): the analysis fits the
    hanging angle (within a few degrees of the encoder's zero on that rig).
    """
    raw = path(REAL_FREE_SWING_RAW, folder)
    return import_free_swing_txt(
        raw, source=_REAL_ORIGIN, rig="real:jensen-benard", trial=1, licence="MIT",
        origin_repository="jensen-benard/rotary-inverted-pendulum",
        origin_commit="1f3bb8046d5af4cc32c2965cad34336f1e13e43a",
        notes="arm held still by its stepper motor, pendulum released by hand; AS5600 "
        "magnetic encoder, 4096 counts/rev (0.088 deg steps)",
    )


# ----------------------------------------------------------------------- identified params


@dataclass(frozen=True)
class Identified:
    """Identified parameters of a rig, as stored in ``data/identified_class_rig.json``.

    Attributes
    ----------
    params : PendulumParams
        The point-mass model's parameters (SI).
    std : dict of str to float
        Standard error of each identified or measured field, same units.
    covariance : ndarray, shape (3, 3)
        Covariance of ``(m1, b1, Km)`` from the joint fit.
    info : dict
        Everything else of the file (method, friction findings, source).
    """

    params: PendulumParams
    std: dict
    covariance: np.ndarray
    info: dict

    def ufloats(self) -> dict:
        """``m1, b1, Km`` as correlated ufloats, the other fields as independent ones (a
        field without a standard error, such as ``g``, as a plain float)."""
        out = dict(zip(("m1", "b1", "Km"), correlated_values(
            [self.params.m1, self.params.b1, self.params.Km], self.covariance), strict=True))
        from uncertainties import ufloat

        for key, value in self.params.to_dict().items():
            if key not in out:
                std = self.std.get(key, 0.0)
                out[key] = ufloat(value, std) if std > 0 else value
        return out


def identify_class_rig(
    recordings: Sequence[_data.Recording], free_swing: _data.Recording, l1: float,
    pendulum_length: float, pendulum_mass: float,
) -> dict[str, Any]:
    """Identify the class rig's point-mass parameters from its bundled recordings.

    - ``m1, b1, Km``: :func:`labkit.fitting.identify_arm` on the identification set (handout
      eq. (19), (22); viscous damping as in the handout's model, so ``b1`` lumps the arm's
      Coulomb friction and the loop delay at these amplitudes);
    - ``m2, l2``: a uniform rod's equivalent point mass, 3/4 of the weighed mass at 2/3 of
      the measured length (docs/conventions.md); ``l1`` measured. Their standard errors are the
      rounding of the ruler (1 mm) and the scale (0.1 g), ``resolution / sqrt(12)``;
    - ``b2``: :func:`labkit.fitting.identify_pendulum_damping` on the free swing, the viscous
      part of the best-supported friction model (``PendulumDamping.best_b2``).

    Returns
    -------
    dict
        The JSON document written to ``data/identified_class_rig.json``.
    """
    from . import fitting

    arm = fitting.identify_arm(recordings, l1=l1)
    m2 = 0.75 * pendulum_mass
    l2 = 2.0 / 3.0 * pendulum_length
    swing = fitting.identify_pendulum_damping(free_swing, m2=m2, l2=l2)
    b2 = swing.best_b2
    params = PendulumParams(m1=arm.m1.n, m2=m2, l1=l1, l2=l2, b1=arm.b1.n, b2=b2.n,
                            Km=arm.Km.n)
    ruler, scale = 1e-3 / math.sqrt(12.0), 1e-4 / math.sqrt(12.0)
    return {
        "description": "point-mass parameters of the labkit class rig (simulated, student "
        f"{CLASS_RIG!r}) identified from the bundled recordings; made by python -m "
        "labkit.datasets",
        "params": json.loads(params.to_json()),
        "std": {"m1": arm.m1.s, "b1": arm.b1.s, "Km": arm.Km.s, "b2": b2.s, "l1": ruler,
                "m2": 0.75 * scale, "l2": 2.0 / 3.0 * ruler},
        "covariance_m1_b1_Km": np.asarray(arm.covariance).tolist(),
        "method": {
            "m1_b1_Km": f"labkit.fitting.identify_arm on {len(recordings)} arm_oscillation "
            "recordings (viscous damping)",
            "m2_l2": "uniform rod: 3/4 of the pendulum mass at 2/3 of its length",
            "b2": "labkit.fitting.identify_pendulum_damping (nonlinear turning points), viscous "
            "part of the best-supported friction model",
        },
        "pendulum_friction": {
            "best_model": swing.friction.best,
            "coulomb_torque": swing.best_coulomb_torque.n,
            "coulomb_torque_std": swing.best_coulomb_torque.s,
            "omega0": swing.omega0.n,
            "omega0_std": swing.omega0.s,
        },
        "files": {"identification": [c.file for c in captures() if c.group == "identification"],
                  "free_swing": [c.file for c in captures() if c.group == "free_swing"]},
    }


def load_identified(file: str | Path | None = None) -> Identified:
    """Read ``data/identified_class_rig.json`` (or another file of that layout).

    Raises
    ------
    ValueError
        The file is not of that layout (the message names the file and the key).
    """
    p = Path(file) if file is not None else path(IDENTIFIED_JSON)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        params = PendulumParams.from_json(json.dumps(doc["params"]), source=str(p))
        std = {str(k): float(v) for k, v in doc["std"].items()}
        cov = np.array(doc["covariance_m1_b1_Km"], dtype=float)
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: not an identified-parameters file ({exc!r})") from None
    if cov.shape != (3, 3):
        raise ValueError(f"{p}: covariance_m1_b1_Km must be 3x3, got shape {cov.shape}")
    info = {k: v for k, v in doc.items() if k not in ("params", "std", "covariance_m1_b1_Km")}
    return Identified(params, std, cov, info)


# ---------------------------------------------------------------------------- regeneration


def _files(folder: Path) -> dict[str, Callable[[], bytes]]:
    """File name -> function making its bytes (in the order they are made)."""
    from .rig import open_rig

    makers: dict[str, Callable[[], bytes]] = {}
    made: dict[str, _data.Recording] = {}

    def sim(c: Capture) -> Callable[[], bytes]:
        def make() -> bytes:
            made[c.file] = make_recording(c)
            return _data.format_recording(made[c.file]).encode("utf-8")
        return make

    for c in captures():
        makers[c.file] = sim(c)
    makers[REAL_FREE_SWING] = lambda: _data.format_recording(
        import_real_free_swing(folder)).encode("utf-8")

    def identified() -> bytes:
        with open_rig("sim://", student=CLASS_RIG) as rig:
            meas = rig.measurements()
        ident = [made[c.file] for c in captures() if c.group == "identification"]
        swing = [made[c.file] for c in captures() if c.group == "free_swing"][0]
        doc = identify_class_rig(ident, swing, meas["l1"], meas["pendulum_length"],
                                 meas["pendulum_mass"])
        return (json.dumps(_rounded(doc), indent=2) + "\n").encode("utf-8")

    makers[IDENTIFIED_JSON] = identified
    return makers


#: Relative tolerance within which a regenerated identified-parameters file is the same as
#: the stored one. The recordings are integers of encoder counts and regenerate bit for bit;
#: the identified parameters come out of iterative least-squares fits whose last digits depend
#: on the machine (the CPU's vector instructions in the compiled simulation and in the linear
#: algebra: one machine gave b2 = 1.12827142045e-5, another 1.1282714165e-5, 3.5e-9 apart, and
#: the standard errors, from the fits' Jacobians, up to 3.3e-7 apart). 1e-5 is far below every
#: parameter's standard error (above 1e-3 relative) and changes no digit a notebook prints.
IDENTIFIED_RTOL = 1e-5


def _close(a: Any, b: Any, rtol: float) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return (isinstance(a, int | float) and isinstance(b, int | float)
                and not isinstance(a, bool) and not isinstance(b, bool)
                and math.isclose(a, b, rel_tol=rtol, abs_tol=1e-300))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k], rtol) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y, rtol) for x, y in zip(a, b, strict=True))
    return a == b


def same_content(name: str, old: bytes, new: bytes) -> bool:
    """Whether ``old`` (a file in ``data/``) is what ``make data`` makes now (``new``).

    Byte for byte for the recordings; for :data:`IDENTIFIED_JSON` every number within
    :data:`IDENTIFIED_RTOL` (relative) and everything else equal."""
    if old == new:
        return True
    if name != IDENTIFIED_JSON:
        return False
    try:
        a, b = json.loads(old.decode("utf-8")), json.loads(new.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return False
    return _close(a, b, IDENTIFIED_RTOL)


def _rounded(value: Any, digits: int = 12) -> Any:
    """``value`` with every float rounded to ``digits`` significant digits, recursively
    (the file stays readable; :func:`same_content` decides whether it is up to date)."""
    if isinstance(value, float):
        return float(f"{value:.{digits}g}")
    if isinstance(value, dict):
        return {k: _rounded(v, digits) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_rounded(v, digits) for v in value]
    return value


#: Name of the file in the data folder that records the SHA-256 of every generated file as
#: :func:`regenerate` last wrote it (``sha256sum -c`` format), to tell a hand edit from a file
#: that is merely out of date.
MANIFEST = ".generated.sha256"


class EditedDataError(FileExistsError):
    """A generated data file was changed by hand; :func:`regenerate` will not overwrite it
    unless forced. ``names`` lists the files."""

    def __init__(self, message: str, names: list[str]):
        super().__init__(message)
        self.names = names


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _read_manifest(folder: Path) -> dict[str, str]:
    """File name -> SHA-256 from the manifest (empty if there is none)."""
    try:
        text = (folder / MANIFEST).read_text(encoding="utf-8")
    except FileNotFoundError:
        return {}
    out = {}
    for line in text.splitlines():
        digest, _, name = line.partition("  ")
        if name:
            out[name] = digest
    return out


def _write_atomic(path: Path, data: bytes) -> None:
    with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.name}.", delete=False) as f:
        f.write(data)
    Path(f.name).replace(path)


def _backup(folder: Path, target: Path) -> Path:
    """Copy ``target`` to a new, unused ``folder/.backup/NAME.YYYYmmdd-HHMMSS-ffffff[-N]``."""
    backups = folder / ".backup"
    backups.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S") + f"-{time.time_ns() // 1000 % 1_000_000:06d}"
    data = target.read_bytes()
    for n in range(1000):
        path = backups / f"{target.name}.{stamp}{f'-{n}' if n else ''}"
        try:
            with open(path, "xb") as fh:
                fh.write(data)
            return path
        except FileExistsError:
            continue
    raise EditedDataError(f"{backups}: no free backup name for {target.name}", [target.name])


def regenerate(folder: str | Path | None = None, *, check: bool = False,
               raw_from: str | Path | None = None, force: bool = False) -> list[str]:
    """Rewrite every generated file of ``data/`` (``make data``), or compare (``check``).

    A file that differs from what the code makes is rewritten when it is what an earlier run
    wrote (its SHA-256 is in :data:`MANIFEST`) or missing. One changed by hand (or not in the
    manifest) is refused, and nothing is written, unless ``force``: then it is first copied to
    ``folder/.backup/NAME.YYYYmmdd-HHMMSS-ffffff``. The manifest is brought up to date.

    Parameters
    ----------
    folder : str or path-like, optional
        Where to write (default :data:`DATA_DIR`).
    check : bool, optional
        Write nothing; return the names of the files that are missing or differ.
    raw_from : str or path-like, optional
        Folder holding the real file's original (default: ``folder``).
    force : bool, optional
        Overwrite hand-edited files too (after a backup copy).

    Returns
    -------
    list of str
        ``check``: names of missing or differing files (empty: all up to date). Otherwise
        the names of the files whose bytes changed (written atomically).

    Raises
    ------
    EditedDataError
        A file to be rewritten was changed by hand and ``force`` is False (the message and
        ``names`` list them; nothing was written).
    """
    folder = Path(folder if folder is not None else DATA_DIR)
    raw = Path(raw_from) if raw_from is not None else folder
    made = {name: make() for name, make in _files(raw).items()}
    changed, edited = [], []
    manifest = _read_manifest(folder)
    for name, new in made.items():
        target = folder / name
        old = target.read_bytes() if target.is_file() else None
        if old is not None and same_content(name, old, new):
            made[name] = old  # the file as it is (the manifest then records its bytes)
            continue
        changed.append(name)
        if old is not None and manifest.get(name) != _sha256(old):
            edited.append(name)
    if check:
        return changed
    if edited and not force:
        raise EditedDataError(
            f"{folder}: {', '.join(edited)} differ(s) from what labkit last generated (changed "
            f"by hand, or not recorded in {MANIFEST}); refusing to overwrite. Move the "
            f"file(s) away, or pass --force (force=True) to replace them after a backup copy "
            f"in {folder / '.backup'}", edited)
    if changed:
        folder.mkdir(parents=True, exist_ok=True)
    for name in changed:
        target = folder / name
        if name in edited:
            _backup(folder, target)
        _write_atomic(target, made[name])
    text = "".join(f"{_sha256(made[name])}  {name}\n" for name in sorted(made))
    manifest_path = folder / MANIFEST
    if folder.is_dir() and (not manifest_path.is_file()
                            or manifest_path.read_text(encoding="utf-8") != text):
        _write_atomic(manifest_path, text.encode("utf-8"))
    return changed


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m labkit.datasets [--check] [--force] [--folder DIR]``."""
    ap = argparse.ArgumentParser(prog="python -m labkit.datasets", description=__doc__.split(
        "\n")[0])
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if stale")
    ap.add_argument("--folder", default=None, help="data folder (default: data/)")
    ap.add_argument("--force", action="store_true",
                    help="also replace files changed by hand (after a copy in .backup/)")
    args = ap.parse_args(argv)
    try:
        changed = regenerate(args.folder, check=args.check, force=args.force)
    except EditedDataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        for name in changed:
            print(f"stale: {name}")
        return 1 if changed else 0
    print(f"{len(changed)} file(s) rewritten" + (": " + ", ".join(changed) if changed else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
