"""Readable text reports of an ``UpdateResult`` (``summary_text``) and a ``Diagnosis``
(``diagnosis_text``), and the JSON report of an ``UpdateResult`` (``result_dict``)."""
from __future__ import annotations

import math

import numpy as np

from cre_nlp.data.testdata import mac
from cre_nlp.decide.draws import noise_draws_text
from cre_nlp.decide.noise import p_value
from cre_nlp.decide.uncertainty import beyond_text, mode_consistency, stds

BAR = 40


def _pct(a, b):
    return 100.0 * (a - b) / b


def _zone_label(name):
    return f"element {name}" if isinstance(name, (int, np.integer)) else str(name)


def _key_label(pm, key):
    return pm.parameters[pm.param_index(key)].text


def paired_mac(result, which):
    modes = result.initial_modes if which == "initial" else result.updated_modes
    pairing = result.initial_pairing if which == "initial" else result.updated_pairing
    idx = result.final.sensor_idx
    if which == "initial" and getattr(result, "initial_sensor_idx", None) is not None:
        idx = result.initial_sensor_idx
    return np.diag(mac(result.test.shapes, modes.phi[np.ix_(idx, pairing.fe)]))


def error_map_lines(L, top=10, pm=None):
    """The error map's worst zones, then (if ``pm`` has groups) every group's share."""
    eps2 = max(L.eps**2, 1e-300)
    share = L.zone_eps**2 / eps2
    order = L.ranking()[:top]
    big = share[order[0]] if len(order) else 1.0
    lines = [f"  {'rank':>4}  {'zone':<16} {'eps^q(s)':>10} {'share':>7} {'eta^q(s)':>9}  error share"]
    for k, z in enumerate(order, 1):
        n = round(BAR * share[z] / big) if big > 0 else 0
        lines.append(f"  {k:>4}  {_zone_label(L.zone_names[z]):<16} {L.zone_eps[z]:>10.4g} "
                     f"{100 * share[z]:>6.1f}% {L.zone_eta[z]:>9.3g}  {'#' * n}")
    groups = pm.group_errors(L.zone_eps) if pm is not None and pm.groups else {}
    if groups:
        lines.append(f"  {'':>4}  {'group':<16} {'eps^q(g)':>10} {'share':>7} {'elements':>9}")
        for g, e in sorted(groups.items(), key=lambda ge: -ge[1]):
            lines.append(f"  {'':>4}  {g!s:<16} {e:>10.4g} {100 * e**2 / eps2:>6.1f}% {len(pm.groups[g]):>9}")
    return lines


