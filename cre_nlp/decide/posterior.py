"""Posterior samples of a diagnosis' accepted parameters by MCMC (emcee).

The likelihood is the one the maximum-likelihood refinement maximizes
(``decide.likelihood.refine``): log L = -chi2 / 2, chi2 = |r|^2 with r the
whitened modal residual in the stated std (``decide.likelihood.residual``: each
shape's scale profiled out), evaluated on the working model with the
accepted parameters free and every other one at the diagnosis' value.  The
prior is uniform on the parameters' factor bounds (the ``Staged`` bounds that
``refine`` keeps).  An assumed noise (a test without std) is used as if
stated, as the refinement does.

The walkers (``walkers``, default max(2 n + 2, 8) for n parameters) start in
a ball of ``BALL`` x ``std_fisher`` around the diagnosis' values (the
maximum-likelihood estimate under the noise test at a stated level) and move
by differential evolution (emcee's DE and DE-snooker moves: short
autocorrelation times on a nearly Gaussian posterior).  The chain runs until
it holds the asked number of samples after the burn-in (at least ``BURN``
steps, and twice the integrated autocorrelation time tau) and thinning by
tau, so that the samples are nearly independent.  The estimate of tau is
reliable when the chain after the burn-in is at least ``TAU_LENGTHS`` tau
long (emcee's criterion), that is with at least ``TAU_LENGTHS`` x walkers
samples; otherwise the result says so (``Posterior.warning``).

emcee is optional: ``pip install 'cre_nlp[posterior]'``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from cre_nlp.data.draws import with_relative_std
from cre_nlp.decide.likelihood import residual, weights
from cre_nlp.errors import InputError, SolverError, require

#: radius of the walkers' start ball, in std_fisher
BALL = 0.1
#: steps discarded at least (the burn-in is also at least 2 tau)
BURN = 50
#: a chain at least this many autocorrelation times long gives a reliable tau (emcee's ``tol``)
TAU_LENGTHS = 50
#: the most steps of a chain
MAX_STEPS = 20000
#: seconds between progress lines
PROGRESS_SECONDS = 10.0


def require_emcee():
    """The emcee module, or the one-line error naming the extra that installs it."""
    return require("emcee", "posterior", "drawing posterior samples")


@dataclass(frozen=True)
class Posterior:
    """MCMC samples of the accepted parameters.

    ``parameters``: per parameter, its location and kind, ``unit``, ``value``
    (the diagnosis' estimate), ``std_fisher`` and the posterior's ``mean``,
    ``std``, ``median``, ``q05``, ``q95`` (the 90 % credible interval) and
    ``tau`` (its integrated autocorrelation time, steps), all in the
    parameter's units; ``keys``: the parameters' keys; ``samples``:
    (n_samples, n_params) in their units.  ``tau``: the largest of the
    parameters' (nan if not estimated); ``n_effective``: walkers x steps after
    the burn-in / tau; ``acceptance``: the walkers' mean acceptance fraction;
    ``warning``: why the samples may not be reliable, or None.
    """

    parameters: tuple
    keys: tuple
    samples: np.ndarray
    n_samples: int
    walkers: int
    steps: int
    burn: int
    thin: int
    acceptance: float
    tau: float
    n_effective: float
    seconds: float
    seed: int
    warning: str | None = None

    def to_dict(self):
        return {"parameters": [dict(d) for d in self.parameters], "n_samples": self.n_samples,
                "walkers": self.walkers, "steps": self.steps, "burn": self.burn, "thin": self.thin,
                "acceptance": _num(self.acceptance), "tau": _num(self.tau), "n_effective": _num(self.n_effective),
                "seconds": self.seconds, "seed": self.seed, "warning": self.warning}


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _test_with_std(dg):
    """The diagnosis' test with the std of its likelihood (stated, or the assumed one), or None."""
    test = dg.result.test
    if weights(test) is None and dg.noise_source == "assumed" and test.freq_std is None and test.shape_std is None:
        test = with_relative_std(test, *dg.noise)
    return test if weights(test) is not None else None


def _tau(chain):
    """Per parameter, the integrated autocorrelation time (steps) of ``chain`` (steps, walkers, n)."""
    from emcee.autocorr import integrated_time

    if chain.shape[0] < 2:
        return np.full(chain.shape[2], np.nan)
    with np.errstate(all="ignore"):
        tau = integrated_time(chain, tol=0, quiet=True)
    return np.where(np.isfinite(tau) & (tau > 0), tau, np.nan)


def sample(dg, n_samples=1000, walkers=None, seed=0, progress=None):
    """Posterior samples of the accepted parameters of the diagnosis ``dg`` (``diagnose.Diagnosis``).

    ``n_samples``: the samples wanted after burn-in and thinning; ``walkers``: default
    max(2 n + 2, 8); ``seed``: the start ball's and the sampler's.  Returns a ``Posterior``,
    or None when nothing is accepted or the test has no std (stated or assumed).
    """
    emcee = require_emcee()
    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    if not isinstance(n_samples, (int, np.integer)) or isinstance(n_samples, bool) or n_samples < 1:
        raise InputError(f"posterior: the number of samples must be a positive integer, got {n_samples!r}")
    res, acc = dg.result, dg.accepted
    test = _test_with_std(dg)
    if not acc or test is None:
        say("posterior: " + ("nothing accepted" if not acc else "the test states no std (and none is assumed)")
            + "; no samples")
        return None
    index = {par.key: j for j, par in enumerate(res.model.parameters)}
    keep = [index[h.key] for h in acc]
    pars = [res.model.parameters[j] for j in keep]
    n = len(keep)
    nw = int(walkers) if walkers is not None else max(2 * n + 2, 8)
    if nw < 2 * n:
        raise InputError(f"posterior: at least {2 * n} walkers are needed for {n} parameters, got {walkers!r}")
    w = res.working(keep)
    act = np.asarray(w.indices(keep), dtype=np.int64)
    lo, hi = np.asarray(w.bounds(res.settings.bounds), float)[act].T
    q_ml = np.array(w.p(res.p), float)
    wts = weights(test)

    def values(theta):
        """(samples, n) parameter values of the working parameters ``theta`` (samples, n)."""
        qs = np.repeat(q_ml[None, :], len(theta), axis=0)
        qs[:, act] = theta
        p = (1.0 + qs) * w.ref[None, :] - 1.0  # Working.full on each row (only the working parameters)
        return np.array([[par.value(p[i, k]) for par, k in zip(pars, act)] for i in range(len(theta))])

    def log_prob(theta):
        if np.any(1.0 + theta <= lo) or np.any(1.0 + theta >= hi):
            return -np.inf
        q = q_ml.copy()
        q[act] = theta
        try:
            r = residual(w.model, q, test, wts)
        except (InputError, SolverError, np.linalg.LinAlgError):
            return -np.inf
        c = float(r @ r)
        return -0.5 * c if math.isfinite(c) else -np.inf

    # d value / d theta: the value is affine in the working parameter
    unit = values(q_ml[act][None, :] + np.eye(n)).diagonal() - values(q_ml[act][None, :])[0]
    sd = np.array([h.std_fisher for h in acc], float) / np.abs(unit)
    sd = np.where(np.isfinite(sd) & (sd > 0), sd, 1e-3 * np.abs(1.0 + q_ml[act]))
    rng = np.random.default_rng(seed)
    p0 = q_ml[act][None, :] + BALL * sd[None, :] * rng.standard_normal((nw, n))
    p0 = np.clip(1.0 + p0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo)) - 1.0
    sampler = emcee.EnsembleSampler(nw, n, log_prob, moves=[(emcee.moves.DEMove(), 0.8),
                                                             (emcee.moves.DESnookerMove(), 0.2)])
    sampler.random_state = np.random.RandomState(seed).get_state()
    say(f"posterior: MCMC of {n} parameter{'s' if n > 1 else ''} ({nw} walkers) for {n_samples} samples")
    steps, burn, thin, tau, taus = _run(sampler, p0, n_samples, nw, say, t0)
    theta = sampler.get_chain(discard=burn, thin=thin, flat=True)[-n_samples:]
    vals = values(theta)
    kept = steps - burn
    warning = _warning(tau, kept, nw, len(vals), n_samples)
    rows = _rows(acc, pars, vals, taus)
    seconds = time.perf_counter() - t0
    acceptance = float(np.mean(sampler.acceptance_fraction))
    say(f"posterior: {len(vals)} samples ({nw} walkers x {steps} steps, burn-in {burn}, thinned by {thin}; "
        f"acceptance {acceptance:.2f}; autocorrelation time {tau:.3g} steps) in {seconds:.1f} s"
        + (f"; {warning}" if warning else ""))
    return Posterior(parameters=tuple(rows), keys=tuple(h.key for h in acc), samples=vals, n_samples=len(vals),
                     walkers=nw, steps=steps, burn=burn, thin=thin, acceptance=acceptance, tau=tau,
                     n_effective=nw * kept / tau if math.isfinite(tau) and kept > 0 else float("nan"),
                     seconds=seconds, seed=int(seed), warning=warning)


