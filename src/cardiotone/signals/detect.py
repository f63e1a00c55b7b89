"""Beats from ECG (and arterial pressure) by consensus of published detectors across leads.

No new QRS detector is written here. Each lead is run through wfdb.processing's XQRS and
NeuroKit2's detectors; an arterial-pressure channel adds its pulses (NeuroKit2's systolic-peak
finder), moved back by their median delay after the R wave. Then:

1. every candidate is moved to the R apex of its lead (the largest absolute deviation of the
   cleaned lead within +-75 ms), so detectors that mark the onset, the apex or the slope of
   the QRS agree to a sample or two;
2. in each 10 s window every voter (one detector on one lead, or the pressure pulses) gets a
   weight, its mean agreement with the other voters (the F1 of their matched beats within
   150 ms: the bSQI of Li, Clifford and Mark 2008, which the best entries of the 2014
   PhysioNet/CinC Challenge used to pick leads); a voter agreeing with nobody counts nothing;
3. candidates within 60 ms of one another form a cluster; a cluster is a beat when the
   weights of the voters in it reach half the window's total weight (weights raised to a
   high power, so a few good voters outvote many poor ones); the beat sits at the
   candidate of one lead, the reference lead (or a window's best where the reference lead
   is noise), since two leads' apexes can be 20-30 ms apart;
4. a window where no voter agrees with the others (best weight below ``min_quality``) is
   noise: its candidates are not beats and the intervals touching it are excluded, with the
   segment reported.
5. a beat gives way to a cluster 150-250 ms away (one QRS is one instant on every lead, and
   no second QRS follows in the refractory period) that two leads saw, where one lead alone
   saw the beat or where the rival's apex is larger on every lead, unless the rhythm objects
   (see ``vote._rivals``);
6. an interval over 1.3 local medians is searched for a rejected cluster that most of one
   lead's detectors took and another lead also shows (see ``vote._vote_rest``);
7. extra beats are dropped (``vote._drop_extra``) before step 5 and again after step 6: an
   artifact that took the detectors hides the beat 250-300 ms after it behind their own
   refractory periods; once the search-back has found that beat, the artifact splits a
   normal interval (mitdb 105's noise);
8. an interval still over 1.3 local medians is searched for a rejected cluster whose QRS is
   like the sinus beats' on every lead, in shape and size (``_sinus_search_back``: small
   sinus beats after tall ventricular ones, which the detectors' adaptive thresholds miss);
9. each beat moves to where the sinus template matches its QRS, where two leads' matches
   agree on a place over 10 ms from its apex (on mitdb 105, sinus beats whose apex noise
   had moved; see ``ectopic.fiducials``), before the intervals are classed.

References
----------
Q. Li, R. G. Mark, G. D. Clifford, Physiol. Meas. 29 (2008) 15-32 (bSQI); A. E. W. Johnson et
al., Physiol. Meas. 36 (2015) 1665 (the 2014 Challenge's multimodal detection); D. Makowski et
al., Behav. Res. Methods 53 (2021) 1689 (NeuroKit2); wfdb-python's XQRS.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from importlib.metadata import version

import numpy as np

from ..errors import BadInput
from ..records import CleaningReport, RRSeries
from . import _fastpaths
from . import ectopic as _ectopic
from .formats import Signal, choose_channels, read_signal
from .vote import (
    RIVAL_RHYTHM,
    RIVAL_S,
    RIVAL_VOTE,
    VOTE_POWER,
    _drop_extra,
    _in_long_intervals,
    _insert,
    _lead_votes,
    _lone,
    _placing,
    _refractory,
    _rivals,
    _search_back,
    _vote,
    _vote_rest,
    _weights,
)

__all__ = ["DETECTORS", "BeatDetection", "detect_beats"]

#: The detectors run on every lead: wfdb's XQRS and NeuroKit2's methods.
DETECTORS = ("xqrs", "neurokit", "pantompkins1985", "kalidas2017", "hamilton2002", "elgendi2010")
_NK_CLEAN = {"pantompkins1985", "hamilton2002", "elgendi2010"}  # own cleaning in NeuroKit2
_FAST = {"hamilton2002": _fastpaths.hamilton, "elgendi2010": _fastpaths.elgendi}
WINDOW_S = 10.0
APEX_S = 0.075
CLUSTER_S = 0.06
MATCH_S = 0.15
REFRACTORY_S = 0.25
SEARCH_BACK_PASSES = 8
#: A beat searched back by its shape has an apex at least this share of the sinus beats' on
#: every lead (:func:`_sinus_search_back`).
SINUS_SEARCH_BACK_SIZE = 0.12


@dataclass(frozen=True, eq=False)
class BeatDetection:
    """Beats detected in a signal and the classes of the intervals between them.

    Attributes
    ----------
    times : ndarray of float
        Seconds (from the start of the signal) of every detected beat, at the R apex, or
        where two leads' matches with the sinus template agree, over 10 ms from it.
    samples : ndarray of int
        The same beats as sample indices.
    fs : float
        Sampling frequency (Hz); the beat times are multiples of ``1 / fs``.
    excluded : ndarray of bool, shape (len(times) - 1,)
        True where the interval is not sinus-to-sinus (or touches noise).
    reasons : tuple of str, one per interval
        Why each interval is excluded (``""`` where kept).
    classes : ndarray of str, one per interval
        ``normal``, ``ectopic``, ``missed``, ``extra``, ``longshort``, ``morphology`` or
        ``noise`` (see :mod:`cardiotone.signals.ectopic`).
    votes : ndarray of float
        The weighted vote fraction each beat won (0.5..1); for a beat found by the search-back,
        or one that replaced a beat the vote took (its rival), the vote among the detectors of
        its best lead.
    noise : tuple of (float, float)
        Segments (s) judged noise on every lead: no beats are taken there.
    pressure : PressureBeats or None
        Per-beat systolic, mean and diastolic pressure when an arterial channel exists.
    channels : str
        Which channels were used and how they were chosen.
    provenance : dict
        Detectors, leads, settings, package versions, voter weights summary, timings.
    """

    times: np.ndarray
    samples: np.ndarray
    fs: float
    excluded: np.ndarray
    reasons: tuple[str, ...]
    classes: np.ndarray
    votes: np.ndarray
    noise: tuple[tuple[float, float], ...]
    pressure: object | None
    channels: str
    source: str
    record: str | None
    provenance: dict = field(default_factory=dict)

    @property
    def counts(self) -> dict[str, int]:
        """Number of intervals of each class."""
        names, n = np.unique(self.classes, return_counts=True)
        return {str(a): int(b) for a, b in zip(names, n, strict=True)}

    def rr(self) -> RRSeries:
        """The kept (sinus-to-sinus) intervals as an RRSeries, resolution 1/fs, ready for fit.

        Excluded intervals are left out, not interpolated (as ``clean="nn"`` does for
        annotations); ``cleaning`` reports how many and why.
        """
        keep = ~self.excluded
        if keep.sum() < 2:
            from ..errors import TooFewIntervals

            raise TooFewIntervals(
                f"{self.source}: {int(keep.sum())} sinus interval(s) detected; at least 2"
            )
        d = np.diff(self.samples)
        removed: dict[str, int] = {}
        for r in self.reasons:
            if r:
                removed[r] = removed.get(r, 0) + 1
        report = CleaningReport(
            rule="detected beats, non-sinus intervals excluded",
            n_annotations=int(self.samples.size),
            n_beats=int(self.samples.size),
            n_raw=int(d.size),
            n_kept=int(keep.sum()),
            removed=removed,
        )
        meta = {
            "source": self.source,
            "detection": self.channels,
            "units": f"detected beats at {self.fs:g} Hz",
            "provenance": self.provenance,
        }
        if self.pressure is not None:  # the pulse ejected during each kept interval
            meta["pressure"] = {
                "times": self.samples[1:][keep] / self.fs,
                "systolic": self.pressure.per_interval("systolic")[keep],
                "mean": self.pressure.per_interval("mean")[keep],
            }
        return RRSeries(
            times=self.samples[1:][keep] / self.fs,
            rr=d[keep] / self.fs,
            symbols=np.full(int(keep.sum()), "N"),
            fs=self.fs,
            resolution=1.0 / self.fs,
            record=self.record,
            meta=meta,
            cleaning=report,
        )

    def to_frame(self):
        """A DataFrame, one row per beat: time (s), sample, vote, and the class and reason of
        the interval ending at the beat (empty for the first)."""
        import pandas as pd

        cls = np.r_[[""], self.classes]
        why = ["", *self.reasons]
        frame = pd.DataFrame(
            {
                "time_s": self.times,
                "sample": self.samples,
                "vote": np.round(self.votes, 4),
                "interval_class": cls,
                "excluded": np.r_[False, self.excluded],
                "reason": why,
            }
        )
        if self.pressure is not None:
            for k in ("systolic", "mean", "diastolic"):
                frame[f"{k}_mmHg"] = np.round(getattr(self.pressure, k), 3)
        return frame

    def summary(self) -> str:
        """A few lines: beats, classes, noise, channels."""
        n_int = self.excluded.size
        lines = [
            f"detected {self.times.size} beats in {self.source} ({self.channels})",
            f"intervals {n_int}: kept {int((~self.excluded).sum())}, excluded "
            f"{int(self.excluded.sum())}",
        ]
        for k, v in sorted(self.counts.items()):
            if k != "normal":
                lines.append(f"  {k}: {v}")
        if self.noise:
            total = sum(b - a for a, b in self.noise)
            lines.append(f"noise on every lead: {len(self.noise)} segment(s), {total:.0f} s")
        d = self.provenance.get("dropped_leads")
        if d:
            lines.append("leads not used: " + "; ".join(f"{k} ({v})" for k, v in d.items()))
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# running the published detectors
# --------------------------------------------------------------------------------------------


def _quietly(fn, *args, **kwargs):
    """Call a third-party detector with its numeric and deprecation warnings silenced (XQRS
    and NeuroKit2 warn on flat stretches and on pandas API changes, not on our input)."""
    with warnings.catch_warnings():
        for cat in (RuntimeWarning, FutureWarning, DeprecationWarning, UserWarning):
            warnings.simplefilter("ignore", cat)
        return fn(*args, **kwargs)


def _xqrs(x, fs):
    from wfdb import processing

    def run():
        xq = processing.XQRS(sig=x, fs=fs)
        with _fastpaths.xqrs_speedup():  # the same beats, 20-45x faster (see _fastpaths)
            xq.detect(verbose=False)
        return np.asarray(xq.qrs_inds, dtype=np.int64)

    return _quietly(run)


def _neurokit(x, fs, method):
    import neurokit2 as nk

    def run():
        clean = nk.ecg_clean(
            x, sampling_rate=fs, method=method if method in _NK_CLEAN else "neurokit"
        )
        if method in _FAST:  # NeuroKit2's own method, its loop visiting fewer samples
            return _FAST[method](nk.signal_sanitize(clean), fs)
        return np.asarray(nk.ecg_findpeaks(clean, sampling_rate=fs, method=method)["ECG_R_Peaks"])

    return _quietly(run).astype(np.int64)


def _cleaned(x, fs):
    """The lead without baseline wander and mains (NeuroKit2's default ECG cleaning)."""
    import neurokit2 as nk

    return _quietly(nk.ecg_clean, x, sampling_rate=fs, method="neurokit")


def _pulses(p, fs):
    """Systolic peaks of an arterial-pressure channel (NeuroKit2's pulse-wave peak finder)."""
    import neurokit2 as nk

    def run():
        clean = nk.ppg_clean(p, sampling_rate=fs)
        return np.asarray(nk.ppg_findpeaks(clean, sampling_rate=fs)["PPG_Peaks"])

    return _quietly(run).astype(np.int64)


def _lead_problem(x, fs) -> str | None:
    """Why a lead cannot be used at all (flat, clipped, non-finite), or None."""
    if not np.all(np.isfinite(x)):
        return "non-finite samples"
    if np.ptp(x) == 0:
        return "flat"
    lo, hi = x.min(), x.max()
    at_rail = np.mean((x == lo) | (x == hi))
    if at_rail > 0.05:
        return f"clipped ({100 * at_rail:.0f}% of samples at the rails)"
    if np.mean(np.diff(x) == 0) > 0.9:
        return "flat"
    return None


def _apex(y, cand, half):
    """Move each candidate to the largest |y| within +-half samples; sorted and unique."""
    if cand.size == 0:
        return cand
    n = y.size
    cand = cand[(cand >= 0) & (cand < n)]
    offs = np.arange(-half, half + 1)
    idx = np.clip(cand[:, None] + offs, 0, n - 1)
    best = idx[np.arange(cand.size), np.argmax(np.abs(y[idx]), axis=1)]
    return np.unique(best)


def _apex_size(leads, at, beats, half):
    """The largest |y| within +-half samples of each of ``at``, per lead, shape (len(at),
    len(leads)), in units of its median at ``beats``."""
    offs = np.arange(-half, half + 1)
    out = np.empty((at.size, len(leads)))
    for j, y in enumerate(leads):
        a = np.abs(y[np.clip(at[:, None] + offs, 0, y.size - 1)]).max(axis=1)
        typical = float(np.median(a[np.searchsorted(at, beats)])) if beats.size else 1.0
        out[:, j] = a / max(typical, 1e-12)
    return out


def _sinus_search_back(beats, frac, clusters, own, spare, fs, leads, half):
    """Add back, into an interval too long for the rhythm (``vote._in_long_intervals``, as
    the vote's search-back), a rejected cluster some detector took (of ``clusters``, where
    ``spare``; its vote the best lead's, of ``own``, :func:`vote._lead_votes`) whose QRS is
    like the sinus beats' on every lead: its template distance (``ectopic.template_distance``)
    under FENCE_IQR on each lead, and its apex (largest |y| within +-``half``) at least
    SINUS_SEARCH_BACK_SIZE of the sinus beats' on each; per interval and pass the candidate
    most like them, one pass after another while beats are added.

    The vote's search-back (``vote._search_back``) asks most of one lead's detectors to have
    taken the cluster. After a tall ventricular beat, detectors with adaptive thresholds miss
    the small sinus beats that follow (mitdb 208, 207-212 s: six narrow N beats a third the
    height of the usual on MLII, taken by two of its six detectors). Their shape is what
    tells them from T waves, noise and baseline, which a detector's vote does not: a T wave
    or a flat stretch in a pause is unlike the sinus QRS on some lead, or far smaller on one
    (mitdb 106's compensatory pauses, 0.02-0.08 of the sinus apex on MLII)."""
    beats = np.asarray(beats, dtype=np.int64)
    cands = clusters[spare]
    for _ in range(SEARCH_BACK_PASSES):
        if beats.size < 5:
            break
        idx, j = _in_long_intervals(beats, cands)
        if not idx.size:
            break
        c = cands[idx]
        timing = _ectopic.timing_classes(beats, fs)["ectopic_beat"]
        sinus = beats[_ectopic.sinus_template_beats(beats, fs, timing_ectopic=timing)]
        at = np.union1d(beats, c)
        t_at, at_c = np.isin(at, sinus), np.searchsorted(at, c)
        corr, jitter = _ectopic.template_correlation(at, leads, fs, template=t_at)
        z = _ectopic.template_distance(corr, jitter, t_at)[0][:, at_c]
        size = _apex_size(leads, at, sinus, half)[at_c]
        like = (z < _ectopic.FENCE_IQR).all(axis=0) & (size >= SINUS_SEARCH_BACK_SIZE).all(axis=1)
        score = np.where(like, z.max(axis=0), np.inf)
        add = [c[i][np.argmin(score[i])] for i in (j == jj for jj in np.unique(j[like]))]
        if not add:
            break
        beats, frac = _insert(beats, frac, add, own[np.searchsorted(clusters, add)].max(axis=1))
    return beats, frac


# --------------------------------------------------------------------------------------------
# consensus
# --------------------------------------------------------------------------------------------


def _pressure_voter(pulses, ecg_beats, fs):
    """Pulse peaks moved back by their median delay after the preceding ECG beat."""
    if pulses.size < 3 or ecg_beats.size < 3:
        return None, None
    j = np.searchsorted(ecg_beats, pulses) - 1
    ok = j >= 0
    lag = pulses[ok] - ecg_beats[j[ok]]
    lag = lag[(lag > 0.05 * fs) & (lag < 0.5 * fs)]
    if lag.size < 3:
        return None, None
    d = int(np.median(lag))
    return np.unique(pulses - d), d / fs


def detect_beats(
    source,
    *,
    fs: float | None = None,
    channels=None,
    detectors=DETECTORS,
    use_pressure: bool = True,
    min_quality: float = 0.6,
    window: float = WINDOW_S,
) -> BeatDetection:
    """Detect heart beats in an ECG signal (with arterial pressure where present).

    Parameters
    ----------
    source : path, Signal or array
        A WFDB record path (without extension; ``db/record`` under ``$CARDIOTONE_DATA`` also
        works), an EDF/EDF+ file, or an array ``(n_samples,)`` / ``(n_samples, n_leads)`` of
        ECG samples with ``fs=``.
    fs : float, optional
        Sampling frequency of an array source (Hz).
    channels : str, int or sequence, optional
        ECG leads by name or index; default every channel named like an ECG lead.
    detectors : sequence of str
        Detectors run on every lead: ``"xqrs"`` (wfdb) and NeuroKit2's ``ecg_findpeaks``
        methods (default :data:`DETECTORS`).
    use_pressure : bool
        Let an arterial-pressure channel's pulses vote, and measure per-beat pressure.
    min_quality : float
        A window whose best voter agrees with the others less than this (bSQI) is noise.
    window : float
        Seconds per quality window.

    Returns
    -------
    BeatDetection

    Raises
    ------
    BadInput
        No ECG channel, every lead flat or clipped, fs below 100 Hz, an unknown detector.
    """
    t_start = time.perf_counter()
    sig = read_signal(source, fs=fs) if not isinstance(source, Signal) else source
    unknown = [d for d in detectors if d not in DETECTORS]
    if unknown or not detectors:
        raise BadInput(f"unknown detector(s) {unknown}; choose from {DETECTORS}")
    ecg, pressure, said = choose_channels(sig, channels)
    fs_ = sig.fs
    dropped = {}
    leads = []
    for i in ecg:
        why = _lead_problem(sig.data[:, i], fs_)
        if why:
            dropped[sig.names[i]] = why
        else:
            leads.append(i)
    if not leads:
        raise BadInput(
            f"{sig.source}: no usable ECG lead ("
            + "; ".join(f"{k}: {v}" for k, v in dropped.items())
            + ")"
        )
    half = int(round(APEX_S * fs_))
    tol = int(round(MATCH_S * fs_))
    win = int(round(window * fs_))
    n = sig.n_samples
    n_win = int(np.ceil(n / win))
    cands, voters, groups, cleaned, timings = [], [], [], {}, {}
    for i in leads:
        x = sig.data[:, i]
        y = _cleaned(x, fs_)
        cleaned[i] = y
        for det in detectors:
            t0 = time.perf_counter()
            raw = _xqrs(x, fs_) if det == "xqrs" else _neurokit(x, fs_, det)
            timings[f"{sig.names[i]}:{det}"] = round(time.perf_counter() - t0, 3)
            cands.append(_apex(y, raw, half))
            voters.append(f"{sig.names[i]}:{det}")
            groups.append(i)
    gap = int(round(CLUSTER_S * fs_))
    weights = _weights(cands, groups, n_win, win, tol)
    place, ref_lead = _placing(weights, groups, min_quality)
    beats, frac, k = _vote(cands, weights, win, gap, place)
    pulse_delay = None
    if use_pressure and pressure:
        p = sig.data[:, pressure[0]]
        if _lead_problem(p, fs_) is None:
            t0 = time.perf_counter()
            pv, pulse_delay = _pressure_voter(_pulses(p, fs_), beats[frac >= 0.5], fs_)
            timings[f"{sig.names[pressure[0]]}:pulses"] = round(time.perf_counter() - t0, 3)
            if pv is not None:
                # pulse times are not R apexes: snap each to the apex of the best lead nearby
                cands.append(_apex(cleaned[leads[0]], pv, half))
                voters.append(f"{sig.names[pressure[0]]}:pulses")
                groups.append(-1)
                weights = _weights(cands, groups, n_win, win, tol)
                place, ref_lead = _placing(weights, groups, min_quality)
                beats, frac, k = _vote(cands, weights, win, gap, place)
    quality = weights.max(axis=0)
    noisy_win = quality < min_quality
    usable = ~noisy_win[k]
    accept = (frac >= 0.5) & usable
    beats, frac = _refractory(beats[accept], frac[accept], int(round(REFRACTORY_S * fs_)))
    clusters, own = _lead_votes(cands, weights, win, gap, place, groups)
    beats, frac = _drop_extra(beats, frac, _lone(beats, clusters, own))
    size = _apex_size([cleaned[g] for g in sorted(leads)], clusters, beats, half)
    beats, frac = _rivals(beats, frac, clusters, own, size, usable, fs_)
    spare_b, spare_f = _vote_rest(clusters, own, cands, groups, ~accept & usable, tol)
    for _ in range(SEARCH_BACK_PASSES):  # one beat per long interval and pass
        n_before = beats.size
        beats, frac = _search_back(beats, frac, spare_b, spare_f)
        if beats.size == n_before:
            break
    beats, frac = _drop_extra(beats, frac, _lone(beats, clusters, own))
    spare = ~noisy_win[np.minimum(clusters // win, n_win - 1)]
    beats, frac = _sinus_search_back(
        beats, frac, clusters, own, spare, fs_, [cleaned[i] for i in leads], half
    )
    noise = _segments(noisy_win, win, n, fs_)
    beats = _ectopic.fiducials(beats, fs_, [cleaned[i] for i in leads], reach_s=MATCH_S)
    classes, reasons = _ectopic.classify(beats, fs_, [cleaned[i] for i in leads], noise=noise)
    pbeats = None
    if use_pressure and pressure:
        from .pressure import per_beat_pressure

        pbeats = per_beat_pressure(sig.data[:, pressure[0]], beats, fs_)
    provenance = {
        "detectors": list(detectors),
        "leads": [sig.names[i] for i in leads],
        "dropped_leads": dropped,
        "voters": voters,
        "mean_voter_weight": {
            v: round(float(w), 4) for v, w in zip(voters, weights.mean(1), strict=True)
        },
        "reference_lead": sig.names[ref_lead],
        "pressure_channel": sig.names[pressure[0]] if pressure else None,
        "pulse_delay_s": pulse_delay,
        "settings": {
            "window_s": window,
            "apex_s": APEX_S,
            "cluster_s": CLUSTER_S,
            "match_s": MATCH_S,
            "min_quality": min_quality,
            "vote": f"weighted half, weights = bSQI^{VOTE_POWER:g}",
            "placement": "the reference lead's candidate (a window's best lead where it is noise), "
            "moved to the template match two leads agree on over 10 ms from it",
            "rivals": f"{RIVAL_S[0]:g}-{RIVAL_S[1]:g} s away, lead vote {RIVAL_VOTE:g}, "
            f"rhythm slack {RIVAL_RHYTHM:g} of the neighbours' span",
        },
        "versions": {p: version(p) for p in ("wfdb", "neurokit2")},
        "timings_s": {**timings, "total": round(time.perf_counter() - t_start, 3)},
        "fs": fs_,
    }
    return BeatDetection(
        times=beats / fs_,
        samples=beats,
        fs=fs_,
        excluded=reasons != "",
        reasons=tuple(str(r) for r in reasons),
        classes=classes,
        votes=frac,
        noise=noise,
        pressure=pbeats,
        channels=said,
        source=sig.source,
        record=sig.record,
        provenance=provenance,
    )


def _segments(mask, win, n, fs):
    """Runs of True windows as (start, end) seconds."""
    out = []
    k = 0
    while k < mask.size:
        if mask[k]:
            j = k
            while j + 1 < mask.size and mask[j + 1]:
                j += 1
            out.append((k * win / fs, min((j + 1) * win, n) / fs))
            k = j + 1
        else:
            k += 1
    return tuple(out)
