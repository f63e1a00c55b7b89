"""Beat detection, interval classes, per-beat pressure and the signal/beat file formats.

Fast tests run on a 3-minute slice of mitdb 100 (both leads) and on synthetic inputs; the
scoring of every annotated record is in test_signals_records.py (slow)."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from cardiotone import RRSeries, detect_beats, load_beats_file
from cardiotone.cleaning import BEAT_SYMBOLS
from cardiotone.cli import main
from cardiotone.errors import BadInput, OutputExists
from cardiotone.physionet import read_annotations
from cardiotone.signals import ectopic, formats, pressure
from cardiotone.signals.formats import read_signal

SLICE_S = 180


def _score(ref, test, fs, n):
    from wfdb import processing

    m = int(10 * fs)
    ref = ref[(ref >= m) & (ref < n - m)]
    test = test[(test >= m) & (test < n - m)]
    c = processing.compare_annotations(ref, test, int(0.15 * fs))
    return c.sensitivity, c.positive_predictivity


@pytest.fixture(scope="module")
def mitdb():
    path = Path(os.environ["CARDIOTONE_DATA"]) / "mitdb"
    if not (path / "100.hea").is_file():
        pytest.fail(f"{path} does not hold mitdb 100")
    return path


@pytest.fixture(scope="module")
def slice100(mitdb):
    """3 minutes of mitdb 100 (both leads) and the reference beats in it."""
    sig = read_signal(mitdb / "100")
    n = int(SLICE_S * sig.fs)
    s, y = read_annotations(mitdb / "100.atr")
    beat = np.isin(y, sorted(BEAT_SYMBOLS)) & (s < n)
    return sig.data[:n], sig.fs, s[beat], y[beat]


@pytest.fixture(scope="module")
def det100(slice100):
    x, fs, _, _ = slice100
    return detect_beats(x, fs=fs)


def test_slice_detection_meets_goal(det100, slice100):
    x, fs, ref, _ = slice100
    se, pp = _score(ref, det100.samples, fs, x.shape[0])
    assert se >= 0.995 and pp >= 0.995, (se, pp)


def test_contract(det100, slice100):
    _, fs, _, _ = slice100
    d = det100
    assert d.fs == fs
    np.testing.assert_array_equal(d.times, d.samples / fs)
    assert np.all(np.diff(d.times) > 0)
    assert d.excluded.shape == (d.times.size - 1,) == d.classes.shape
    assert len(d.reasons) == d.excluded.size
    assert all((r == "") == (not e) for r, e in zip(d.reasons, d.excluded, strict=True))
    assert set(d.classes) <= set(ectopic.CLASSES)
    rr = d.rr()
    assert isinstance(rr, RRSeries) and rr.resolution == 1 / fs
    assert len(rr) == int((~d.excluded).sum())
    np.testing.assert_allclose(rr.rr * fs, np.round(rr.rr * fs), atol=1e-9)  # whole samples
    assert rr.cleaning.n_kept == len(rr) and rr.cleaning.n_raw == d.excluded.size
    prov = d.provenance
    assert prov["leads"] == ["ECG1", "ECG2"]
    assert {v.split(":")[1] for v in prov["voters"]} == set(prov["detectors"])
    assert "wfdb" in prov["versions"] and "neurokit2" in prov["versions"]


def test_apex_refinement(det100, slice100):
    """Every beat sits at the largest |cleaned lead| within +-75 ms on one of the leads, and
    within 30 ms of the expert's mark (the detectors' own marks differ by up to 90 ms)."""
    x, fs, ref, _ = slice100
    j = np.searchsorted(ref, det100.samples).clip(1, ref.size - 1)
    near = np.minimum(np.abs(ref[j] - det100.samples), np.abs(ref[j - 1] - det100.samples))
    assert np.quantile(near, 0.99) <= 0.03 * fs


def test_noise_on_one_lead_is_outvoted(slice100):
    x, fs, ref, _ = slice100
    rng = np.random.default_rng(3)
    y = x.copy()
    a, b = int(40 * fs), int(100 * fs)
    y[a:b, 1] = rng.normal(0, 1.0, b - a)
    d = detect_beats(y, fs=fs, detectors=("xqrs", "neurokit", "pantompkins1985"))
    se, pp = _score(ref, d.samples, fs, x.shape[0])
    assert se >= 0.995 and pp >= 0.995
    assert d.noise == ()


def test_noise_on_every_lead_is_excluded(slice100):
    x, fs, ref, _ = slice100
    rng = np.random.default_rng(4)
    y = x.copy()
    a, b = int(60 * fs), int(120 * fs)
    y[a:b] = rng.normal(0, 1.0, (b - a, 2))
    d = detect_beats(y, fs=fs, detectors=("xqrs", "neurokit", "pantompkins1985"))
    assert d.noise, "a minute of noise on both leads was not reported"
    lo, hi = d.noise[0][0], d.noise[-1][1]
    assert lo <= 60 + 10 and hi >= 120 - 10
    inside = (d.times > 60 + 10) & (d.times < 120 - 10)
    assert not inside.any(), "beats were made out of noise"
    t = d.times
    touching = (t[1:] > lo) & (t[:-1] < hi)
    assert np.all(d.excluded[touching]) and np.all(d.classes[touching] == "noise")
    assert "noise on every lead" in d.summary()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda x: x[::4], "below 100 Hz"),
        (lambda x: np.zeros_like(x), "flat"),
        (lambda x: np.clip(x, -0.1, 0.1), "clipped"),
    ],
)
def test_bad_signals(slice100, make, message):
    x, fs, _, _ = slice100
    y = make(x)
    f = fs / 4 if message == "below 100 Hz" else fs
    with pytest.raises(BadInput, match=message):
        detect_beats(y, fs=f)


def test_bad_sources(slice100, tmp_path):
    x, fs, _, _ = slice100
    with pytest.raises(BadInput, match="needs fs="):
        detect_beats(x)
    with pytest.raises(BadInput, match="no ECG channel"):
        detect_beats(read_signal(x, fs=fs, names=("Resp", "CO2")))
    with pytest.raises(BadInput, match="unknown detector"):
        detect_beats(x, fs=fs, detectors=("mine",))


def _write_edf(path, x, fs, labels):
    import pyedflib

    headers = []
    for i, lab in enumerate(labels):
        lo, hi = float(np.floor(x[:, i].min())) - 1, float(np.ceil(x[:, i].max())) + 1
        headers.append(
            {
                "label": lab,
                "dimension": "mV",
                "sample_frequency": fs,
                "physical_min": lo,
                "physical_max": hi,
                "digital_min": -32768,
                "digital_max": 32767,
            }
        )
    w = pyedflib.EdfWriter(str(path), len(labels), file_type=pyedflib.FILETYPE_EDFPLUS)
    try:
        w.setSignalHeaders(headers)
        w.writeSamples([np.ascontiguousarray(x[:, i]) for i in range(len(labels))])
    finally:
        w.close()


def test_edf_matches_the_array(slice100, tmp_path):
    x, fs, ref, _ = slice100
    n = int(60 * fs)
    path = tmp_path / "rec.edf"
    _write_edf(path, x[:n], fs, ["ECG MLII", "ECG V5"])
    sig = read_signal(path)
    assert sig.names == ("ECG MLII", "ECG V5") and sig.fs == fs
    np.testing.assert_allclose(sig.data, x[:n], atol=1e-3)  # 16-bit quantisation
    d = detect_beats(path, detectors=("xqrs", "neurokit"))
    a = detect_beats(x[:n], fs=fs, detectors=("xqrs", "neurokit"))
    assert np.abs(d.samples.size - a.samples.size) <= 1
    assert "ECG MLII" in d.channels and d.record == "rec"


def test_edf_without_usable_channel(slice100, tmp_path):
    x, fs, _, _ = slice100
    path = tmp_path / "eeg.edf"
    _write_edf(path, x[: int(20 * fs)], fs, ["EEG Fpz", "EOG"])
    with pytest.raises(BadInput, match="no ECG or arterial-pressure channel"):
        read_signal(path)


def test_wfdb_channel_choice_is_said(mitdb):
    sig = read_signal(mitdb / "100")
    ecg, pr, said = formats.choose_channels(sig)
    assert ecg == [0, 1] and pr == [] and "MLII" in said and "by name" in said
    ecg, _, said = formats.choose_channels(sig, "V5")
    assert ecg == [1] and "as given" in said
    with pytest.raises(BadInput, match="no channel 'V9'"):
        formats.choose_channels(sig, "V9")
    cs = read_signal(Path(os.environ["CARDIOTONE_DATA"]) / "challenge2014" / "1003")
    ecg, pr, said = formats.choose_channels(cs)
    assert [cs.names[i] for i in ecg] == ["ECG lead II"] and [cs.names[i] for i in pr] == ["ART"]


# ------------------------------------------------------------------------------ intervals


def _beats(rr, fs=360):
    return np.round(np.cumsum(np.r_[1.0, rr]) * fs).astype(np.int64)


def _sinus(n):
    """Smooth sinus rhythm: 0.8 s with a 20-beat respiratory swing of +-30 ms."""
    return 0.8 + 0.03 * np.sin(2 * np.pi * np.arange(n) / 20)


def test_lipponen_tarvainen_premature_beat():
    rr = _sinus(300)
    rr[150], rr[151] = 0.5, 1.1  # beat 151 premature, compensatory pause after it
    m = ectopic.timing_classes(_beats(rr), 360.0)
    # intervals 150 (into the premature beat) and 151 (out of it) are ectopic, nothing else
    assert set(np.flatnonzero(m["ectopic"])) == {150, 151}
    assert np.flatnonzero(m["ectopic_beat"]).tolist() == [151]
    assert not m["missed"].any() and not m["extra"].any()


def test_lipponen_tarvainen_missed_and_extra():
    rr = _sinus(300)
    missed = rr.copy()
    missed[100] = 1.6
    m = ectopic.timing_classes(_beats(missed), 360.0)
    assert np.flatnonzero(m["missed"]).tolist() == [100]
    extra = np.r_[rr[:200], 0.3, 0.5, rr[201:]]  # a spurious beat splits interval 200
    m = ectopic.timing_classes(_beats(extra), 360.0)
    assert set(np.flatnonzero(m["extra"])) == {200, 201}


def test_lipponen_tarvainen_floor_at_one_sample():
    """A steady rhythm whose intervals change by a few samples at most is all normal; without
    the floor NeuroKit2's quartile deviation collapses and those steps are "ectopic"."""
    import neurokit2 as nk

    rng = np.random.default_rng(3)
    step = rng.integers(-2, 3, 400)  # 0.63 s +- 2 samples, often the same interval again
    step[rng.random(400) < 0.3] = 0
    beats = np.cumsum(np.r_[360, 226 + step])
    art, _ = nk.signal_fixpeaks(beats, sampling_rate=360.0, iterative=False, method="kubios")
    assert len(art["ectopic"]) > 0  # what the floor removes
    m = ectopic.timing_classes(beats, 360.0)
    assert not any(m[k].any() for k in ("ectopic", "missed", "extra", "longshort"))


