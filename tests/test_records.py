"""Every record of the shared PhysioNet mirror, checked against an independent reading of the
WFDB annotation files, and the paper's numbers for nsr001."""

from __future__ import annotations

import csv
from collections import Counter
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from cardiotone import load_record
from cardiotone.cleaning import clean_intervals
from cardiotone.physionet import list_records, record_stats

MIRROR = {"nsr2db": "ecg", "chf2db": "ecg", "nsrdb": "atr"}

# MIT annotation codes (WFDB's ecgcodes.h) -> symbols, written out here independently of wfdb.
MIT_SYMBOLS = dict(
    enumerate(
        [None, "N", "L", "R", "a", "V", "F", "J", "A", "S", "E", "j", "/", "Q", "~", None, "|"]
        + [None, "s", "T", "*", "D", '"', "=", "p", "B", "^", "t", "+", "u", "?", "!", "[", "]"]
        + ["e", "n", "@", "x", "f", "(", ")", "r"]
    )
)
MIT_BEATS = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 25, 30, 31, 34, 35, 38, 41}
SKIP, NUM, SUB, CHN, AUX = 59, 60, 61, 62, 63


@cache
def read_mit(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Independent reader of the WFDB MIT annotation format: (sample numbers, codes).

    16-bit little-endian words, code = top 6 bits, time increment = low 10 bits; SKIP is
    followed by a 32-bit increment (high word first), AUX by its bytes padded to a word;
    NUM/SUB/CHN modify the previous annotation; a zero word ends the file.
    """
    words = np.frombuffer(path.read_bytes(), dtype="<u2").astype(np.int64)
    codes = words >> 10
    # Only SKIP, AUX and the end word carry payloads; walk those, vectorise the rest.
    stops = np.flatnonzero((codes == SKIP) | (codes == AUX) | (words == 0))
    incr, code_out = [], []
    pos, extra = 0, 0
    for s in stops:
        if s < pos:
            continue  # inside a payload
        seg = slice(pos, s)
        plain = (codes[seg] < NUM) & (codes[seg] > 0)
        i = words[seg] & 0x3FF
        # the time increment of skipped (modifier) words is their value, not time: drop them
        incr.append(i[plain])
        code_out.append(codes[seg][plain])
        if incr[-1].size:
            incr[-1][0] += extra
            extra = 0
        if words[s] == 0:
            break
        if codes[s] == SKIP:
            hi, lo = words[s + 1], words[s + 2]
            delta = (hi << 16) | lo
            extra += delta - (1 << 32) if delta >= 1 << 31 else delta
            pos = s + 3
        else:  # AUX
            pos = s + 1 + (int(words[s] & 0x3FF) + 1) // 2
    else:
        raise AssertionError(f"{path}: no end-of-file word")
    return np.cumsum(np.concatenate(incr)), np.concatenate(code_out)


def mirror_records():
    for db in MIRROR:
        for rec in list_records(db):
            yield db, rec


# A few records in the default run (first and last of each database and some with rare beat
# types); the full sweep over all 101 is marked slow (wfdb takes ~0.5 s per record).
QUICK = {"nsr001", "nsr054", "chf201", "chf229", "16265", "19830", "chf215", "nsr018"}


@pytest.fixture(scope="module")
def record_stats_tsv(mirror) -> dict[str, dict]:
    with open(mirror / "RECORD_STATS.tsv", newline="") as fh:
        return {row["record"]: row for row in csv.DictReader(fh, delimiter="\t")}


def test_independent_reader_agrees_with_mirror_stats_and_registry(mirror, record_stats_tsv):
    """Fast check over all 101 records: independent parse vs RECORD_STATS.tsv and registry."""
    n = 0
    for db, rec in mirror_records():
        samples, codes = read_mit(mirror / db / f"{rec}.{MIRROR[db]}")
        counts = Counter(MIT_SYMBOLS[c] for c in codes.tolist())
        row = record_stats_tsv[rec]
        listed = dict(kv.split(":") for kv in row["symbols"].split())
        assert {k: str(v) for k, v in counts.items()} == listed, rec
        beats = int(np.isin(codes, list(MIT_BEATS)).sum())
        assert beats == int(row["n_beats"]) == record_stats(db)[rec]["beats"], rec
        assert codes.size == int(row["n_ann"]), rec
        assert np.all(np.diff(samples) >= 0), rec
        n += 1
    assert n == 54 + 29 + 18


@pytest.mark.parametrize(
    ("db", "rec"),
    [
        pytest.param(db, rec, marks=() if rec in QUICK else pytest.mark.slow, id=rec)
        for db, rec in mirror_records()
    ],
)
def test_record_loads_and_matches_independent_reading(mirror, db, rec):
    samples, codes = read_mit(mirror / db / f"{rec}.{MIRROR[db]}")
    beat = np.isin(codes, list(MIT_BEATS))
    beat_samples = samples[beat]
    beat_symbols = np.array([MIT_SYMBOLS[c] for c in codes[beat].tolist()])

    raw = load_record(rec, clean=None, download=False)
    assert raw.db == db and raw.record == rec and raw.fs == 128.0
    assert raw.cleaning.n_beats == beat_samples.size
    assert raw.cleaning.n_annotations == codes.size
    # raw intervals: exactly the beat-to-beat sample differences (none zero in the mirror)
    np.testing.assert_array_equal(raw.times * raw.fs, beat_samples[1:])
    np.testing.assert_array_equal(raw.rr * raw.fs, np.diff(beat_samples))
    np.testing.assert_array_equal(raw.symbols, beat_symbols[1:])
    assert raw.contiguous[1:].all()

    nn = load_record(rec, download=False)
    # independent NN rule: consecutive beats (in annotation order) both N, nothing in between
    bidx = np.flatnonzero(beat)
    ok = (np.diff(bidx) == 1) & (codes[bidx[:-1]] == 1) & (codes[bidx[1:]] == 1)
    np.testing.assert_array_equal(nn.times * nn.fs, samples[bidx[1:]][ok])
    np.testing.assert_array_equal(nn.rr * nn.fs, np.diff(samples[bidx])[ok])
    assert nn.cleaning.n_kept == ok.sum() == len(nn)
    assert sum(nn.cleaning.removed.values()) == nn.cleaning.n_raw - nn.cleaning.n_kept
    assert np.all(nn.rr > 0) and set(nn.symbols) == {"N"}
    # rr are exact multiples of 1/fs, and each interval starts at a beat of the record
    assert np.array_equal(nn.rr * nn.fs, np.round(nn.rr * nn.fs))
    assert np.isin((nn.times - nn.rr) * nn.fs, beat_samples).all()
    # contiguous exactly where the previous kept interval ended at this one's start
    starts = np.round((nn.times - nn.rr) * nn.fs)
    np.testing.assert_array_equal(nn.contiguous[1:], starts[1:] == np.round(nn.times[:-1] * nn.fs))
    assert nn.meta["sha256_ok"] == {f: True for f in nn.meta["sha256"]}


def test_nsr001_first_1000_intervals_match_the_paper(nsr001):
    """The paper quotes RRmin .531 s and RRmax .852 s for nsr001's first 1000 intervals."""
    w = nsr001.window(beats=1000)
    assert len(w) == 1000
    assert w.rr.min() == 0.53125
    assert w.rr.max() == 0.8515625
    assert w.resolution == 1 / 128


def test_nsr001_metadata(nsr001):
    assert nsr001.meta["age"] == 64 and nsr001.meta["sex"] == "F"
    assert nsr001.meta["comments"] == ("Age: 64 Sex: F",)
    assert nsr001.meta["sha256"]["nsr001.ecg"].startswith("e3e207a42f2c2b07")
    frame = nsr001.to_frame()
    assert list(frame.columns) == ["time", "rr", "symbol"] and len(frame) == len(nsr001)


# ---------------------------------------------------------------------------------------------
# the cleaning rules on hand-made annotation sequences
# ---------------------------------------------------------------------------------------------


def test_nn_cleaning_rules_by_reason():
    #            0    1    2    3    4    5    6    7    8    9
    symbols = ["N", "N", "~", "N", "N", "V", "N", "N", "|", "N", "N", "N"]
    samples = [0, 100, 150, 200, 300, 390, 500, 600, 650, 700, 800, 1000]
    end, length, rep = clean_intervals(samples, symbols, 100.0)
    # beats at indices 0 1 3 4 5 6 7 9 10 11 -> 9 raw intervals
    assert rep.n_beats == 10 and rep.n_raw == 9 and rep.n_annotations == 12
    assert dict(rep.removed) == {
        "spans non-beat annotation '~'": 1,
        "spans non-beat annotation '|'": 1,
        "non-N beat at either end": 2,
    }
    np.testing.assert_array_equal(end, [1, 4, 7, 10, 11])
    np.testing.assert_array_equal(length, [100, 100, 100, 100, 200])

    _, _, rep = clean_intervals(samples, symbols, 100.0, rr_range=(0.5, 1.5))
    assert rep.removed["outside rr_range [0.5, 1.5] s"] == 1 and rep.n_kept == 4

    end, length, rep = clean_intervals(samples, symbols, 100.0, clean=None)
    assert rep.n_kept == 9 and rep.removed == {}
    np.testing.assert_array_equal(
        length, np.diff(np.array(samples)[[0, 1, 3, 4, 5, 6, 7, 9, 10, 11]])
    )


def test_zero_length_interval_dropped():
    _, length, rep = clean_intervals([0, 10, 10, 20], ["N", "N", "N", "N"], 10.0, clean=None)
    assert rep.removed == {"zero length (two beats at one sample)": 1}
    np.testing.assert_array_equal(length, [10, 10])


def test_rr_range_filter_on_a_record(nsr001):
    r = load_record("nsr001", download=False, rr_range=(0.6, 1.0))
    assert r.rr.min() >= 0.6 and r.rr.max() <= 1.0
    assert r.cleaning.n_kept == int(((nsr001.rr >= 0.6) & (nsr001.rr <= 1.0)).sum())


class _Holder:  # what a process pool sends: a plain object holding a series, no __reduce__
    def __init__(self, data):
        self.data = data


def test_series_pickles_natively(nsr001):
    import pickle

    from cardiotone.records import CleaningReport, FrozenMap, RRSeries

    assert "__reduce__" not in vars(RRSeries) and "__reduce__" not in vars(CleaningReport)
    part = nsr001.window(0, beats=500)
    back = pickle.loads(pickle.dumps(_Holder(part))).data
    np.testing.assert_array_equal(back.rr, part.rr)
    np.testing.assert_array_equal(back.times, part.times)
    np.testing.assert_array_equal(back.symbols, part.symbols)
    assert (back.db, back.record, back.resolution, back.fs) == (
        part.db,
        part.record,
        part.resolution,
        part.fs,
    )
    assert dict(back.meta) == dict(part.meta) and isinstance(back.meta, FrozenMap)
    assert back.cleaning == part.cleaning and back.sha256 == part.sha256
    # as immutable as the original
    for a in (back.rr, back.times, back.symbols):
        assert not a.flags.writeable
    with pytest.raises(TypeError):
        back.meta["age"] = 1
    with pytest.raises(TypeError):
        back.cleaning.removed["x"] = 1
    with pytest.raises(AttributeError):
        back.meta._items = {}
