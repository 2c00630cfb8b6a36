"""Reports of an update, a diagnosis or an identification: text, Markdown and figures.

Modules: ``text`` (the readable summary and the JSON report of a result),
``figures`` (``write_report(result, directory)``: ``report.md`` with its PNG
figures and ``report.json``; one function per figure), ``markdown`` (the text of
``report.md``) and ``identification`` (``write_identification_report(ident,
directory)``: the stabilization diagram, the auto-MAC and the modes' table).
The figures need matplotlib (the ``report`` extra).

Offers ``write_report`` and ``write_identification_report``, imported when first
asked for: the result types import ``report.text``, and this face stays light.
"""
import importlib

#: name -> the module that defines it
_OFFERED = {"write_report": "cre_nlp.report.figures",
            "write_identification_report": "cre_nlp.report.identification"}

__all__ = sorted(_OFFERED)


def __getattr__(name):
    if name not in _OFFERED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_OFFERED[name]), name)
