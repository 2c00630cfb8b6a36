"""The text of the Markdown report (``report.md``) from the report dictionary
(``write.report_dict``): the verdict, the frequency table, each stage's error
map ranked, the diagnosis; and the small readings of that dictionary the
figures share (``stage_shares``, ``ranked_zones``)."""
from __future__ import annotations

from cre_nlp.hypotheses.kinds import ELEMENT, SUBSTRUCTURE, kind

TOP = 10  # rows of the ranked error table


def param_label(item: dict) -> str:
    """'element 8: I', 'substructure K3', 'point mass at node 11', ... from a describe() dict."""
    return kind(item.get("kind", ELEMENT.name if "element" in item else SUBSTRUCTURE.name)).label(item)


def stage_shares(stage: dict) -> dict:
    """{zone: eps^q(s)^2 / (eps^q)^2} of one stage dict (sums to 1)."""
    eps2 = max(float(stage["global_error"]) ** 2, 1e-300)
    return {z: float(e) ** 2 / eps2 for z, e in stage["element_errors"].items()}


def ranked_zones(stage: dict) -> list:
    """Zones sorted by decreasing eps^q(s) (stable: the map's own ranking)."""
    items = list(stage["element_errors"].items())
    order = sorted(range(len(items)), key=lambda k: -items[k][1])
    return [items[k][0] for k in order]


def shown_std(h: dict) -> str:
    """The key of the std a hypothesis dict shows: ``std_fisher`` (the Laplace std the
    finding's sentence gives) when it has one, else ``std`` (noise resampling)."""
    return "std_fisher" if h.get("std_fisher") is not None else "std"


def _esc(s):
    return str(s).replace("|", "\\|")


def _g(v, fmt=".4g"):
    return "n/a" if v is None else format(float(v), fmt)