def summary_text(res):
    pm, test = res.model, res.test
    f_meas, f_init, f_upd = res.frequencies()
    mac_i, mac_u = paired_mac(res, "initial"), paired_mac(res, "updated")
    out = []
    out.append(f"CRE model updating: {pm.name} ({pm.n_dofs} DOFs, {pm.n_params} candidate parameters) "
               f"vs {test.source} ({test.n_modes} modes, {len(test.sensors)} sensors)")
    if res.noise_floor is not None:
        nf = res.noise_floor
        src = ("assumed" if res.test.freq_std is None and res.test.shape_std is None else "stated")
        if nf.test.tests_data and nf.data:
            out.append(f"noise test at level {nf.level:g} ({len(nf.eps_draws)} of at most {nf.planned} draws of the "
                       f"{src} noise on the nominal model, seed {res.settings.seed}): the model's chi2 = "
                       f"{nf.data[0]:.4g}, p = "
                       f"{nf.p_model:.3g}; the best candidates' likelihood ratio {nf.data[1]:.4g}, "
                       f"p = {nf.p_lr(nf.data[1]):.3g}")
        else:
            out.append(f"noise floor from the {src} measurement std ({len(nf.eps_draws)} draws on the nominal "
                       f"model): eps^q = {nf.eps:.4g}; best single parameter removes up to {100 * nf.removal:.1f}% "
                       f"from noise alone")
    for msg in res.initial_pairing.messages:
        out.append(f"pairing (initial model): {msg}")
    out.append("")
    out.append("Frequencies (Hz) and MAC, test mode -> paired FE mode")
    out.append(f"  {'mode':>4} {'measured':>10} {'initial':>10} {'err %':>7} {'updated':>10} {'err %':>8} "
               f"{'MAC init':>8} {'MAC upd':>8}")
    for i in range(test.n_modes):
        out.append(f"  {i + 1:>4} {f_meas[i]:>10.4f} {f_init[i]:>10.4f} {_pct(f_init[i], f_meas[i]):>7.2f} "
                   f"{f_upd[i]:>10.4f} {_pct(f_upd[i], f_meas[i]):>8.4f} {mac_i[i]:>8.4f} {mac_u[i]:>8.4f}")
    for st in res.stages:
        L = st.localization
        out.append("")
        out.append(f"Stage {st.number}: r = {st.r:g}, global error eps^q = {L.eps:.4g} "
                   f"(localization {L.seconds:.3f} s)")
        out.extend(error_map_lines(L, pm=pm))
        if st.scores:
            out.append("  candidates by CRE removed if freed alone:")
            for s in st.scores[:5]:
                par = pm.parameters[s.index]
                val = (f"factor {s.factor_alone:.3f}" if par.hyp.is_factor
                       else f"value {s.value_alone:.3g} {par.unit}")
                out.append(f"    {_key_label(pm, s.key):<60} {100 * s.removal:6.1f}%  {val}")
        for s in st.selected:
            out.append(f"  selected: {_key_label(pm, s.key)} -- {s.reason}")
        if st.solver is not None:
            sv = st.solver
            out.append(f"  correction ({res.formulation}): {sv.status}, {sv.iterations} iterations, {sv.seconds:.3f} s "
                       f"(build {sv.build_seconds:.3f} s); equilibrium residual {st.equilibrium_residual:.1e}, "
                       f"orthogonality residual {st.orthogonality_residual:.1e}")
            for j in st.active:
                par = pm.parameters[j]
                if par.hyp.is_factor:
                    out.append(f"    {par.text}: factor {1 + st.p_before[j]:.4f} -> {1 + st.p_after[j]:.4f}")
                else:
                    out.append(f"    {par.text}: {par.value(st.p_before[j]):.4g} -> {par.value(st.p_after[j]):.4g} {par.unit}")
    out.append("")
    out.append(f"Stopped: {res.stop_reason}")
    out += _consistency_lines(res)
    out.append(f"Global error eps^q: {res.global_error_initial:.4g} -> {res.global_error_final:.4g}")
    fi = res.findings()
    if fi:
        out.append("Findings:")
        for f in fi:
            out.append(f"  - {f['text']}")
    else:
        out.append("Findings: none (no parameter changed by more than 1%)")
    out.append(f"Total time {res.seconds:.2f} s")
    return "\n".join(out)


def _consistency_lines(res):
    """The updated model's residuals per test mode in the stated std, and the modes still
    beyond it at the stop (with why the candidates did not explain them: the stop)."""
    rows = res.mode_consistency
    if not rows:
        return []
    out = [f"Residuals of the updated model in the stated std (noise scale {res.noise_scale:.3g}):",
           f"  {'mode':>4} {'freq err/std':>12} {'shape chi2/dof':>15} {'p':>9}  beyond"]
    for row in rows:
        z = f"{row['freq_z']:+12.2f}" if math.isfinite(row["freq_z"]) else f"{'-':>12}"
        sh = f"{row['shape_chi2']:>8.1f}/{row['dof']:<6d}" if row["dof"] else f"{'-':>15}"
        out.append(f"  {row['mode']:>4} {z} {sh} {row['p_value']:>9.2g}  {'yes' if row['beyond'] else 'no'}")
    left = beyond_text(rows)
    if left:
        out.append(f"Beyond the stated std at the stop: {left}. The candidates cannot explain it within this "
                   f"strategy: {res.stop_reason}.")
    else:
        out.append("Every mode is within its stated std at the stop.")
    return out


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _rows(rows):
    return [{k: (_num(v) if isinstance(v, float) else v) for k, v in row.items()} for row in rows]


def _std(res):
    """The frequency and shape std of the residuals (stated, else the noise test's assumed), or None."""
    return stds(res.test, getattr(res.settings, "assumed_noise", None))


