"""The lab's configuration file: safety limits and approval rules that belong to the lab.

One job: read the TA-owned lab configuration and decide which limits a rig runs with. A
student may *tighten* a limit (a lower voltage clamp, a smaller trip angle, a shorter
watchdog) from the rig URL or a keyword, never *loosen* it: that is a ValueError naming the
lab file and its value. Without a lab file the lab's limits are the safe defaults of
:mod:`labkit.rig.spec`, so nothing can be raised at all.

Where the file is (the first that applies):

1. the environment variable ``LABKIT_LAB_CONFIG`` (a path; the TA sets it for the class,
   e.g. in the JupyterHub spawner's environment);
2. the default location :data:`DEFAULT_PATH`: ``/etc/labkit/lab.toml`` (POSIX), or
   ``%PROGRAMDATA%\\labkit\\lab.toml`` (Windows).

Making it read-only for students is the TA's business; labkit only reads it. Format (TOML,
read with :mod:`tomllib`; every key optional)::

    [limits]                      # the most a student may use; students may go lower
    voltage_clamp = 5.0           # V, also capped by the rig's max_voltage (HELLO_REPLY)
    arm_angle_limit = 2.5         # rad
    arm_speed_limit = 30.0        # rad/s
    pendulum_speed_limit = 40.0   # rad/s
    watchdog_timeout = 0.2        # s (0.01 to 1)

    [approval]
    required = true               # false: the serial rig runs any gains (not recommended)
    records = "/srv/labkit/approvals"   # folder of approval records (labkit.rig.approval)

Units: V, rad, rad/s, s.
"""

from __future__ import annotations

import math
import os
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import spec

__all__ = [
    "DEFAULT_PATH",
    "ENV_VAR",
    "LIMIT_NAMES",
    "LabConfig",
    "lab_config",
    "resolve_limits",
    "default_limits",
]

#: Environment variable naming the lab configuration file.
ENV_VAR = "LABKIT_LAB_CONFIG"

if sys.platform == "win32":  # pragma: no cover - Windows
    DEFAULT_PATH = Path(os.environ.get("PROGRAMDATA", r"C:\ProgramData")) / "labkit" / "lab.toml"
else:
    #: The lab configuration file read when :data:`ENV_VAR` is not set.
    DEFAULT_PATH = Path("/etc/labkit/lab.toml")

#: The safety limits, in the order of SET_LIMITS (PROTOCOL.md section 5); larger is looser.
LIMIT_NAMES = ("voltage_clamp", "arm_angle_limit", "arm_speed_limit", "pendulum_speed_limit",
               "watchdog_timeout")

_UNITS = {"voltage_clamp": "V", "arm_angle_limit": "rad", "arm_speed_limit": "rad/s",
          "pendulum_speed_limit": "rad/s", "watchdog_timeout": "s"}


def default_limits() -> dict[str, float]:
    """The safe defaults (no lab file): :mod:`labkit.rig.spec`'s clamp, trips and watchdog."""
    return {"voltage_clamp": spec.SERIAL_VOLTAGE_CLAMP, **spec.DEFAULT_LIMITS,
            "watchdog_timeout": spec.WATCHDOG_TIMEOUT}


@dataclass(frozen=True)
class LabConfig:
    """The lab's configuration (what :func:`lab_config` read).

    Attributes
    ----------
    path : pathlib.Path or None
        The file read; None when there is none (the safe defaults).
    limits : dict
        The most a student may use of each limit of :data:`LIMIT_NAMES` (V, rad, rad/s, s).
    approval_required : bool
        Whether the serial rig refuses gains without an approval record.
    records : pathlib.Path
        Folder of the approval records.
    """

    path: Path | None
    limits: dict[str, float] = field(default_factory=default_limits)
    approval_required: bool = True
    records: Path = field(default_factory=lambda: Path.home() / ".labkit" / "approvals")

    @property
    def source(self) -> str:
        """Where the limits come from, for messages."""
        if self.path is None:
            return (f"labkit's safe defaults (no lab configuration file: set {ENV_VAR} or "
                    f"create {DEFAULT_PATH})")
        return f"the lab configuration file {self.path}"


def _positive(value: Any, where: str, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
            value) or value <= 0:
        raise ValueError(f"{where} must be a number > 0 in {unit}, got {value!r}")
    return float(value)


