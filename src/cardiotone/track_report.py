"""The report of a tone trajectory (:class:`~cardiotone.tracking.Track`): ``report.html``,
``track.json`` and ``figures/*.png``.

:func:`track_report_content` computes every number once (JSON-ready) and the figures (PNG
bytes); :func:`write_track_report` writes them atomically, the page built with the posterior
report's helpers (:mod:`cardiotone._report_html`: style, escaping, tables, base64 images).
:func:`tracking_night_band` is the night window the report shades, public so that analyses
reuse the same rule.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from ._io import atomic_write
from .report import Report, _jsonable
from .units import display_unit

__all__ = [
    "EDGE_THRESHOLD",
    "HR_SMOOTH_BEATS",
    "NIGHT_CLOCK",
    "NIGHT_HOURS",
    "SEGMENT_SIZE",
    "smoothed_hr",
    "track_report_content",
    "tracking_night_band",
    "write_track_report",
]

NIGHT_CLOCK = (0.0, 6.0)  # clock hours of the night band when the record's start time is known
NIGHT_HOURS = 4.0  # width of the lowest-HR window otherwise
HR_SMOOTH_BEATS = 60  # running median of 60/RR shown as HR
SEGMENT_SIZE = 1000  # intervals per segment of the segment-wise KS
EDGE_THRESHOLD = 0.05  # share of the record with a band at the grid edge that is reported
MAX_POINTS = 4000  # plotted points per panel (the quantiles are thinned by a stride)
DAY = 86400.0


def _clock(seconds: float) -> str:
    s = int(round(seconds)) % int(DAY)
    return f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _lowest_hr(time_s: np.ndarray, rr: np.ndarray, width: float) -> tuple[float, float]:
    """[start, start + width) s of the lowest mean 60/RR over the intervals ending inside,
    the start sliding over every interval's start time."""
    hr = np.concatenate([[0.0], np.cumsum(60.0 / rr)])
    starts = time_s - rr
    ends = np.searchsorted(time_s, starts + width, side="right")
    ok = starts + width <= time_s[-1] + 1e-9
    if not ok.any():  # shorter than the window: the whole series
        return float(starts[0]), float(time_s[-1])
    i = np.arange(time_s.size)
    mean = np.where(ok, (hr[ends] - hr[i]) / np.maximum(ends - i, 1), np.inf)
    k = int(np.argmin(mean))
    return float(starts[k]), float(starts[k] + width)


def tracking_night_band(track, *, clock=NIGHT_CLOCK, hours: float = NIGHT_HOURS) -> dict:
    """The night band of a track, in its time axis (s since the series start).

    Rule ``"clock"``: when the record header gives its start time (``meta["base_time"]``),
    the clock hours ``clock`` (default 00:00-06:00) mapped onto the record, wrapping past
    midnight; if that night falls twice into the record (a start after midnight), the longer
    piece. Rule ``"lowest-hr"``: otherwise (or when no clock night falls into the record),
    the ``hours``-long window of lowest mean heart rate (mean of 60/RR over the intervals
    ending in it, the window's start sliding over every interval start); a series shorter
    than that is its whole length.

    Parameters
    ----------
    track : Track
    clock : (float, float)
        Start and stop clock hours of the night (stop may be below start: wraps midnight).
    hours : float
        Width of the lowest-HR window.

    Returns
    -------
    dict
        ``start_s``, ``stop_s``, ``rule`` (``"clock"`` or ``"lowest-hr"``) and
        ``description``, one sentence saying the rule and the band's times.
    """
    t, rr = np.asarray(track.time_s, dtype=float), np.asarray(track.rr, dtype=float)
    t_lo, t_hi = float(t[0] - rr[0]), float(t[-1])
    base = track.meta.get("base_time")
    fmt = f"{t_lo / 3600:.2f}"
    if base:
        h, m, s = (int(x) for x in base.split(":"))
        start_clock = h * 3600 + m * 60 + s + track.meta.get("series_start_s", 0.0)
        a, b = (3600.0 * c for c in clock)
        length = (b - a) % DAY or DAY
        first = (a - start_clock) % DAY - DAY  # a night start at or before time 0
        pieces = []
        while first < t_hi:
            lo, hi = max(first, t_lo), min(first + length, t_hi)
            if hi > lo:
                pieces.append((lo, hi))
            first += DAY
        if pieces:
            lo, hi = max(pieces, key=lambda p: p[1] - p[0])
            return {
                "start_s": lo,
                "stop_s": hi,
                "rule": "clock",
                "description": (
                    f"Night band by the clock: {_clock(a)}-{_clock(b)} at the record's start "
                    f"time {base} (WFDB header) is {lo / 3600:.2f}-{hi / 3600:.2f} h of the "
                    f"series (clock {_clock(start_clock + lo)}-{_clock(start_clock + hi)})."
                ),
            }
        why = f"the clock night {_clock(a)}-{_clock(b)} does not fall into the series"
    else:
        why = "the record header gives no start time"
    lo, hi = _lowest_hr(t, rr, 3600.0 * hours)
    whole = hi - lo < 3600.0 * hours
    return {
        "start_s": lo,
        "stop_s": hi,
        "rule": "lowest-hr",
        "description": (
            f"Night band by the lowest heart rate ({why}): "
            + (
                f"the series ({fmt}-{hi / 3600:.2f} h) is shorter than {hours:g} h, so the band "
                "is all of it."
                if whole
                else f"the {hours:g}-h window of lowest mean 60/RR is {lo / 3600:.2f}-"
                f"{hi / 3600:.2f} h of the series."
            )
        ),
    }


