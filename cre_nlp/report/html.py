"""The report as one self-contained page (``report.html``) from the report dictionary
(``write.report_dict``): figures inline as SVG, the style inline, no script, readable on a
phone and printable.

Every number taken from the dictionary is written by ``number``: the element carries
``data-json`` (its path in ``report.json``, parts joined by dots, e.g. ``hypotheses.0.std``),
``data-fmt`` (its format) and, when shown in per cent, ``data-scale``; ``fmt`` is the page's
one number formatter, so a test reads the page back and compares each number with the JSON.

``page(d, figures, note)`` is the page of an update or a diagnosis; ``figures`` maps a section
name to a list of ``(name, svg, caption)`` (``write.FIGURES`` says which section each figure
belongs to).  ``identification_page`` is the page of an identification.
"""
from __future__ import annotations

import html
import math
import platform
import re
from importlib import metadata
from typing import Any

from cre_nlp.report.markdown import param_label, ranked_zones, shown_std

#: the project's colours (``figures``: measured, initial, updated; selected zone)
INK, INITIAL, UPDATED, SELECTED = "#333333", "#dd8452", "#4c72b0", "#d62728"
TOP = 5  # zones listed under each error map
VERSIONED = ("cre_nlp", "numpy", "scipy", "casadi", "matplotlib")

CSS = f"""
:root {{ color-scheme: light; }}
body {{ font: 16px/1.5 "DejaVu Sans", Verdana, sans-serif; color: {INK};
  margin: 0 auto; padding: 1rem; max-width: 62rem; background: #fff; }}
h1 {{ font-size: 1.5rem; margin: .5rem 0; }}
h2 {{ font-size: 1.2rem; margin: 2rem 0 .5rem; border-bottom: 2px solid {UPDATED}; padding-bottom: .2rem; }}
h3 {{ font-size: 1rem; margin: 1.2rem 0 .3rem; }}
p.verdict {{ font-size: 1.1rem; border-left: 4px solid {UPDATED}; padding: .4rem .8rem; background: #f4f6fa; }}
p.verdict strong {{ color: {SELECTED}; }}
figure {{ margin: 1rem 0; }}
figure svg {{ width: 100%; height: auto; display: block; }}
figcaption {{ font-size: .9rem; color: #555; margin-top: .3rem; }}
.scroll {{ overflow-x: auto; }}
table {{ border-collapse: collapse; font-size: .9rem; margin: .5rem 0; }}
th, td {{ padding: .25rem .6rem; border-bottom: 1px solid #ddd; text-align: right; vertical-align: top; }}
th {{ background: #f4f6fa; }}
td {{ white-space: nowrap; }}
td.text, th.text {{ text-align: left; white-space: normal; min-width: 10rem; }}
tr.accepted td {{ font-weight: 600; }}
.note {{ color: #555; font-style: italic; }}
@media (max-width: 40rem) {{ body {{ font-size: 15px; padding: .5rem; }} th, td {{ padding: .2rem .3rem; }} }}
@media print {{ body {{ max-width: none; padding: 0; font-size: 11pt; }} h2 {{ break-after: avoid; }}
  figure, table {{ break-inside: avoid; }} .scroll {{ overflow: visible; }} a {{ color: inherit; }} }}
"""


# --------------------------------------------------------------------------
# numbers: the one formatter, the path lookup, the tagged element
# --------------------------------------------------------------------------
def fmt(value: Any, spec: str = ".4g", scale: float = 1.0) -> str:
    """The page's one number formatter: ``format(value * scale, spec)``, "n/a" for None or non-finite."""
    if value is None or isinstance(value, bool):
        return "n/a" if value is None else str(value)
    v = float(value)
    if not math.isfinite(v):
        return "n/a"
    return format(round(v * scale), spec) if spec.endswith("d") else format(v * scale, spec)


def lookup(d: Any, path: str) -> Any:
    """The value at a dotted ``path`` of the JSON dictionary ``d`` (list indices as numbers;
    a key that itself holds a dot is matched whole)."""
    parts = path.split(".")
    node, k = d, 0
    while k < len(parts):
        if isinstance(node, list):
            node, k = node[int(parts[k])], k + 1
            continue
        for j in range(len(parts), k, -1):  # the longest key first
            key = ".".join(parts[k:j])
            if key in node:
                node, k = node[key], j
                break
        else:
            raise KeyError(f"{path}: no {parts[k]!r} in the report")
    return node


