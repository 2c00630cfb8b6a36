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

Import the names from their modules (``from cre_nlp.model.frame2d import Frame2D``); the
package's own face is ``cre_nlp``.
"""
