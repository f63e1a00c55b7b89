"""Screens of the cohort windows without the race (analyses/10_model_adequacy.py): what shape
the race must produce (:func:`residual_shape`) and how much history the beats need
(:func:`order_screen`), each one table over all planned windows."""

from __future__ import annotations

import numpy as np
import pandas as pd
from _common import daytime_window, write_table


def residual_shape(name: str, seed: int) -> dict:
    """What shape the race must produce, read off the window without the race: the residual
    e_k of the least-squares AR(2) fit of RR_k on RR_{k-1}, RR_{k-2} (with intercept),
    fitted by maximum likelihood as Gaussian and as exponentially modified Gaussian (scipy's
    ``norm`` and ``exponnorm``: N(0, sigma^2) plus an Exp wait of mean 1 / Lam, the law of
    one race channel with a jittered threshold). The KS distance of each is that of the
    randomised PIT over RR_k's 1/128 s bin, against the band 1.36 / sqrt(M); the AR
    coefficients are estimated, so these are screens, not tests."""
    from scipy import stats

    import cardiotone
    from cardiotone.checks.goodness import ks_test

    win, _ = daytime_window(cardiotone.load_record(name, download=False))
    rr, half = win.rr, 0.5 * win.resolution
    y = rr[2:]
    design = np.column_stack([np.ones(y.size), rr[1:-1], rr[:-2]])
    e = y - design @ np.linalg.lstsq(design, y, rcond=None)[0]
    v = np.random.default_rng(seed + sum(map(ord, name))).random(e.size)

    def pit(dist):
        lo, hi = dist.cdf(e - half), dist.cdf(e + half)
        return lo + v * (hi - lo)

    gauss = stats.norm(*stats.norm.fit(e))
    K, loc, scale = stats.exponnorm.fit(e)
    exg = stats.exponnorm(K, loc, scale)
    return {
        "record": name,
        "group": "healthy" if name.startswith("nsr") else "CHF",
        "n": int(e.size),
        "sd_ms": 1e3 * float(e.std()),
        "skewness": float(stats.skew(e)),
        "jitter_ms": 1e3 * float(scale),
        "mean_wait_ms": 1e3 * float(K * scale),
        "dloglik_exg_vs_gauss": float(np.sum(exg.logpdf(e)) - np.sum(gauss.logpdf(e))),
        "ks_gauss": float(ks_test(pit(gauss)).distance),
        "ks_exgauss": float(ks_test(pit(exg)).distance),
        "ks_band": float(ks_test(pit(exg)).band),
    }


SCREEN_ORDERS = (1, 2, 4, 8, 16)


def order_screen(name: str) -> dict:
    """Which history order the window needs, read off it without the race: least-squares
    AR(p) fits of RR_k on RR_{k-1..k-p} (with intercept) for p in ``SCREEN_ORDERS``, on the
    same intervals (those with 16 contiguous predecessors), with their AIC (Gaussian
    residuals) and the lag-1 autocorrelation of the residuals against +-1.96/sqrt(M).

    Beside it the lag-1 autocorrelation of the successive differences RR_k - RR_{k-1} (-0.5
    for white RR; below that, neighbouring intervals anti-correlate) and the share of their
    variance that rounding the beat times to 1/128 s alone would give (6 d^2 / 12: each
    difference holds three rounding errors), to tell quantisation from physiology.
    """
    import cardiotone
    from cardiotone.models.conditioning import prepare_history

    win, _ = daytime_window(cardiotone.load_record(name, download=False))
    top = max(SCREEN_ORDERS)
    prep = prepare_history(win, top, "density", "order screen")
    y, m = prep.r, prep.r.size
    out = {"record": name, "group": "healthy" if name.startswith("nsr") else "CHF", "n": m}
    aic = {}
    for p in SCREEN_ORDERS:
        design = np.column_stack([np.ones(m), prep.X[:, :p]])
        e = y - design @ np.linalg.lstsq(design, y, rcond=None)[0]
        aic[p] = m * np.log(np.mean(e**2)) + 2 * (p + 1)
        out[f"acf1_ar{p}"] = float(np.corrcoef(e[:-1], e[1:])[0, 1])
    out["acf_band"] = 1.96 / np.sqrt(m)
    out["aic_order"] = int(min(aic, key=aic.get))
    d = np.diff(win.rr)[win.contiguous[1:]]
    out["rmssd_ms"] = 1e3 * float(np.sqrt(np.mean(d**2)))
    out["diff_acf1"] = float(np.corrcoef(d[:-1], d[1:])[0, 1])
    out["rounding_share"] = float(6 * win.resolution**2 / 12 / np.var(d))
    return out


def write_screens(names, out, seed: int) -> dict:
    """Write ``residual_shape.csv/.md`` and ``order_screen.csv/.md`` for the windows of
    ``names`` into ``out``; return their summaries (``summary.json``'s ``residual_shape`` and
    ``order_screen``)."""
    shape = pd.DataFrame([residual_shape(n, seed) for n in names])
    write_table(
        shape,
        out,
        "residual_shape",
        "Per window (all planned, no race fit): the least-squares AR(2) residual's sd and "
        "skewness, its maximum-likelihood exponentially modified Gaussian (jitter sd, mean "
        "wait) and the log-likelihood it gains over a Gaussian, and the KS distances of both "
        "(randomised PIT over the 1/128 s bins) against the 95% band.",
    )
    screen = pd.DataFrame([order_screen(n) for n in names])
    write_table(
        screen,
        out,
        "order_screen",
        "Per window (all planned, no race fit): lag-1 autocorrelation of the least-squares "
        f"AR(p) residuals for p in {SCREEN_ORDERS} (same intervals: those with 16 contiguous "
        "predecessors) against the band +-1.96/sqrt(M), the order of least AIC, RMSSD, the lag-1 "
        "autocorrelation of the successive differences, and the share of their variance that "
        "rounding the beat times to 1/128 s would give.",
    )
    inside = {p: screen[f"acf1_ar{p}"].abs() <= screen.acf_band for p in SCREEN_ORDERS}
    screen_summary = {
        "windows": len(screen),
        "acf1_inside_by_order": {p: float(inside[p].mean()) for p in SCREEN_ORDERS},
        "aic_order_counts": {int(k): int(v) for k, v in screen.aic_order.value_counts().items()},
        "diff_acf1_below_minus_half": float(np.mean(screen.diff_acf1 < -0.5)),
        "rounding_share_median": float(screen.rounding_share.median()),
        "rounding_share_max": float(screen.rounding_share.max()),
    }
    shape_summary = {
        "windows": len(shape),
        "ks_gauss_inside": float(np.mean(shape.ks_gauss <= shape.ks_band)),
        "ks_exgauss_inside": float(np.mean(shape.ks_exgauss <= shape.ks_band)),
        "exgauss_gain_over_2_nats": float(np.mean(shape.dloglik_exg_vs_gauss > 2.0)),
        "mean_wait_ms_median": float(shape.mean_wait_ms.median()),
        "mean_wait_ms_range": [float(shape.mean_wait_ms.min()), float(shape.mean_wait_ms.max())],
        "jitter_ms_median": float(shape.jitter_ms.median()),
    }
    return {"residual_shape": shape_summary, "order_screen": screen_summary}