def lab_config(path: str | os.PathLike | None = None) -> LabConfig:
    """Read the lab configuration file.

    Parameters
    ----------
    path : str or path-like, optional
        The file; default ``$LABKIT_LAB_CONFIG``, else :data:`DEFAULT_PATH` if it exists,
        else none (the safe defaults).

    Returns
    -------
    LabConfig

    Raises
    ------
    ValueError
        The file named by ``path`` or ``LABKIT_LAB_CONFIG`` does not exist, is not valid
        TOML, or has an unknown section or key or a bad value (the message names the file,
        the key and what would be right).
    """
    if path is None:
        env = os.environ.get(ENV_VAR, "").strip()
        if env:
            path = Path(env)
            if not path.is_file():
                raise ValueError(f"{ENV_VAR} names {path}, which is not a file; ask your TA "
                                 "for the lab configuration file's path (or unset it)")
        elif DEFAULT_PATH.is_file():
            path = DEFAULT_PATH
        else:
            return LabConfig(None)
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"lab configuration file {path}: cannot read it ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"lab configuration file {path}: not valid TOML ({exc})") from None
    unknown = sorted(set(data) - {"limits", "approval"})
    if unknown:
        raise ValueError(f"lab configuration file {path}: unknown section(s) "
                         f"{', '.join(unknown)}; valid: [limits], [approval]")
    limits = default_limits()
    section = data.get("limits", {})
    bad = sorted(set(section) - set(LIMIT_NAMES))
    if bad:
        raise ValueError(f"lab configuration file {path}: unknown key(s) {', '.join(bad)} in "
                         f"[limits]; valid: {', '.join(LIMIT_NAMES)}")
    for name, value in section.items():
        limits[name] = _positive(value, f"lab configuration file {path}: [limits] {name}",
                                 _UNITS[name])
    low, high = spec.WATCHDOG_RANGE
    if not low <= limits["watchdog_timeout"] <= high:
        raise ValueError(f"lab configuration file {path}: [limits] watchdog_timeout must be "
                         f"from {low:g} to {high:g} s (PROTOCOL.md section 7), got "
                         f"{limits['watchdog_timeout']!r}")
    approval = data.get("approval", {})
    bad = sorted(set(approval) - {"required", "records"})
    if bad:
        raise ValueError(f"lab configuration file {path}: unknown key(s) {', '.join(bad)} in "
                         "[approval]; valid: required, records")
    required = approval.get("required", True)
    if not isinstance(required, bool):
        raise ValueError(f"lab configuration file {path}: [approval] required must be true or "
                         f"false, got {required!r}")
    records = approval.get("records")
    if records is not None and (not isinstance(records, str) or not records.strip()):
        raise ValueError(f"lab configuration file {path}: [approval] records must be a folder "
                         f"path (text), got {records!r}")
    kwargs: dict[str, Any] = {}
    if records is not None:
        folder = Path(records).expanduser()
        kwargs["records"] = folder if folder.is_absolute() else path.parent / folder
    return LabConfig(path, limits, required, **kwargs)


def resolve_limits(requested: dict[str, float | None], lab: LabConfig, *,
                   max_voltage: float | None = None) -> dict[str, float]:
    """The limits a rig runs with: the lab's, tightened where the student asked.

    Parameters
    ----------
    requested : dict
        Limit name -> the student's value (V, rad, rad/s, s), or None (the lab's).
    lab : LabConfig
    max_voltage : float, optional
        The rig's own maximum (HELLO_REPLY), V: the clamp never exceeds it.

    Returns
    -------
    dict
        Every name of :data:`LIMIT_NAMES` with the value in force.

    Raises
    ------
    ValueError
        A requested value looser (larger) than the lab's: the message names the limit, both
        values and the lab file.
    """
    out = {}
    for name in LIMIT_NAMES:
        most = lab.limits[name]
        if name == "voltage_clamp" and max_voltage is not None:
            most = min(most, float(max_voltage))
        value = requested.get(name)
        if value is None:
            out[name] = most
            continue
        if value > most * (1 + 1e-12):
            extra = (f" and the rig's max_voltage {max_voltage:g} V" if name == "voltage_clamp"
                     and max_voltage is not None and max_voltage < lab.limits[name] else "")
            raise ValueError(
                f"option {name} = {value:g} {_UNITS[name]} would loosen a safety limit: the "
                f"most allowed is {most:g} {_UNITS[name]} ({lab.source}{extra}). A student may "
                f"tighten a limit, never loosen it; ask your TA to change the lab file if the "
                "experiment needs more")
        out[name] = float(value)
    return out
