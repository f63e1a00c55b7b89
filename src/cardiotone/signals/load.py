"""One entry for every source a user brings: a signal record is detected (or its annotations
read), a device export is parsed; the command line calls these and prints."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import BadInput, TooFewIntervals
from ..records import RRSeries
from .formats import _quiet_wfdb, _resolve_wfdb

__all__ = ["has_signals", "load_signal_record", "write_beats_csv"]

_EDF = (".edf", ".bdf", ".rec")


def has_signals(source) -> bool:
    """True for an EDF file, or a WFDB record whose signal files are all present."""
    p = Path(source)
    if p.suffix.lower() in _EDF:
        return p.is_file()
    w = _resolve_wfdb(str(source))
    if w is None:
        return False
    with _quiet_wfdb() as wfdb:
        try:
            h = wfdb.rdheader(str(w))
        except Exception:  # a header wfdb cannot read is not a signal record
            return False
    files = set(h.file_name or ())
    return bool(files) and all((w.parent / f).is_file() for f in files)


def _from_annotations(w: Path, *, clean, rr_range) -> RRSeries:
    from ..cleaning import clean_intervals
    from ..physionet import read_annotations, read_header

    fs, comments, _ = read_header(w.with_name(w.name + ".hea"))
    samples, symbols = read_annotations(w.with_name(w.name + ".atr"))
    end, length, report = clean_intervals(samples, symbols, fs, clean=clean, rr_range=rr_range)
    if report.n_kept < 2:
        raise TooFewIntervals(f"record {w}: {report.n_kept} interval(s) left after cleaning")
    return RRSeries(
        times=samples[end] / fs,
        rr=length / fs,
        symbols=symbols[end],
        fs=fs,
        resolution=1.0 / fs,
        record=w.name,
        meta={"source": str(w), "comments": comments, "units": f"annotations (.atr) at {fs:g} Hz"},
        cleaning=report,
    )


def load_signal_record(
    source: str | os.PathLike,
    *,
    detect: bool = False,
    channels=None,
    clean: str | None = "nn",
    rr_range=None,
) -> RRSeries | None:
    """RR intervals of a signal record, or None when ``source`` is not one (a registry name
    such as ``nsr001`` or an RR text file: the caller's usual loader takes it).

    A WFDB record (path, or ``db/record`` under ``$CARDIOTONE_DATA``) with reference
    annotations (``.atr``) is read from them unless ``detect``; one without annotations, or an
    EDF file, is detected (:func:`~cardiotone.signals.detect.detect_beats`). The returned
    series' ``meta["detection_summary"]`` says what detection found.

    Raises
    ------
    BadInput
        ``detect`` for a source with no signal samples.
    """
    w = _resolve_wfdb(str(source))
    if not has_signals(source):
        if detect and (w is not None or Path(source).is_file()):
            raise BadInput(f"{source} has no signal samples to detect beats in")
        return None
    if w is not None and not detect and w.with_name(w.name + ".atr").is_file():
        return _from_annotations(w, clean=clean, rr_range=rr_range)
    if rr_range is not None or clean not in ("nn", None):
        raise BadInput(
            "--clean and --rr-range apply to annotations; detected beats are cleaned "
            "by their interval classes"
        )
    from .detect import detect_beats

    det = detect_beats(source if w is None else w, channels=channels)
    rr = det.rr()
    meta = dict(rr.meta)
    meta["detection_summary"] = det.summary()
    return RRSeries(
        times=rr.times,
        rr=rr.rr,
        symbols=rr.symbols,
        fs=rr.fs,
        resolution=rr.resolution,
        record=rr.record,
        meta=meta,
        cleaning=rr.cleaning,
    )


def write_beats_csv(detection, path, *, force: bool = False) -> Path:
    """Write one row per detected beat (see ``BeatDetection.to_frame``) atomically."""
    from .._io import atomic_write
    from ..errors import OutputExists

    path = Path(path)
    if path.exists() and not force:
        raise OutputExists(f"{path} exists; pass --force to overwrite it")
    frame = detection.to_frame()
    text = frame.to_csv(index=False, float_format="%.6f")
    return atomic_write(path, text)
