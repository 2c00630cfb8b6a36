"""What every figure of the report shares: matplotlib loaded on demand (the ``report`` extra),
one font, the project's colours, and the atomic write of a figure in the format of its path's
extension (``.png``, ``.svg``, ...)."""
from __future__ import annotations

import os
from typing import Any

from cre_nlp.errors import require
from cre_nlp.io.outputs import atomic_write

DPI = 120
FONT = "DejaVu Sans"  # the one font of every figure (matplotlib's own, so always there)
C_ZONE = "#4c72b0"  # ordinary zone
C_SELECTED = "#d62728"  # zone of a parameter selected in the stage; a finding
C_MEASURED, C_INITIAL, C_UPDATED = "#333333", "#dd8452", "#4c72b0"
C_BAND = "#bbbbbb"  # the +-1 and +-2 std bands of the noise


def _plt() -> Any:
    """matplotlib.pyplot on the Agg back end with the report's font, or an ``InputError``
    naming the ``report`` extra."""
    matplotlib = require("matplotlib", "report", "--report")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["font.family"] = FONT
    plt.rcParams["mathtext.fontset"] = "dejavusans"
    plt.rcParams["svg.fonttype"] = "none"  # text stays text in the page (its font: FONT), a fraction of the size
    return plt


def _save(plt: Any, fig: Any, path: str | os.PathLike, crop: bool = False) -> None:
    """Write the figure to ``path`` (its extension the format) whole or not at all
    (``outputs.atomic_write``)."""
    fig.tight_layout()
    fmt = os.path.splitext(os.fspath(path))[1][1:] or "png"
    kw = {"bbox_inches": "tight", "pad_inches": 0.1} if crop else {}
    try:
        atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=DPI, **kw), "the figure")
    finally:
        plt.close(fig)
