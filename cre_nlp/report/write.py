"""The report folder of an update or a diagnosis: ``write_report(result, directory)`` writes
``report.json`` (the result's ``to_dict()``, plus the MAC matrices), the figures
(``cre_nlp.report.figures``) and ``report.md`` (``cre_nlp.report.markdown``), all from one
dictionary, so that every number in them is the same.
"""
from __future__ import annotations

import os
from typing import Any

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.io.outputs import atomic_write_json, atomic_write_text
from cre_nlp.report.figures import _plt, oblique_view, plot_error_map, plot_frequencies, plot_mac, plot_structure
from cre_nlp.report.markdown import diagnosis_markdown, markdown
from cre_nlp.report.shapes import mode_shape_dict


def report_dict(result: Any) -> dict:
    """``result.to_dict()`` plus the full MAC matrices (test x FE modes) and the mode shapes
    (``shapes.mode_shape_dict``: at the sensors, and a frame's nodal translations)."""
    d = result.to_dict()
    d["mac_matrix"] = {"initial": np.asarray(result.initial_pairing.mac_matrix, float).tolist(),
                       "updated": np.asarray(result.updated_pairing.mac_matrix, float).tolist()}
    d["mode_shapes"] = mode_shape_dict(result)
    return d


def write_report(result: Any, directory: str | os.PathLike) -> dict:
    """Write ``report.md``, ``report.json`` and the PNG figures into ``directory``.

    ``result``: an UpdateResult, or a Diagnosis (then the report opens with
    the diagnosis and report.json is ``diagnosis.to_dict()`` plus the MAC
    matrices).  Each file is replaced whole or not at all (``outputs.atomic_write``).
    Returns {"markdown": path, "json": path, "figures": {name: path}, "data":
    {name: plotted data}}.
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

    files, data = {}, {}

    def fig(name, fn, *args, **kw):
        fname = f"{name}.png"
        data[name] = fn(*args, os.path.join(directory, fname), **kw)
        files[name] = fname

    for k in range(len(d["stages"])):
        fig(f"error_map_stage{k + 1}", plot_error_map, d, k)
    frame = getattr(result.model, "frame", None)
    note = None
    if frame is not None and d["stages"]:
        view = oblique_view(frame) if getattr(frame, "dim", 2) == 3 else frame
        fig("structure", plot_structure, d, view, sensors=list(result.test.sensors))
    else:
        note = ("No structure drawing: the model is not a Frame2D (matrices from another FE code), "
                "so there is no geometry to draw." if frame is None else "No structure drawing: no stage ran.")
    fig("frequencies", plot_frequencies, d)
    fig("mac", plot_mac, d)

    md_path = os.path.join(directory, "report.md")
    text = markdown(d, files, note)
    if diagnosis is not None:
        head, rest = text.split("\n", 1)
        text = head + "\n\n" + diagnosis_markdown(d) + rest
    atomic_write_text(md_path, text, "the report")
    return {"markdown": md_path, "json": json_path,
            "figures": {k: os.path.join(directory, v) for k, v in files.items()}, "data": data}