def initial_consistency(res) -> list:
    """Per test mode, the initial model's residuals in the std of ``mode_consistency`` (the same
    std as the updated model's rows); [] without std or for a test that does not match."""
    sd = _std(res)
    if sd is None or res.mismatch is not None or not res.mode_consistency:
        return []
    w = res.working(())
    rows, _ = mode_consistency(w.model, res.test, w.p(np.zeros(res.model.n_params)), sd, n_params=0,
                               level=res.settings.level)
    return _rows(rows)


def noise_test_dict(nf, best_removal: float | None, eps_initial: float) -> dict | None:
    """The noise test's draws as JSON lists: per null draw eps^q (``eps_draws``), the best
    candidate's share (``removal_draws``) and, when the test tests the data's own statistics,
    the model's chi2 (``chi2_draws``) and the best likelihood ratio (``lr_draws``); the data's
    statistics (``data``: [chi2, LR]; ``data_removal``: the best stage-1 candidate's share;
    ``data_eps``: eps^q of the initial model) with their p-values and thresholds."""
    if nf is None:
        return None
    t = nf.test
    tests = bool(t.tests_data and nf.data)
    out = {"rule": t.rule, "level": t.level, "alpha": t.alpha, "tests_data": tests,
           "draws": len(nf.eps_draws), "planned": nf.planned,
           "eps": _num(nf.eps), "eps_threshold": _num(nf.eps_threshold), "eps_draws": [_num(v) for v in nf.eps_draws],
           "removal": _num(nf.removal), "removal_draws": [_num(v) for v in nf.removal_draws],
           "chi2_draws": [_num(v) for v in nf.chi2_draws], "lr_draws": [_num(v) for v in nf.lr_draws],
           "data": [_num(v) for v in nf.data] if nf.data else None,
           "data_eps": _num(eps_initial), "p_eps": _num(p_value(eps_initial, nf.eps_draws)),
           "data_removal": None if best_removal is None else _num(best_removal),
           "p_removal": None if best_removal is None else _num(p_value(best_removal, nf.removal_draws))}
    if tests:
        out.update({"p_model": _num(nf.p_model), "p_lr": _num(nf.p_lr(nf.data[1])),
                    "chi2_threshold": _num(nf.chi2_threshold), "lr_threshold": _num(nf.lr_threshold)})
    return out


def _frequency_std_pct(res):
    sd = _std(res)
    if sd is None:
        return None
    return [_num(v) for v in 100.0 * np.asarray(sd[0], float) / np.abs(res.test.freq)]


def result_dict(res):
    pm = res.model
    f_meas, f_init, f_upd = res.frequencies()
    stages = []
    best = max((s.removal for s in res.stages[0].scores), default=None) if res.stages else None
    for st in res.stages:
        L = st.localization
        stages.append({
            "r": st.r,
            "global_error": L.eps,
            "mode_errors": [float(e) for e in L.eps_modes],
            "element_errors": {str(z): float(e) for z, e in zip(L.zone_names, L.zone_eps)},
            "element_eta": {str(z): float(e) for z, e in zip(L.zone_names, L.zone_eta)},
            "group_errors": pm.group_errors(L.zone_eps),
            "candidate_scores": [{**pm.parameters[s.index].describe(), "error_removed": s.removal,
                                  "factor_alone": s.factor_alone, "value_alone": _num(s.value_alone)}
                                 for s in st.scores[:20]],
            "selected": [{**pm.parameters[s.index].describe(), "reason": s.reason} for s in st.selected],
            "corrections": [{**pm.parameters[j].describe(), "factor": 1.0 + float(st.p_after[j]),
                             "value": pm.parameters[j].value(st.p_after[j])} for j in st.active],
            "solver": None if st.solver is None else {**st.solver.to_dict(),
                                                      "equilibrium_residual": _num(st.equilibrium_residual),
                                                      "orthogonality_residual": _num(st.orthogonality_residual)},
        })
    return {
        "model": pm.name,
        "n_dofs": pm.n_dofs,
        "test": res.test.source,
        "sensors": [{"node": n, "dof": d} for n, d in res.test.sensors],
        "global_error_initial": res.global_error_initial,
        "global_error_final": res.global_error_final,
        "noise_floor": None if res.noise_floor is None else res.noise_floor.eps,
        "noise_floor_removal": None if res.noise_floor is None else res.noise_floor.removal,
        "frequencies": {"measured": f_meas.tolist(), "initial": f_init.tolist(), "updated": f_upd.tolist()},
        "frequency_errors_pct": {"initial": _pct(f_init, f_meas).tolist(), "updated": _pct(f_upd, f_meas).tolist()},
        "mac": {"initial": paired_mac(res, "initial").tolist(), "updated": paired_mac(res, "updated").tolist()},
        "pairing": {"initial_fe_modes": (res.initial_pairing.fe + 1).tolist(),
                    "updated_fe_modes": (res.updated_pairing.fe + 1).tolist(),
                    "messages": list(res.initial_pairing.messages)},
        "formulation": res.formulation,
        "selection": res.selection,
        "stages": stages,
        "findings": res.findings(),
        "stop_reason": res.stop_reason,
        "mode_consistency": _rows(res.mode_consistency),
        "mode_consistency_initial": initial_consistency(res),
        "frequency_std_pct": _frequency_std_pct(res),
        "noise_test": noise_test_dict(res.noise_floor, best, res.global_error_initial),
        "noise_scale": _num(res.noise_scale),
        "seconds": res.seconds,
    }