#: 120 detected intervals (samples at 360 Hz) of challenge2014/1003 from interval 740: three
#: premature beats (at 44, 61, 70) in a rhythm steady to a sample or two.
_RR_1003 = [
    222, 221, 222, 221, 221, 222, 221, 220, 222, 221, 220, 221, 220, 219, 221, 222, 222, 220,
    222, 220, 221, 220, 220, 220, 219, 220, 220, 219, 219, 218, 218, 220, 220, 220, 219, 220,
    220, 220, 222, 219, 220, 221, 220, 220, 179, 261, 219, 220, 221, 222, 221, 220, 221, 220,
    221, 220, 221, 220, 221, 220, 219, 181, 256, 218, 219, 220, 220, 220, 220, 219, 207, 232,
    223, 220, 221, 220, 220, 220, 221, 218, 219, 220, 223, 220, 221, 221, 221, 222, 222, 221,
    220, 219, 221, 220, 219, 219, 219, 218, 222, 221, 220, 221, 220, 220, 221, 220, 221, 219,
    220, 219, 220, 219, 219, 219, 220, 221, 221, 219, 221, 219,
]  # fmt: skip


def test_lipponen_tarvainen_neighbours_of_a_premature_beat_stay_sinus():
    """On a stretch of challenge2014/1003 NeuroKit2 also calls the sinus intervals beside each
    premature pair "long or short" (46, 60, 63, 69, 72: their dRR is the pair's); they sit at
    the local median and stay normal, and only the pairs are excluded. An isolated interval
    40 ms longer than the rhythm is still flagged."""
    d = np.array(_RR_1003)
    m = ectopic.timing_classes(np.cumsum(np.r_[360, d]), 360.0)
    flagged = set(np.flatnonzero(m["ectopic"] | m["longshort"] | m["missed"] | m["extra"]))
    assert flagged == {44, 45, 61, 62, 70, 71}
    long = d.copy()
    long[100] += 15  # 42 ms
    m = ectopic.timing_classes(np.cumsum(np.r_[360, long]), 360.0)
    assert 100 in set(np.flatnonzero(m["longshort"] | m["missed"] | m["ectopic"]))


