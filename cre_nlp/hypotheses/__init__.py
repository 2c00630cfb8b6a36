"""The candidates: what a diagnosis may hypothesise, one vocabulary for frames and matrices.

``cre_nlp.hypotheses.kinds``
    one small type per kind of parameter: ``ElementFactor``, ``GroupFactor``,
    ``SubstructureFactor``, ``PointMass``, ``SupportSpring``, ``HingeSpring``,
    ``GroundSpring``; ``KINDS`` (a frame's hypothesis kinds), ``kind_of`` (the kind of
    a parameter).
``cre_nlp.hypotheses.frame``
    ``extend``: a frame with every hypothesis of the kinds asked for (point masses at
    free nodes, supports released onto springs, joints made semi-rigid), each nominally
    absent; ``Extension`` (the model, the extended model, its parametric form and
    ``apply``), built once by ``extension`` for frames and FE matrices alike.
``cre_nlp.hypotheses.matrix``
    ``matrix_hypotheses``: point masses and springs to ground at the mapped nodes of
    FE matrices; ``MATRIX_KINDS``.
"""

from cre_nlp._lazy import lazy_face

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.hypotheses.kinds": ("ElementFactor", "GroundSpring", "GroupFactor", "HingeSpring", "KINDS", "PointMass", "SubstructureFactor", "SupportSpring", "kind_of",),
    "cre_nlp.hypotheses.frame": ("Extension", "extend", "extension",),
    "cre_nlp.hypotheses.matrix": ("MATRIX_KINDS", "matrix_hypotheses",),
})
