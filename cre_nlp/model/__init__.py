"""What is updated: finite-element models and their affine parametric form.

    frame.py             ``FrameBase``: what plane and space frames share (fields, ``with_*``
                         edits, validation, DOF map, assembly, ``parametric()``), the admissible
                         values (``PROPERTY_LIMITS``, the ``MAX_*`` ratios)
    frame2d.py           ``Frame2D``, ``Element``: the plane frame and its element matrices
    frame3d.py           ``Frame3D``, ``Element3D``: the space frame and its element matrices
    frame_parameters.py  a frame's element, group and extension parameters
    parametric.py        ``ParametricModel`` (K(p) = K0 + sum p_j dK_j, M(p)), ``Parameter``,
                         ``ZoneSet``, ``coo_from_blocks``; ``ParametricModel.from_matrices`` for
                         FE matrices from another code
    modes.py             ``Modes`` and the eigen-solutions of a parametric model
    tying.py             rebasing and tying spring extensions
    sensitivity.py       exact eigen-sensitivities (Nelson's method)
    linalg.py            the symmetric factorizations and THE size policy: the dense / sparse
                         direct / Krylov thresholds
    protocol.py          the ``Model`` protocol: ``parametric()`` and ``is_frame``

The public names, loaded from their modules when first asked for (``from cre_nlp.model import
Frame3D``): ``Frame2D``, ``Element``, ``Frame3D``, ``Element3D``, ``FrameBase``, ``ParametricModel``,
``Parameter``, ``Modes``, ``Model``, ``PROPERTY_LIMITS``.
"""

from cre_nlp._lazy import lazy_face

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.model.frame": ("FrameBase", "PROPERTY_LIMITS",),
    "cre_nlp.model.frame2d": ("Element", "Frame2D",),
    "cre_nlp.model.frame3d": ("Element3D", "Frame3D",),
    "cre_nlp.model.parametric": ("Parameter", "ParametricModel",),
    "cre_nlp.model.modes": ("Modes",),
    "cre_nlp.model.protocol": ("Model",),
})