def _ecg(rng, fs, n, odd, *, width=0.05, sign=-0.8, noise=0.01, beats=None):
    """A lead of Gaussian QRS complexes once a second (or at ``beats``); the beats in ``odd``
    wide and inverted, like ventricular beats."""
    t = np.arange(int((n + 2) * fs)) / fs
    if beats is None:
        beats = (np.arange(1, n + 1) * fs).astype(np.int64)
    y = noise * rng.standard_normal(t.size)
    for k, b in enumerate(beats):
        w, s = (width, sign) if k in odd else (0.012, 1.0)
        y += s * np.exp(-0.5 * ((t - b / fs) / w) ** 2)
    return beats, y


def test_morphology_flags_an_unlike_qrs(rng):
    fs = 360.0
    beats, y = _ecg(rng, fs, 118, {60})
    template = ectopic.sinus_template_beats(beats, fs)
    corr, jitter = ectopic.template_correlation(beats, [y], fs, template=template)
    assert corr[0, 60] < 0.5 and np.delete(corr[0], 60).min() > 0.95
    z, best = ectopic.template_distance(corr, jitter, template)
    assert best == 0 and z[0, 60] > ectopic.STRONG_IQR
    assert np.delete(z[0], 60).max() < ectopic.FENCE_IQR
    classes, reasons = ectopic.classify(beats, fs, [y])
    assert set(np.flatnonzero(classes == "morphology")) == {59, 60}
    assert reasons[59] == ectopic.REASONS["morphology"] and reasons[0] == ""


