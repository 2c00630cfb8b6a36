"""Records -> modes: identification of the modes a test file states.

    from cre_nlp.identify import identify, identify_from_frf

``cre_nlp.identify.ssi``
    ``identify``: output-only identification of time records by
    covariance-driven SSI (pyOMA2, the optional extra ``cre-nlp[oma]``), each
    mode with its stds from the scatter over record segments and model orders;
    ``Identification``, the identified modes (``test_dict`` gives a test file).
``cre_nlp.identify.frf``
    ``identify_from_frf``: the same from FRFs (LSCF poles and LSFD residues of
    sdypy-EMA), the stds by a parametric bootstrap and refits on other bands;
    ``identify_frf``, the fit alone.

The names are loaded when first asked for, from the module that defines them,
so that importing one module of this folder imports only what that module needs.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cre_nlp.identify.frf import identify_frf, identify_from_frf
    from cre_nlp.identify.ssi import Identification, identify

_SSI = ("Identification", "identify")
_FRF = ("identify_frf", "identify_from_frf")
__all__ = ["Identification", "identify", "identify_frf", "identify_from_frf"]


def __getattr__(name: str):
    """The public name ``name`` from the module that defines it."""
    if name in _SSI:
        from cre_nlp.identify import ssi as module
    elif name in _FRF:
        from cre_nlp.identify import frf as module
    else:
        raise AttributeError(f"module 'cre_nlp.identify' has no attribute {name!r}")
    return getattr(module, name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
