"""Records -> modes: identification of the modes a test file states.

    from cre_nlp.identify import identify, identify_from_frf

``cre_nlp.identify.ssi``
    ``identify``: output-only identification of time records by
    covariance-driven SSI (pyOMA2, the optional extra ``cre-nlp[oma]``), each
    mode with its stds from the scatter over record segments and model orders;
    ``Identification``, the identified modes (``test_dict`` gives a test file);
    ``mac``, the MAC of two complex shapes (``cre_nlp.data.mac`` is that of real
    shape matrices).
``cre_nlp.identify.frf``
    ``identify_from_frf``: the same from FRFs (LSCF poles and LSFD residues of
    sdypy-EMA), the stds by a parametric bootstrap and refits on other bands;
    ``identify_frf``, the fit alone.
``cre_nlp.identify.records``
    what identification reads: ``Records`` (time series or FRFs per channel)
    and ``SensorMap`` (which channel measures which model DOF); the files
    are read by ``cre_nlp.io``.

The names are loaded when first asked for, from the module that defines them,
so that importing one module of this folder imports only what that module needs.
"""

from cre_nlp._lazy import lazy_face

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.identify.ssi": ("Identification", "identify", "mac",),
    "cre_nlp.identify.frf": ("identify_frf", "identify_from_frf",),
    "cre_nlp.identify.records": ("Records", "SensorMap",),
})