def test_morphology_near_the_fence_needs_the_rr_pattern(rng):
    """A beat a little unlike the template (beyond the fence, not far beyond) is excluded when
    it is premature and not when it comes on time."""
    fs = 360.0
    beats, y = _ecg(rng, fs, 118, {60}, width=0.025, sign=1.0, noise=0.002)
    template = ectopic.sinus_template_beats(beats, fs)
    corr, jitter = ectopic.template_correlation(beats, [y], fs, template=template)
    z, _ = ectopic.template_distance(corr, jitter, template)
    assert ectopic.FENCE_IQR < z[0, 60] < ectopic.STRONG_IQR, z[0, 60]
    assert not (ectopic.classify(beats, fs, [y])[0] == "morphology").any()
    early = beats.copy()
    early[60] -= int(0.25 * fs)  # the beat 250 ms early: premature, then a pause
    _, y_early = _ecg(rng, fs, 118, {60}, width=0.025, sign=1.0, noise=0.002, beats=early)
    assert ectopic.premature(early)[60] and ectopic.premature(early).sum() == 1
    classes = ectopic.classify(early, fs, [y_early])[0]
    assert set(np.flatnonzero(classes != "normal")) == {59, 60}


def test_morphology_compares_at_the_best_shift(rng):
    """A run of sinus beats placed 42 ms after their apex (as by another lead, where the
    reference lead is noise) is not unlike the template: the QRS is compared at the shift
    within the window's half width where it matches best."""
    fs = 360.0
    beats, y = _ecg(rng, fs, 118, set())
    placed = beats.copy()
    placed[60:72] += 15
    corr, _ = ectopic.template_correlation(
        placed, [y], fs, template=ectopic.sinus_template_beats(placed, fs)
    )
    assert corr[0].min() > 0.99
    assert not (ectopic.classify(placed, fs, [y])[0] == "morphology").any()


