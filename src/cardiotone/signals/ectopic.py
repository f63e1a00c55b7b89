"""Classes of detected intervals: normal, ectopic, missed, extra, long/short (Lipponen and
Tarvainen 2019), QRS morphology, and noise.

The interval classes come from NeuroKit2's implementation of Lipponen and Tarvainen's method
(``signal_fixpeaks(method="kubios")``, the method of Kubios HRV), run once on the detected
beats (not iterated: its indices must stay those of our beats). Its corrections are not used:
non-sinus intervals are excluded, not interpolated, as ``clean="nn"`` does for annotations.

Lipponen and Tarvainen's thresholds are 5.2 quartile deviations of the local dRR; with a
steady rhythm the beat times' own resolution (one sample) sets a floor under the quartile
deviation, else a change of one sample is called ectopic (:func:`timing_classes`).

Morphology adds what interval timing misses (bigeminy and frequent ventricular beats widen
the Lipponen-Tarvainen thresholds until a regular bigeminy passes as normal). Each beat's QRS
(+-60 ms) is correlated, per lead, with the median QRS of the sinus-template beats (not
premature, not ectopic by timing), at the shift within +-60 ms where it matches best; the
distance of a beat is how far its correlation falls below the template beats' first
quartile, in units of their interquartile range (floored at the correlation one sample of
fiducial jitter costs). So the threshold comes from each record's and lead's own
distribution, not from a fixed correlation. A beat is ventricular-like when

* it is beyond Tukey's far-out fence (3 IQR) on some lead **and** the RR pattern agrees: the
  interval before is over 15% shorter than the running median, or the interval after is over
  15% longer than the one before (the compensatory pause); or
* it is beyond 10 IQR on the lead whose template beats are most alike, whatever its timing
  (late-coupled ventricular beats and couplets, mitdb 208);

counting only the leads that are not noisy at that beat (:func:`noisy_leads`). Both intervals
touching a ventricular-like beat are excluded.

Why the shift: a beat sits at one lead's apex, and which lead places the beats changes from
window to window (where the reference lead is noise), and noise can move the apex; one QRS's
apexes on two leads are tens of ms apart. Compared at the placed sample, a run of sinus beats
placed by the other lead was "unlike" its template (mitdb 108, 1768-1780 s: 12 beats 40-60
ms off), and so was every beat whose apex noise had moved.

Why the noise gate: noise in the QRS band distorts a sinus QRS as much as an ectopic focus
does, and on the expert labels it was the main source of sinus intervals wrongly excluded
(mitdb 105, 1194-1340 s: slope noise 5-30 times the lead's typical, sinus beats correlating
down to -0.9 with their template). Where a lead is noisy its shape is not judged, and the
interval is judged by its timing alone. Below the gate the distance is divided by the
noise a stretch shares (:func:`local_noise`, when over the typical): the template beats'
spread is measured at the typical noise, and the correlation deficit noise causes grows
with its power (on mitdb 105 sinus beats 10-15 spreads out on the best lead at 1.2-1.9
times its typical noise were excluded by the far-out rule, which ignores timing; the
division took the N-N intervals wrongly excluded from 51 to 43, and cost 0.5-0.8 points of
the V-touching exclusion on 106 and 208; divided by each beat's own noise instead, wide
ventricular beats raising their own slopes, 106's fell to 91%).

Why the fiducials (:func:`fiducials`, applied by the detection before the classes): noise
on the placing lead moves the apex (mitdb 105: beats 50-130 ms from the expert's mark
where that lead was noisy), and the intervals then look premature or long-short. Where the
template matches of two leads agree on a place over 10 ms from the apex, the beat moves
there. On 105 that moved 29 beats, 28 of them nearer the expert's mark; sinus beats over
50 ms from it went from 44 to 22, kept N-N intervals over 20 ms off the expert's from 60 to
35, and N-N intervals wrongly excluded from 70 to 51 (to 43 with the noise division).

Interval ``j`` joins beat ``j`` and beat ``j + 1``. An ectopic or extra beat excludes both
intervals touching it; a missed beat or a long/short interval excludes the interval itself.

References
----------
J. A. Lipponen, M. P. Tarvainen, J. Med. Eng. Technol. 43 (2019) 173-181.
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = [
    "CLASSES",
    "REASONS",
    "classify",
    "fiducials",
    "local_noise",
    "noise_ratio",
    "noisy_leads",
    "premature",
    "sinus_template_beats",
    "template_correlation",
    "timing_classes",
    "template_distance",
]

#: Interval classes, in the order of precedence when several apply.
CLASSES = ("noise", "extra", "missed", "ectopic", "morphology", "longshort", "normal")
REASONS = {
    "noise": "touches a segment that is noise on every lead",
    "extra": "extra beat (Lipponen-Tarvainen)",
    "missed": "missed beat (Lipponen-Tarvainen)",
    "ectopic": "ectopic beat (Lipponen-Tarvainen)",
    "morphology": "QRS unlike the sinus template",
    "longshort": "long or short interval (Lipponen-Tarvainen)",
    "normal": "",
}
QRS_S = 0.06
LT_ALPHA = 5.2  # Lipponen and Tarvainen's threshold, in quartile deviations of dRR
FENCE_IQR = 3.0
STRONG_IQR = 10.0
PREMATURE = 0.15
#: The slopes of a QRS, a wide ventricular one too, lie within this of its apex (s).
NOISE_GAP_S = 0.1
#: Noise power, over the lead's typical, above which a lead's QRS shapes are not judged.
NOISE_RATIO = 2.0
#: Two leads' template matches within this (s) agree; an apex within it of them stays.
FIDUCIAL_TOL_S = 0.01


def timing_classes(beats, fs: float) -> dict[str, np.ndarray]:
    """Boolean masks over the intervals (len(beats) - 1) for the Lipponen-Tarvainen classes
    ``ectopic``, ``missed``, ``extra``, ``longshort``, and over the beats for ``ectopic_beat``.
    """
    import neurokit2 as nk

    beats = np.asarray(beats, dtype=np.int64)
    n_int = beats.size - 1
    out = {k: np.zeros(n_int, dtype=bool) for k in ("ectopic", "missed", "extra", "longshort")}
    out["ectopic_beat"] = np.zeros(beats.size, dtype=bool)
    if beats.size < 4:
        return out
    with warnings.catch_warnings():
        for cat in (RuntimeWarning, FutureWarning, DeprecationWarning):
            warnings.simplefilter("ignore", cat)
        art, _ = nk.signal_fixpeaks(beats, sampling_rate=fs, iterative=False, method="kubios")

    # NeuroKit2 indexes by peak: its rr[i] ends at peak i, i.e. our interval i - 1. An index
    # flagged "ectopic" is the peak after the ectopic beat (the middle of the dRR sign
    # pattern: with a premature beat at peak i - 1, rr[i - 1] is short and rr[i] long), so the
    # ectopic beat is peak i - 1 and the intervals touching it are ours i - 2 and i - 1. An
    # "extra" index is the extra peak itself (it ends the short interval).
    #
    # Lipponen and Tarvainen's threshold is 5.2 quartile deviations of the local |dRR|. With a
    # steady rhythm sampled at fs, |dRR| is mostly 0 or 1 sample, the quartile deviation
    # collapses to a fraction of a sample (or to zero), and one sample of change becomes
    # "ectopic". The quartile deviation cannot be finer than the beat times are, so a flag
    # stands only where the change of interval at it (or at the next peak) exceeds 5.2
    # samples: the threshold with the quartile deviation floored at one sample.
    d = np.diff(beats)
    step = np.full(beats.size + 1, np.inf)
    step[2:-1] = np.abs(np.diff(d))

    def resolved(i):
        return max(step[i], step[i + 1]) > LT_ALPHA

    def flag(key, k):
        if 0 <= k < n_int:
            out[key][k] = True

    art = {
        k: [i for i in map(int, art[k]) if resolved(i)]
        for k in ("ectopic", "missed", "extra", "longshort")
    }
    for i in art["ectopic"]:
        flag("ectopic", i - 2)
        flag("ectopic", i - 1)
        if i >= 1:
            out["ectopic_beat"][i - 1] = True
    for i in art["extra"]:
        flag("extra", i - 1)
        flag("extra", i)
        out["ectopic_beat"][min(i, beats.size - 1)] = True
    for i in art["missed"]:
        flag("missed", i - 1)
    # A long or short interval differs from the rhythm around it, not only from the interval
    # before it: next to an ectopic pair a sinus interval has a large dRR (the premature beat's
    # or the pause's) while it sits at the local median. The flag stands where the interval's
    # own distance from the running median is resolved (more than LT_ALPHA samples).
    off = np.abs(d - _local_median(d)) > LT_ALPHA
    for i in art["longshort"]:
        if 1 <= i <= n_int and off[i - 1]:
            flag("longshort", i - 1)
    return out


def _segments(beats, y, half):
    idx = np.clip(beats[:, None] + np.arange(-half, half + 1), 0, y.size - 1)
    return y[idx]


def _local_median(rr):
    """Running median of 21 intervals, one per interval."""
    import pandas as pd

    return pd.Series(rr).rolling(21, center=True, min_periods=1).median().to_numpy()


def sinus_template_beats(beats, fs: float, *, timing_ectopic=None) -> np.ndarray:
    """Beats that make the sinus template: not premature (the interval before is at least the
    running median of 21 intervals) and not ectopic by timing. With frequent ventricular
    beats (bigeminy) these are mostly the sinus beats after the pauses."""
    beats = np.asarray(beats, dtype=np.int64)
    rr = np.diff(beats).astype(float)
    before = np.r_[False, rr >= _local_median(rr)]
    if timing_ectopic is not None:
        before &= ~timing_ectopic
    return before if before.sum() >= 5 else np.ones(beats.size, dtype=bool)


def _unit(seg):
    """Rows with the mean removed, scaled to unit norm (zero rows stay zero)."""
    seg = seg - seg.mean(axis=1, keepdims=True)
    norm = np.linalg.norm(seg, axis=1, keepdims=True)
    return np.divide(seg, norm, out=np.zeros_like(seg), where=norm > 0)


def _matches(beats, leads, fs: float, template, reach: int):
    """One pass over the shifts of each beat's QRS window (+-QRS_S): per lead, the largest
    correlation with the template's median QRS within +-QRS_S, the template's one-sample
    jitter, and the shift within +-``reach`` samples where the correlation is largest."""
    beats = np.asarray(beats, dtype=np.int64)
    half = int(round(QRS_S * fs))
    corr = np.full((len(leads), beats.size), -np.inf)
    best = np.full((len(leads), beats.size), -np.inf)
    shift = np.zeros((len(leads), beats.size), dtype=np.int64)
    jitter = np.empty(len(leads))
    for k, y in enumerate(leads):
        tmpl = np.median(_unit(_segments(beats[template], y, half)), axis=0)
        tmpl = tmpl / max(np.linalg.norm(tmpl), 1e-12)
        for s in range(-max(half, reach), max(half, reach) + 1):
            c = _unit(_segments(beats + s, y, half)) @ tmpl
            if abs(s) <= half:
                corr[k] = np.maximum(corr[k], c)
            if abs(s) <= reach:
                better = c > best[k]
                best[k] = np.where(better, c, best[k])
                shift[k] = np.where(better, s, shift[k])
        a, b = tmpl[1:] - tmpl[1:].mean(), tmpl[:-1] - tmpl[:-1].mean()
        jitter[k] = 1.0 - a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12)
    return corr, jitter, shift


def template_correlation(beats, leads, fs: float, *, template):
    """Correlation of each beat's QRS (+-60 ms, mean removed) with the median QRS of the
    ``template`` beats, per lead, at the shift of the beat's window within +-60 ms where it is
    largest, shape (len(leads), len(beats)); and per lead the correlation the template loses
    against itself one sample off (the fiducial's own resolution)."""
    corr, jitter, _ = _matches(beats, leads, fs, template, 0)
    return corr, jitter


def fiducials(beats, fs: float, leads, *, reach_s: float = 0.15) -> np.ndarray:
    """The beats, each moved to where the sinus template matches its QRS, where two leads
    agree on that place and it lies over FIDUCIAL_TOL_S from the apex.

    Noise on the placing lead can take the detectors and the apex step (the largest
    deflection within 75 ms of a candidate): on mitdb 105 the beats 50-130 ms from the
    expert's mark were where that lead was noisy, and their intervals looked premature or
    long-short. The template match uses the whole QRS, not one sample, and a QRS is one
    instant on every lead, so where the best lead's match (the lead whose template beats are
    most alike, :func:`template_distance`) and another lead's agree within FIDUCIAL_TOL_S,
    that is where the QRS is. The search reaches ``reach_s``, the detection's tolerance for
    one beat (its MATCH_S); a match at the end of the search is no match. Elsewhere (a
    clean sinus beat, matched within FIDUCIAL_TOL_S of its apex; a beat the leads'
    matches disagree on) the apex stays, and one lead alone moves nothing (on 105,
    letting the best lead's match move a beat where it was like the template and the other
    lead disagreed moved 19 more beats and left the kept N-N intervals less accurate: rms
    error against the expert's 3.0 -> 4.1 samples).

    Ventricular beats move too where the two leads' matches agree, to the part of their QRS
    most like the sinus one: 136 on mitdb 106 (114 of them nearer the expert's mark) and 45
    on 208 (42 nearer); their intervals are excluded by their shape all the same (asking
    the match to be like the template as well kept them in place but moved fewer of 105's
    noisy sinus beats: N-N wrongly excluded 1.90% instead of 1.74%).

    Parameters
    ----------
    beats : array of int
        Beat sample indices (R apexes), increasing.
    fs : float
    leads : list of arrays
        Cleaned ECG leads.
    reach_s : float
        How far (s) the search for the match reaches either side of the beat.

    Returns
    -------
    ndarray of int
        The beats, moved or not, still increasing.
    """
    beats = np.asarray(beats, dtype=np.int64)
    if len(leads) < 2 or beats.size < 5:
        return beats
    template = sinus_template_beats(
        beats, fs, timing_ectopic=timing_classes(beats, fs)["ectopic_beat"]
    )
    reach = int(round(reach_s * fs))
    corr, jitter, shift = _matches(beats, leads, fs, template, reach)
    best = template_distance(corr, jitter, template)[1]
    tol = int(round(FIDUCIAL_TOL_S * fs))
    s = shift[best]
    agree = (np.abs(np.delete(shift, best, axis=0) - s) <= tol).any(axis=0)
    moved = np.where(agree & (np.abs(s) > tol) & (np.abs(s) < reach), beats + s, beats)
    clash = np.flatnonzero(np.diff(moved) <= 0)  # never reorder beats
    moved[clash] = beats[clash]
    moved[clash + 1] = beats[clash + 1]
    return moved


def noise_ratio(beats, leads, fs: float, *, template) -> np.ndarray:
    """Noise power around each beat, per lead, over the lead's typical, shape (len(leads),
    len(beats)).

    The noise is the mean square of the lead's first difference (its slopes) between the
    midpoints to the neighbouring beats, leaving out NOISE_GAP_S around each apex. The QRS is
    the steepest wave of the cycle, and P and T waves and baseline wander have small slopes,
    so what is left is muscle and electrode-motion noise in the QRS's own band. Each side of
    the beat is taken over its median at the ``template`` beats (a P wave lies before a sinus
    QRS, a T wave after), and the quieter side counts: a premature beat's side before holds
    the previous T wave and a ventricular beat's side after its own large T wave, while noise
    at the beat shows on both."""
    beats = np.asarray(beats, dtype=np.int64)
    gap = int(round(NOISE_GAP_S * fs))
    out = np.empty((len(leads), beats.size))
    for k, y in enumerate(leads):
        cs = np.r_[0.0, np.cumsum(np.diff(y, prepend=y[0]) ** 2)]
        mid = np.clip(np.r_[beats[0], (beats[1:] + beats[:-1]) // 2, beats[-1]], 0, y.size)
        sides = [_mean_square(cs, mid[:-1], beats - gap), _mean_square(cs, beats + gap, mid[1:])]
        out[k] = np.fmin(*(x / max(float(np.nanmedian(x[template])), 1e-300) for x in sides))
    return out


def _mean_square(cs, lo, hi):
    """Mean of the squares summed in ``cs`` over [lo, hi), NaN where empty."""
    lo = np.clip(lo, 0, cs.size - 1)
    hi = np.clip(hi, 0, cs.size - 1)
    n = hi - lo
    return np.where(n > 0, (cs[hi] - cs[lo]) / np.maximum(n, 1), np.nan)


def local_noise(ratio, template) -> np.ndarray:
    """The noise of :func:`noise_ratio` that a stretch shares, shape of ``ratio``: at each beat
    the smaller of its own and the larger at the nearest template beats before and after it.

    A wide ventricular QRS and its T wave raise the slopes around that beat alone, while the
    noise of a noisy stretch is around its sinus beats too; so noise counts where a neighbour
    agrees."""
    ti = np.flatnonzero(template)
    i = np.arange(ratio.shape[1])
    before = ti[np.clip(np.searchsorted(ti, i) - 1, 0, ti.size - 1)]
    after = ti[np.clip(np.searchsorted(ti, i, side="right"), 0, ti.size - 1)]
    return np.minimum(ratio, np.maximum(ratio[:, before], ratio[:, after]))


def noisy_leads(ratio, template) -> np.ndarray:
    """Where a lead is too noisy to judge a beat's QRS, shape of ``ratio``: its noise
    (:func:`noise_ratio`) is over NOISE_RATIO at the beat and at the nearest template beat
    before or after it (:func:`local_noise`).

    The template beats' spread, the scale of :func:`template_distance`, is measured at the
    lead's typical noise, and noise power is what widens it; at twice that power a sinus
    beat's distance is no longer on that scale (on a clean record, mitdb 100, 90% of the
    sinus beats are within 1.2 times the typical). Below that, :func:`classify` divides the
    distance by the local noise: additive noise of power P on a QRS of power S lowers its
    correlation with the template by about P / 2S, so the deficit a sinus beat shows, and its
    spread, grow in proportion to the noise power."""
    return local_noise(ratio, template) > NOISE_RATIO


def template_distance(corr, jitter, template) -> tuple[np.ndarray, int]:
    """How far below the template beats each beat's correlation falls, per lead, shape
    (len(leads), len(beats)), and the lead whose template beats are most alike.

    On each lead the distance is ``(Q1 - corr) / scale``, with Q1 the first quartile of the
    template beats' correlations and ``scale`` their interquartile range, or the correlation
    the template loses to one sample of fiducial jitter if larger. The scale follows each
    lead's spread: on a clean lead sinus beats correlate within a few thousandths and a
    ventricular beat falls tens of scales below; on a lead that is poor for the whole record
    the spread is wide and the lead judges little.

    The lead most alike is the one with the smallest interquartile range, not the smallest
    scale: the jitter floor measures how sharp the template is, not how alike its beats
    are, and it sets most leads' scale (mitdb 105: ranges 0.0031 and 0.0133, floored scales
    0.0130 and 0.0133, so that moving 25 beats swapped the leads and added 23 sinus
    intervals excluded by the far-out rule on the poorer lead)."""
    q1, q3 = np.quantile(corr[:, template], [0.25, 0.75], axis=1)
    scale = np.maximum(q3 - q1, jitter)
    return (q1[:, None] - corr) / scale[:, None], int(np.argmin(q3 - q1))


def premature(beats) -> np.ndarray:
    """Beats out of the sinus rhythm by timing: the interval before is shorter than the running
    median by more than PREMATURE, or the interval after is longer than the one before by more
    than PREMATURE (the compensatory pause, which holds in bigeminy too, where the median sits
    between the short and the long intervals)."""
    beats = np.asarray(beats, dtype=np.int64)
    rr = np.diff(beats).astype(float)
    med = _local_median(rr)
    before = np.r_[np.inf, rr]
    after = np.r_[rr, 0.0]
    return (before < (1 - PREMATURE) * np.r_[np.inf, med]) | (after > (1 + PREMATURE) * before)


def classify(beats, fs: float, leads, *, noise=()):
    """Class and exclusion reason of every interval between detected beats.

    Parameters
    ----------
    beats : array of int
        Beat sample indices, increasing.
    fs : float
    leads : list of arrays
        Cleaned ECG leads (for morphology); empty to skip it.
    noise : sequence of (start_s, end_s)
        Segments where no lead is usable; intervals touching one are ``noise``.

    Returns
    -------
    classes : ndarray of str (len(beats) - 1)
    reasons : ndarray of str, ``""`` for normal intervals
    """
    beats = np.asarray(beats, dtype=np.int64)
    n_int = max(beats.size - 1, 0)
    masks = timing_classes(beats, fs)
    masks["morphology"] = np.zeros(n_int, dtype=bool)
    if leads and beats.size >= 5:
        template = sinus_template_beats(beats, fs, timing_ectopic=masks["ectopic_beat"])
        corr, jitter = template_correlation(beats, leads, fs, template=template)
        z, best = template_distance(corr, jitter, template)
        ratio = noise_ratio(beats, leads, fs, template=template)
        z /= np.maximum(local_noise(ratio, template), 1.0)
        z[noisy_leads(ratio, template)] = -np.inf
        odd = ((z.max(axis=0) > FENCE_IQR) & premature(beats)) | (z[best] > STRONG_IQR)
        masks["morphology"] = odd[:-1] | odd[1:]
    nz = np.zeros(n_int, dtype=bool)
    t = beats / fs
    for a, b in noise:
        nz |= (t[1:] > a) & (t[:-1] < b)
    masks["noise"] = nz
    classes = np.full(n_int, "normal", dtype="U10")
    for c in reversed(CLASSES[:-1]):  # lowest precedence first, overwritten by higher ones
        classes[masks[c]] = c
    reasons = np.array([REASONS[c] for c in classes], dtype=object).astype(str)
    return classes, reasons
