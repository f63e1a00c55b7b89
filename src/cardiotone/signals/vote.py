"""The vote of :func:`cardiotone.signals.detect.detect_beats`: per-window voter weights (bSQI),
clusters of candidates, the refractory rule, dropping extra beats, one-lead beats giving way to
two-lead rivals, and the search-back.

Candidates are sample indices of R apexes, one array per voter (a detector on a lead, or the
pressure pulses); see the detect module's notes for the procedure these steps make up.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "RIVAL_RHYTHM",
    "RIVAL_S",
    "RIVAL_VOTE",
    "SEARCH_BACK_LONG",
    "SEARCH_BACK_VOTE",
    "VOTE_POWER",
]

VOTE_POWER = 12.0
#: The weighted vote among one lead's detectors that a rejected cluster needs to be searched back.
SEARCH_BACK_VOTE = 0.5
#: An interval this many local medians long may hide a beat the vote rejected.
SEARCH_BACK_LONG = 1.3
#: Beyond the first, two clusters are not one QRS seen on two leads; within the second, a second
#: QRS cannot follow (the refractory period): of two clusters so far apart, one is no beat.
RIVAL_S = (0.15, 0.25)
#: The weighted vote among one lead's detectors a two-lead rival of a one-lead beat needs.
RIVAL_VOTE = 0.3
#: How much further from the middle of its neighbours (a fraction of their span) a rival may
#: sit than the beat it replaces.
RIVAL_RHYTHM = 0.1


def _matched(a, b, tol):
    """For each element of sorted ``a``: is there an element of sorted ``b`` within tol?"""
    if a.size == 0 or b.size == 0:
        return np.zeros(a.size, dtype=bool)
    j = np.searchsorted(b, a)
    lo = b[np.clip(j - 1, 0, b.size - 1)]
    hi = b[np.clip(j, 0, b.size - 1)]
    return np.minimum(np.abs(a - lo), np.abs(hi - a)) <= tol


def _weights(cands, groups, n_win, win, tol):
    """Per-window quality of every voter, shape (V, n_win): its mean agreement (the F1 of
    matched beats, bSQI) with the other detectors on the same lead; a voter alone in its group
    (the pressure pulses, or one detector per lead) is compared with every other voter."""
    V = len(cands)
    groups = np.asarray(groups)
    count = np.stack([np.bincount(c // win, minlength=n_win)[:n_win] for c in cands])
    f1 = np.zeros((V, V, n_win))
    for a in range(V):
        for b in range(a + 1, V):
            ma = np.bincount(cands[a][_matched(cands[a], cands[b], tol)] // win, minlength=n_win)
            mb = np.bincount(cands[b][_matched(cands[b], cands[a], tol)] // win, minlength=n_win)
            tot = count[a] + count[b]
            f = np.divide(ma[:n_win] + mb[:n_win], tot, out=np.zeros(n_win), where=tot > 0)
            f1[a, b] = f1[b, a] = f
    out = np.zeros((V, n_win))
    for a in range(V):
        peers = np.flatnonzero((groups == groups[a]) & (np.arange(V) != a))
        if peers.size == 0:
            peers = np.flatnonzero(np.arange(V) != a)
        if peers.size:
            out[a] = f1[a, peers].mean(axis=0)
    return out


def _placing(weights, groups, min_quality):
    """Which voters place the beats of each window, shape (V, n_win), and the reference lead.

    Every lead's candidates sit at that lead's R apex, and the apexes of two leads are not the
    same instant (one lead's largest deflection can be the S wave, 20-30 ms after the other's
    R). A cluster's median candidate would then hop between leads from beat to beat, and the
    intervals would carry that hop as jitter. So beats are placed by one lead: the reference
    lead (best mean weight over the record), or in a window where it is noise (its weight
    below ``min_quality``) that window's best lead."""
    groups = np.asarray(groups)
    leads = np.unique(groups[groups >= 0])
    lead_w = np.stack([weights[groups == g].mean(axis=0) for g in leads])
    ref = int(np.argmax(lead_w.mean(axis=1)))
    pick = np.where(lead_w[ref] >= min_quality, ref, np.argmax(lead_w, axis=0))
    return groups[:, None] == leads[pick][None, :], int(leads[ref])