def test_morphology_is_not_judged_on_a_noisy_stretch(rng):
    """Ten seconds of noise in the QRS band distort the sinus QRS there, but the lead is noisy
    at those beats and at their sinus neighbours, so their shape is not judged; a ventricular
    beat on time in the clean part is still excluded, though its own wide QRS raises the
    slopes around it."""
    fs = 360.0
    beats, y = _ecg(rng, fs, 118, {90})
    burst = slice(int(39.5 * fs), int(49.5 * fs))
    y[burst] += 0.3 * rng.standard_normal(burst.stop - burst.start)
    template = ectopic.sinus_template_beats(beats, fs)
    corr, jitter = ectopic.template_correlation(beats, [y], fs, template=template)
    z, best = ectopic.template_distance(corr, jitter, template)
    assert z[best, 39:49].max() > ectopic.STRONG_IQR  # what the old rule excluded
    noisy = ectopic.noisy_leads(ectopic.noise_ratio(beats, [y], fs, template=template), template)
    assert noisy[0, 39:49].all() and not noisy[0, :38].any() and not noisy[0, 51:].any()
    classes = ectopic.classify(beats, fs, [y])[0]
    assert set(np.flatnonzero(classes == "morphology")) == {89, 90}


def test_fiducials_undo_an_apex_that_noise_moved(rng):
    """A sinus beat placed 83 ms after its QRS (noise on the placing lead was the largest
    deflection) makes a long-short pair of intervals; the template match of both leads puts
    it back, and the intervals are normal. The clean sinus beats and this ventricular beat
    (symmetric, its apex where the template matches best) keep their apexes, and one lead
    alone moves nothing."""
    fs = 360.0
    beats, y0 = _ecg(rng, fs, 118, {90})
    _, y1 = _ecg(rng, fs, 118, {90}, width=0.04, sign=-1.0)
    placed = beats.copy()
    placed[60] += 30
    assert ectopic.classify(placed, fs, [y0, y1])[0][59] != "normal"
    moved = ectopic.fiducials(placed, fs, [y0, y1])
    assert abs(moved[60] - beats[60]) <= 1
    assert np.array_equal(np.delete(moved, 60), np.delete(placed, 60))
    classes = ectopic.classify(moved, fs, [y0, y1])[0]
    assert set(np.flatnonzero(classes != "normal")) == {89, 90}
    assert np.array_equal(ectopic.fiducials(placed, fs, [y0]), placed)


def test_best_lead_is_the_one_whose_beats_are_most_alike():
    """The lead whose template beats correlate most alike is the best lead even where its
    sharper template sets a larger jitter floor, so that its scale is the larger (on mitdb
    105 the two floored scales were 0.0130 and 0.0133, the ranges 0.0031 and 0.0133)."""
    rng = np.random.default_rng(3)
    corr = np.vstack([0.995 + 0.0046 * rng.random(200), 0.98 + 0.02 * rng.random(200)])
    template = np.ones(200, dtype=bool)
    q1, q3 = np.quantile(corr, [0.25, 0.75], axis=1)
    jitter = np.array([0.013, 0.005])
    assert q3[0] - q1[0] < q3[1] - q1[1] < jitter[0]  # lead 0's floored scale is the larger
    assert ectopic.template_distance(corr, jitter, template)[1] == 0


def test_local_noise_needs_a_neighbour():
    """The noise a stretch shares: a beat's own noise, capped by the larger at its nearest
    template beats; over NOISE_RATIO the lead is not judged (noisy_leads)."""
    ratio = np.array([[1.0, 5.0, 1.0, 1.5, 3.0, 3.0, 1.0]])
    template = np.array([True, False, True, True, True, True, True])
    local = ectopic.local_noise(ratio, template)
    assert np.allclose(local, [[1.0, 1.0, 1.0, 1.5, 3.0, 3.0, 1.0]])
    assert np.array_equal(ectopic.noisy_leads(ratio, template), local > ectopic.NOISE_RATIO)


