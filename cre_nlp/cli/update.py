"""``cre-nlp update MODEL.json TEST.json``: update a model file from a test file
(JSON, or UFF) and write the updated model (``--updated-model``)."""
from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from cre_nlp.cli.options import _formulation_from_args, _staged_from_args, ipopt_options
from cre_nlp.errors import InputError

if TYPE_CHECKING:
    from cre_nlp.model.protocol import Model
    from cre_nlp.pipeline.update import UpdateResult


def _update_rule(args):
    """``update``'s decision settings from --rule, --level and --min-gain."""
    from cre_nlp.decide.rules import check_level, level_settings

    kw = {}
    if getattr(args, "rule", "level") == "max":
        if args.level is not None:
            raise InputError("--level: the 'max' rule has no level; use --rule level (the default) with --level")
        kw.update(floor_rule="max", noise_floor_draws=8)
    else:
        kw.update(level_settings(check_level(0.01 if args.level is None else args.level, "--level")))
    if args.min_gain is not None:
        if not (math.isfinite(args.min_gain) and 0.0 <= args.min_gain < 1.0):
            raise InputError(f"--min-gain: a share of the CRE between 0 and 1 (e.g. 0.05), got {args.min_gain!r}")
        kw["min_gain"] = args.min_gain
    return kw


def update_from_args(args: argparse.Namespace, progress: Callable[[str], None] | None = None) -> tuple:
    """(result, model): ``model()`` gives the updated model's JSON structure (``io.model_to_dict``)."""
    from cre_nlp.io import models as io
    from cre_nlp.io import testfiles
    from cre_nlp.pipeline.update import update

    frame, candidates = io.load_model(args.model)
    test = testfiles.load_test(args.test, model=frame, tol=args.node_tol)
    result = update(frame, test, _staged_from_args(args, **_update_rule(args)), candidates=candidates, progress=progress,
                    formulation=_formulation_from_args(args), ipopt_options=ipopt_options(args.ipopt),
                    noise=getattr(args, "noise", None))
    if not frame.is_frame:  # FE matrices: the model file with the substructures' factors
        from cre_nlp.io.matrices import updated_model_dict

        factors = {key[0]: fac for _, key, fac in result.corrections()}
        return result, lambda: updated_model_dict(args.model, factors, args.updated_model)
    return result, lambda: io.model_to_dict(updated_frame(frame, result), candidates)


def updated_frame(frame: Model, result: UpdateResult) -> Model:
    """The frame with the update's factors applied (element parameters only)."""
    factors = {}
    for j, key, fac in result.corrections():
        if result.model.parameters[j].hyp.is_factor:
            factors[key] = factors.get(key, 1.0) * fac
    return frame.with_factors(factors)
