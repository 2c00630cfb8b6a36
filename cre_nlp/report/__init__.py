"""Reports of an update, a diagnosis or an identification: text, Markdown and figures.

Modules: ``text`` (the readable summary and the JSON report of a result),
``write`` (``write_report(result, directory)``: ``report.md`` with its PNG
figures and ``report.json``), ``figures`` (one function per figure, returning the data
it drew; with ``marks`` for the findings on the structure, ``noise_figures`` for the
residuals and the noise test, ``shapes`` for the mode shapes, ``plotting`` for what they
share), ``markdown`` (the text of ``report.md``) and ``identification`` (``write_identification_report(ident,
directory)``: the stabilization diagram, the auto-MAC and the modes' table).
The figures need matplotlib (the ``report`` extra).

Offers ``write_report`` and ``write_identification_report``, imported when first
asked for: the result types import ``report.text``, and this face stays light.
"""

from cre_nlp._lazy import lazy_face

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.report.write": ("write_report",),
    "cre_nlp.report.identification": ("write_identification_report",),
})
