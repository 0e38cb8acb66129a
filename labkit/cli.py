"""The ``labkit`` command: one entry point for the TA's and the student's tools.

::

    labkit key ...                      answer keys for a roster (labkit.key)
    labkit approve ...                  approve gains for a real rig (labkit.rig.approval)
    labkit grade-summary SUBMISSION...  the self-checks of each exercise (labkit.grading)
    labkit report NOTEBOOK              offline HTML (and PDF) of a notebook (labkit.export)

Each subcommand imports its module only when it runs, so ``labkit --help`` is quick and a
subcommand whose module is not installed says so in one line. A user mistake (a missing
file, a bad option, a file that is not a labkit notebook) is one line on stderr and exit
status 2, never a traceback; set ``LABKIT_DEBUG=1`` to see the traceback of an unexpected
error.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

__all__ = ["main", "build_parser", "SUBCOMMANDS"]

#: Subcommands handed whole to another module's ``main(argv) -> int``: name -> (module, help).
DELEGATED = {
    "key": ("labkit.key", "answer keys: what a correct analysis of each student's data gives"),
    "approve": ("labkit.rig.approval", "approve a design's gains for a student's real rig"),
}
#: Every subcommand with its one-line description.
SUBCOMMANDS = {
    **{name: text for name, (_, text) in DELEGATED.items()},
    "grade-summary": "execute student notebooks and list every exercise: ok / todo / wrong",
    "report": "export an executed notebook to offline HTML (and PDF through chromium)",
}


class UsageError(Exception):
    """A mistake in the command line or its files: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (with a pointer to --help), not a usage dump."""

    def error(self, message):
        raise UsageError(f"{message} (see {self.prog} --help)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``labkit`` (delegated subcommands parse their own options)."""
    parser = _Parser(
        prog="labkit",
        description="labkit: the rotary pendulum lab's command-line tools.",
        epilog="Run 'labkit SUBCOMMAND --help' for the options of one subcommand.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"labkit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", parser_class=_Parser)
    for name, text in SUBCOMMANDS.items():
        if name in DELEGATED:
            sub.add_parser(name, help=text, add_help=False)

    p = sub.add_parser(
        "grade-summary",
        help=SUBCOMMANDS["grade-summary"],
        description=(
            "Execute each student notebook (in a temporary copy, errors allowed, so one wrong "
            "answer does not hide the rest) and print a table of every exercise: ok, todo "
            "(placeholder still there), wrong (with the check's message), error, not run, and "
            "the written answers to grade by hand. This is the students' self-checks; "
            "'nbgrader autograde' gives the grade (hidden tests included)."
        ),
    )
    p.add_argument("submissions", nargs="+", metavar="SUBMISSION", help="student .ipynb files")
    p.add_argument("--csv", metavar="FILE", help="also write the table as CSV ('-': stdout only)")
    p.add_argument(
        "--no-execute",
        action="store_true",
        help="summarize the outputs stored in the notebooks, do not run them",
    )
    p.add_argument(
        "--timeout", type=float, default=300.0, metavar="S", help="seconds per cell (300)"
    )
    p.add_argument(
        "--student",
        metavar="ID",
        help="run as this student (LABKIT_STUDENT); default: the id in an nbgrader path "
        "(submitted/ID/...), else the environment's",
    )

    p = sub.add_parser(
        "report",
        help=SUBCOMMANDS["report"],
        description=(
            "Export a notebook to one self-contained HTML file that renders offline (MathJax "
            "and the widget state embedded, widget figures as static images) and, when "
            "chromium is installed, to PDF."
        ),
    )
    p.add_argument("notebook", metavar="NOTEBOOK", help="an executed .ipynb file")
    p.add_argument("-o", "--output", metavar="HTML", help="the HTML file (default: NOTEBOOK.html)")
    pdf = p.add_mutually_exclusive_group()
    pdf.add_argument(
        "--pdf", action="store_true", help="the PDF is required: fail if chromium is missing"
    )
    pdf.add_argument("--no-pdf", action="store_true", help="write the HTML only")
    p.add_argument(
        "--execute",
        action="store_true",
        help="run the notebook first (in a temporary copy), so interactive figures get images",
    )
    p.add_argument("--timeout", type=float, default=300.0, metavar="S", help="seconds per cell")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    return parser


def _delegate(name: str, argv: list[str]) -> int:
    module_name = DELEGATED[name][0]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module_name.startswith(exc.name):
            raise UsageError(
                f"'labkit {name}' is not available in this version of labkit "
                f"({module_name} is not installed)"
            ) from None
        raise
    target = getattr(module, "main", None)
    if target is None:
        raise UsageError(f"'labkit {name}': {module_name} has no main()")
    try:
        code = target(argv)
    except SystemExit as exc:  # argparse in the target exits for --help and bad options
        code = exc.code
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


def _grade_summary(args) -> int:
    from . import grading

    def progress(path):
        print(f"running {path} ...", file=sys.stderr, flush=True)

    try:
        results = grading.grade_summary(
            args.submissions,
            execute=not args.no_execute,
            timeout=args.timeout,
            student=args.student,
            progress=progress,
        )
    except grading.GradingError as exc:
        raise UsageError(str(exc)) from None
    if args.csv == "-":
        sys.stdout.write(grading.to_csv(results))
        return 0
    print(grading.format_table(results))
    if args.csv:
        _write_new(args.csv, grading.to_csv(results))
        print(f"wrote {args.csv}", file=sys.stderr)
    return 0


def _write_new(path: str, text: str) -> None:
    try:
        with open(path, "x", encoding="utf-8") as handle:
            handle.write(text)
    except FileExistsError:
        raise UsageError(f"{path} exists already; not overwriting it (give another name)") from None
    except OSError as exc:
        raise UsageError(f"{path}: cannot write ({exc.strerror})") from None


def _report(args) -> int:
    from . import export

    try:
        written, note = export.report(
            args.notebook,
            html=args.output,
            pdf=False if args.no_pdf else (True if args.pdf else None),
            execute=args.execute,
            timeout=args.timeout,
            force=args.force,
        )
    except export.ExportError as exc:
        raise UsageError(str(exc)) from None
    for path in written:
        print(f"wrote {path}")
    if note:
        print(note, file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run ``labkit`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    prog = "labkit"
    try:
        if argv and argv[0] in DELEGATED:
            prog = f"labkit {argv[0]}"
            return _delegate(argv[0], argv[1:])
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        prog = f"labkit {args.command}"
        if args.command == "grade-summary":
            return _grade_summary(args)
        return _report(args)
    except UsageError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("LABKIT_DEBUG"):
            raise
        print(
            f"{prog}: unexpected error: {type(exc).__name__}: {exc} "
            "(LABKIT_DEBUG=1 shows the traceback; please report it)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
