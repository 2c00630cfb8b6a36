"""``cre-nlp identify RECORDS [--sensors SENSORS.json] --out TEST.json``: records
to identified modes, written as a test file that ``update`` and ``diagnose`` load.

Time records (ambient or shaker responses) go through covariance-driven SSI
(``cre_nlp.identify.ssi.identify``, pyOMA2); FRFs (UFF 58, function type 4)
through LSCF/LSFD (``cre_nlp.identify.frf.identify_from_frf``, sdypy-EMA)."""
from __future__ import annotations

import argparse
import math
import sys
import warnings
from collections.abc import Callable

from cre_nlp.cli.outputs import print_summary, report_written
from cre_nlp.errors import InputError, require

#: ranges of the options (checked before any work)
MAX_SEGMENTS = 64
MAX_BLOCK_ROWS = 500


def _check_options(args):
    if args.fs is not None and not (math.isfinite(args.fs) and args.fs > 0):
        raise InputError(f"--fs must be a positive sampling rate in Hz, got {args.fs!r}")
    if args.n_modes is not None and args.n_modes < 1:
        raise InputError(f"--n-modes must be >= 1, got {args.n_modes}")
    if args.band is not None:
        f1, f2 = args.band
        if not (math.isfinite(f1) and math.isfinite(f2) and 0 <= f1 < f2):
            raise InputError(f"--band: two frequencies 0 <= F1 < F2 in Hz, got {f1:g} {f2:g}")
    if not 3 <= args.segments <= MAX_SEGMENTS:
        raise InputError(f"--segments must be between 3 and {MAX_SEGMENTS} (the stds come from their "
                         f"scatter), got {args.segments}")
    if args.block_rows is not None and not 2 <= args.block_rows <= MAX_BLOCK_ROWS:
        raise InputError(f"--block-rows must be between 2 and {MAX_BLOCK_ROWS}, got {args.block_rows}")
    if args.max_order is not None and args.max_order < 4:
        raise InputError(f"--max-order must be >= 4, got {args.max_order}")


def _check_outputs(args):
    from cre_nlp.io.outputs import check_outputs

    inputs = [(what, path) for what, path in (("the records", args.records), ("the sensors file", args.sensors),
                                              ("the model file", args.model)) if path]
    files = [(option, path) for option, path in (("--out", args.out), ("--json", args.json)) if path]
    check_outputs(inputs, files, ("--report", args.report) if args.report else None)
    if args.report:  # the figures need matplotlib: say so before the identification, not after it
        require("matplotlib", "report", "--report")


def identify_to_test(args: argparse.Namespace, progress: Callable[[str], None] | None = None) -> tuple:
    """(identification, test-file structure) from the parsed arguments."""
    from dataclasses import replace

    import numpy as np

    from cre_nlp.identify.frf import identify_from_frf
    from cre_nlp.identify.ssi import identify
    from cre_nlp.io import models as io
    from cre_nlp.io import testfiles
    from cre_nlp.io.records import read_records
    from cre_nlp.io.sensors import (
        check_against_model,
        read_sensors,
        sensors_from_records,
    )

    records = read_records(args.records, fs=args.fs)
    smap = read_sensors(args.sensors, records) if args.sensors else sensors_from_records(records)
    if args.model:
        model, _ = io.load_model(args.model)
        check_against_model(smap, model.parametric())
    cols = list(smap.channels)
    pick = (lambda items: None if items is None else tuple(items[c] for c in cols))
    picked = replace(records, data=records.data[:, cols] * np.asarray(smap.signs, float),
                     channels=tuple(records.channels[c] for c in cols), locations=pick(records.locations),
                     references=pick(records.references))
    if records.kind == "frf":
        ident = identify_from_frf(picked, n_modes=args.n_modes, band=args.band, max_order=args.max_order,
                                  progress=progress)
    else:
        ident = identify(picked, n_modes=args.n_modes, band=args.band, br=args.block_rows,
                         ordmax=args.max_order, segments=args.segments, progress=progress)
    test = ident.test_dict(smap.sensors)
    testfiles.test_from_dict(test, source=args.out)  # what we write must load back
    return ident, test


def run_identify(args: argparse.Namespace, progress: Callable[[str], None] | None = None) -> None:
    """Run ``cre-nlp identify``: write the outputs and print the summary.  Bad input or an
    output that cannot be written raises ``InputError`` (``cli.main``: one line, exit 2)."""
    from cre_nlp.io.outputs import atomic_write_json

    _check_options(args)
    _check_outputs(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ident, test = identify_to_test(args, progress)
    try:
        atomic_write_json(args.out, test, "the test file", indent=1, allow_nan=False)
        written = [f"Test file written to {args.out}"]
        if args.json:
            atomic_write_json(args.json, ident.to_dict(), "the identification")
            written.append(f"Identification written to {args.json}")
        if args.report:
            from cre_nlp.report.identification import write_identification_report

            write_identification_report(ident, args.report)
            written.append(report_written(args.report))
    except OSError as exc:
        raise InputError(f"{exc.filename or args.out}: {exc.strerror or exc}") from None
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    print_summary([ident.summary(), *written])
