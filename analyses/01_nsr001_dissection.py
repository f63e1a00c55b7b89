"""nsr001 dissected: the paper's worked example of Eq. 26, the MLE of the rates at the paper's
thresholds, and the full posterior with free thresholds.

Data: nsr2db record nsr001, its first 1000 intervals (NN-cleaned and raw beat-to-beat give the
same 1000 intervals' statistics here; both are reported), RR quantised at 1/128 s.

MLE at fixed T (the paper's option (B)). For fixed T the density [16] is piecewise exponential,
p(r) = c_j exp(-Lam r) on the segments [T_1, T_2), [T_2, T_3), [T_3, inf) with
c_1 = lam_1 e^{Lam T_1}, c_2 = c_1 + lam_2 e^{Lam T_2}, c_3 = c_2 + lam_3 e^{Lam T_3}; the
normalisation sum_j c_j Z_j(Lam) = 1 (Z_j = integral of e^{-Lam r} over segment j) is equivalent
to Lam = sum lam_i. Writing pi_j = c_j Z_j, log [26] = sum_j n_j log pi_j - sum_j n_j log Z_j(Lam)
- Lam sum RR separates: pi_j = n_j / N (multinomial) and Lam solves the one-dimensional, monotone
equation sum_j n_j E_Lam[r | segment j] = sum RR (a common-rate truncated-exponential fit).
Then lam_1 = c_1 e^{-Lam T_1}, lam_2 = (c_2 - c_1) e^{-Lam T_2}, lam_3 = (c_3 - c_2) e^{-Lam T_3}.
If that gives a negative rate the maximum lies on a face lam_i = 0, where segments merge; the
script solves every face and keeps the best feasible one (exact). This closed form (up to one
scalar root) is checked against numerical maximisation of the package's likelihood; the censored
likelihood (bins of 1/128 s) has no such form and is maximised numerically.
"""

from __future__ import annotations

import sys
from itertools import combinations, pairwise
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import describe_fit, figure, parse, run_fit, save_figure, write_json, write_table
from scipy import optimize

STEM = "01_nsr001_dissection"
RECORD = "nsr001"
N_BEATS = 1000
T_PAPER = (0.508, 0.65, 0.80)
PAPER = {"n": 589, "l": 409, "m": 2, "RRmin": 0.531, "RRmax": 0.852}
SEED = 20261214
CHANNELS = ("sym", "int", "vag")


def _trunc_mean(a: float, b: float, lam: float) -> float:
    """Mean of an exponential of rate ``lam`` truncated to [a, b) (b may be inf)."""
    if np.isinf(b):
        return a + 1.0 / lam
    w = b - a
    with np.errstate(over="ignore"):
        return a + 1.0 / lam - w / np.expm1(lam * w)


def _log_z(a: float, b: float, lam: float) -> float:
    """log of the integral of exp(-lam r) over [a, b)."""
    if np.isinf(b):
        return -lam * a - np.log(lam)
    return -lam * a + np.log(-np.expm1(-lam * (b - a))) - np.log(lam)


def closed_form_mle(rr, T):
    """Exact MLE of (lam_sym, lam_int, lam_vag) under the density [16] at fixed thresholds T.

    Returns (lam (3,), log-likelihood, active face as a string)."""
    rr = np.asarray(rr, dtype=float)
    T = np.asarray(T, dtype=float)
    if rr.min() < T[0]:
        raise ValueError(f"min RR {rr.min()} < T_sym {T[0]}: the likelihood [16] is 0")
    total = rr.sum()
    best = None
    for k in (2, 1, 0):  # number of active inner breakpoints
        for inner in combinations((1, 2), k):
            edges = [T[0], *(T[i] for i in inner), np.inf]
            n = np.array([np.sum((rr >= lo) & (rr < hi)) for lo, hi in pairwise(edges)], float)
            if n[-1] == 0 or np.any(n == 0):
                continue

            def score(lam, edges=edges, n=n):
                means = [_trunc_mean(lo, hi, lam) for lo, hi in pairwise(edges)]
                return float(np.dot(n, means) - total)

            Lam = optimize.brentq(score, 1e-6, 1e4, xtol=1e-14, rtol=1e-14)
            logz = np.array([_log_z(lo, hi, Lam) for lo, hi in pairwise(edges)])
            log_c = np.log(n / n.sum()) - logz
            c = np.exp(log_c)
            lam = np.zeros(3)
            lam[0] = c[0] * np.exp(-Lam * T[0])
            for j, i in enumerate(inner):
                lam[i] = (c[j + 1] - c[j]) * np.exp(-Lam * T[i])
            if np.any(lam < -1e-12) or not np.isclose(lam.sum(), Lam, rtol=1e-8):
                continue
            loglik = float(np.dot(n, log_c) - Lam * total)
            face = (
                "interior"
                if k == 2
                else "lam_" + "=lam_".join(CHANNELS[i] for i in (1, 2) if i not in inner) + "=0"
            )
            if best is None or loglik > best[1]:
                best = (np.maximum(lam, 0.0), loglik, face)
    return best


