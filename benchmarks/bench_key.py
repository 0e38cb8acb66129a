"""Speed of the answer key (``labkit key``): seconds per student on 2 cores.

The key runs the solution pipeline of notebooks 01-03 for each student
(:func:`labkit.key.solve_student`): capture the student's identification set and free swing
on the simulated rig, identify, design, check the design on the model, the truth and the rig.
The baseline, measured in the same run, is the part no key can skip: capturing one student's
19 recordings (:func:`labkit.live.recordings`) in one process. Targets: with two worker
processes the key costs at most 2.5x that baseline per student (the analysis, the design and
the balance runs, shared over 2 cores), and (the issue's figure, for information on a loaded
machine) under 2 s per student.
"""

from __future__ import annotations

import time

from benchmarks._util import best_time, report
from labkit import key, live

STUDENTS = [f"bench{i:02d}" for i in range(8)]


def _captures() -> None:
    live.recordings("identification", "bench-base")
    live.recordings("free_swing", "bench-base")


def main() -> bool:
    key.solve_student("bench-warm")  # imports and compiled code, outside the timings
    base = best_time(_captures, repeat=3)
    t0 = time.perf_counter()
    table = key.answer_key(STUDENTS, jobs=2)
    per_student = (time.perf_counter() - t0) / len(STUDENTS)
    ok_rows = bool(table["error"].isna().all())
    ratio = per_student / base
    a = report("key: s per student (2 jobs) / capture baseline", ratio, "<= 2.5",
               ratio <= 2.5 and ok_rows, f"baseline {base:.2f} s, {len(STUDENTS)} students")
    b = report("key: s per student on 2 cores", per_student, "< 2 s", per_student < 2.0)
    return a and b


if __name__ == "__main__":
    main()
