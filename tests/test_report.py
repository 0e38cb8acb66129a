"""labkit.report: the fixed-precision formats and say(), the notebooks' wrapped print."""

from __future__ import annotations

import pytest

from labkit import report


def test_fmt_has_no_negative_zero():
    assert report.fmt(-0.00001) == "+0.0000"
    assert report.fmt(-1.23456, 2) == "-1.23"


def test_say_keeps_short_lines_and_wraps_long_ones_between_words(capsys):
    report.say("a short line", "and another", sep="\n")
    assert capsys.readouterr().out == "a short line\nand another\n"
    words = " ".join(f"w{i}" for i in range(40)) + " -4.8501"
    report.say("  [wrong] " + words)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) > 1 and all(len(line) <= report.WIDTH for line in lines)
    assert lines[0].startswith("  [wrong] w0 ")
    assert all(line.startswith("    w") or line.startswith("    -") for line in lines[1:])
    assert " ".join(line.strip() for line in lines) == "[wrong] " + words  # no word split
    assert "-4.8501" in lines[-1]


@pytest.mark.parametrize("width", [20, 72])
def test_say_never_prints_a_line_longer_than_its_width(capsys, width):
    report.say("path: /" + "x" * 150 + " end", width=width)
    assert all(len(line) <= width for line in capsys.readouterr().out.splitlines())
