"""Selection (stage 2): which parameters a stage of the update frees.

After the localization (eqs. 10-16: the error map eps^q(s) and the admissible
pairs), every candidate is scored by the share of the modified error E^2
(eq. 12) it removes when freed alone -- in closed form from eq. 15 by
Woodbury updates of the localization's KKT systems (``scoring``,
``symmetric``) -- and a ``Selector`` decides what the stage frees:

    from cre_nlp.select import selector
    picks = selector("greedy").pick(loc, L, p, active, refs, need=need, eps_tol=eps_tol)
    picks.picked, picks.support, picks.p_start

* ``Selector``, ``Picks``: the one interface and its result (``base``);
* ``GreedySelector`` (``greedy``): one candidate at a time, the one that alone
  removes most of the CRE (conditional picks within a stage);
* ``SparseSelector`` (``sparse``): all candidates fitted jointly in the
  eliminated CRE (eq. 16 summed over modes) with an L1 penalty;
* ``selector(name)``: the selector named "greedy" or "sparse";
* ``Selection``: a scored candidate; ``score_candidates``: every candidate
  scored, best first; ``score_in_basis``: the same in a reduced basis.
"""
from cre_nlp.errors import InputError
from cre_nlp.select.base import Picks, Selector
from cre_nlp.select.greedy import GreedySelector, score_candidates
from cre_nlp.select.scoring import Selection, score_in_basis
from cre_nlp.select.sparse import SparseSelector

#: the selectors by name
SELECTORS = {"greedy": GreedySelector, "sparse": SparseSelector}


def selector(name: str) -> Selector:
    """A new selector for ``name`` ("greedy" or "sparse")."""
    if name not in SELECTORS:
        raise InputError(f"unknown selection {name!r}; choose from {', '.join(SELECTORS)}")
    return SELECTORS[name]()


__all__ = [
    "SELECTORS",
    "GreedySelector",
    "Picks",
    "Selection",
    "Selector",
    "SparseSelector",
    "score_candidates",
    "score_in_basis",
    "selector",
]