def _vote(cands, weights, win, gap, place, power=VOTE_POWER):
    """Clusters of candidates (gaps > ``gap`` samples split them) and their weighted vote.

    A beat sits at the median candidate of the voters that ``place`` it in its window (see
    :func:`_placing`), or of all its candidates when none of those voted for it."""
    t = np.concatenate(cands)
    v = np.concatenate([np.full(c.size, i) for i, c in enumerate(cands)])
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    if t.size == 0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64)
    cid = np.r_[0, np.cumsum(np.diff(t) > gap)]
    n_cl = int(cid[-1]) + 1
    w = weights**power
    n_win = weights.shape[1]
    centre = np.zeros(n_cl)
    np.add.at(centre, cid, t)
    size = np.bincount(cid, minlength=n_cl)
    centre = centre / size
    k = np.minimum((centre // win).astype(np.int64), n_win - 1)
    # each voter counts once per cluster
    pair = np.unique(cid * len(cands) + v)
    pc, pv = pair // len(cands), pair % len(cands)
    got = np.zeros(n_cl)
    np.add.at(got, pc, w[pv, k[pc]])
    total = w.sum(axis=0)[k]
    frac = np.divide(got, total, out=np.zeros(n_cl), where=total > 0)
    med = np.empty(n_cl, dtype=np.int64)
    bounds = np.r_[0, np.flatnonzero(np.diff(cid)) + 1, t.size]
    for i in range(n_cl):
        seg = t[bounds[i] : bounds[i + 1]]
        by_ref = place[v[bounds[i] : bounds[i + 1]], k[i]]
        if by_ref.any():
            seg = seg[by_ref]
        med[i] = seg[(seg.size - 1) // 2]
    return med, frac, k


def _refractory(beats, frac, gap):
    """Of two beats closer than ``gap`` samples keep the one nearer the middle of its
    neighbours (an artifact or a T wave breaks the rhythm; the QRS keeps it), one pair at a
    time from the start."""
    beats, frac = beats.copy(), frac.copy()
    keep = np.ones(beats.size, dtype=bool)
    close = np.flatnonzero(np.diff(beats) < gap)
    for i in close:
        if not (keep[i] and keep[i + 1]):
            continue
        prev = beats[:i][keep[:i]]
        nxt = beats[i + 2 :][keep[i + 2 :]]
        if prev.size and nxt.size:
            mid = 0.5 * (prev[-1] + nxt[0])
            drop = i if abs(beats[i] - mid) > abs(beats[i + 1] - mid) else i + 1
        else:
            drop = i if frac[i] < frac[i + 1] else i + 1
        keep[drop] = False
    return beats[keep], frac[keep]


def _local_median(beats):
    """Running median (21 intervals) of the intervals between ``beats``, one per interval."""
    import pandas as pd

    rr = np.diff(beats).astype(float)
    return pd.Series(rr).rolling(21, center=True, min_periods=1).median().to_numpy()


def _drop_extra(beats, frac, lone, *, sure=0.9):
    """Remove beats that split a normal interval into two short ones (their sum within 25% of
    the local median): weakly voted ones with both intervals under 0.7 of the median
    (artifacts most voters took), and ``lone`` ones, which no voter of some other lead took.

    A beat is seen on every lead, and an extra beat between two sinus beats (an interpolated
    ventricular beat) is no exception; a deflection that all of one lead's detectors take and
    none of another lead's, halfway through an interval, is an artifact of that lead (on
    mitdb 108 electrode pops on V1, the clean MLII silent)."""
    if beats.size < 5:
        return beats, frac
    med = _local_median(beats)
    rr = np.diff(beats)
    i = np.arange(1, beats.size - 1)  # inner beats: interval i-1 before, i after
    m = 0.5 * (med[i - 1] + med[i])
    split = np.abs(rr[i - 1] + rr[i] - m) < 0.25 * m
    weak = (rr[i - 1] < 0.7 * m) & (rr[i] < 0.7 * m) & (frac[i] < sure)
    odd = split & (weak | lone[i])
    keep = np.ones(beats.size, dtype=bool)
    keep[i[odd]] = False
    return beats[keep], frac[keep]


def _lone(beats, clusters, own):
    """Per beat (a cluster of :func:`_lead_votes`): True where no voter of some lead took it."""
    if own.shape[1] < 2:
        return np.zeros(beats.size, dtype=bool)
    return (own[np.searchsorted(clusters, beats)] == 0).any(axis=1)


def _lead_votes(cands, weights, win, gap, place, groups):
    """The clusters of :func:`_vote` (their samples) and, per lead, the weighted vote among
    that lead's own voters, shape (n_clusters, n_leads) in the order of ``np.unique(groups)``
    without the pressure pulses (group -1)."""
    groups = np.asarray(groups)
    med, _, _ = _vote(cands, weights, win, gap, place)
    own = [
        _vote(cands, np.where((groups == g)[:, None], weights, 0.0), win, gap, place)[1]
        for g in np.unique(groups[groups >= 0])
    ]
    return med, np.stack(own, axis=1)


def _vote_rest(clusters, own, cands, groups, rest, tol):
    """The clusters picked by ``rest`` that most of one lead's detectors saw (a weighted vote
    of SEARCH_BACK_VOTE among that lead's voters, ``own`` of :func:`_lead_votes`): their
    samples and that vote, the largest over the leads.

    The cluster must also have a candidate of another lead (or the pressure pulses) within
    ``tol`` samples, where there is another. A beat is an event of the heart, seen on every
    lead if small on some; a cluster most of one lead's detectors took, with some sign on
    another lead, is mostly a beat the window's vote missed (a ventricular beat small on the
    dominant lead, a dropout of that lead); one that few detectors took, or one lead alone, is
    mostly a T wave or an artifact of that lead (on mitdb 106 and 208 the one-lead clusters
    were artifacts)."""
    groups = np.asarray(groups)
    by_lead = np.zeros(clusters.size)
    for j, g in enumerate(np.unique(groups[groups >= 0])):
        other = [c for c, m in zip(cands, groups == g, strict=True) if not m]
        seen = _matched(clusters, np.unique(np.concatenate(other)), tol) if other else True
        by_lead = np.maximum(by_lead, np.where(seen, own[:, j], 0.0))
    pick = rest & (by_lead >= SEARCH_BACK_VOTE)
    return clusters[pick], by_lead[pick]


def _rivals(beats, frac, clusters, own, size, eligible, fs):
    """Replace a beat by a cluster RIVAL_S[0]..RIVAL_S[1] s away that is more like a QRS,
    unless that breaks the rhythm.

    Ventricular depolarisation is one event, seen at the same instant on every lead (its apex
    on two leads at most a QRS width, RIVAL_S[0], apart), and a second QRS cannot follow
    within the refractory period (RIVAL_S[1]). So of two clusters in that range, at most one
    is the QRS. A rival (``eligible``: not in a noise window) needs a weighted vote of
    RIVAL_VOTE among one lead's detectors (``own`` of :func:`_lead_votes`) and voters of two
    leads, and it replaces the beat the vote took

    * when no voter of another lead took that beat: a wave one lead alone shows is that
      lead's P wave, T wave or artifact (on mitdb 108 sharp P-like waves 200 ms before a low
      QRS took most MLII detectors while the QRS had V1's); the rival with the largest summed
      vote wins; or
    * when the rival has voters of as many leads as the beat and a larger apex on every lead
      (``size``: the largest absolute deviation of each cleaned lead within +-75 ms, in units
      of its median at the beats): the QRS is the largest deflection of the cycle, and a P or
      T wave that took the detectors is smaller on every lead; the largest summed apex wins.

    A two-lead artifact in the refractory period looks the same; the rhythm tells them apart:
    with every replacement made, one is undone if the new beat sits further from the middle
    of its neighbours than the old beat did from the middle of its own by more than
    RIVAL_RHYTHM of the neighbours' span. Replacements are judged together, so a run of
    misplaced beats is moved as a whole. The new beat's vote is its best lead's."""
    if own.shape[1] < 2 or beats.size < 3:
        return beats, frac
    n_seen = (own > 0).sum(axis=1)
    ci = np.searchsorted(clusters, beats)
    lo, hi = (round(s * fs) for s in RIVAL_S)
    fit = eligible & (n_seen >= 2) & (own.max(axis=1) >= RIVAL_VOTE)
    fit[ci] = False
    new = beats.copy()
    for i, c in enumerate(ci):
        d = np.abs(clusters - beats[i])
        r = np.flatnonzero(fit & (d > lo) & (d < hi))
        if not r.size:
            continue
        if n_seen[c] == 1:
            new[i] = clusters[r[np.argmax(own[r].sum(axis=1))]]
            continue
        r = r[(n_seen[r] >= n_seen[c]) & (size[r] > size[c]).all(axis=1)]
        if r.size:
            new[i] = clusters[r[np.argmax(size[r].sum(axis=1))]]

    def off(b):  # distance from the middle of the neighbours, and the neighbours' span
        return np.abs(b[1:-1] - 0.5 * (b[:-2] + b[2:])), b[2:] - b[:-2]

    (was, _), (now, span) = off(beats), off(new)
    undo = np.r_[False, now > was + RIVAL_RHYTHM * span, False]
    moved = (new != beats) & ~undo
    f = frac.copy()
    f[moved] = own[np.searchsorted(clusters, new[moved])].max(axis=1)
    b = np.where(moved, new, beats)
    o = np.argsort(b, kind="stable")
    return b[o], f[o]


def _in_long_intervals(beats, cands):
    """The candidates (indices into ``cands``, in order; beats already taken left out) that lie
    inside an interval of ``beats`` over SEARCH_BACK_LONG times the local median, at least 0.3
    of the median from both ends, and the index j of that interval (beats[j], beats[j + 1])."""
    idx = np.flatnonzero(~np.isin(cands, beats))
    j = np.searchsorted(beats, cands[idx]) - 1
    ok = (j >= 0) & (j < beats.size - 1)
    idx, j = idx[ok], j[ok]
    c, m = cands[idx], _local_median(beats)[j]
    fit = (beats[j + 1] - beats[j] > SEARCH_BACK_LONG * m) & (c - beats[j] > 0.3 * m)
    fit &= beats[j + 1] - c > 0.3 * m
    return idx[fit], j[fit]


def _insert(beats, frac, add, add_frac):
    """``beats`` and their votes with the beats ``add`` (votes ``add_frac``) put in order."""
    b, f = np.r_[beats, add], np.r_[frac, add_frac]
    o = np.argsort(b, kind="stable")
    return b[o], f[o]


def _search_back(beats, frac, spare, spare_frac):
    """Add back a rejected cluster of :func:`_vote_rest` lying inside an interval over
    SEARCH_BACK_LONG times the local median, at least 0.3 of the median from both ends (a
    beat most detectors missed: wide or small ventricular beats, a lead's dropout), the
    best-voted first."""
    if beats.size < 5 or spare.size == 0:
        return beats, frac
    idx, j = _in_long_intervals(beats, spare)
    if not idx.size:
        return beats, frac
    order = np.argsort(-spare_frac[idx], kind="stable")
    add, add_f, used = [], [], set()
    for s_, f_, jj in zip(spare[idx][order], spare_frac[idx][order], j[order], strict=True):
        if jj in used:
            continue
        used.add(jj)
        add.append(s_)
        add_f.append(f_)
    return _insert(beats, frac, add, add_f)
