"""Figures of a fit: the only module that imports matplotlib.

Every function takes plain arrays (never a model or a fit, never a flag inside a computation),
builds a :class:`matplotlib.figure.Figure` without pyplot (so no global figure state, no GUI
backend and nothing left open) and returns it. :func:`png_bytes` renders one with Agg.
matplotlib is imported inside the functions so that ``import cardiotone`` stays light.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .units import display_unit

__all__ = [
    "CHANNEL_COLORS",
    "acf_plot",
    "ks_plot",
    "origin_plot",
    "pair_plot",
    "png_bytes",
    "ppc_plot",
    "pressure_plot",
    "rank_plot",
    "rr_histogram",
    "segment_ks_plot",
    "trace_plot",
    "track_plot",
]

#: Colours of the three channels (sympathetic, intrinsic, vagal), used in every figure.
CHANNEL_COLORS = {"sym": "#c0392b", "int": "#7f8c8d", "vag": "#2471a3"}
_CHAIN_CMAP = "tab10"


def _figure(width: float, height: float, *, layout: str | None = "constrained"):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout=layout)


def _panels(n: int, width: float, height: float):
    """A figure with ``n`` panels of ``width`` x ``height`` inches, three per row (the axes
    beyond ``n`` switched off); returns (figure, flat array of the ``n`` axes)."""
    ncols = min(3, n)
    nrows = -(-n // ncols)
    fig = _figure(width * ncols, height * nrows + 0.5)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_axis_off()
    return fig, axes[:n]


def png_bytes(fig, *, dpi: int = 100) -> bytes:
    """Render ``fig`` to PNG bytes with the Agg canvas (no display needed)."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _label(name: str) -> str:
    """Axis label with the display unit of a parameter (rates in spikes/s, times in ms)."""
    unit = display_unit(name)[0]
    return f"{name} ({unit})" if unit else name


def _scale(name: str) -> float:
    """Display factor of a parameter (thresholds are shown in ms)."""
    return display_unit(name)[1]


def _chain_colors(n: int):
    from matplotlib import colormaps

    cmap = colormaps[_CHAIN_CMAP]
    return [cmap(c % cmap.N) for c in range(n)]


def rr_histogram(
    rr,
    edges,
    band,
    *,
    band_label: str = "posterior predictive, 94% band",
    title: str = "RR intervals",
):
    """Histogram of the observed RR intervals (density) with a posterior-predictive band.

    Parameters
    ----------
    rr : array (N,)
        Observed intervals (s).
    edges : array (B+1,)
        Bin edges (s); for quantized data they should sit half-way between measurable values.
    band : array (3, B)
        Lower, central and upper predicted density (1/s) in each bin, e.g. quantiles over
        posterior draws of ``(F(edge_{b+1}) - F(edge_b)) / width_b``.
    """
    rr = np.asarray(rr, dtype=float)
    edges = np.asarray(edges, dtype=float)
    band = np.asarray(band, dtype=float)
    fig = _figure(7.5, 3.6)
    ax = fig.add_subplot()
    ms = edges * 1e3
    counts, _ = np.histogram(rr, bins=edges)
    density = counts / (rr.size * np.diff(edges))
    ax.stairs(density, ms, fill=True, color="0.75", label=f"observed (N = {rr.size})")
    ax.stairs(band[1], ms, color="k", lw=1.2, label="posterior predictive, median")
    ax.fill_between(
        ms,
        np.r_[band[0], band[0][-1]],
        np.r_[band[2], band[2][-1]],
        step="post",
        color="#e67e22",
        alpha=0.45,
        lw=0,
        label=band_label,
    )
    ax.set_xlabel("RR (ms)")
    ax.set_ylabel("density (1/s)")
    ax.set_title(title)
    ax.legend(frameon=False, fontsize=8)
    return fig