# --------------------------------------------------------------------------
# the diagnosis
# --------------------------------------------------------------------------
def _corrected_lines(dg, acc):
    """The accepted hypotheses with their std, bound and (when sampled) posterior."""
    out = []
    post = dict(zip(dg.posterior.keys, dg.posterior.parameters)) if dg.posterior is not None else {}
    for h in acc:
        bound = f" (Cramer-Rao bound {h.crb:.3g})" if math.isfinite(h.crb) else ""
        out.append(f"  - {h.text}{bound}")
        if h.key in post:
            d = post[h.key]
            u, sd = ("" if d["unit"] == "x" else f" {d['unit']}"), (float("nan") if d["std"] is None else d["std"])
            out.append(f"      posterior median {d['median']:.4g}{u}, 90 % credible interval {d['q05']:.4g} .. "
                       f"{d['q95']:.4g}{u} (posterior std {sd:.3g}; std_fisher {h.std_fisher:.3g})")
    if dg.posterior is not None:
        ps = dg.posterior
        out.append(f"  (posterior by MCMC: {ps.n_samples} samples, {ps.walkers} walkers x {ps.steps} steps, "
                   f"burn-in {ps.burn}, thinned by {ps.thin}; acceptance {ps.acceptance:.2f}; autocorrelation "
                   f"time {ps.tau:.3g} steps; {ps.seconds:.1f} s" + (f"; {ps.warning}" if ps.warning else "") + ")")
    return out


