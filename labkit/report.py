"""Plain-text formatting of the numbers notebooks print (fixed precision, no "-0.0000").

Notebook outputs are compared by the tests, so every number a notebook prints goes through a
fixed-precision format here; none of these functions computes anything.
"""

from __future__ import annotations

import textwrap

import numpy as np

__all__ = ["WIDTH", "fmt", "fmt_poles", "say"]

#: Longest printed line, characters: JupyterLab wraps a longer one at the edge of a narrow
#: window (1024 px with the file browser open), tests/test_output_width.py holds the
#: notebooks to it.
WIDTH = 72


def fmt(value: float, digits: int = 4) -> str:
    """``value`` with ``digits`` decimals; a result that rounds to zero prints as +0."""
    v = round(float(value), digits) + 0.0  # + 0.0 turns -0.0 into 0.0
    return f"{v:+.{digits}f}"


def fmt_poles(poles, digits: int = 4, unit: str = "1/s") -> str:
    """Poles (complex) as ``-1.2954, -0.4790 +- 13.9563j, +0.0000`` with conjugate pairs
    folded, in the order given."""
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    tol = 0.5 * 10.0**-digits
    parts, used = [], np.zeros(len(poles), dtype=bool)
    for i, z in enumerate(poles):
        if used[i]:
            continue
        used[i] = True
        if abs(z.imag) < tol:
            parts.append(fmt(z.real, digits))
            continue
        for j in range(i + 1, len(poles)):
            if not used[j] and abs(poles[j] - np.conj(z)) < tol:
                used[j] = True
                break
        parts.append(f"{fmt(z.real, digits)} +- {abs(z.imag):.{digits}f}j")
    return ", ".join(parts) + (f" {unit}" if unit else "")


def say(*parts, sep: str = " ", width: int = WIDTH) -> None:
    """``print(*parts, sep=sep)`` with every line longer than ``width`` wrapped between words.

    labkit's messages (a check's verdict, the identity line, a warning) are single long lines;
    a wrapped line's continuation is indented two spaces past the line's own indent. Numbers
    are never split at their minus sign (``break_on_hyphens=False``); a single word longer than
    ``width`` (a path) is broken, so no printed line exceeds ``width``.
    """
    for line in sep.join(str(p) for p in parts).split("\n"):
        if len(line) <= width:
            print(line)
            continue
        indent = line[: len(line) - len(line.lstrip())]
        print(textwrap.fill(line, width, subsequent_indent=indent + "  ",
                            break_on_hyphens=False))