def trace_plot(draws: Mapping[str, np.ndarray], *, truth: Mapping[str, float] | None = None):
    """Trace (left) and per-chain marginal histograms (right) of each parameter.

    ``draws`` maps a parameter name to an array (chain, draw); ``truth`` (optional) marks known
    values with a dashed line.
    """
    names = list(draws)
    fig = _figure(9.0, 1.45 * len(names) + 0.6)
    axes = fig.subplots(len(names), 2, squeeze=False, width_ratios=(3, 1))
    for row, name in enumerate(names):
        x = np.asarray(draws[name], dtype=float) * _scale(name)
        colors = _chain_colors(x.shape[0])
        bins = np.histogram_bin_edges(x, bins=40)
        for c in range(x.shape[0]):
            axes[row, 0].plot(x[c], color=colors[c], lw=0.5, alpha=0.8)
            axes[row, 1].hist(x[c], bins=bins, histtype="step", color=colors[c], density=True)
        if truth is not None and name in truth:
            t = truth[name] * _scale(name)
            axes[row, 0].axhline(t, color="k", ls="--", lw=1)
            axes[row, 1].axvline(t, color="k", ls="--", lw=1)
        axes[row, 0].set_ylabel(_label(name), fontsize=8)
        axes[row, 1].set_yticks([])
    axes[-1, 0].set_xlabel("draw (after burn-in and thinning)")
    axes[-1, 1].set_xlabel("value")
    fig.suptitle("Trace per chain" + (" (dashed: true value)" if truth else ""))
    return fig


def rank_plot(draws: Mapping[str, np.ndarray], *, bins: int = 20):
    """Rank plots: histograms, per chain, of each draw's rank among all chains' draws.

    Uniform histograms mean the chains explore the same distribution (Vehtari et al. 2021).
    ``draws`` maps a parameter name to an array (chain, draw).
    """
    from scipy.stats import rankdata

    names = list(draws)
    first = np.asarray(draws[names[0]])
    n_chain = first.shape[0]
    colors = _chain_colors(n_chain)
    fig, axes = _panels(len(names), 3.2, 2.2)
    for ax, name in zip(axes, names, strict=True):
        x = np.asarray(draws[name], dtype=float)
        ranks = rankdata(x, axis=None).reshape(x.shape)
        edges = np.linspace(0.5, x.size + 0.5, bins + 1)
        expected = x.shape[1] / bins
        for c in range(n_chain):
            counts, _ = np.histogram(ranks[c], bins=edges)
            ax.stairs(counts, edges, color=colors[c], lw=1, baseline=None)
        ax.axhline(expected, color="k", ls=":", lw=1)
        ax.set_ylim(0, None)
        ax.set_title(name, fontsize=9)
        ax.set_yticks([])
    fig.suptitle(f"Rank plots ({bins} bins; dotted: uniform expectation)")
    return fig


def pair_plot(
    draws: Mapping[str, np.ndarray],
    *,
    truth: Mapping[str, float] | None = None,
    max_points: int = 1500,
    rng=None,
):
    """Pairwise scatter (lower triangle) and marginal histograms (diagonal) of the draws.

    ``draws`` maps names to arrays of any shape holding the same number of draws; at most
    ``max_points`` of them (chosen with ``rng``) are drawn in the scatter panels.
    """
    from ._validate import as_rng

    names = list(draws)
    flat = np.stack([np.ravel(draws[n]).astype(float) * _scale(n) for n in names])
    idx = np.arange(flat.shape[1])
    if idx.size > max_points:
        idx = np.sort(as_rng(rng).choice(idx, size=max_points, replace=False))
    k = len(names)
    fig = _figure(1.55 * k + 0.6, 1.55 * k + 0.6, layout=None)  # constrained: slow on k^2 axes
    fig.subplots_adjust(left=0.1, bottom=0.1, right=0.98, top=0.94, wspace=0.25, hspace=0.25)
    axes = fig.subplots(k, k, squeeze=False)
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if j > i:
                ax.set_axis_off()
                continue
            if i == j:
                ax.stairs(*np.histogram(flat[i], bins=40), fill=True, color="0.45")
                ax.set_yticks([])
            else:
                ax.scatter(flat[j, idx], flat[i, idx], s=1.5, alpha=0.35, color="#1f4e79", lw=0)
            if truth is not None and names[j] in truth:
                ax.axvline(truth[names[j]] * _scale(names[j]), color="#c0392b", ls="--", lw=0.9)
            if truth is not None and i != j and names[i] in truth:
                ax.axhline(truth[names[i]] * _scale(names[i]), color="#c0392b", ls="--", lw=0.9)
            ax.tick_params(labelsize=6)
            if i == k - 1:
                ax.set_xlabel(_label(names[j]), fontsize=7)
            if j == 0 and i > 0:
                ax.set_ylabel(_label(names[i]), fontsize=7)
    fig.suptitle(
        "Pair plot of the posterior" + (" (red dashed: true value)" if truth is not None else "")
    )
    return fig