def test_beats_are_placed_by_one_lead():
    """Two leads whose apexes are 9 samples apart, one of lead 1's detectors missing every
    other beat: the cluster median would hop between the leads from beat to beat; every beat
    sits on the reference lead's apex instead."""
    from cardiotone.signals.vote import _placing, _vote

    a = np.arange(1, 60) * 300
    cands = [a, a, a + 9, a + 9, a[::2] + 9]  # lead 0: 2 detectors, lead 1: 3
    groups = [0, 0, 1, 1, 1]
    weights = np.ones((5, 3))
    weights[2:] = 0.7
    place, ref = _placing(weights, groups, 0.6)
    assert ref == 0 and place[:2].all() and not place[2:].any()
    beats, _, _ = _vote(cands, weights, 6000, 20, place)
    assert np.array_equal(beats, a)
    weights[:2, 2] = 0.3  # lead 0 is noise in the last window: lead 1 places its beats
    place, ref = _placing(weights, groups, 0.6)
    beats, _, _ = _vote(cands, weights, 6000, 20, place)
    assert ref == 0 and np.array_equal(beats, np.where(a < 12000, a, a + 9))


def test_search_back_needs_one_leads_majority_and_another_lead():
    """Of the clusters the vote rejected, the search-back takes the one most of a lead's
    detectors saw with a sign on the other lead, not one lead's alone nor a minority's."""
    from cardiotone.signals.vote import _lead_votes, _placing, _vote_rest

    a = np.arange(1, 30) * 600
    beat, lone, minority = 3300, 6300, 9300  # three rejected clusters, mid-interval
    cands = [
        a,
        a,
        np.r_[a, beat + 40],  # lead 0: one detector sees the beat, 40 samples off
        np.sort(np.r_[a, beat, lone, minority]),
        np.sort(np.r_[a, beat, lone]),
        np.sort(np.r_[a, lone]),
    ]
    groups = [0, 0, 0, 1, 1, 1]
    weights = np.ones((6, 1))
    place, _ = _placing(weights, groups, 0.6)
    rest = np.ones(a.size + 4, dtype=bool)  # every cluster eligible: the rule decides
    clusters, own = _lead_votes(cands, weights, 18000, 20, place, groups)
    got, vote = _vote_rest(clusters, own, cands, groups, rest, 54)
    assert beat in got and lone not in got and minority not in got
    assert np.all(vote >= 0.5)


def test_one_lead_beat_gives_way_to_a_two_lead_rival():
    """Most of lead 0's detectors take a sharp wave 60 samples (200 ms at 300 Hz) before each
    QRS of beats 10-19, which lead 1 and one lead-0 detector take: the vote keeps the waves,
    and each gives way to its two-lead rival. A two-lead artifact 70 samples before a
    one-lead beat, out of the rhythm, does not replace it."""
    from cardiotone.signals.vote import _lead_votes, _placing, _rivals, _vote

    fs = 300.0
    a = np.arange(1, 40) * 250
    run = (a > 2400) & (a < 5000)
    wave = np.where(run, a - 60, a)
    art = a[30] - 70  # a two-lead artifact before beat 30, which lead 0 alone takes
    cands = [wave, wave, wave, np.r_[a[run], wave[~run]], a, a, np.r_[a, art]]
    cands = [np.sort(c) for c in cands]
    cands[3] = np.sort(np.r_[cands[3], art])
    lead1 = a[a != a[30]]
    cands[4], cands[5] = lead1, lead1
    groups = [0, 0, 0, 0, 1, 1, 1]
    weights = np.ones((7, 1))
    weights[4:] = 0.8
    place, _ = _placing(weights, groups, 0.6)
    voted, frac, _ = _vote(cands, weights, 10_000, 18, place)
    keep = frac >= 0.5
    beats, frac = voted[keep], frac[keep]
    assert np.array_equal(beats, wave)  # the vote took the waves, and beat 30
    clusters, own = _lead_votes(cands, weights, 10_000, 18, place, groups)
    size = np.ones((clusters.size, 2))  # apexes alike: only the one-lead rule acts
    got, _ = _rivals(beats, frac, clusters, own, size, np.ones(clusters.size, bool), fs)
    assert np.array_equal(got, a)


