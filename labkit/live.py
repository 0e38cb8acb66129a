"""Live mode: the notebooks' experiments on the student's own simulated rig.

In live mode (an identity is set, :mod:`labkit.identity`) every notebook captures from the
student's simulated rig (``open_rig("sim://?student=ID")``) exactly the runs the shipped
class-rig files hold (the protocol of ``data/README.md``, :func:`labkit.datasets.captures`:
same settings, same seeds), so the analysis is the same and the numbers are the student's.
Every recording made here carries the id in its metadata (``student``, besides ``rig:
sim:ID``).

The rig's voltage limit that designs are judged against comes from the rig itself
(:func:`voltage_limit`), so that notebook 03 designs for the clamp of the rig it runs on.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import parse_qsl, urlsplit

from . import datasets, identity
from .data import Recording

__all__ = ["recording", "recordings", "measurements", "voltage_limit"]


def recording(capture: datasets.Capture, student: str) -> Recording:
    """One run of the shipped protocol, captured on ``student``'s simulated rig.

    Parameters
    ----------
    capture : labkit.datasets.Capture
        One entry of :func:`labkit.datasets.captures` (settings, start, seed).
    student : str
        The student id (normalized here).

    Returns
    -------
    Recording
        As the rig recorded it, with ``student``, ``trial`` and ``notes`` in the metadata and
        a ``source`` saying it was captured live (no ``dataset`` key: it is not a shipped file).
    """
    sid = identity.normalize_id(student)
    rec = datasets.make_recording(capture, student=sid)
    meta = {k: v for k, v in rec.meta.items() if k != "dataset"}
    meta["source"] = (f"simulated: labkit sim rig of student {sid!r}, seed {capture.seed}, "
                      f"captured live ({capture.group} run {capture.file} of data/README.md's "
                      "protocol)")
    meta["student"] = sid
    return Recording(rec.frame, meta)


def recordings(group: str, student: str) -> list[Recording]:
    """Every run of one group of the shipped protocol, on ``student``'s rig, in file order.

    Parameters
    ----------
    group : {"identification", "free_swing", "verification"}
        As in :func:`labkit.datasets.names`.
    student : str
        The student id.

    Raises
    ------
    ValueError
        An unknown group (the message lists the valid ones).
    """
    groups = ("identification", "free_swing", "verification")
    if group not in groups:
        raise ValueError(f"group must be one of {', '.join(groups)}, got {group!r}")
    return [recording(c, student) for c in datasets.captures() if c.group == group]


def measurements(student: str) -> dict[str, float]:
    """What a ruler and a scale give on ``student``'s rig (``l1``, pendulum length, mass), SI."""
    from .rig import open_rig

    with open_rig("sim://", student=identity.normalize_id(student)) as rig:
        return rig.measurements()


def voltage_limit(rig: Any) -> float:
    """The voltage a rig's computer clamps its output to, V.

    Parameters
    ----------
    rig : str or labkit.rig.Rig
        A rig URL (``"sim://?student=jdoe"``, ``"sim://?u_max=5"``) or an open rig. The real
        rig reports its ``limits["voltage_clamp"]``; the simulated rig's is its ``u_max``
        option (default 10 V).

    Returns
    -------
    float
        Volts, > 0.

    Raises
    ------
    ValueError
        A URL of another scheme (open the rig and pass it instead) or a bad option value.
    """
    if isinstance(rig, str):
        parts = urlsplit(rig)
        if parts.scheme.lower() != "sim":
            raise ValueError(f"voltage_limit({rig!r}): give an open rig for a {parts.scheme}:// "
                             "URL (its limits come from the rig); a URL only for sim://")
        from .rig.sim import parse_options

        return float(parse_options(dict(parse_qsl(parts.query)))["u_max"])
    from .rig import active_clamp

    try:  # the serial rig's clamp in force, the simulated rig's saturation
        return active_clamp(rig)
    except TypeError:
        raise ValueError(f"cannot tell the voltage limit of {rig!r}: neither a sim:// URL nor "
                         "a rig with limits['voltage_clamp']") from None
