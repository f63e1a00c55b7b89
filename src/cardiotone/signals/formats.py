"""Signals and beat files users bring: WFDB signal records, EDF/EDF+, arrays, and RR or
beat-time text exports (Polar, Kubios, CSV with a time column).

EDF/EDF+ is read with pyedflib (a thin wrapper of the reference EDFlib C library: it reads
EDF and EDF+ with per-channel rates and physical scaling, and writes them, which the tests use
to build small files; MNE would bring a much larger stack for the same reading).
"""

from __future__ import annotations

import hashlib
import os
import re
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import BadInput, BadRecord, RecordNotFound
from ..records import RRSeries

__all__ = [
    "ECG_NAMES",
    "PRESSURE_NAMES",
    "Signal",
    "choose_channels",
    "load_beats_file",
    "read_signal",
]

#: Channel names taken for ECG leads (case-insensitive, whole name or prefix "ECG").
ECG_NAMES = re.compile(
    r"^(ecg.*|ekg.*|ml ?ii|mlii|mli|mliii|v[1-6]|i|ii|iii|avr|avl|avf|lead.*|d[1-3])$",
    re.IGNORECASE,
)
#: Channel names taken for arterial pressure (invasive ART/ABP, finger pressure).
PRESSURE_NAMES = re.compile(r"^(art|abp|ap|bp|aobp|fap|finger.*pressure|pleth.*bp)$", re.I)
MIN_FS = 100.0  # Hz: below it the QRS complex is not resolved