def number(d: dict, path: str, spec: str = ".4g", scale: float = 1.0, tag: str = "td", unit: str = "") -> str:
    """The element showing the number at ``path`` of ``d``, tagged with its path and format."""
    sc = "" if scale == 1.0 else f' data-scale="{scale:g}"'
    text = fmt(lookup(d, path), spec, scale)
    el = f'data-json="{html.escape(path)}" data-fmt="{spec}"{sc}'
    if not unit or text == "n/a":
        return f"<{tag} {el}>{text}</{tag}>"
    inner = f"<span {el}>{text}</span>{_e(unit)}"
    return inner if tag == "span" else f"<{tag}>{inner}</{tag}>"


def _e(s: Any) -> str:
    return html.escape(str(s))


def table(head: list[str], rows: list[list[str]], accepted: list[bool] | None = None) -> str:
    """An HTML table: ``head`` the column titles (a leading "text:" makes a left-aligned column),
    ``rows`` the cells already written (``number`` or ``text_cell``)."""
    th = "".join(f'<th class="text">{_e(h[5:])}</th>' if h.startswith("text:") else f"<th>{_e(h)}</th>"
                 for h in head)
    body = []
    for i, r in enumerate(rows):
        cls = ' class="accepted"' if accepted and accepted[i] else ""
        body.append(f"<tr{cls}>{''.join(r)}</tr>")
    return f'<div class="scroll"><table><thead><tr>{th}</tr></thead><tbody>{"".join(body)}</tbody></table></div>'


def text_cell(s: Any) -> str:
    """A left-aligned table cell of text (escaped)."""
    return f'<td class="text">{_e(s)}</td>'


def svg_inline(svg: str) -> str:
    """An SVG file's text without its XML prolog, to be placed in the page."""
    svg = re.sub(r"<\?xml[^>]*\?>", "", svg)
    svg = re.sub(r"<!DOCTYPE[^>]*>", "", svg, flags=re.DOTALL)
    return re.sub(r"<metadata>.*?</metadata>", "", svg, flags=re.DOTALL).strip()


def figure_html(name: str, svg: str, caption: str | None) -> str:
    """One figure: the inline SVG and its caption."""
    cap = f"<figcaption>{_e(caption)}</figcaption>" if caption else ""
    return f'<figure id="fig-{_e(name)}" data-figure="{_e(name)}">{svg_inline(svg)}{cap}</figure>'


def document(title: str, body: list[str], n_figures: int) -> str:
    """The whole page: head with the inline style, then ``body``."""
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{_e(title)}</title><style>{CSS}</style></head>"
            f'<body data-figures="{n_figures}"><main>{"".join(body)}</main></body></html>\n')


def versions() -> list[tuple[str, str]]:
    """(package, version) of python and the packages the report depends on."""
    out = [("python", platform.python_version())]
    for name in VERSIONED:
        try:
            out.append((name, metadata.version(name)))
        except metadata.PackageNotFoundError:
            mod = __import__(name) if name == "cre_nlp" else None
            out.append((name, getattr(mod, "__version__", "not installed")))
    return out


# --------------------------------------------------------------------------
# the sections of an update or a diagnosis
# --------------------------------------------------------------------------
def verdict_section(d: dict) -> str:
    """The verdict in one sentence (the diagnosis' words, or the update's findings and errors)."""
    if "verdict" in d:
        head, sep, rest = d["verdict_text"].partition(": ")
        if not sep:
            head, rest = d["verdict"].capitalize(), d["verdict_text"]
        return f'<p class="verdict" data-verdict="{_e(d["verdict"])}"><strong>{_e(head)}:</strong> {_e(rest)}</p>'
    fi = "; ".join(f["text"] for f in d.get("findings", [])) or "no parameter changed by more than 1%"
    return (f'<p class="verdict"><strong>Findings:</strong> {_e(fi)}; global error eps<sup>q</sup> '
            f'{number(d, "global_error_initial", tag="span")} &rarr; {number(d, "global_error_final", tag="span")} '
            f'in {len(d["stages"])} stage(s); stopped: {_e(d["stop_reason"])}.</p>')


def _cell(d: dict, item: dict, at: str, key: str, spec: str = ".4g", scale: float = 1.0, unit: str = "") -> str:
    return number(d, at + key, spec, scale, unit=unit) if key in item else "<td>-</td>"