def frequency_table(d: dict) -> list[str]:
    """The Markdown table of the frequencies, their errors and the MACs per test mode."""
    fr, er, mac = d["frequencies"], d["frequency_errors_pct"], d["mac"]
    lines = [("| mode | measured (Hz) | initial (Hz) | initial error (%) | updated (Hz) | updated error (%) "
              "| MAC initial | MAC updated |"),
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for i in range(len(fr["measured"])):
        lines.append(f"| {i + 1} | {fr['measured'][i]:.4f} | {fr['initial'][i]:.4f} | {er['initial'][i]:.3g} "
                     f"| {fr['updated'][i]:.4f} | {er['updated'][i]:.3g} | {mac['initial'][i]:.4f} "
                     f"| {mac['updated'][i]:.4f} |")
    return lines


def error_table(stage: dict, top: int = TOP) -> list[str]:
    """The Markdown table of a stage's ``top`` zones by decreasing eps^q(s)."""
    shares = stage_shares(stage)
    lines = ["| rank | zone | eps^q(s) | share of (eps^q)^2 (%) | eta^q(s) |", "|---:|---|---:|---:|---:|"]
    for k, z in enumerate(ranked_zones(stage)[:top], 1):
        eta = stage.get("element_eta", {}).get(z)
        lines.append(f"| {k} | {_esc(z)} | {stage['element_errors'][z]:.4g} | {100 * shares[z]:.1f} | {_g(eta, '.3g')} |")
    return lines


def verdict(d: dict) -> str:
    """The verdict paragraph: findings, errors before and after, why the update stopped."""
    out = []
    fi = d.get("findings", [])
    if fi:
        out.append("Findings: " + "; ".join(f["text"] for f in fi) + ".")
    else:
        out.append("Findings: none (no parameter changed by more than 1%).")
    e0, e1 = d["global_error_initial"], d["global_error_final"]
    red = f" ({100 * (1 - e1 / e0):.2f}% lower)" if e0 else ""
    out.append(f"Global error eps^q: {e0:.4g} -> {e1:.4g}{red}, in {len(d['stages'])} stage(s).")
    ei, eu = d["frequency_errors_pct"]["initial"], d["frequency_errors_pct"]["updated"]
    if ei:
        out.append(f"Largest frequency error: {max(map(abs, ei)):.3g}% -> {max(map(abs, eu)):.3g}%.")
    out.append(f"Stopped: {d['stop_reason']}.")
    if d.get("noise_floor") is not None:
        out.append(f"Noise floor of the stated measurement noise: eps^q = {d['noise_floor']:.4g}"
                   + ("" if d.get("noise_floor_removal") is None else
                      f"; the best single parameter removes up to {100 * d['noise_floor_removal']:.1f}% "
                      f"from noise alone") + ".")
    for m in d.get("pairing", {}).get("messages", []):
        out.append(f"Pairing (initial model): {m}.")
    return " ".join(_esc(s) for s in out)


def markdown(d: dict, figures: dict, structure_note: str | None = None) -> str:
    """The report text; ``figures`` maps figure names to PNG file names (relative)."""
    L = [f"# CRE model updating report: {_esc(d['model'])}", "",
         (f"Model *{_esc(d['model'])}* ({d['n_dofs']} DOFs) updated against *{_esc(d['test'])}* by the error in "
          f"constitutive relation (Ladeveze, Nedjar & Reynier 1994); total time {d['seconds']:.2f} s."), "",
         "## Verdict", "", verdict(d), "",
         "## Frequencies", "", *frequency_table(d), "",
         ("Errors are (FE - test)/test; test modes 1, 2, ... are paired with FE modes "
          f"{d['pairing']['initial_fe_modes']} (initial) and {d['pairing']['updated_fe_modes']} (updated)."), "",
         "## Structure", ""]
    if "structure" in figures:
        L += [f"![structure]({figures['structure']})", "",
              ("Elements coloured by their share of (eps^q)^2 in stage 1; corrected elements (final factors, "
               "findings above) thick and labelled; supports and sensors marked."), ""]
    else:
        L += [f"*{structure_note or 'No structure drawing.'}*", ""]
    for k, st in enumerate(d["stages"]):
        n = k + 1
        L += [f"## Stage {n}: r = {st['r']:g}, eps^q = {st['global_error']:.4g}", ""]
        name = f"error_map_stage{n}"
        if name in figures:
            L += [f"![error map, stage {n}]({figures[name]})", ""]
        L += [f"Error map (top {min(TOP, len(st['element_errors']))} of {len(st['element_errors'])} zones):", "",
              *error_table(st), ""]
        if st.get("mode_errors"):
            L += ["Per-mode errors eps_i: " + ", ".join(f"{e:.3g}" for e in st["mode_errors"]) + ".", ""]
        if st["selected"]:
            L += ["Selected parameters:", ""]
            L += [f"- **{_esc(param_label(s))}**: {_esc(s['reason'])}" for s in st["selected"]]
            L.append("")
        else:
            L += ["No parameter selected in this stage: the update stopped here.", ""]
        sv = st.get("solver")
        if sv is not None:
            L += [(f"Joint NLP (IPOPT): {sv['status']}, {sv['iterations']} iterations, {sv['seconds']:.4g} s "
                   f"(build {sv['build_seconds']:.4g} s), objective {_g(sv['objective'], '.3g')}; equilibrium "
                   f"residual {_g(sv.get('equilibrium_residual'), '.2g')}, orthogonality residual "
                   f"{_g(sv.get('orthogonality_residual'), '.2g')}."), ""]
        if st["corrections"] and sv is not None:
            L += ["Values after the stage: " + "; ".join(
                f"{_esc(param_label(c))} " + (f"x{c['factor']:.4f}" if kind(c.get("kind", ELEMENT.name)).is_factor
                                              else f"{c['value']:.4g}") for c in st["corrections"]) + ".", ""]
    L += ["## MAC", ""]
    if "mac" in figures:
        L += [f"![MAC matrices]({figures['mac']})", "",
              "Test modes (rows) against FE modes (columns); the paired cells are outlined.", ""]
    L += ["## Frequency comparison", ""]
    if "frequencies" in figures:
        L += [f"![frequencies]({figures['frequencies']})", ""]
    for name, title in (("residuals", "Per-mode residuals"), ("noise_test", "Noise test"),
                        ("mode_shapes", "Mode shapes")):
        if name in figures:
            L += [f"## {title}", "", f"![{name.replace('_', ' ')}]({figures[name]})", ""]
    L += ["The numbers are in `report.json` (`result.to_dict()` plus `mac_matrix`).", ""]
    return "\n".join(L)


def diagnosis_markdown(d: dict) -> str:
    """The diagnosis section: verdict, hypotheses table, gain table (from the report dict)."""
    g = d["gain"]
    L = ["## Diagnosis", "", f"**Verdict: {_esc(d['verdict'])}.** {_esc(d['verdict_text'])}", ""]
    nf = d.get("noise_floor")
    noise = d.get("noise", {})
    if nf is not None:
        L += [(f"Noise floor: eps^q = {nf:.4g} (median; {d.get('noise_floor_max', nf):.4g} at its 99 % level) from "
               f"{noise.get('source', 'stated')} noise of {100 * noise.get('frequency', 0):.2g}% on frequencies and "
               f"{100 * noise.get('shape', 0):.2g}% on shapes."), ""]
    L += ["| hypothesis | value | std | CRE removed | p | accepted |", "|---|---|---|---|---|---|"]
    for h in d["hypotheses"]:
        unit = f" {h['unit']}" if h["unit"] != "x" else ""
        removed = None if h["error_removed"] is None else 100 * h["error_removed"]
        L.append(f"| {_esc(h['text'].split('; not accepted')[0])} | {_g(h['value'])}{unit} "
                 f"| {_g(h[shown_std(h)], '.2g')}{unit if h[shown_std(h)] is not None else ''} "
                 f"| {_g(removed, '.3g')}% | {_g(h.get('p_value'), '.2g')} | {'yes' if h['accepted'] else 'no'} |")
    L += ["", "| gain | before | after |", "|---|---|---|",
          f"| global error eps^q | {_g(g['global_error'][0])} | {_g(g['global_error'][1])} |",
          f"| largest frequency error % | {_g(g['max_abs_frequency_error_pct'][0])} | {_g(g['max_abs_frequency_error_pct'][1])} |",
          f"| lowest MAC | {_g(g['min_mac'][0])} | {_g(g['min_mac'][1])} |"]
    for h in g["held_out"]["per_mode"]:
        L.append(f"| held-out mode {h['mode']}: frequency error % | {_g(h['frequency_error_pct'][0])} | "
                 f"{_g(h['frequency_error_pct'][1])} |")
        L.append(f"| held-out mode {h['mode']}: MAC | {_g(h['mac'][0])} | {_g(h['mac'][1])} |")
    L += ["", "Held-out modes: the accepted hypotheses are refitted without the mode, which is then predicted.", ""]
    return "\n".join(L) + "\n"
