"""The answer key: the solution pipeline of notebooks 01-03 for one student, without notebooks.

:func:`solve_student` makes the labkit calls the solution notebooks make in live mode, on the
student's own simulated rig (:mod:`labkit.live`):

1. notebook 01: capture the identification set and the pendulum's free swing, identify
   ``m1, b1, Km`` (:func:`labkit.fitting.identify_arm`, handout eq. (19), (22)) and ``b2``
   (:func:`labkit.fitting.identify_pendulum_damping`), as the results file would hold them
   (:func:`labkit.results.make_document`);
2. notebook 03: the solution of Exercise 2 (:data:`SOLUTION_POLES`, placed on the student's
   identified upright model, handout eq. (26)-(29)) as rig gains (eq. (17), (27)), judged at
   the rig's own voltage clamp (:func:`labkit.live.voltage_limit`);
3. whether those gains balance: on the identified model, on the rig's equivalent point-mass
   truth (:func:`labkit.rig.hidden_truth`) and on the student's simulated rig itself (a 5 s
   capture released from :data:`TILT`).

Next to the identified values stands the rig's equivalent truth and the distance in standard
errors (``m1`` as ``J_arm / l1^2`` with the measured ``l1``, the quantity the fit determines).
The truth is for TAs only: it is printed here, never in a notebook.

Command line (``labkit key``, ``python -m labkit.key``)::

    python -m labkit.key jdoe asmith bchen          # a table
    python -m labkit.key --roster roster.csv --csv key.csv

A mistake (an unknown id, a roster that does not parse, nothing to do) is one line on stderr
and exit status 2; a student whose pipeline fails gets a row with the error, and exit status 1.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from . import design, identity

__all__ = [
    "SOLUTION_POLES",
    "TILT",
    "COLUMNS",
    "identify_student",
    "solve_student",
    "answer_key",
    "main",
]

#: Notebook 03, Exercise 2's solution: pairs (zeta, omega_n) = (0.8, 7 rad/s), (0.9, 14 rad/s).
SOLUTION_ZETA, SOLUTION_OMEGA = (0.8, 0.9), (7.0, 14.0)
#: The same as poles, 1/s.
SOLUTION_POLES = design.poles_from_specs(list(SOLUTION_ZETA), list(SOLUTION_OMEGA))
#: Initial tilt from upright of the balance checks, rad (notebook 03's Exercise 2).
TILT = 0.1
_RIG_SECONDS = 5.0  # capture on the rig, s
_BALANCED = 0.05  # rad: |phi| after 3 s on the rig below this is "balanced" (notebook 03)

#: Columns of :func:`answer_key`'s table, in order.
COLUMNS = (
    "student",
    "m1", "m1_se", "m1_true", "m1_z",
    "b1", "b1_se", "b1_true", "b1_z",
    "Km", "Km_se", "Km_true", "Km_z",
    "b2", "b2_se", "b2_true",
    "Kp1", "Kp2", "Kd1", "Kd2", "u_max",
    "balances_model", "balances_truth", "balances_rig", "rig_peak_u", "error",
)


def identify_student(student: str) -> tuple[dict, Any, Any]:
    """Notebook 01's solution on ``student``'s rig: the results document and the two fits.

    Returns
    -------
    (dict, ArmIdentification, PendulumDamping)
        :func:`labkit.results.make_document`'s document, ``identify_arm``'s and
        ``identify_pendulum_damping``'s results.

    Raises
    ------
    labkit.fitting.FitError
        The student's data do not identify the parameters.
    """
    from . import fitting, live, results

    sid = identity.normalize_id(student)
    meas = live.measurements(sid)
    recs = live.recordings("identification", sid)
    arm = fitting.identify_arm(recs, l1=meas["l1"])  # handout eq. (19), (22)
    swing_rec = live.recordings("free_swing", sid)[0]
    m2, l2 = 0.75 * meas["pendulum_mass"], 2.0 / 3.0 * meas["pendulum_length"]
    swing = fitting.identify_pendulum_damping(swing_rec, m2=m2, l2=l2)
    doc = results.make_document(
        sid, arm, swing, l1=meas["l1"], pendulum_length=meas["pendulum_length"],
        pendulum_mass=meas["pendulum_mass"],
        recordings={"rig": recs[0].meta.get("rig"), "identification": len(recs),
                    "free_swing": 1})
    return doc, arm, swing


def _balanced_on_rig(url: str, gains: dict, u_max: float) -> tuple[bool, float]:
    from . import model, widgets

    rec = widgets.run_on_rig(url, gains, TILT, _RIG_SECONDS)
    frame = rec.frame
    phi = model.wrap_angle(frame["theta2"].to_numpy() - math.pi)
    late = frame["t"].to_numpy() >= 3.0
    peak = float(np.abs(frame["u"].to_numpy()).max())
    ok = bool(np.abs(phi[late]).max() < _BALANCED and np.abs(frame["theta1"].to_numpy()[late])
              .max() < 0.5 and peak <= u_max + 1e-9)
    return ok, peak


def solve_student(student: str) -> dict[str, Any]:
    """One row of the answer key: what a correct analysis of ``student``'s data gives.

    Parameters
    ----------
    student : str
        The student id (normalized; not checked against a roster here).

    Returns
    -------
    dict
        The keys of :data:`COLUMNS`: identified ``m1`` (kg), ``b1`` (N m s/rad), ``Km``
        (N m/V), ``b2`` (N m s/rad) with standard errors (``_se``), the rig's equivalent truth
        (``_true``) and the distance in standard errors (``_z``); the solution's rig gains
        ``Kp1, Kp2`` (V/rad), ``Kd1, Kd2`` (V s/rad); the rig's clamp ``u_max`` (V); whether
        they balance the identified model, the true plant's equivalent and the simulated rig
        from :data:`TILT` rad, and the rig run's peak voltage ``rig_peak_u`` (V); ``error`` is
        None (see :func:`answer_key` for failures).
    """
    from . import live, model
    from .params import PendulumParams
    from .rig import hidden_truth

    sid = identity.normalize_id(student)
    doc, arm, swing = identify_student(sid)
    p = PendulumParams(**doc["params"])
    truth, equivalent = hidden_truth(sid)
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row["student"] = sid
    l1 = doc["params"]["l1"]
    true = {"m1": truth.J_arm / l1**2, "b1": equivalent.b1, "Km": equivalent.Km,
            "b2": equivalent.b2}
    for name in ("m1", "b1", "Km", "b2"):
        row[name] = doc["params"][name]
        row[f"{name}_se"] = doc["std"][name]
        row[f"{name}_true"] = true[name]
        if f"{name}_z" in row:
            row[f"{name}_z"] = (row[name] - true[name]) / row[f"{name}_se"]
    url = identity.rig_url(sid)
    u_max = live.voltage_limit(url)
    A_u, B_u = model.linearize(p, "up", input="voltage")  # eq. (15)-(16), B_u = Km B
    K_u = design.place(A_u, B_u, SOLUTION_POLES)
    ev = design.evaluate(p, K_u, input="voltage", tilts=[TILT], u_max=u_max)
    run = ev.runs.iloc[0]
    row.update(ev.gains)
    row["u_max"] = u_max
    row["balances_model"] = bool(ev.stabilizes and run["peak_voltage"] <= u_max)
    ev_true = design.evaluate(equivalent, K_u, input="voltage", tilts=[TILT], u_max=u_max)
    row["balances_truth"] = bool(ev_true.stabilizes
                                 and ev_true.runs["peak_voltage"].iloc[0] <= u_max)
    row["balances_rig"], row["rig_peak_u"] = _balanced_on_rig(url, ev.gains, u_max)
    return row


def _safe_row(student: str) -> dict[str, Any]:
    try:
        return solve_student(student)
    except Exception as exc:  # one student's failure must not hide the others' rows
        row: dict[str, Any] = dict.fromkeys(COLUMNS)
        row["student"] = student
        row["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        return row


def answer_key(students: Iterable[str], *, jobs: int = 1,
               progress: Callable[[int, int, str], None] | None = None):
    """The answer key of several students, one row each (see :func:`solve_student`).

    Parameters
    ----------
    students : iterable of str
        Student ids (normalized here; duplicates kept once).
    jobs : int, optional
        Worker processes (1: in this process).
    progress : callable, optional
        ``progress(done, total, student)`` after each student.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`COLUMNS`, in the order of ``students``. A student whose pipeline
        failed has only ``student`` and ``error`` filled in.
    """
    import pandas as pd

    ids = list(dict.fromkeys(identity.normalize_id(s) for s in students))
    rows: dict[str, dict] = {}
    if jobs <= 1 or len(ids) <= 1:
        for n, sid in enumerate(ids, 1):
            rows[sid] = _safe_row(sid)
            if progress:
                progress(n, len(ids), sid)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(ids)), mp_context=ctx) as pool:
            futures = {pool.submit(_safe_row, sid): sid for sid in ids}
            for n, fut in enumerate(as_completed(futures), 1):
                rows[futures[fut]] = fut.result()
                if progress:
                    progress(n, len(ids), futures[fut])
    return pd.DataFrame([rows[s] for s in ids], columns=list(COLUMNS))


class _Bar:
    """A one-line progress bar on a stream: ``[#####-----] 12/30 jdoe``."""

    def __init__(self, stream, width: int = 30):
        self.stream, self.width, self.t0 = stream, width, time.monotonic()

    def __call__(self, done: int, total: int, student: str) -> None:
        fill = round(self.width * done / total)
        rate = (time.monotonic() - self.t0) / done
        self.stream.write(f"\r[{'#' * fill}{'-' * (self.width - fill)}] {done}/{total} "
                          f"{rate:.1f} s/student {student[:20]:<20}")
        if done == total:
            self.stream.write("\n")
        self.stream.flush()


def _format_table(table) -> str:
    shown = table.copy()
    for col in shown.columns:
        if col.endswith("_z"):
            shown[col] = shown[col].map(lambda v: "" if v is None or v != v else f"{v:+.1f}")
        elif col in ("Kp1", "Kp2", "Kd1", "Kd2", "u_max", "rig_peak_u"):
            shown[col] = shown[col].map(lambda v: "" if v is None or v != v else f"{v:.3f}")
        elif col.startswith(("m1", "b1", "Km", "b2")):
            shown[col] = shown[col].map(lambda v: "" if v is None or v != v else f"{v:.4g}")
        elif col.startswith("balances"):
            shown[col] = shown[col].map(lambda v: "" if v is None else ("yes" if v else "NO"))
    shown["error"] = shown["error"].fillna("")
    if not shown["error"].astype(bool).any():
        shown = shown.drop(columns="error")
    return shown.to_string(index=False)


def main(argv: Sequence[str] | None = None) -> int:
    """``labkit key [ID ...] [--roster FILE] [--csv FILE|-] [--jobs N]``; exit status."""
    ap = argparse.ArgumentParser(
        prog="labkit key",
        description="Answer key: per student, the parameters the solution identifies from "
        "their own simulated rig (value, standard error), the rig's equivalent truth, the "
        "solution's gains and whether they balance that rig.")
    ap.add_argument("students", nargs="*", metavar="ID", help="student ids")
    ap.add_argument("--roster", metavar="FILE",
                    help="roster file (text or CSV; default: LABKIT_ROSTER or the course "
                    "configuration's roster, if any): its ids, or the ids given checked "
                    "against it")
    ap.add_argument("--csv", metavar="FILE", help="also write the table as CSV ('-': stdout "
                    "only, instead of the table)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes (default: 2 or the number of cores)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    args = ap.parse_args(argv)
    try:
        if args.jobs < 1:
            raise identity.IdentityError(f"--jobs must be >= 1, got {args.jobs}")
        roster_file = args.roster or identity.roster_path()  # given ids are checked too
        roster = identity.load_roster(roster_file) if roster_file else None
        if args.students:
            ids = [identity.normalize_id(s, where="student id") for s in args.students]
            if roster is not None:
                ids = [identity.check_roster(s, roster, where=f"the roster {roster_file}")
                       for s in ids]
        elif roster is not None:
            ids = list(roster)
        else:
            raise identity.IdentityError(
                "no students: give ids (labkit key jdoe asmith) or a roster (--roster FILE, "
                f"or {identity.ROSTER_ENV})")
        if args.csv and args.csv != "-":
            folder = os.path.dirname(os.path.abspath(args.csv))
            if not os.path.isdir(folder):
                raise identity.IdentityError(f"--csv {args.csv}: folder {folder} does not exist")
    except identity.IdentityError as exc:
        print(f"labkit key: error: {exc}", file=sys.stderr)
        return 2
    show_bar = not args.no_progress and (roster is not None or len(ids) > 1)
    bar = _Bar(sys.stderr) if show_bar else None
    table = answer_key(ids, jobs=args.jobs, progress=bar)
    if args.csv == "-":
        table.to_csv(sys.stdout, index=False)
    else:
        print(_format_table(table))
        if args.csv:
            try:
                table.to_csv(args.csv, index=False)
            except OSError as exc:
                print(f"labkit key: error: --csv {args.csv}: {exc.strerror}", file=sys.stderr)
                return 2
            print(f"written: {args.csv}")
    failed = table["error"].notna()
    if failed.any():
        print(f"labkit key: {int(failed.sum())} student(s) failed: "
              + ", ".join(table.loc[failed, "student"]), file=sys.stderr)
        return 1
    return 0

if __name__ == "__main__":
    sys.exit(main())