def diagnosis_text(dg) -> str:
    """The readable report of a ``Diagnosis``: what the simulation gets wrong, the cause, the
    model corrected and extended, the gain."""
    res, test = dg.result, dg.test
    g = dg.gain
    out = [(f"CRE diagnosis: {getattr(dg.model, 'name', 'model')} vs {test.source} "
            f"({test.n_modes} modes, {len(test.sensors)} sensors)"), ""]
    out.append("1. What the simulation gets wrong")
    out.append(f"  {'mode':>4} {'measured Hz':>11} {'model Hz':>10} {'err %':>7} {'MAC':>6}")
    fm, fb = g["frequencies"]["measured"], g["frequencies"]["before"]
    m0 = res.to_dict()["mac"]["initial"]
    for i in range(test.n_modes):
        out.append(f"  {i + 1:>4} {fm[i]:>11.4f} {fb[i]:>10.4f} {_pct(fb[i], fm[i]):>7.2f} {m0[i]:>6.3f}")
    for msg in res.initial_pairing.messages:
        out.append(f"  pairing: {msg}")
    e0 = g["global_error"][0]
    if dg.noise_floor is not None:
        nf = dg.noise_floor
        src = (f"stated in the test, drawn {noise_draws_text(test)}" if dg.noise_source == "stated" else
               f"assumed: {100 * dg.noise[0]:.2g}% on frequencies, {100 * dg.noise[1]:.2g}% on shapes; "
               "state frequency_std/shape_std or use --noise")
        if nf.test.tests_data:
            out.append(f"  global CRE error eps^q = {e0:.4g}; noise alone gives {nf.eps:.4g} (median of "
                       f"{len(nf.eps_draws)} draws; noise {src})")
            out.append(f"  noise test at level {dg.level:g} (two Monte Carlo tests at {nf.alpha:g}, {len(nf.eps_draws)} "
                       f"of at most {nf.planned} draws, seed {dg.result.settings.seed}): the model's chi2 in the "
                       f"std = {nf.data[0]:.4g}, "
                       f"p = {dg.p_model:.3g}; the best candidates' likelihood ratio = {nf.data[1]:.4g}, "
                       f"p = {nf.p_lr(nf.data[1]):.3g}")
        else:
            out.append(f"  global CRE error eps^q = {e0:.4g}; noise alone gives {nf.eps:.4g} "
                       f"(median of {len(nf.eps_draws)} draws, {nf.eps_threshold:.4g} at its 99 % level; noise {src})")
    else:
        out.append(f"  global CRE error eps^q = {e0:.4g} (data treated as exact: no noise floor)")
    out.append("")
    out.append(f"2. The cause -- verdict: {dg.verdict.upper()}")
    out.append(f"  {dg.verdict_text}")
    if dg.hypotheses:
        out.append("  hypotheses, ranked (share of the CRE removed when freed):")
        for h in dg.hypotheses:
            mark = "ACCEPTED" if h.accepted else "rejected"
            out.append(f"    [{mark}] {h.text}" + (f"; removes {100 * h.error_removed:.1f}%" if h.accepted and
                                                  math.isfinite(h.error_removed) else ""))
    out.append("")
    out.append("3. The model, corrected and extended")
    acc = dg.accepted
    if acc:
        out += _corrected_lines(dg, acc)
        if dg.updated_model is not None:
            out.append("  (write it out with --updated-model OUT.json; it reloads with the same frequencies)")
    else:
        out.append("  nothing to change")
    out.append("")
    out.append("4. The gain")
    out.append(f"  eps^q: {g['global_error'][0]:.4g} -> {g['global_error'][1]:.4g}")
    out.append(f"  largest |frequency error|: {g['max_abs_frequency_error_pct'][0]:.3f}% -> "
               f"{g['max_abs_frequency_error_pct'][1]:.3f}%")
    out.append(f"  lowest MAC: {g['min_mac'][0]:.4f} -> {g['min_mac'][1]:.4f}")
    ho = g["held_out"]
    if ho["modes"]:
        for h in ho["per_mode"]:
            out.append(f"  held-out mode {h['mode']} (refit without it, then predicted): frequency error "
                       f"{h['frequency_error_pct'][0]:.3f}% -> {h['frequency_error_pct'][1]:.3f}%, MAC "
                       f"{h['mac'][0]:.4f} -> {h['mac'][1]:.4f}")
    else:
        out.append("  held-out modes: none (fewer than 4 modes, or none asked)")
    if dg.mode_consistency:
        out.append(f"  residuals of the {'corrected ' if acc else ''}model in the {dg.noise_source} std"
                   + (f" (times {dg.noise_scale_used:.3g})" if dg.noise_scale_used != 1.0 else "") + ":")
        out.append(f"  {'mode':>4} {'freq z':>7} {'shape chi2/dof':>15} {'p':>8}")
        for row in dg.mode_consistency:
            out.append(f"  {row['mode']:>4} {row['freq_z']:>7.2f} {row['shape_chi2']:>9.1f}/{row['dof']:<5d} "
                       f"{row['p_value']:>8.2g}" + ("  beyond its stated std" if row["beyond"] else ""))
        out.append(f"  noise scale (residuals / stated std): {dg.noise_scale:.3g}")
        out += _chi2_lines(dg)
    out.append("")
    out.append(f"Stages: {len(res.stages)}; stopped: {res.stop_reason}; total {dg.seconds:.2f} s")
    return "\n".join(out)


def _chi2_lines(dg):
    """The model's chi2 in the std before and after the correction, with its dof and p (a line)."""
    c = dg.chi2 or {}
    if not (c.get("before") and c.get("after")):
        return []
    b, a = c["before"], c["after"]
    return [(f"  the model's chi2 in the std: {b['chi2']:.4g} for {b['dof']} dof (p = {b['p']:.2g}) before, "
             f"{a['chi2']:.4g} for {a['dof']} dof (p = {a['p']:.2g}) after the correction")]
