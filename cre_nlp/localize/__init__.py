"""Localization (stage 1): the CRE error map of a model against measured modes.

For each measured mode (lam_i, Pi u_i) the admissible pair (u_i, v_i) minimizes
the modified error in constitutive relation (eq. 12),

    E_i^2 = ||u - v||_K^2 + r/(1-r) ||Pi u - Pi u_meas||_{K_r}^2   subject to  K v = lam_i M u  (eq. 13),

solved as one symmetric KKT system per mode (eliminating w = u - v gives
eq. 15); the global error eps^q and the zone errors eps^q(s) are eqs. 10-11,
with the paper's energy-weighted indicator eta^q(s) after them.  ``localize``
is the one entry point:

    from cre_nlp.localize import localize
    L = localize(pm, test, r=0.1, p=p)          # a Localization: L.eps, L.zone_eps, L.ranking(), L.U, L.V
    L = localize(pm, test, r=0.1, p=p, basis=ReducedBasis())   # the same in a reduced basis

What it offers:

* ``localize``, ``Localization``: the stage and its result (``error_map``);
  ``measurement_norm``, ``normalise_shapes``, ``objective_at``, ``check_r``;
* ``CRESystem`` (``kkt``): the KKT systems of eqs. 12-13 -- dense, sparse
  direct or Krylov by size -- reused by the scores and the corrections;
  ``solve_pairs_pcg`` (``krylov``): their deflated PCG for large models;
* ``EliminatedCRE`` (``eliminated``): E^2(p) with (u, w) eliminated (eq. 16),
  its exact gradient and Hessian;
* ``working``, ``Working`` (``working``): the model a stage compares with the
  data (spring extensions not in play tied rigid, free springs rebased);
* ``ReducedBasis``, ``Basis``, ``reduced_model``, ``owner_slices``
  (``reduced``): the reduced-basis back-end (u_i = T a_i, v_i = T b_i).
"""
from cre_nlp.localize.eliminated import EliminatedCRE
from cre_nlp.localize.error_map import (
                                        Localization,
                                        check_r,
                                        localize,
                                        measurement_norm,
                                        normalise_shapes,
                                        objective_at,
)
from cre_nlp.localize.kkt import CRESystem
from cre_nlp.localize.krylov import solve_pairs_pcg
from cre_nlp.localize.reduced import Basis, ReducedBasis, owner_slices, reduced_model
from cre_nlp.localize.working import Working, working

__all__ = ["Basis", "CRESystem", "EliminatedCRE", "Localization", "ReducedBasis", "Working", "check_r", "localize",
           "measurement_norm", "normalise_shapes", "objective_at", "owner_slices", "reduced_model",
           "solve_pairs_pcg", "working"]