def hypotheses_table(d: dict) -> str:
    """The hypotheses of a diagnosis (value, std, CRE removed, p), or the update's findings."""
    key = "hypotheses" if "hypotheses" in d else "findings"
    items = d.get(key, [])
    if not items:
        return '<p class="note">No finding: no parameter changed by more than 1%.</p>'
    rows = []
    for i, h in enumerate(items):
        unit = "" if h.get("unit", "x") == "x" else f" {h['unit']}"
        at = f"{key}.{i}."
        rows.append([text_cell(h["text"].split("; not accepted")[0]),
                     _cell(d, h, at, "value" if "value" in h else "factor", unit=unit),
                     _cell(d, h, at, shown_std(h), ".2g", unit=unit),
                     _cell(d, h, at, "error_removed", ".3g", 100.0, " %"),
                     _cell(d, h, at, "p_value", ".2g"), text_cell("yes" if h.get("accepted", True) else "no")])
    head = ["text:hypothesis" if key == "hypotheses" else "text:finding", "value", "std", "CRE removed", "p",
            "text:accepted"]
    return table(head, rows, [bool(h.get("accepted", True)) for h in items])


def stage_table(d: dict, k: int) -> str:
    """The ``TOP`` zones of stage ``k`` by decreasing eps^q(s)."""
    st = d["stages"][k]
    rows = [[text_cell(z), number(d, f"stages.{k}.element_errors.{z}")]
            for z in ranked_zones(st)[:TOP]]
    sel = ", ".join(param_label(s) for s in st["selected"]) or "none (the update stopped here)"
    return (f'<p>Stage {k + 1}: r = {number(d, f"stages.{k}.r", "g", tag="span")}, eps<sup>q</sup> = '
            f'{number(d, f"stages.{k}.global_error", tag="span")}; selected: {_e(sel)}.</p>'
            + table(["text:zone", "eps^q(s)"], rows))


def frequency_table(d: dict) -> str:
    """Measured, initial and updated frequencies, their errors and the MAC per test mode."""
    rows = []
    for i in range(len(d["frequencies"]["measured"])):
        rows.append([f"<td>{i + 1}</td>", number(d, f"frequencies.measured.{i}", ".4f"),
                     number(d, f"frequencies.initial.{i}", ".4f"),
                     number(d, f"frequency_errors_pct.initial.{i}", ".3g"),
                     number(d, f"frequencies.updated.{i}", ".4f"),
                     number(d, f"frequency_errors_pct.updated.{i}", ".3g"),
                     number(d, f"mac.initial.{i}", ".4f"), number(d, f"mac.updated.{i}", ".4f")])
    return table(["mode", "measured (Hz)", "initial (Hz)", "error (%)", "updated (Hz)", "error (%)",
                  "MAC initial", "MAC updated"], rows)


def residual_table(d: dict) -> str:
    """Per-mode residuals in std at the stop: frequency z, shape chi2 with its dof, p."""
    mc = d.get("mode_consistency") or []
    rows = [[number(d, f"mode_consistency.{i}.mode", "d"), number(d, f"mode_consistency.{i}.freq_z", ".2f"),
             number(d, f"mode_consistency.{i}.shape_chi2", ".3g"), number(d, f"mode_consistency.{i}.dof", "d"),
             number(d, f"mode_consistency.{i}.p_value", ".2g")] for i in range(len(mc))]
    return table(["mode", "frequency z", "shape chi2", "dof", "p"], rows) if rows else ""


def noise_paragraph(d: dict) -> str:
    """The noise test in words: the level, the model's p, the noise floor and the stop."""
    out = []
    if d.get("level") is not None:
        out.append(f'Level of the noise test: {number(d, "level", "g", tag="span")}')
    if d.get("model_p_value") is not None:
        out.append(f'p of the updated model against noise alone: {number(d, "model_p_value", ".2g", tag="span")}')
    if d.get("noise_floor") is not None:
        out.append(f'noise floor eps<sup>q</sup> = {number(d, "noise_floor", tag="span")}')
    if d.get("noise_scale") is not None:
        out.append(f'noise scale (residuals / stated std) {number(d, "noise_scale", ".3g", tag="span")}')
    out.append(f"stopped: {_e(d['stop_reason'])}")
    return "<p>" + "; ".join(out) + ".</p>"


def held_out_table(d: dict) -> str:
    """The held-out modes of a diagnosis: frequency error and MAC before and after."""
    per = d.get("gain", {}).get("held_out", {}).get("per_mode", [])
    if not per:
        return '<p class="note">No held-out mode.</p>'
    base = "gain.held_out.per_mode"
    rows = [[number(d, f"{base}.{i}.mode", "d"), number(d, f"{base}.{i}.frequency_error_pct.0", ".3g"),
             number(d, f"{base}.{i}.frequency_error_pct.1", ".3g"), number(d, f"{base}.{i}.mac.0", ".4f"),
             number(d, f"{base}.{i}.mac.1", ".4f")] for i in range(len(per))]
    return ("<p>Each held-out mode is predicted by the accepted hypotheses refitted without it.</p>"
            + table(["mode", "frequency error before (%)", "after (%)", "MAC before", "MAC after"], rows))