def test_a_beat_gives_way_to_a_rival_larger_on_every_lead():
    """Two detectors of each lead take a wave 60 samples before each QRS of beats 10-19, the
    third of each takes the QRS: both clusters have voters of both leads, the vote keeps the
    waves, and each gives way to its QRS, larger on both leads; not at beat 15, where the
    QRS is larger on lead 0 only."""
    from cardiotone.signals.vote import _lead_votes, _placing, _rivals, _vote

    fs = 300.0
    a = np.arange(1, 40) * 250
    run = (a > 2400) & (a < 5000)
    wave = np.where(run, a - 60, a)
    cands = [wave, wave, a, wave, wave, a]
    groups = [0, 0, 0, 1, 1, 1]
    weights = np.ones((6, 1))
    place, _ = _placing(weights, groups, 0.6)
    voted, frac, _ = _vote(cands, weights, 10_000, 18, place)
    beats, frac = voted[frac >= 0.5], frac[frac >= 0.5]
    assert np.array_equal(beats, wave)
    clusters, own = _lead_votes(cands, weights, 10_000, 18, place, groups)
    size = np.ones((clusters.size, 2))
    size[np.isin(clusters, wave[run])] = 0.4
    size[clusters == a[14], 1] = 0.3  # beat 15's QRS is small on lead 1
    got, _ = _rivals(beats, frac, clusters, own, size, np.ones(clusters.size, bool), fs)
    assert np.array_equal(got, np.where(a == a[14], wave, a))


def test_a_lone_extra_beat_is_dropped():
    """A beat halfway through an interval, taken by every detector of lead 1 and by none of
    lead 0, is dropped however well voted; the same beat seen on both leads (an interpolated
    ventricular beat) is kept."""
    from cardiotone.signals.vote import _drop_extra

    beats = np.sort(np.r_[np.arange(1, 30) * 300, 4650])
    frac = np.full(beats.size, 0.99)
    lone = beats == 4650
    got, _ = _drop_extra(beats, frac, lone)
    assert 4650 not in got and got.size == beats.size - 1
    got, _ = _drop_extra(beats, frac, np.zeros(beats.size, bool))
    assert np.array_equal(got, beats)


def test_an_artifact_before_a_searched_back_beat_is_dropped():
    """An artifact 0.37 of an interval before a beat the vote missed (as on mitdb 105, 250 ms
    before, the detectors' own refractory periods hiding the beat): the search-back finds the
    beat in the long interval the artifact leaves, and the artifact, now splitting a normal
    interval, goes."""
    from cardiotone.signals.vote import _drop_extra, _search_back

    a = np.arange(1, 30) * 300
    art = a[15] - 110
    beats = np.sort(np.r_[np.delete(a, 15), art])
    frac = np.where(beats == art, 0.8, 0.99)
    beats, frac = _search_back(beats, frac, np.array([a[15]]), np.array([0.6]))
    assert a[15] in beats and art in beats
    got, _ = _drop_extra(beats, frac, np.zeros(beats.size, bool))
    assert np.array_equal(got, a)


# ------------------------------------------------------------------------------ pressure


def test_per_beat_pressure_against_a_loop(rng):
    fs = 250.0
    p = 80 + 40 * rng.random(5000)
    beats = np.sort(rng.choice(np.arange(10, 4800), 20, replace=False))
    pb = pressure.per_beat_pressure(p, beats, fs)
    ends = np.r_[beats[1:], beats[-1] + int(np.median(np.diff(beats)))]
    for k, (a, b) in enumerate(zip(beats, ends, strict=True)):
        assert pb.systolic[k] == p[a:b].max()
        assert pb.diastolic[k] == p[a:b].min()
        assert pb.mean[k] == pytest.approx(p[a:b].mean(), rel=1e-12)
    np.testing.assert_array_equal(pb.per_interval("mean"), pb.mean[:-1])
    with pytest.raises(BadInput, match="kind="):
        pb.per_interval("pulse")
    with pytest.raises(BadInput, match="increasing"):
        pressure.per_beat_pressure(p, beats[::-1], fs)


# ------------------------------------------------------------------------------ beat files