def smoothed_hr(rr, beats: int = HR_SMOOTH_BEATS) -> np.ndarray:
    """60/RR (beats/min) under a centred running median over ``beats`` intervals."""
    from scipy.ndimage import median_filter

    return median_filter(60.0 / np.asarray(rr, dtype=float), size=beats, mode="nearest")


# --------------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------------


def _segment_ks(track) -> dict[str, Any]:
    table = track.segment_ks(size=SEGMENT_SIZE)
    n = len(table)
    share = float(table["inside"].mean()) if n else None
    sentence = (
        f"{int(table['inside'].sum())} of {n} segments of {SEGMENT_SIZE} intervals "
        f"({share:.0%}) have a KS distance inside the 95% band; about 95% would if the model "
        "held."
        if n
        else f"The series has fewer than {SEGMENT_SIZE} intervals with a PIT: no segment-wise KS."
    )
    return {
        "share_inside": share,
        "n_segments": n,
        "sentence": sentence,
        "rows": table.to_dict(orient="records"),
        "note": "KS distance of the one-step-ahead randomised PIT u_k (the predictive mixture "
        f"over the grid, before interval k) over consecutive {SEGMENT_SIZE}-interval segments "
        "of the intervals with a PIT (the last partial segment dropped); the band is the "
        "asymptotic 95% critical value 1.36/sqrt(n). The static parameters and the walk sd "
        "are plug-in estimates, so the band is slightly wide for a perfect model.",
    }


def _and(names) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    names = list(names)
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"


