"""The report folder of an update or a diagnosis: ``write_report(result, directory)`` writes
``report.json`` (the result's ``to_dict()``, plus the MAC matrices), the figures
(``cre_nlp.report.figures``), ``report.md`` (``cre_nlp.report.markdown``) and the one
self-contained page ``report.html`` (``cre_nlp.report.html``), all from one dictionary, so
that every number in them is the same.

``FIGURES`` is the one table of the figures: the page's section, the figure's name, the
function's name in ``figures`` and its arguments.  A figure whose data say it does not apply
(None, or a None caption) is left out.
"""
from __future__ import annotations

import os
import tempfile
from typing import Any

import numpy as np

import cre_nlp.report.figures as figs
from cre_nlp.errors import InputError
from cre_nlp.io.outputs import atomic_write_json, atomic_write_text
from cre_nlp.report.figures import _plt, oblique_view
from cre_nlp.report.html import page
from cre_nlp.report.markdown import diagnosis_markdown, markdown
from cre_nlp.report.shapes import mode_shape_dict

#: (section, figure name, function in ``figures``, its positional arguments before the path,
#: its keyword arguments, the caption when the function gives none).  Arguments name the
#: context of ``_context``: "d" the report dictionary, "view" the structure's drawing
#: (frame, or oblique view of a 3-D frame; the figure is left out without one), "view_or_none"
#: the same or None, "stage" the stage index (one figure per stage, named with {n}),
#: "sensors" the test's sensors.
FIGURES = (
    ("structure", "structure", "plot_structure", ("d", "view"), {"sensors": "sensors"},
     ("Elements coloured by their share of (eps^q)^2 in stage 1: the brightest (yellow) are where the "
      "model is most wrong; corrected elements and accepted hypotheses are thick and labelled; supports "
      "and sensors marked.")),
    ("error_map_stage{n}", "error_map_stage{n}", "plot_error_map", ("d", "stage"), {},
     "eps^q(s) per zone: a few tall bars point at the error; the zones selected in the stage are in red."),
    ("frequencies", "frequencies", "plot_frequencies", ("d",), {},
     ("Measured, initial and updated frequencies and their errors: the updated ones should fall within "
      "the measurement's +-1 and +-2 std bands.")),
    ("residuals", "residuals", "plot_residuals", ("d",), {},
     "Per-mode residuals in std before and after: after the update they should be of order 1."),
    ("noise_test", "noise_test", "plot_noise_test", ("d",), {},
     "The noise test: the statistic's draws on noise alone against the data's; p is the share above it."),
    ("mode_shapes", "mode_shapes", "plot_mode_shapes", ("d", "view_or_none"), {},
     "Mode shapes measured, initial and updated: the updated should follow the measured."),
    ("mac", "mac", "plot_mac", ("d",), {},
     ("Test modes (rows) against FE modes (columns), paired cells outlined: after the update the "
      "diagonal should be dark and the rest pale.")),
)


def report_dict(result: Any) -> dict:
    """``result.to_dict()`` plus the full MAC matrices (test x FE modes) and the mode shapes
    (``shapes.mode_shape_dict``: at the sensors, and a frame's nodal translations)."""
    d = result.to_dict()
    d["mac_matrix"] = {"initial": np.asarray(result.initial_pairing.mac_matrix, float).tolist(),
                       "updated": np.asarray(result.updated_pairing.mac_matrix, float).tolist()}
    d["mode_shapes"] = mode_shape_dict(result)
    return d


def _context(result: Any, d: dict, diagnosis: Any = None) -> tuple[dict, str | None]:
    """The figures' arguments (see ``FIGURES``) and the note replacing a missing structure drawing.
    A diagnosis draws the user's frame (its supports as given), not the extended one, whose
    supports are released onto stiff springs."""
    frame = getattr(result.model, "frame", None)
    if diagnosis is not None and frame is not None and diagnosis.model.is_frame:
        frame = diagnosis.model
    view, note = None, None
    if frame is not None and d["stages"]:
        view = oblique_view(frame) if getattr(frame, "dim", 2) == 3 else frame
    else:
        note = ("No structure drawing: the model is not a Frame2D (matrices from another FE code), "
                "so there is no geometry to draw." if frame is None else "No structure drawing: no stage ran.")
    return {"d": d, "view": view, "view_or_none": view, "sensors": list(result.test.sensors)}, note


