"""The solver options ``update`` and ``diagnose`` share, checked and turned into
the package's settings: ``--r``, ``--max-stages``, ``--max-per-stage`` and
``--selection`` (a ``Staged`` strategy), ``--formulation`` and ``--ipopt``."""
from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from cre_nlp.errors import InputError

if TYPE_CHECKING:
    from cre_nlp.pipeline.settings import Staged


def _staged_from_args(args: argparse.Namespace, **defaults) -> Staged:
    """The ``Staged`` strategy of the parsed options over ``defaults`` (each option checked)."""
    from cre_nlp.pipeline.settings import Staged

    kw = dict(defaults)
    if getattr(args, "r", None):
        bad = [r for r in args.r if not 0.0 < r < 1.0]
        if bad:
            raise InputError(f"--r: the confidence r is between 0 and 1 (exclusive), got {bad[0]!r}")
        kw["r"] = tuple(args.r)
    if args.max_stages is not None:
        if args.max_stages < 1:
            raise InputError(f"--max-stages must be >= 1, got {args.max_stages}")
        kw["max_stages"] = args.max_stages
    if getattr(args, "max_per_stage", None) is not None:
        if args.max_per_stage < 1:
            raise InputError(f"--max-per-stage must be >= 1, got {args.max_per_stage}")
        kw["max_per_stage"] = args.max_per_stage
    kw["selection"] = args.selection
    return Staged(**kw)


def _ipopt_value(key, text):
    """An IPOPT option's value: an int, else a finite float, else the text."""
    for conv in (int, float):
        try:
            v = conv(text)
        except ValueError:
            continue
        if isinstance(v, float) and not math.isfinite(v):
            raise InputError(f"--ipopt {key}={text}: the value must be a finite number")
        return v
    return text


def ipopt_options(items: list[str] | None) -> dict | None:
    """{key: value} from ``--ipopt KEY=VALUE`` items (ints and floats converted), or None."""
    if not items:
        return None
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise InputError(f"--ipopt: expected KEY=VALUE (e.g. max_iter=200), got {item!r}")
        out[key.strip()] = _ipopt_value(key.strip(), value.strip())
    return out


def _formulation_from_args(args: argparse.Namespace):
    """The registry's formulation named by ``--formulation``, or None for the default."""
    from formulations import get, names

    if args.formulation is None:
        return None
    if args.formulation not in names():
        raise InputError(f"--formulation: unknown formulation {args.formulation!r}; choose from {', '.join(names())}")
    return get(args.formulation)