def _identified(track) -> dict[str, Any]:
    from .tracking import SIGMA_RANGE

    meta = track.meta
    lines = []
    for name, edge in meta["edge_mass"].items():
        lo, hi = meta["grid"][name][:2]
        unit, f = display_unit(name)
        for side, share, bound in (("low", edge["low"], lo), ("high", edge["high"], hi)):
            if share > EDGE_THRESHOLD:
                lines.append(
                    f"{name}: for {share:.0%} of the tracked intervals the 90% band is pressed "
                    f"against the {side} edge of the grid ({bound * f:.4g} {unit}; the grid "
                    "spans the static estimate +-span times the axis scale in log, cut to the "
                    "prior's and the model's support), so "
                    f"{name} is not identified there: the data only bound it from one side."
                )
        if not any(s > EDGE_THRESHOLD for s in edge.values()):
            lines.append(
                f"{name}: its 90% band stays off the grid edges for at least "
                f"{1 - EDGE_THRESHOLD:.0%} of the record (low edge {edge['low']:.1%}, high "
                f"{edge['high']:.1%})."
            )
    for name, s in track.sigma.items():
        if s <= SIGMA_RANGE[0] * 1.01:
            lines.append(
                f"{name}: the walk sd sits at the lower end of its search range "
                f"({SIGMA_RANGE[0]:g} per beat): the marginal likelihood on the subsample prefers "
                "the least movement it may have, so slow drifts of this rate are not resolved; "
                "steps in its trajectory are moves between neighbouring grid cells."
            )
        elif s >= SIGMA_RANGE[1] * 0.99:
            lines.append(
                f"{name}: the walk sd sits at the upper end of its search range "
                f"({SIGMA_RANGE[1]:g} per beat): the trajectory follows beat-to-beat noise."
            )
    held = [n for n in ("lam_sym", "lam_int", "lam_vag") if n in track.static]
    if held:
        values = ", ".join(f"{n} = {track.static[n]:.4g} /s" for n in held)
        lines.append(
            f"Not tracked: {values}, held at their static estimates through the whole record. "
            f"P_vag moves only through the tracked {_and(meta['tracked'])}."
        )
    rate = [n for n in meta["tracked"] if n.startswith("lam_")]
    if rate and "jitter" in meta["tracked"]:
        lines.append(
            f"The tracked rate {rate[0]} is the exponential wait of its channel's interval, "
            "beside the threshold and the jitter. Which channel carries the beats is not "
            "identified by this model: the static search's ends on nsr001 put the vagal, the "
            "intrinsic or the sympathetic channel there with the others nearly silent "
            "(tracking.default_tracked), so the channel's name is a label of the race, not a "
            "measured sympathetic or vagal tone. The page says nothing about how the "
            "sympathetic or vagal tone moves."
        )
    elif any(n in track.static for n in ("lam_sym", "lam_vag")):
        lines.append(
            "The nerve rates held static are not identified by window fits of this model "
            "(analyses/10): the page says nothing about how the sympathetic or vagal tone moves."
        )
    gaps = meta.get("long_gaps", [])
    lines.append(
        f"{meta.get('impossible_intervals', 0)} intervals no grid point could produce "
        "(probability 0 under the static parameters) were not used to update the filter."
    )
    lines.append(
        f"{len(gaps)} cleaning gaps longer than max_gap = {meta['settings']['max_gap']:g} s "
        f"split the trajectory into {len(track.segments)} tracked segment(s)"
        + (
            " (gaps after "
            + ", ".join(f"{g['after_s'] / 3600:.2f} h ({g['gap_s']:.0f} s)" for g in gaps)
            + ")."
            if gaps
            else "."
        )
    )
    return {"lines": lines, "long_gaps": gaps}


def _settings(track, night: Mapping[str, Any], stride: int) -> list[tuple[str, Any, str]]:
    s = track.meta["settings"]
    return [
        ("method", track.meta.get("method"), "estimator of the trajectories"),
        ("grid", s["grid"], "grid points per tracked parameter"),
        (
            "span",
            s["span"],
            "half-width of each grid axis around the static estimate, log "
            "units times the axis scale",
        ),
        ("fit_beats", s["fit_beats"], "subsample intervals for the static parameters and sigma"),
        ("max_gap", s["max_gap"], "s; a longer cleaning gap splits the trajectory"),
        ("min_segment", s["min_segment"], "segments with fewer intervals are not tracked"),
        ("block", s["block"], "intervals per likelihood block"),
        ("entropy (seed)", s["entropy"], "seeds the static mode search and the randomised PIT"),
        ("bands", "q05, median, q95", "quantiles of the smoothed posterior, per interval"),
        ("HR smoothing", f"{HR_SMOOTH_BEATS}-beat running median", "of 60/RR, centred"),
        ("plot stride", stride, "every stride-th interval is plotted (the tables use all)"),
        ("segment KS", f"{SEGMENT_SIZE} intervals", "per segment; band 1.36/sqrt(n)"),
        ("night rule", night["rule"], night["description"]),
        ("edge threshold", EDGE_THRESHOLD, "share of the record at a grid edge that is reported"),
    ]