def numerical_mle(model, data, T, starts):
    """Maximise the model's log-likelihood over lam >= 0 at fixed T (L-BFGS-B, several starts).

    Returns (lam (3,), log-likelihood)."""
    T = np.asarray(T, dtype=float)

    def nll(lam):
        v = float(model.log_likelihood(np.concatenate([lam, T]), data))
        return -v if np.isfinite(v) else 1e300

    best = None
    for s in starts:
        res = optimize.minimize(
            nll,
            np.asarray(s, float),
            method="L-BFGS-B",
            bounds=[(0.0, None)] * 3,
            options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 2000},
        )
        res = (
            optimize.minimize(
                nll,
                res.x,
                method="Nelder-Mead",
                options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000},
            )
            if np.all(res.x > 0)
            else res
        )
        if best is None or res.fun < best.fun:
            best = res
    return np.maximum(best.x, 0.0), -float(best.fun)


def counts_table(data_by_rule):
    """Eq. 26 statistics of each cleaning rule's first 1000 intervals, beside the paper's."""
    from cardiotone.analytic import counts

    rows = []
    for rule, d in data_by_rule.items():
        c = counts(d.rr, T_PAPER)
        got = {"n": c.n, "l": c.l, "m": c.m, "RRmin": d.rr.min(), "RRmax": d.rr.max()}
        for key, paper in PAPER.items():
            rows.append(
                {
                    "cleaning": rule,
                    "quantity": key,
                    "ours": got[key],
                    "paper": paper,
                    "agrees": bool(
                        got[key] == paper if key in "nlm" else abs(got[key] - paper) < 5e-4
                    ),
                }
            )
    return pd.DataFrame(rows)