@dataclass(frozen=True, eq=False)
class Signal:
    """Samples of a multichannel recording in physical units.

    Attributes
    ----------
    data : ndarray, shape (n_samples, n_channels)
    fs : float
        Sampling frequency (Hz).
    names, units : tuple of str
        Channel names and physical units.
    source : str
        Where the samples came from (a path, or ``"array"``).
    record : str or None
        Record name (file stem), where there is one.
    annotations : dict
        Reference beat annotations found beside a WFDB record: ``{"sample", "symbol",
        "path"}``; empty when none.
    meta : dict
        Format, sha256 of the files read.
    """

    data: np.ndarray
    fs: float
    names: tuple[str, ...]
    units: tuple[str, ...]
    source: str
    record: str | None = None
    annotations: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.data.shape[0])


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@contextmanager
def _quiet_wfdb():
    """Import wfdb with its pandas deprecation warnings silenced (as physionet._wfdb)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The inplace keyword")
        import wfdb

        yield wfdb


def _resolve_wfdb(source: str) -> Path | None:
    """The record path (no extension) of a WFDB record ``source``, or None if not one.

    ``source`` may be a path with or without ``.hea``, or ``db/record`` under
    ``$CARDIOTONE_DATA``.
    """
    p = Path(source)
    if p.suffix == ".hea":
        p = p.with_suffix("")
    if p.with_name(p.name + ".hea").is_file():
        return p
    root = os.environ.get("CARDIOTONE_DATA")
    if root and not p.is_absolute():
        q = Path(root) / p
        if q.with_name(q.name + ".hea").is_file():
            return q
    return None


def _read_wfdb(path: Path, *, annotator: str = "atr") -> Signal:
    with _quiet_wfdb() as wfdb:
        try:
            rec = wfdb.rdrecord(str(path))
        except Exception as exc:  # wfdb raises many types on bad files
            raise BadRecord(f"cannot read the WFDB record {path}: {exc}") from None
        if rec.p_signal is None or rec.n_sig == 0:
            raise BadRecord(f"WFDB record {path} holds no signals")
        ann = {}
        apath = path.with_name(f"{path.name}.{annotator}")
        if apath.is_file():
            try:
                a = wfdb.rdann(str(path), annotator)
            except Exception as exc:
                raise BadRecord(f"cannot read the annotation file {apath}: {exc}") from None
            ann = {
                "sample": np.asarray(a.sample, dtype=np.int64),
                "symbol": np.asarray(a.symbol, dtype="U1"),
                "path": str(apath),
            }
    files = [path.with_name(path.name + ".hea"), *{path.parent / f for f in rec.file_name}]
    return Signal(
        data=np.asarray(rec.p_signal, dtype=np.float64),
        fs=float(rec.fs),
        names=tuple(str(n) for n in rec.sig_name),
        units=tuple(str(u) for u in rec.units),
        source=str(path),
        record=path.name,
        annotations=ann,
        meta={"format": "WFDB", "sha256": {str(f): _sha256(f) for f in files if f.is_file()}},
    )


def _read_edf(path: Path) -> Signal:
    import pyedflib

    try:
        reader = pyedflib.EdfReader(str(path))
    except OSError as exc:
        raise BadRecord(f"cannot read the EDF file {path}: {exc}") from None
    try:
        labels = [lab.strip() for lab in reader.getSignalLabels()]
        rates = np.array([reader.getSampleFrequency(i) for i in range(len(labels))])
        dims = [reader.getPhysicalDimension(i).strip() for i in range(len(labels))]
        usable = [
            i for i, lab in enumerate(labels) if ECG_NAMES.match(lab) or PRESSURE_NAMES.match(lab)
        ]
        if not usable:
            raise BadInput(
                f"EDF file {path} has no ECG or arterial-pressure channel (channels: {labels}); "
                "name one with channels="
            )
        fs = float(rates[usable[0]])
        keep = [i for i in range(len(labels)) if rates[i] == fs]
        data = np.stack([reader.readSignal(i) for i in keep], axis=1)
    finally:
        reader.close()
    return Signal(
        data=data.astype(np.float64),
        fs=fs,
        names=tuple(labels[i] for i in keep),
        units=tuple(dims[i] for i in keep),
        source=str(path),
        record=path.stem,
        meta={"format": "EDF", "sha256": {str(path): _sha256(path)}},
    )


def read_signal(source, *, fs: float | None = None, names=None) -> Signal:
    """Read a recording: a WFDB record path (no extension needed), an EDF/EDF+ file, or an
    array ``(n_samples,)`` / ``(n_samples, n_channels)`` with ``fs=``.

    Raises
    ------
    RecordNotFound
        No such file or record.
    BadInput
        An array without ``fs``, fs below 100 Hz, non-finite samples, an EDF with no ECG or
        pressure channel.
    """
    if isinstance(source, Signal):
        sig = source
    elif isinstance(source, (str, os.PathLike)):
        if fs is not None:
            raise BadInput("fs= is for arrays; a file gives its own sampling frequency")
        p = Path(source)
        if p.suffix.lower() in (".edf", ".bdf", ".rec") and p.is_file():
            sig = _read_edf(p)
        elif (w := _resolve_wfdb(str(source))) is not None:
            sig = _read_wfdb(w)
        elif p.is_file():
            raise BadInput(
                f"{p} is neither a WFDB record nor an EDF file; RR or beat-time text files are "
                "read by load_beats_file"
            )
        else:
            raise RecordNotFound(f"no WFDB record ({p}.hea) or EDF file {p} found")
    else:
        if fs is None:
            raise BadInput("an array source needs fs= (its sampling frequency in Hz)")
        try:
            data = np.asarray(source, dtype=np.float64)
        except (TypeError, ValueError):
            raise BadInput("the signal array must be numeric") from None
        if data.ndim == 1:
            data = data[:, None]
        if data.ndim != 2:
            raise BadInput(f"the signal array must be 1-D or 2-D, got shape {data.shape}")
        n = data.shape[1]
        nm = (
            tuple(names)
            if names is not None
            else ("ECG",)
            if n == 1
            else tuple(f"ECG{i + 1}" for i in range(n))
        )
        if len(nm) != n:
            raise BadInput(f"{len(nm)} names for {n} channels")
        sig = Signal(
            data=data,
            fs=float(fs),
            names=nm,
            units=("",) * n,
            source="array",
            meta={"format": "array"},
        )
    if not sig.fs >= MIN_FS:
        raise BadInput(
            f"{sig.source}: fs = {sig.fs:g} Hz is below {MIN_FS:g} Hz; QRS detection needs at "
            "least 100 Hz"
        )
    if sig.n_samples < 10 * sig.fs:
        raise BadInput(f"{sig.source}: {sig.n_samples / sig.fs:.1f} s of signal; at least 10 s")
    return sig


def choose_channels(sig: Signal, channels=None) -> tuple[list[int], list[int], str]:
    """ECG lead and arterial-pressure channel indices, and a sentence saying the choice.

    ``channels`` selects leads by name or index (a single one or a sequence); by default every
    channel whose name looks like an ECG lead (:data:`ECG_NAMES`; an unnamed single channel
    counts). Pressure channels are found by name (:data:`PRESSURE_NAMES`).
    """
    pressure = [i for i, n in enumerate(sig.names) if PRESSURE_NAMES.match(n.strip())]
    if channels is None:
        ecg = [i for i, n in enumerate(sig.names) if ECG_NAMES.match(n.strip())]
        if not ecg and len(sig.names) == 1 and not pressure:
            ecg = [0]
        how = "chosen by name"
    else:
        items = [channels] if isinstance(channels, (str, int, np.integer)) else list(channels)
        ecg = []
        for c in items:
            if isinstance(c, (int, np.integer)):
                if not 0 <= c < len(sig.names):
                    raise BadInput(f"channel {c} is out of range (channels: {list(sig.names)})")
                ecg.append(int(c))
            elif c in sig.names:
                ecg.append(sig.names.index(c))
            else:
                raise BadInput(f"no channel {c!r} in {sig.source} (channels: {list(sig.names)})")
        pressure = [i for i in pressure if i not in ecg]
        how = "as given"
    if not ecg:
        raise BadInput(
            f"{sig.source} has no ECG channel (channels: {list(sig.names)}); name one with "
            "channels="
        )
    said = f"ECG leads {[sig.names[i] for i in ecg]} ({how})"
    if pressure:
        said += f", arterial pressure {[sig.names[i] for i in pressure]}"
    return ecg, pressure, said


_TIME_HEADER = re.compile(r"^(t|time|times|time_?s|beat_?time.*|timestamp.*|seconds?)$", re.I)
_RR_HEADER = re.compile(r"^(rr|ibi|nn).*", re.I)


def _split(line: str) -> list[str]:
    for sep in (",", "\t", ";"):
        if sep in line:
            return [f.strip() for f in line.split(sep)]
    return line.split()


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def load_beats_file(path, *, units: str = "auto", resolution: float | None = None) -> RRSeries:
    """RR intervals or beat times from a device export.

    Recognised layouts (blank lines and ``#`` comments skipped; fields split on ``,``, tab,
    ``;`` or white space):

    * Polar / Kubios RR text: one RR value per line (ms or s, decided as ``load_rr_file``
      does), with or without a one-line header;
    * a table with a header: a column named like ``rr``/``RR-interval [ms]``/``ibi`` gives
      intervals (ms when the header says ``ms``, else decided from the values); a column named
      ``time``/``t``/``time_s``/``beat_time``/``timestamp`` gives beat times in seconds, whose
      differences are the intervals.

    Raises
    ------
    BadInput
        Non-numeric values (the line is named), non-monotonic beat times, no usable column.
    """
    from ..textfiles import load_rr_file

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise RecordNotFound(f"beat file {path} not found") from None
    except UnicodeDecodeError:
        raise BadInput(f"beat file {path} is not a UTF-8 text file") from None
    rows = [
        (i, _split(line.strip()))
        for i, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.strip().startswith("#")
    ]
    if not rows:
        raise BadInput(f"beat file {path} holds no values")
    header = rows[0][1] if any(_number(f) is None for f in rows[0][1]) else None
    if header is None or len(header) == 1:
        return load_rr_file(path, units=units, resolution=resolution)
    time_cols = [i for i, h in enumerate(header) if _TIME_HEADER.match(h)]
    rr_cols = [i for i, h in enumerate(header) if _RR_HEADER.match(h)]
    if not time_cols and not rr_cols:
        raise BadInput(f"beat file {path}: no time or RR column among {header}")
    use_time = bool(time_cols) and not rr_cols
    col = time_cols[0] if use_time else rr_cols[0]
    values = []
    for lineno, fields in rows[1:]:
        v = _number(fields[col]) if col < len(fields) else None
        if v is None or not np.isfinite(v):
            raise BadInput(
                f"beat file {path}, line {lineno}: {fields!r} has no number in "
                f"column {header[col]!r}"
            )
        values.append(v)
    x = np.asarray(values)
    meta = {"source": str(path), "sha256": _sha256(path), "column": header[col]}
    if use_time:
        if x.size < 3:
            raise BadInput(f"beat file {path} holds {x.size} beat time(s); at least 3 are needed")
        d = np.diff(x)
        if np.any(d <= 0):
            k = int(np.flatnonzero(d <= 0)[0])
            raise BadInput(
                f"beat file {path}: beat times are not increasing (line {rows[k + 2][0]}: "
                f"{x[k + 1]:g} after {x[k]:g})"
            )
        meta["units"] = "beat times in seconds (column " + repr(header[col]) + ")"
        return RRSeries(
            times=x[1:],
            rr=d,
            symbols=np.full(d.size, "N"),
            resolution=resolution,
            record=path.stem,
            meta=meta,
        )
    if "ms" in header[col].lower():
        units = "ms" if units == "auto" else units
    from ..textfiles import _decide_units

    if np.any(x <= 0):
        raise BadInput(f"beat file {path}: RR values must be > 0")
    scale, decided = _decide_units(path, x, units)
    meta["units"] = decided + f" (column {header[col]!r})"
    return RRSeries.from_rr(x * scale, resolution=resolution, record=path.stem, meta=meta)
