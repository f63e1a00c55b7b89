"""The issue's goals on every given annotated record (the detection of all eight, 2 leads of
30 min each, takes about 30 s; the constant-model fits of the end-to-end check are slow).
Records below a goal are strict xfails naming the measured figure, so that the suite turns
red the day they pass without the marker being removed."""

from __future__ import annotations

import pytest

from cardiotone import detect_beats
from cardiotone.signals.evaluate import interval_labels, reference_beats, score_beats
from cardiotone.signals.formats import read_signal

_CACHE: dict = {}


def _detected(name):
    if name not in _CACHE:
        sig = read_signal(name)
        _CACHE[name] = (sig, detect_beats(sig))
    return _CACHE[name]


def _short(reason):
    return pytest.mark.xfail(strict=True, reason=reason)


@pytest.mark.parametrize(
    ("name", "goal"),
    [
        ("mitdb/100", 0.995),
        ("mitdb/101", 0.995),
        ("mitdb/103", 0.995),
        ("mitdb/105", 0.995),
        ("mitdb/106", 0.995),
        ("mitdb/108", 0.98),
        ("mitdb/208", 0.995),
        ("challenge2014/1003", 0.995),
    ],
)
def test_detection_goal(name, goal):
    sig, det = _detected(name)
    ref, _ = reference_beats(sig.annotations["sample"], sig.annotations["symbol"])
    s = score_beats(ref, det.samples, sig.fs, sig.n_samples)
    assert s.se >= goal and s.ppv >= goal, s


def test_gross_detection_goal():
    """Gross Se and +P over every given annotated record and challenge2014/1003 >= 99.7%
    (measured 99.85% and 99.74%: 25 FN and 43 FP against 16,292 reference beats)."""
    tp = fn = fp = 0
    for name in ("100", "101", "103", "105", "106", "108", "208"):
        sig, det = _detected(f"mitdb/{name}")
        ref, _ = reference_beats(sig.annotations["sample"], sig.annotations["symbol"])
        s = score_beats(ref, det.samples, sig.fs, sig.n_samples)
        tp, fn, fp = tp + s.tp, fn + s.fn, fp + s.fp
    sig, det = _detected("challenge2014/1003")
    ref, _ = reference_beats(sig.annotations["sample"], sig.annotations["symbol"])
    s = score_beats(ref, det.samples, sig.fs, sig.n_samples)
    tp, fn, fp = tp + s.tp, fn + s.fn, fp + s.fp
    assert tp / (tp + fn) >= 0.997 and tp / (tp + fp) >= 0.997, (tp, fn, fp)


#: The issue's anchors (Se, +P in %, first lead): wfdb XQRS and NeuroKit2 0.3's default.
ANCHORS = {
    "mitdb/100": ((100.0, 100.0), (99.96, 100.0)),
    "mitdb/105": ((99.84, 98.72), (98.98, 99.41)),
    "mitdb/106": ((95.61, 100.0), (99.75, 99.55)),
    "mitdb/108": ((94.54, 86.77), (89.26, 90.03)),
    "mitdb/208": ((92.44, 99.78), (99.69, 99.86)),
}


@pytest.mark.parametrize(
    ("name", "which"),
    [
        (n, w)
        if (n, w) not in {("mitdb/106", "+P"), ("mitdb/208", "+P")}
        else pytest.param(
            n,
            w,
            marks=_short(
                "106: 1 FP (XQRS 0); 208: 5 FP (NeuroKit2 4), an isolated QRS-like artifact "
                "the expert marks '|' at 905 s and three detections in 1272-1274 s, a stretch "
                "the expert marks as noise"
            ),
        )
        for n in ANCHORS
        for w in ("Se", "+P")
    ],
)
def test_no_worse_than_either_anchor(name, which):
    """The consensus is at least as good as each anchor, record by record."""
    sig, det = _detected(name)
    ref, _ = reference_beats(sig.annotations["sample"], sig.annotations["symbol"])
    s = score_beats(ref, det.samples, sig.fs, sig.n_samples)
    k = 0 if which == "Se" else 1
    ours = round(100 * (s.se, s.ppv)[k], 2)
    assert all(ours >= a[k] for a in ANCHORS[name]), (ours, ANCHORS[name])


def test_sinus_beats_after_tall_ventricular_beats_are_searched_back():
    """mitdb 208, 205-213 s: after tall V beats, the narrow sinus beats a third of the usual
    height on MLII were taken by two of its six detectors and rejected by the vote (0 of the
    6 found before the shape-confirmed search-back, 3 with it); in 106's compensatory pauses,
    flat on MLII, nothing is added (the baseline at 1670.5 s, and 1724.0 and 1768.7 s, a
    shape within the sinus beats' fence on one lead only or an apex 0.02-0.08 of theirs)."""
    import numpy as np

    sig, det = _detected("mitdb/208")
    ref, sym = reference_beats(sig.annotations["sample"], sig.annotations["symbol"])
    tol = 0.15 * sig.fs
    missed = (207.21, 208.92, 209.46, 210.6, 211.14, 211.68)  # by the vote's search-back
    run = [r for r in ref[sym == "N"] if min(abs(r / sig.fs - t) for t in missed) < 0.02]
    found = [np.abs(det.samples - r).min() <= tol for r in run]
    assert len(run) == 6 and sum(found) >= 3, found
    sig, det = _detected("mitdb/106")
    for t in (1670.54, 1723.97, 1768.7):
        assert np.abs(det.times - t).min() > 0.15, t