def main(argv=None):
    args = parse(STEM, __doc__.splitlines()[0], argv)
    import cardiotone
    from cardiotone.models.constant import ConstantRates

    data = {
        rule: cardiotone.load_record(RECORD, download=False, clean=clean).window(0, beats=N_BEATS)
        for rule, clean in (("nn", "nn"), ("none", None))
    }
    window = data["nn"]
    ctab = counts_table(data)
    write_table(
        ctab,
        args.out,
        "eq26_counts",
        f"Eq. 26 sufficient statistics of {RECORD}'s first {N_BEATS} intervals at the paper's "
        f"T = {T_PAPER} s (n, l, m: intervals in [T1,T2), [T2,T3), [T3,inf); RRmin/RRmax in s, "
        "agreement to the paper's 3 decimals), for NN-cleaned and raw intervals.",
    )

    lam_cf, ll_cf, face = closed_form_mle(window.rr, T_PAPER)
    rows = [{"method": f"closed form ({face}), density [16]", **_lam_row(lam_cf, T_PAPER, ll_cf)}]
    starts = [(1.0, 1.0, 1.0), (5.0, 1.0, 0.1), (0.5, 5.0, 2.0)]
    for lik in ("density", "censored"):
        model = ConstantRates(likelihood=lik)
        lam_num, ll_num = numerical_mle(model, window, T_PAPER, starts)
        label = f"numerical L-BFGS-B + Nelder-Mead, {lik}" + (
            " (bins of 1/128 s)" if lik == "censored" else " [16]"
        )
        rows.append({"method": label, **_lam_row(lam_num, T_PAPER, ll_num)})
        if lik == "density":
            check_ll = float(model.log_likelihood(np.concatenate([lam_cf, T_PAPER]), window))
    mtab = pd.DataFrame(rows)
    write_table(
        mtab,
        args.out,
        "mle_fixed_T",
        f"MLE of the rates (1/s) at the paper's fixed T = {T_PAPER} s, {RECORD} first "
        f"{N_BEATS} NN intervals; P_i = lam_i/Lam [21], mean RR [30] (s), log-likelihood. The "
        "closed form and the numerical maximum of the package's density likelihood must agree.",
    )

    post = posterior(window, quick=args.quick)
    write_table(
        post["table"],
        args.out,
        "posterior_free_T",
        f"Posterior of the constant-rate model with free thresholds on {RECORD}'s first "
        f"{N_BEATS} NN intervals ({post['settings']}).",
    )
    plot(window, lam_cf, post, args.out)
    write_json(
        args.out / "summary.json",
        {
            "record": RECORD,
            "n_beats": N_BEATS,
            "T_paper": T_PAPER,
            "paper": PAPER,
            "counts": ctab.to_dict(orient="records"),
            "mle": mtab.to_dict(orient="records"),
            "closed_form_vs_package_loglik": [ll_cf, check_ll],
            "posterior": post["table"].to_dict(orient="records"),
            "posterior_settings": post["settings"],
        },
    )
    return ctab, mtab, post["table"]


def _lam_row(lam, T, loglik):
    lam = np.asarray(lam, float)
    Lam = lam.sum()
    mean_rr = (1.0 + np.dot(lam, T)) / Lam
    return {
        **{f"lam_{c}": lam[i] for i, c in enumerate(CHANNELS)},
        **{f"P_{c}": lam[i] / Lam for i, c in enumerate(CHANNELS)},
        "mean_rr": mean_rr,
        "loglik": loglik,
    }


def posterior(window, *, quick: bool):
    """Fit the constant model (censored likelihood, free T) and tabulate the posterior."""
    from cardiotone.models.constant import ConstantRates

    fit = run_fit(ConstantRates(), window, seed=SEED, quick=quick or "single")
    table = fit.summary().reset_index().rename(columns={"index": "parameter"})
    conv = fit.convergence
    settings = (
        f"{describe_fit(quick or 'single')}; ConstantRates(thresholds='fixed', "
        f"likelihood='censored'), default priors; converged: {conv.converged}"
    )
    return {"table": table, "fit": fit, "settings": settings}


def plot(window, lam_cf, post, out):
    """Histogram of the 1000 intervals with the Eq. 16 density at the MLE and thresholds."""
    from cardiotone.models import _eq16

    fig, axes = figure(size=(6.5, 4))
    ax = axes[0][0]
    edges = np.arange(window.rr.min() - 1 / 256, window.rr.max() + 1 / 128, 1 / 128)
    ax.hist(window.rr, bins=edges, density=True, color="0.8", label="nsr001, 1000 NN intervals")
    r = np.linspace(0.45, 0.9, 900)
    ax.plot(r, np.exp(_eq16.logpdf(r, lam_cf, T_PAPER)), "C3", label="[16] at MLE, paper's T")
    draws = post["fit"].draws()
    pick = np.random.default_rng(SEED).choice(len(draws), size=min(400, len(draws)), replace=False)
    dens = np.nanmean(post["fit"].model.pdf(r, draws[pick]), axis=0)
    ax.plot(r, dens, "C0", label="[16] averaged over 400 posterior draws (free T)")
    for t in T_PAPER:
        ax.axvline(t, color="C3", ls=":", lw=1)
    ax.set_xlabel("RR (s)")
    ax.set_ylabel("density (1/s)")
    ax.legend(fontsize=7)
    save_figure(fig, out, "histogram_fit")


if __name__ == "__main__":
    main()