def _run(sampler, p0, n_samples, nw, say, t0):
    """Run ``sampler`` from ``p0`` until it holds ``n_samples`` after the burn-in and the
    thinning (or ``MAX_STEPS``): (steps, burn, thin, tau, per-parameter taus)."""
    steps, need, shown = 0, BURN + math.ceil(n_samples / nw), time.perf_counter()
    while True:
        for _ in sampler.sample(sampler.get_last_sample() if steps else p0, iterations=need - steps):
            steps += 1
            if time.perf_counter() - shown > PROGRESS_SECONDS:
                shown = time.perf_counter()
                say(f"posterior: step {steps} of {need} ({nw} walkers), {shown - t0:.0f} s")
        taus = _tau(sampler.get_chain(discard=BURN))
        tau = float(np.max(taus)) if np.all(np.isfinite(taus)) else float("nan")
        thin = max(1, round(tau)) if math.isfinite(tau) else 1
        burn = max(BURN, math.ceil(2 * tau)) if math.isfinite(tau) else BURN
        have = nw * ((steps - burn) // thin) if steps > burn else 0
        if have >= n_samples or steps >= MAX_STEPS:
            break
        need = min(MAX_STEPS, max(steps + 1, burn + thin * math.ceil(n_samples / nw)))
    return steps, burn, thin, tau, taus


def _warning(tau, kept, nw, n_vals, n_samples):
    """Why the samples may not be reliable (a sentence), or None."""
    warning = None
    if not math.isfinite(tau):
        warning = "the autocorrelation time could not be estimated: the samples are not thinned"
    elif kept < TAU_LENGTHS * tau:
        warning = (f"the chain after the burn-in ({kept} steps) is shorter than {TAU_LENGTHS} autocorrelation "
                   f"times ({tau:.3g} steps): tau and the thinning are rough (ask for at least "
                   f"{TAU_LENGTHS * nw} samples)")
    if n_vals < n_samples:
        short = f"{n_vals} samples of the {n_samples} asked in {MAX_STEPS} steps"
        warning = f"{warning}; {short}" if warning else short
    return warning


def _rows(acc, pars, vals, taus):
    """Per accepted hypothesis, its posterior summary (``Posterior.parameters``)."""
    rows = []
    for k, (h, par) in enumerate(zip(acc, pars)):
        v = vals[:, k]
        q05, q50, q95 = np.quantile(v, [0.05, 0.5, 0.95])
        rows.append({**h.location, "kind": h.kind, "unit": par.unit, "value": float(h.value),
                     "std_fisher": _num(h.std_fisher), "mean": float(np.mean(v)),
                     "std": float(np.std(v, ddof=1)) if len(v) > 1 else None, "median": float(q50),
                     "q05": float(q05), "q95": float(q95), "tau": _num(taus[k])})
    return rows