def origin_plot(
    times, rr, probs, *, channels: Sequence[str] = ("sym", "int", "vag"), zoom: int = 120
):
    """Per-beat origin probabilities over time.

    Three panels: the RR series; the probabilities (stacked) as a running mean over
    ``max(1, N // 100)`` beats across the whole series; and the first ``zoom`` beats one bar
    each, where every beat's own probabilities can be read.

    Parameters
    ----------
    times : array (N,)
        Time of each beat (s).
    rr : array (N,)
        The intervals (s).
    probs : array (N, 3)
        Posterior mean probability that beat k came from each channel.
    """
    t = np.asarray(times, dtype=float)
    scale, unit = (60.0, "min") if t[-1] - t[0] > 600 else (1.0, "s")
    rr = np.asarray(rr, dtype=float)
    probs = np.asarray(probs, dtype=float)
    n = probs.shape[0]
    colors = [CHANNEL_COLORS[c] for c in channels]
    w = max(1, n // 100)
    kernel = np.ones(w) / w
    smooth = np.stack([np.convolve(probs[:, j], kernel, mode="valid") for j in range(3)])
    ts = np.convolve(t, kernel, mode="valid") / scale
    fig = _figure(9.0, 6.6)
    top, mid, low = fig.subplots(3, 1, height_ratios=(1, 1.2, 1.2))
    top.plot(t / scale, rr * 1e3, color="k", lw=0.5)
    top.set_ylabel("RR (ms)")
    top.set_xlabel(f"time ({unit})")
    mid.stackplot(ts, smooth, colors=colors, labels=list(channels), lw=0)
    mid.set_ylim(0, 1)
    mid.set_xlim(top.get_xlim())
    mid.set_ylabel("P(origin | RR)")
    mid.set_xlabel(f"time ({unit}); running mean over {w} beat{'s' if w > 1 else ''}")
    mid.legend(loc="upper right", ncols=3, fontsize=8, framealpha=0.85)
    k = min(n, zoom)
    edges = np.arange(k + 1) - 0.5
    cum = np.cumsum(probs[:k], axis=1)
    for j in range(3):
        base = cum[:, j - 1] if j else np.zeros(k)
        low.stairs(cum[:, j], edges, baseline=base, fill=True, color=colors[j], lw=0)
    low.set_xlim(-0.5, k - 0.5)
    low.set_ylim(0, 1)
    low.set_ylabel("P(origin | RR)")
    low.set_xlabel(f"beat (first {k}, one bar each)")
    fig.suptitle("Per-beat origin probabilities (posterior mean)")
    return fig


def ks_plot(u, *, distances=None):
    """Time-rescaling KS plot: empirical CDF of u minus the uniform CDF, with the 95% band.

    Parameters
    ----------
    u : array (N,)
        Rescaled intervals at one posterior draw (Uniform(0, 1) under the model).
    distances : array, optional
        KS distances over posterior draws, shown as a histogram in a second panel.
    """
    u = np.sort(np.asarray(u, dtype=float))
    n = u.size
    band = 1.36 / np.sqrt(n)
    fig = _figure(9.0 if distances is not None else 5.5, 3.6)
    axes = fig.subplots(1, 2 if distances is not None else 1, squeeze=False)[0]
    ax = axes[0]
    ecdf = np.arange(1, n + 1) / n
    ax.plot(u, ecdf - u, color="k", lw=1, label="empirical CDF - uniform")
    ax.axhspan(-band, band, color="#27ae60", alpha=0.2, label=f"95% band 1.36/sqrt(N), N = {n}")
    ax.axhline(0, color="0.4", lw=0.6)
    ax.set_xlim(0, 1)
    ax.set_xlabel("u (model quantile)")
    ax.set_ylabel("ECDF(u) - u")
    ax.legend(fontsize=8, frameon=False)
    ax.set_title("Time-rescaling KS plot (one posterior draw)", fontsize=10)
    if distances is not None:
        d = np.asarray(distances, dtype=float)
        axes[1].stairs(*np.histogram(d, bins=30), fill=True, color="0.5")
        axes[1].axvline(band, color="#27ae60", lw=1.5, label="95% critical value")
        axes[1].set_xlabel("KS distance")
        axes[1].set_yticks([])
        axes[1].set_title(f"KS distance over {d.size} posterior draws", fontsize=10)
        axes[1].legend(fontsize=8, frameon=False)
    return fig


def acf_plot(lags, acf, band: float, *, title: str = "Autocorrelation of Phi^-1(u_k)"):
    """Autocorrelation against lag with the +-``band`` (95%) lines."""
    lags = np.asarray(lags)
    acf = np.asarray(acf, dtype=float)
    fig = _figure(7.5, 3.0)
    ax = fig.add_subplot()
    ax.vlines(lags, 0, acf, color="#1f4e79", lw=1.5)
    ax.plot(lags, acf, "o", color="#1f4e79", ms=3)
    ax.axhspan(-band, band, color="#27ae60", alpha=0.2, label=f"+-{band:.3f} (1.96/sqrt(N))")
    ax.axhline(0, color="0.4", lw=0.6)
    ax.set_xlabel("lag (beats)")
    ax.set_ylabel("autocorrelation")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, frameon=False)
    return fig