def settings_section(d: dict) -> str:
    """The command's settings from ``d`` and the versions of the software."""
    rows = []
    for key, spec in (("model", None), ("test", None), ("n_dofs", "d"), ("formulation", None),
                      ("selection", None), ("level", "g"), ("noise_scale_used", "g"), ("seconds", ".3g")):
        if d.get(key) is not None:
            rows.append([text_cell(key), number(d, key, spec) if spec else text_cell(d[key])])
    for key in ("frequency", "shape"):
        if isinstance(d.get("noise"), dict) and d["noise"].get(key) is not None:
            rows.append([text_cell(f"stated noise, {key}"), number(d, f"noise.{key}", "g")])
    rows += [[text_cell(name), text_cell(v)] for name, v in versions()]
    return table(["text:setting", "text:value"], rows)


def _figures(figures: dict, section: str) -> str:
    return "".join(figure_html(n, s, c) for n, s, c in figures.get(section, ()))


def page(d: dict, figures: dict, structure_note: str | None = None) -> str:
    """The page of an update or a diagnosis (sections in the order of ``write.FIGURES``)."""
    f = (lambda s: _figures(figures, s))
    stages = "".join(f"<h3>Stage {k + 1}</h3>{_figures(figures, f'error_map_stage{k + 1}')}{stage_table(d, k)}"
                     for k in range(len(d["stages"])))
    body = [f"<h1>CRE model updating report: {_e(d['model'])}</h1>",
            (f"<p>Model <em>{_e(d['model'])}</em> ({number(d, 'n_dofs', 'd', tag='span')} DOFs) against "
             f"<em>{_e(d['test'])}</em>, by the error in constitutive relation (Ladeveze, Nedjar &amp; "
             "Reynier 1994).</p>"),
            "<h2>Verdict</h2>", verdict_section(d),
            "<h2>Findings on the structure</h2>",
            f("structure") or f'<p class="note">{_e(structure_note or "No structure drawing.")}</p>',
            hypotheses_table(d),
            "<h2>Error map per stage</h2>", stages,
            "<h2>Frequencies</h2>", f("frequencies"), frequency_table(d),
            "<h2>Per-mode residuals</h2>", f("residuals"), residual_table(d),
            "<h2>Noise test</h2>", f("noise_test"), noise_paragraph(d)]
    if figures.get("mode_shapes"):
        body += ["<h2>Mode shapes</h2>", f("mode_shapes")]
    body += ["<h2>MAC</h2>", f("mac"), "<h2>Held-out modes</h2>", held_out_table(d),
             "<h2>Settings and versions</h2>", settings_section(d),
             '<p class="note">Every number on this page is in report.json, at the path its element names.</p>']
    n = sum(len(v) for v in figures.values())
    return document(f"CRE report: {d['model']}", body, n)


# --------------------------------------------------------------------------
# identification
# --------------------------------------------------------------------------
def identification_page(data: dict, how: str, figures: list[tuple[str, str, str]]) -> str:
    """The page of an identification: how it ran, the modes' table (from ``data``, the
    identification JSON), the stabilization diagram and the auto-MAC."""
    rows = [[f"<td>{i + 1}</td>", number(data, f"frequency.{i}", ".5g"), number(data, f"frequency_std.{i}", ".3g"),
             number(data, f"damping.{i}", ".3f", 100.0), number(data, f"damping_std.{i}", ".3f", 100.0),
             number(data, f"mpc.{i}", ".4f")] for i in range(len(data["frequency"]))]
    std = data.get("std", {})
    how_std = "".join(f"<li>{_e(k)}: {_e(std[k])}</li>" for k in ("frequency", "shape", "damping") if k in std)
    body = [f"<h1>Identification: {_e(data['source'])}</h1>", f"<p>{_e(how)}</p>", "<h2>Modes</h2>",
            table(["mode", "frequency (Hz)", "std (Hz)", "damping (%)", "std (%)", "MPC"], rows),
            ("<p>Shapes are real (the closest real vector to each complex shape), scaled to a largest component "
             "of +1; their stds per component are in identification.json.</p>"),
            f"<p>How each std was obtained:</p><ul>{how_std}</ul>"]
    for name, svg, caption in figures:
        title = {"stabilization": "Stabilization diagram", "auto_mac": "Auto-MAC"}.get(name, name)
        body += [f"<h2>{_e(title)}</h2>", figure_html(name, svg, caption)]
    body += ["<h2>Versions</h2>", table(["text:package", "text:version"],
                                        [[text_cell(n), text_cell(v)] for n, v in versions()])]
    return document(f"Identification: {data['source']}", body, len(figures))
