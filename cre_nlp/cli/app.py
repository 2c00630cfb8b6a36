"""Command line: ``cre-nlp run CASE.py``, ``cre-nlp update MODEL.json TEST.json``,
``cre-nlp diagnose MODEL.json TEST.json``, ``cre-nlp identify RECORDS --out TEST.json``,
``cre-nlp plan MODEL.json --modes M --noise FREQ SHAPE`` and ``cre-nlp study STUDY.py``.

Each prints the readable report; ``--json OUT`` also writes the JSON report,
``--updated-model OUT`` the updated model, ``--report DIR`` the report (``report.html``, ``report.md``).
Every output path is checked before the run (not an input file, not another
output, in a writable folder); each output is replaced whole or not at all
(``outputs.atomic_write``; a device or named pipe is written in place), the JSON
report first.  Errors in the input or the outputs (a write, flush or close that
fails, e.g. on a full disk, the standard output included) are one line on stderr
(exit status 2); a failed solve exits with status 3.

This module dispatches; the parser is ``cli.parser``, each subcommand its own
module (``cli.run``, ``cli.update``, ``cli.diagnose``, ``cli.identify``,
``cli.study``), and the outputs of the first three ``cli.outputs``.
"""
from __future__ import annotations

import sys

from cre_nlp.cli.diagnose import diagnose_from_args
from cre_nlp.cli.outputs import run_and_report
from cre_nlp.cli.parser import build_parser
from cre_nlp.cli.run import run_from_args
from cre_nlp.cli.update import update_from_args
from cre_nlp.errors import InputError, SolverError

#: the subcommands that report an update or a diagnosis: (args, progress) -> (result, model)
REPORTING = {"run": run_from_args, "update": update_from_args, "diagnose": diagnose_from_args}


def main(argv: list[str] | None = None) -> int:
    """Run ``cre-nlp`` on ``argv`` (default: the command line); the exit status."""
    args = build_parser().parse_args(argv)
    if args.command == "study":
        from cre_nlp.cli.study import main_from_args
        return main_from_args(args)
    progress = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        if args.command == "identify":
            from cre_nlp.cli.identify import run_identify

            run_identify(args, progress)
            return 0
        if args.command == "plan":
            from cre_nlp.cli.plan import run_plan

            run_plan(args, progress)
            return 0
        return run_and_report(args, lambda: REPORTING[args.command](args, progress))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"solver error: {exc}", file=sys.stderr)
        return 3
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
