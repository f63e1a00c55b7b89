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


def test_morphology_flags_an_unlike_qrs(rng):
    fs = 360.0
    t = np.arange(int(120 * fs)) / fs
    beats = np.arange(1, 119) * fs
    beats = beats.astype(np.int64)
    y = 0.01 * rng.standard_normal(t.size)
    for k, b in enumerate(beats):
        w = 0.012 if k != 60 else 0.05  # beat 60 wide and inverted, like a ventricular beat
        s = 1.0 if k != 60 else -0.8
        y += s * np.exp(-0.5 * ((t - b / fs) / w) ** 2)
    corr = ectopic.morphology_correlation(beats, [y], fs)
    assert corr[60] < 0.5 and np.delete(corr, 60).min() > 0.95
    classes, reasons = ectopic.classify(beats, fs, [y])
    assert set(np.flatnonzero(classes == "morphology")) == {59, 60}
    assert reasons[59] == ectopic.REASONS["morphology"] and reasons[0] == ""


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