@pytest.mark.parametrize(
    "name",
    [
        "mitdb/100",
        "mitdb/101",
        "mitdb/103",
        pytest.param(
            "mitdb/105",
            marks=_short(
                "N-N wrongly excluded 1.74% > 1%: 28 timing flags (19 at a beat still >20 ms "
                "off the expert's mark, where the leads' template matches disagree), 15 morphology"
            ),
        ),
        "mitdb/106",
        pytest.param(
            "mitdb/108",
            marks=_short(
                "N-N wrongly excluded 3.92% > 1% (66 intervals): most are timing flags on "
                "rhythm jumps (the beats match the template where placed)"
            ),
        ),
        "mitdb/208",
        pytest.param(
            "challenge2014/1003",
            marks=_short(
                "N-N wrongly excluded 1.05% > 1%: the 10 intervals of 5 premature beats with "
                "compensatory pauses (e.g. 561 then 731 ms) that the reference labels N"
            ),
        ),
    ],
)
def test_ectopic_validation(name):
    """At most 1% of the N-N intervals excluded; at least 90% of the intervals touching a V
    beat excluded where there are some (10 or more)."""
    sig, det = _detected(name)
    ref, sym = reference_beats(sig.annotations["sample"], sig.annotations["symbol"])
    nn, touches_v = interval_labels(det.samples, ref, sym, sig.fs)
    if touches_v.sum() >= 10:
        assert det.excluded[touches_v].mean() >= 0.90
    assert det.excluded[nn].mean() <= 0.01


def test_noise_moved_beats_are_put_back_at_the_qrs():
    """On mitdb 105 noise on the placing lead moved sinus beats' apexes 50-130 ms off their
    QRS; where two leads' template matches agree, the beat moves there. Sinus beats over
    50 ms from the expert's mark: measured 22 (44 at the apexes); N-N intervals wrongly
    excluded 1.74% (2.84% at the apexes)."""
    import numpy as np

    sig, det = _detected("mitdb/105")
    ref, sym = reference_beats(sig.annotations["sample"], sig.annotations["symbol"])
    j = np.clip(np.searchsorted(ref, det.samples), 1, ref.size - 1)
    j = np.where(det.samples - ref[j - 1] <= ref[j] - det.samples, j - 1, j)
    off = det.samples - ref[j]
    sinus = (sym[j] == "N") & (np.abs(off) <= 0.15 * sig.fs)
    far = sinus & (np.abs(off - np.median(off)) > 0.05 * sig.fs)
    assert far.sum() <= 25, far.sum()
    nn, _ = interval_labels(det.samples, ref, sym, sig.fs)
    assert det.excluded[nn].mean() <= 0.02


@pytest.mark.parametrize("name", ["mitdb/100", "mitdb/103"])
def test_end_to_end_nn_agreement(name):
    from cardiotone.signals.formats import _resolve_wfdb
    from cardiotone.signals.load import _from_annotations

    _, det = _detected(name)
    ann = _from_annotations(_resolve_wfdb(name), clean="nn", rr_range=None).rr
    rr = det.rr().rr
    assert abs(rr.mean() - ann.mean()) <= 1e-3
    assert abs(rr.std(ddof=1) / ann.std(ddof=1) - 1) <= 0.02


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        pytest.param(
            "mitdb/100",
            marks=_short(
                "the constant-model posterior of 100 is multimodal: the annotated series alone "
                "with seeds 7 and 8 gives disjoint HDIs (lam_sym 2.06 [1.77, 2.35] vs 0.85 "
                "[0.67, 1.05]); the detected series' fit (0.83) sits in the seed-8 mode"
            ),
        ),
        pytest.param(
            "mitdb/103",
            marks=_short(
                "the fits with rng=7, chains=2 do not converge: the annotated series' own fit "
                "has tau 516 for T_int (18529 steps kept, not > 50 tau) and R-hat 1.03 for "
                "T_vag, the detected series' R-hat 1.0103 for T_int; T_vag medians 0.8310 "
                "(detected) and 0.8332 (annotated) lie outside each other's HDI"
            ),
        ),
    ],
)
def test_constant_model_posteriors_agree(name):
    """Fits of the detected and of the annotated NN series: each posterior median lies inside
    the other fit's 94% HDI, for every parameter."""
    import cardiotone
    from cardiotone.models import ConstantRates
    from cardiotone.signals.formats import _resolve_wfdb
    from cardiotone.signals.load import _from_annotations

    _, det = _detected(name)
    ann = _from_annotations(_resolve_wfdb(name), clean="nn", rr_range=None)
    fits = [
        cardiotone.fit(ConstantRates(), rr, rng=7, chains=2, progress=False).summary()
        for rr in (det.rr(), ann)
    ]
    for a, b in (fits, fits[::-1]):
        inside = (a["median"] >= b["hdi94_lb"]) & (a["median"] <= b["hdi94_ub"])
        assert inside.all(), a.loc[~inside, ["median"]].join(b[["hdi94_lb", "hdi94_ub"]])