def pressure_plot(
    times,
    series: Mapping[str, np.ndarray],
    sensed: str,
    grid,
    curves: Mapping[str, np.ndarray],
    *,
    band_label: str = "90% band",
):
    """The per-beat pressures of a record and the sigmoids fitted to them.

    Parameters
    ----------
    times : array (N,)
        Beat times (s) of the intervals.
    series : mapping of str to array (N,)
        Per-beat pressures (mmHg) by kind ("systolic", "mean").
    sensed : str
        The kind the model senses: drawn bold, and marked as a rug under the curves.
    grid : array (G,)
        Pressures (mmHg) at which the curves are given.
    curves : mapping of str to array (3, G)
        Lower band edge, median and upper band edge of ``T_S``, ``T_P`` (tones, 0-1),
        ``lam_sym`` and ``lam_vag`` (rates, 1/s) over ``grid``.
    band_label : str
        What the bands are, for the legends.
    """
    t = np.asarray(times, dtype=float) / 60.0
    grid = np.asarray(grid, dtype=float)
    fig = _figure(14.0, 3.8)
    axes = fig.subplots(1, 3)
    ax = axes[0]
    for kind, p in series.items():
        bold = kind == sensed
        label = f"{kind}" + (" (sensed by the model)" if bold else "")
        ax.plot(t, p, lw=0.9 if bold else 0.6, alpha=1.0 if bold else 0.6, label=label)
    ax.set_xlabel("time (min)")
    ax.set_ylabel("pressure (mmHg)")
    ax.set_title("Per-beat arterial pressure the fit used", fontsize=10)
    ax.legend(fontsize=8, frameon=False)
    panels = (
        (axes[1], (("T_S", "T_S(P)", "sym"), ("T_P", "T_P(P)", "vag")), "tone (0-1)"),
        (
            axes[2],
            (("lam_sym", "SYM T_S(P)", "sym"), ("lam_vag", "PARASYM T_P(P)", "vag")),
            "rate (spikes/s)",
        ),
    )
    rug = np.asarray(series[sensed], dtype=float)
    for ax, keys, ylabel in panels:
        for key, label, channel in keys:
            lo, med, hi = np.asarray(curves[key], dtype=float)
            color = CHANNEL_COLORS[channel]
            ax.fill_between(grid, lo, hi, color=color, alpha=0.25, lw=0)
            ax.plot(grid, med, color=color, lw=1.5, label=f"{label}, median ({band_label})")
        ax.plot(rug, np.zeros_like(rug), "|", color="k", ms=8, alpha=0.3, label="observed P")
        ax.set_xlabel(f"sensed {sensed} pressure P (mmHg)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, frameon=False)
    axes[1].set_title("Fitted sigmoids", fontsize=10)
    axes[2].set_title("Fitted rates", fontsize=10)
    return fig


def ppc_plot(predicted: Mapping[str, np.ndarray], observed: Mapping[str, float]):
    """Posterior-predictive distribution of each statistic with the observed value marked.

    ``predicted`` maps a statistic's name to its values over predictive series; ``observed``
    maps the same names to the record's value.
    """
    names = list(predicted)
    fig, axes = _panels(len(names), 3.3, 2.5)
    for ax, name in zip(axes, names, strict=True):
        x = np.asarray(predicted[name], dtype=float)
        x = x[np.isfinite(x)]
        obs = float(observed[name])
        ax.set_title(name, fontsize=9)
        ax.set_yticks([])
        if x.size == 0 or not np.isfinite(obs):
            ax.text(0.5, 0.5, "no finite values", ha="center", transform=ax.transAxes)
            continue
        lo, hi = min(x.min(), obs), max(x.max(), obs)
        pad = 0.05 * (hi - lo) if hi > lo else 0.5 * abs(hi) + 1e-3
        ax.stairs(*np.histogram(x, bins=30, range=(lo - pad, hi + pad)), fill=True, color="0.6")
        ax.axvline(obs, color="#c0392b", lw=2, label="observed")
    axes[0].legend(fontsize=8, frameon=False)
    fig.suptitle("Posterior-predictive checks (grey: simulated records; red: observed)")
    return fig


def _night(ax, night) -> None:
    if night is not None:
        ax.axvspan(*night, color="#5d6d7e", alpha=0.15, lw=0)


def track_plot(
    hours,
    hr,
    bands: Mapping[str, tuple],
    *,
    night: tuple[float, float] | None = None,
    hr_label: str = "HR",
):
    """Panels over a record's time axis: heart rate, then each tracked quantity's median
    with its band.

    Parameters
    ----------
    hours : array (n,)
        Time of each plotted point, hours since the series start.
    hr : array (n,)
        Heart rate (beats/min) at those points.
    bands : mapping of str to (q_low, median, q_high)
        Arrays (n,) per quantity, in stored units (NaN where not tracked: the line breaks).
    night : (start_h, stop_h), optional
        Shaded in every panel.
    hr_label : str
        Legend text of the HR line (say how it was smoothed).
    """
    names = list(bands)
    fig = _figure(10.0, 1.9 * (len(names) + 1) + 0.4)
    axes = fig.subplots(len(names) + 1, 1, sharex=True, squeeze=False)[:, 0]
    axes[0].plot(hours, hr, color="k", lw=0.6, label=hr_label)
    axes[0].set_ylabel("HR (beats/min)")
    _night(axes[0], night)
    axes[0].legend(fontsize=8, frameon=False, loc="upper right")
    colors = {"lam_sym": CHANNEL_COLORS["sym"], "lam_vag": CHANNEL_COLORS["vag"]}
    for ax, name in zip(axes[1:], names, strict=True):
        f = _scale(name)
        lo, med, hi = (np.asarray(x, dtype=float) * f for x in bands[name])
        c = colors.get(name, CHANNEL_COLORS["vag"] if name == "P_vag" else "#1f4e79")
        ax.fill_between(hours, lo, hi, color=c, alpha=0.25, lw=0, label="90% band (q05-q95)")
        ax.plot(hours, med, color=c, lw=0.8, label="posterior median")
        ax.set_ylabel(_label(name), fontsize=9)
        _night(ax, night)
    axes[1].legend(fontsize=8, frameon=False, loc="upper right", ncols=2)
    axes[-1].set_xlabel("time since the series start (h)")
    return fig


def segment_ks_plot(mid_hours, ks, band, inside, *, night: tuple[float, float] | None = None):
    """KS distance of the one-step PIT per segment against its 95% band (a misfit segment
    is drawn red)."""
    mid_hours, ks, band = (np.asarray(x, dtype=float) for x in (mid_hours, ks, band))
    inside = np.asarray(inside, dtype=bool)
    fig = _figure(10.0, 3.0)
    ax = fig.add_subplot()
    _night(ax, night)
    ax.plot(mid_hours, band, color="#27ae60", lw=1.5, label="95% band 1.36/sqrt(n)")
    ax.plot(mid_hours[inside], ks[inside], "o", color="k", ms=3, label="inside")
    ax.plot(mid_hours[~inside], ks[~inside], "o", color="#c0392b", ms=3, label="outside")
    ax.set_ylim(0, None)
    ax.set_xlabel("segment midpoint, time since the series start (h)")
    ax.set_ylabel("KS distance")
    ax.legend(fontsize=8, frameon=False, ncols=3)
    return fig