def _calls(ctx: dict) -> list[tuple]:
    """(section, name, function, args, kwargs, caption) of every figure ``figures`` offers."""
    out = []
    for section, name, fn_name, args, kwargs, caption in FIGURES:
        fn = getattr(figs, fn_name)
        if "view" in args and ctx["view"] is None:
            continue
        kw = {k: ctx[v] for k, v in kwargs.items()}
        if "stage" in args:
            for k in range(len(ctx["d"]["stages"])):
                a = tuple(k if x == "stage" else ctx[x] for x in args)
                out.append((section.format(n=k + 1), name.format(n=k + 1), fn, a, kw, caption))
        else:
            out.append((section, name, fn, tuple(ctx[x] for x in args), kw, caption))
    return out


def draw_figures(ctx: dict, directory: str) -> tuple[dict, dict, dict]:
    """Every figure of ``FIGURES`` as a PNG in ``directory`` (for ``report.md``) and as SVG (for
    ``report.html``).  Returns ({name: PNG file name}, {name: plotted data}, {section: [(name,
    svg, caption)]})."""
    files, data, svgs = {}, {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for section, name, fn, args, kw, caption in _calls(ctx):
            png = os.path.join(directory, f"{name}.png")
            got = fn(*args, png, **kw)
            if got is None or (isinstance(got, dict) and "caption" in got and got["caption"] is None):
                if os.path.exists(png):
                    os.remove(png)
                continue
            files[name], data[name] = f"{name}.png", got
            svg_path = os.path.join(tmp, f"{name}.svg")
            fn(*args, svg_path, **kw)
            if not os.path.exists(svg_path):  # a function that drew nothing: the page goes without it
                continue
            with open(svg_path, encoding="utf-8") as fh:
                svg = fh.read()
            cap = got.get("caption") if isinstance(got, dict) else None
            svgs.setdefault(section, []).append((name, svg, cap or caption))
    return files, data, svgs


def write_report(result: Any, directory: str | os.PathLike) -> dict:
    """Write ``report.html``, ``report.md``, ``report.json`` and the PNG figures into ``directory``.

    ``result``: an UpdateResult, or a Diagnosis (then the report opens with
    the diagnosis and report.json is ``diagnosis.to_dict()`` plus the MAC
    matrices).  Each file is replaced whole or not at all (``outputs.atomic_write``).
    Returns {"html": path, "markdown": path, "json": path, "figures": {name: path},
    "data": {name: plotted data}}.
    """
    diagnosis = None
    if hasattr(result, "verdict") and hasattr(result, "result"):
        diagnosis, result = result, result.result
    _plt()  # fail early, before writing anything, if matplotlib is missing
    directory = os.fspath(directory)
    try:
        os.makedirs(directory, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{directory}: cannot create the report directory: {exc.strerror}") from None
    d = report_dict(result)
    if diagnosis is not None:
        d.update({k: v for k, v in diagnosis.to_dict().items() if k not in d or k in (
            "findings", "noise_floor", "seconds")})
    json_path = os.path.join(directory, "report.json")
    atomic_write_json(json_path, d, "the JSON report")
    ctx, note = _context(result, d, diagnosis)
    files, data, svgs = draw_figures(ctx, directory)

    md_path = os.path.join(directory, "report.md")
    text = markdown(d, files, note)
    if diagnosis is not None:
        head, rest = text.split("\n", 1)
        text = head + "\n\n" + diagnosis_markdown(d) + rest
    atomic_write_text(md_path, text, "the report")
    html_path = os.path.join(directory, "report.html")
    atomic_write_text(html_path, page(d, svgs, note), "the HTML report")
    return {"html": html_path, "markdown": md_path, "json": json_path,
            "figures": {k: os.path.join(directory, v) for k, v in files.items()}, "data": data}
