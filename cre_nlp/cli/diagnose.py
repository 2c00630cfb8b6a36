"""``cre-nlp diagnose MODEL.json TEST.json``: what the model gets wrong, the cause
in words, the model extended, and the gain; the diagnose options are checked
before any solve."""
from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from cre_nlp.cli.options import _formulation_from_args, _staged_from_args, ipopt_options
from cre_nlp.errors import InputError


def diagnose_from_args(args: argparse.Namespace, progress: Callable[[str], None] | None = None) -> tuple:
    """(diagnosis, model): ``model()`` gives the corrected and extended model's JSON structure."""
    from cre_nlp.hypotheses.kinds import KINDS
    from cre_nlp.hypotheses.matrix import MATRIX_KINDS
    from cre_nlp.io import models as io
    from cre_nlp.io import testfiles
    from cre_nlp.pipeline.diagnose import diagnose

    frame, candidates = io.load_model(args.model)
    if candidates is not None:
        raise InputError(f"{args.model}: diagnose generates its own hypotheses; remove \"parameters\" "
                         f"(or use cre-nlp update to update just those)")
    is_frame = frame.is_frame
    allowed = KINDS if is_frame else MATRIX_KINDS
    kinds = tuple(args.kinds) if args.kinds else allowed
    for k in kinds:
        if k not in allowed:
            what = "a frame model" if is_frame else "a matrix model"
            known = k in KINDS or k in MATRIX_KINDS
            raise InputError(f"--kinds: {'' if known else 'unknown hypothesis kind '}{k!r}"
                             f"{' is not a hypothesis kind of ' + what if known else ''}; "
                             f"choose from {', '.join(allowed)}")
    if not is_frame and getattr(args, "updated_model", None):
        raise InputError(f"--updated-model: {args.model} is a matrix model; its diagnosis is in the report "
                         f"(--json); cre-nlp update --updated-model writes updated substructure factors")
    test = testfiles.load_test(args.test, model=frame, tol=args.node_tol)
    held = "auto" if args.held_out is None else (args.held_out or None)
    _check_diagnose_options(args)
    from cre_nlp.decide.rules import level_settings

    strategy = _staged_from_args(args, max_stages=4, **level_settings(args.level))
    dg = diagnose(frame, test, kinds=kinds, strategy=strategy, noise=args.noise, held_out=held,
                  draws=args.draws, n_modes=args.n_modes, progress=progress,
                  formulation=_formulation_from_args(args), ipopt_options=ipopt_options(args.ipopt),
                  level=args.level, noise_scale=_noise_scale(args.noise_scale),
                  posterior=_posterior(args.posterior))
    if dg.updated_model is None:
        return dg, None
    return dg, lambda: io.model_to_dict(dg.updated_model)


#: the most noise-resampling draws ``--draws`` takes (each is one refit)
MAX_DRAWS = 1000
#: the most posterior samples ``--posterior`` takes
MAX_POSTERIOR = 100000


def _noise_scale(text):
    """--noise-scale: None, "auto" or a positive factor."""
    if text is None or text == "auto":
        return text
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"--noise-scale: a positive factor (e.g. 2) or 'auto', got {text!r}")
    return v


def _posterior(text):
    """--posterior: a number of samples, 0 to ``MAX_POSTERIOR``."""
    try:
        v = int(text)
    except ValueError:
        v = -1
    if not 0 <= v <= MAX_POSTERIOR:
        raise InputError(f"--posterior: a number of samples between 0 and {MAX_POSTERIOR} (e.g. 1000), got {text!r}")
    return v


def _check_diagnose_options(args):
    """The diagnose options' ranges, before any solve: one line naming the option."""
    from cre_nlp.decide.rules import check_level

    check_level(args.level, "--level")
    _noise_scale(args.noise_scale)
    _posterior(args.posterior)
    if not 0 <= args.draws <= MAX_DRAWS:
        raise InputError(f"--draws must be between 0 and {MAX_DRAWS}, got {args.draws}")
    if args.noise is not None:
        for name, v in zip(("FREQ", "SHAPE"), args.noise):
            if not (math.isfinite(v) and 0.0 <= v <= 0.5):
                raise InputError(f"--noise {name}: a relative std between 0 and 0.5 (e.g. 0.005 0.03), got {v!r}")
    if args.held_out and any(m < 1 for m in args.held_out):
        raise InputError(f"--held-out: test modes are numbered from 1, got {min(args.held_out)}")
    if args.n_modes is not None and args.n_modes < 1:
        raise InputError(f"--n-modes must be >= 1, got {args.n_modes}")