def _figures(track, night, stride) -> dict[str, Any]:
    from . import plotting

    t = track.time_s[::stride] / 3600
    hr = smoothed_hr(track.rr)[::stride]
    shown = [n for n in (*track.meta["tracked"], "P_vag") if n in track.parameters]
    bands = {
        n: tuple(track.quantiles[track.parameters.index(n), ::stride, i] for i in (0, 1, 2))
        for n in shown
    }
    band_h = (night["start_s"] / 3600, night["stop_s"] / 3600)
    figs = {
        "track": plotting.track_plot(
            t, hr, bands, night=band_h, hr_label=f"60/RR, {HR_SMOOTH_BEATS}-beat running median"
        )
    }
    seg = track.segment_ks(size=SEGMENT_SIZE)
    if len(seg):
        figs["segment_ks"] = plotting.segment_ks_plot(
            (seg["start_s"] + seg["stop_s"]) / 7200, seg["ks"], seg["band"], seg["inside"],
            night=band_h,
        )  # fmt: skip
    return figs


# --------------------------------------------------------------------------------------------
# the public functions
# --------------------------------------------------------------------------------------------


def track_report_content(
    track, *, command: str | None = None, timings: Mapping[str, float] | None = None
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """The numbers (JSON-ready; what ``track.json`` holds) and figures (PNG bytes by stem) of
    a track's report.

    Parameters
    ----------
    track : Track
        From :func:`cardiotone.track` or :func:`cardiotone.load_track`.
    command : str, optional
        The command line that produced it, for the reproducibility block.
    timings : mapping, optional
        Wall times (s) to record, e.g. ``{"track_s": ..., "report_s": ...}``.
    """
    from . import plotting

    meta = track.meta
    night = tracking_night_band(track)
    stride = max(1, track.rr.size // MAX_POINTS)
    dur = float(track.time_s[-1] - track.time_s[0] + track.rr[0])
    content = {
        "title": f"cardiotone tone trajectories: {meta.get('record', 'unnamed')} "
        f"(N = {track.rr.size})",
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "record": meta.get("record"),
        "n_intervals": int(track.rr.size),
        "duration_h": dur / 3600,
        "base_time": meta.get("base_time"),
        "model": meta.get("model_description"),
        "tracked": meta["tracked"],
        "settings": meta["settings"],
        "grid": meta["grid"],
        "sigma": track.sigma,
        "static": track.static,
        "log_marginal_likelihood": meta.get("log_marginal_likelihood"),
        "edge_mass": meta["edge_mass"],
        "impossible_intervals": meta.get("impossible_intervals"),
        "segments": track.segments.tolist(),
        "segment_ks": _segment_ks(track),
        "night_band": night,
        "identification": _identified(track),
        "settings_table": _settings(track, night, stride),
        "plot_stride": stride,
        # a resumed run's wall time counts only its own part
        "timings": dict(timings) if timings else {"track_s": meta.get("seconds")},
        "command": command,
        "cardiotone": meta.get("cardiotone"),
        "versions": meta.get("versions"),
        "data_sha256": meta.get("data_sha256"),
    }
    figs = _figures(track, night, stride)
    return content, {k: plotting.png_bytes(f) for k, f in figs.items()}


_CAPTIONS = {
    "track": "Top: heart rate (60/RR, {beats}-beat running median). Below: the posterior "
    "median (line) and 90% band (q05-q95, shaded) of each tracked parameter and of P_vag, the "
    "vagal share of the total rate, given the whole record (smoothed). Drawn: {drawn}. Grey: the "
    "night band ({rule} rule). Breaks are untracked stretches.",
    "segment_ks": "KS distance of the one-step-ahead PIT per {size}-interval segment (dots; "
    "red outside the band) against the 95% band 1.36/sqrt(n) (green). Grey: the night band.",
}


def _html(content: Mapping[str, Any], images: Mapping[str, str]) -> str:
    from ._report_html import _e, _table, document

    night, seg, ident = content["night_band"], content["segment_ks"], content["identification"]
    fill = {
        "beats": HR_SMOOTH_BEATS,
        "drawn": "every interval"
        if content["plot_stride"] == 1
        else f"every {content['plot_stride']}th interval",
        "rule": night["rule"],
        "size": SEGMENT_SIZE,
    }

    def figure(k: str) -> str:
        if k not in images:
            return ""
        return (
            f'<figure id="fig-{k}"><img alt="{_e(k)}" src="data:image/png;base64,{images[k]}">'
            f"<figcaption>{_e(_CAPTIONS[k].format(**fill))}</figcaption></figure>"
        )

    seg_rows = [
        (r["start_s"] / 3600, r["stop_s"] / 3600, r["n"], r["ks"], r["band"], r["inside"])
        for r in seg["rows"]
    ]
    static = [(k, v * display_unit(k)[1], display_unit(k)[0]) for k, v in content["static"].items()]
    sigma = [(k, v, "per beat, log units") for k, v in content["sigma"].items()]
    grid = [(k, lo, hi, int(n)) for k, (lo, hi, n) in content["grid"].items()]
    timings = ", ".join(f"{k} {v:.1f} s" for k, v in content["timings"].items() if v is not None)
    versions = ", ".join(f"{k} {v}" for k, v in (content["versions"] or {}).items())
    sections = [
        (
            "trajectories",
            "Trajectories",
            f'<p id="night-band">{_e(night["description"])}</p>\n'
            f"<p>{_e(content['model'])}; tracked {_e(', '.join(content['tracked']))}, the other "
            "parameters static. "
            f"{content['n_intervals']} intervals, {content['duration_h']:.2f} h.</p>"
            + figure("track"),
        ),
        (
            "fit",
            "Segment-wise goodness of fit",
            f'<p class="verdict {"ok" if (seg["share_inside"] or 0) >= 0.9 else "bad"}" '
            f'id="segment-ks-share">{_e(seg["sentence"])}</p>\n'
            + figure("segment_ks")
            + "<details><summary>Segment table</summary>"
            + _table(
                "segment-ks",
                ("start (h)", "stop (h)", "n", "KS", "band", "inside"),
                seg_rows,
                seg["note"],
            )
            + "</details>",
        ),
        (
            "identified",
            "What was and was not identified",
            '<ul id="identification">'
            + "".join(f"<li>{_e(line)}</li>" for line in ident["lines"])
            + "</ul>"
            + _table(
                "sigma",
                ("walk sd", "value", "unit"),
                sigma,
                "maximises the filter's "
                "marginal likelihood on the subsample (empirical Bayes, plug-in)",
            )
            + _table(
                "static",
                ("static parameter", "value", "unit"),
                static,
                "posterior mode of the constant-parameter model on the subsample (plug-in)",
            )
            + _table(
                "grid",
                ("tracked", "grid low", "grid high", "points"),
                grid,
                "grid range in the parameter's stored units (rates 1/s; thresholds and jitter "
                "s); axis scale 1 for a rate, about jitter / T for a threshold "
                "(tracking.axis_scales)",
            ),
        ),  # fmt: skip
        (
            "settings",
            "Settings",
            _table("settings", ("setting", "value", "meaning"), content["settings_table"])
            + f"<p>Log marginal likelihood (filter, all segments): "
            f"{content['log_marginal_likelihood']:.2f}.</p>",
        ),
        (
            "repro",
            "Reproducibility",
            f"<p>Command:</p><pre>{_e(content['command'] or 'n/a')}</pre><p>Data sha256: "
            f"<code>{_e(content['data_sha256'])}</code>. Timings: {_e(timings)}. cardiotone "
            f"{_e(content['cardiotone'])}; {_e(versions)}.</p>",
        ),
    ]
    return document(
        content["title"],
        content["created"],
        "Rates in spikes/s, times in ms, time axis in hours since the series start.",
        sections,
    )


def write_track_report(
    track, out_dir, *, command: str | None = None, timings: Mapping[str, float] | None = None
) -> Report:
    """Compute a track's report (:func:`track_report_content`, same options) and write
    ``report.html`` (figures embedded), ``track.json`` and ``figures/*.png`` into
    ``out_dir``, each file atomically."""
    out = Path(out_dir)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    content, images = track_report_content(track, command=command, timings=timings)
    paths = tuple(atomic_write(out / "figures" / f"{k}.png", v) for k, v in images.items())
    json_path = atomic_write(out / "track.json", json.dumps(_jsonable(content), indent=1))
    b64 = {k: base64.b64encode(v).decode("ascii") for k, v in images.items()}
    html_path = atomic_write(out / "report.html", _html(content, b64))
    return Report(html=html_path, json=json_path, figures=paths, content=content)