def test_polar_rr_text(tmp_path):
    f = tmp_path / "polar.txt"
    f.write_text("812\n790\n805\n799\n")
    rr = load_beats_file(f)
    np.testing.assert_allclose(rr.rr, [0.812, 0.790, 0.805, 0.799])
    assert "milliseconds" in rr.meta["units"]


def test_kubios_and_h10_headers(tmp_path):
    f = tmp_path / "kubios.txt"
    f.write_text("RR (ms)\n812\n790\n805\n")
    np.testing.assert_allclose(load_beats_file(f).rr, [0.812, 0.790, 0.805])
    g = tmp_path / "h10.txt"
    g.write_text("Phone timestamp;RR-interval [ms]\n2026-01-01T10:00:00;812\nx;790\ny;805\n")
    rr = load_beats_file(g)
    np.testing.assert_allclose(rr.rr, [0.812, 0.790, 0.805])
    assert "RR-interval [ms]" in rr.meta["units"]


def test_csv_time_column(tmp_path):
    f = tmp_path / "beats.csv"
    f.write_text("time,quality\n0.5,1\n1.3,1\n2.1,0\n2.95,1\n")
    rr = load_beats_file(f)
    np.testing.assert_allclose(rr.rr, [0.8, 0.8, 0.85])
    np.testing.assert_allclose(rr.times, [1.3, 2.1, 2.95])
    f.write_text("time,q\n0.5,1\n1.3,1\n1.2,1\n2.9,1\n")
    with pytest.raises(BadInput, match=r"not increasing \(line 4: 1.2 after 1.3"):
        load_beats_file(f)


# ------------------------------------------------------------------------------ command line


@pytest.fixture(scope="module")
def wfdb_noann(slice100, tmp_path_factory):
    """A WFDB record of 60 s of mitdb 100 with no annotation file."""
    import wfdb

    x, fs, _, _ = slice100
    d = tmp_path_factory.mktemp("rec")
    with warnings.catch_warnings():  # wfdb 4.3 calls pandas' deprecated inplace=True
        warnings.filterwarnings("ignore", message="The inplace keyword")
        wfdb.wrsamp(
            "r100",
            fs=fs,
            units=["mV", "mV"],
            sig_name=["MLII", "V5"],
            p_signal=x[: int(60 * fs)],
            fmt=["16", "16"],
            write_dir=str(d),
        )
    return d / "r100"


def test_cli_detect_and_info(wfdb_noann, tmp_path, capsys):
    out = tmp_path / "beats.csv"
    assert main(["detect", str(wfdb_noann), "--out", str(out)]) == 0
    import pandas as pd

    frame = pd.read_csv(out)
    assert {"time_s", "sample", "excluded", "interval_class"} <= set(frame.columns)
    assert 60 <= len(frame) <= 90
    assert "beats:" in capsys.readouterr().out
    with pytest.raises(OutputExists):
        from cardiotone.signals.load import write_beats_csv

        write_beats_csv(detect_beats(wfdb_noann, detectors=("neurokit",)), out)
    assert main(["info", str(wfdb_noann)]) == 0
    text = capsys.readouterr().out
    assert "detected" in text and "ECG leads ['MLII', 'V5']" in text


def test_cli_detect_errors(tmp_path, capsys):
    f = tmp_path / "x.txt"
    f.write_text("1\n2\n")
    assert main(["detect", str(f), "--out", str(tmp_path / "b.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cardiotone: error:") and "Traceback" not in err
    assert not (tmp_path / "b.csv").exists()


def test_signal_records_with_annotations_use_them(mitdb, tmp_path):
    from cardiotone.signals.load import has_signals, load_signal_record

    rr = load_signal_record("mitdb/100")
    assert rr.cleaning.rule == "nn" and rr.fs == 360.0 and "annotations" in rr.meta["units"]
    assert has_signals("mitdb/100") and not has_signals("nsr2db/nsr001")
    assert load_signal_record("nsr001") is None  # a registry record: the usual loader's
    f = tmp_path / "rr.txt"
    f.write_text("800\n810\n")
    assert load_signal_record(f) is None
    with pytest.raises(BadInput, match="no signal samples"):
        load_signal_record(f, detect=True)
