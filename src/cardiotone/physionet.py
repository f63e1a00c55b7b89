"""PhysioNet records: the database registry, record lookup, download and reading.

Cleaning the beat annotations into RR intervals is :mod:`cardiotone.cleaning`.

This is the only module that imports :mod:`wfdb` (lazily). A record is looked up, in order, in

1. an explicit ``data_dir`` (either the folder of the record's files or a folder holding
   ``<db>/`` sub-folders),
2. ``$CARDIOTONE_DATA`` (a folder holding ``<db>/`` sub-folders, e.g. a PhysioNet mirror),
3. the user cache ``$CARDIOTONE_CACHE/physionet/<db>/`` (default
   ``$XDG_CACHE_HOME/cardiotone`` or ``~/.cache/cardiotone``),
4. a download from PhysioNet into that cache (base URL ``$CARDIOTONE_PHYSIONET_URL`` or
   ``https://physionet.org/files``), each file verified against the registry's sha256 before it is
   written (to a temporary file, then renamed): a mismatch is refused and nothing is kept.

Files found locally (1-3) are hashed too; the result is in ``meta["sha256"]`` and whether each
hash equals the registry's in ``meta["sha256_ok"]``. A cached file whose hash differs is refused
(the cache only ever holds verified downloads); a file in a user folder (1, 2) that differs is
read, and reported there.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import os
import re
import urllib.error
import urllib.request
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache, lru_cache
from pathlib import Path

import numpy as np

from .cleaning import clean_intervals
from .errors import (
    BadInput,
    BadRecord,
    ChecksumMismatch,
    DownloadError,
    RecordNotFound,
    TooFewIntervals,
)
from .records import RRSeries

__all__ = [
    "cache_dir",
    "databases",
    "download_record",
    "find_db",
    "list_records",
    "load_record",
    "read_annotations",
    "read_header",
]

DEFAULT_BASE_URL = "https://physionet.org/files"


# --------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------


@cache
def _registry() -> dict:
    with open(Path(__file__).with_name("data") / "registry.json", encoding="utf-8") as fh:
        return json.load(fh)["databases"]


@dataclass(frozen=True)
class Database:
    """One PhysioNet database of the registry.

    Attributes
    ----------
    name, title, version : str
        Short name (``"nsr2db"``), full title and PhysioNet version (``"1.0.0"``).
    fs : float
        Sampling frequency of the annotations (Hz).
    annotator : str
        Extension of the beat-annotation files (``"ecg"`` or ``"atr"``).
    has_header : bool
        Whether the record's ``.hea`` header is read (age, sex, comments).
    records : tuple of str
        Record names.
    doi, license, notes : str
        Provenance as recorded in the registry.
    """

    name: str
    title: str
    version: str
    fs: float
    annotator: str
    has_header: bool
    records: tuple[str, ...]
    doi: str
    license: str
    notes: str

    @property
    def n_records(self) -> int:
        return len(self.records)


def _closest(name: str, candidates, *, n: int = 4, cutoff: float = 0.5) -> list[str]:
    """The ``n`` candidates most similar to ``name`` (difflib ratio; ties alphabetical)."""
    scored = []
    for c in candidates:
        m = difflib.SequenceMatcher(None, name, c)
        if m.real_quick_ratio() >= cutoff and m.quick_ratio() >= cutoff and m.ratio() >= cutoff:
            scored.append((-m.ratio(), c))
    return [c for _, c in sorted(scored)[:n]]


def _db_entry(db: str) -> dict:
    reg = _registry()
    if db not in reg:
        close = _closest(str(db), reg, n=3, cutoff=0.3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise RecordNotFound(f"unknown database {db!r}{hint} (known: {', '.join(sorted(reg))})")
    return reg[db]


def databases() -> tuple[Database, ...]:
    """The databases of the registry (name, title, version, fs, annotator, records, ...)."""
    return tuple(_database(name) for name in _registry())


@cache
def _database(db: str) -> Database:
    e = _db_entry(db)
    return Database(
        name=db,
        title=e["title"],
        version=e["version"],
        fs=float(e["fs"]),
        annotator=e["annotator"],
        has_header=bool(e["header"]),
        records=tuple(e["records"]),
        doi=e.get("doi", ""),
        license=e.get("license", ""),
        notes=e.get("notes", ""),
    )


def list_records(db: str) -> tuple[str, ...]:
    """Record names of database ``db`` (e.g. ``list_records("nsr2db")[0] == "nsr001"``)."""
    return _database(db).records


def record_stats(db: str) -> dict[str, dict]:
    """Per-record figures stored in the registry (beats, hours, age, sex); empty if unknown."""
    return dict(_db_entry(db).get("stats", {}))


def find_db(name: str, db: str | None = None) -> tuple[str, str]:
    """Return ``(db, record)`` for a record name such as ``"nsr001"`` or ``"nsr2db/nsr001"``.

    Raises
    ------
    RecordNotFound
        Unknown database, or a record name no database lists (the message suggests the
        closest names).
    """
    name = str(name).strip()
    if "/" in name:
        prefix, name = name.split("/", 1)
        if db is not None and db != prefix:
            raise BadInput(f"record {prefix}/{name} given with db={db!r}; give one database")
        db = prefix
    if db is not None:
        if name in _database(db).records:
            return db, name
        candidates = _database(db).records
        where = f"database {db!r}"
    else:
        for d in _registry():
            if name in _database(d).records:
                return d, name
        candidates = tuple(r for d in _registry() for r in _database(d).records)
        where = "any known database"
    close = _closest(name, candidates)
    hint = f"; closest: {', '.join(close)}" if close else ""
    raise RecordNotFound(
        f"record {name!r} is not in {where}{hint} (list them with `cardiotone records`)"
    )


# --------------------------------------------------------------------------------------------
# files: lookup, hashing, download
# --------------------------------------------------------------------------------------------


def cache_dir() -> Path:
    """Root of the PhysioNet download cache: ``$CARDIOTONE_CACHE/physionet`` or
    ``$XDG_CACHE_HOME/cardiotone/physionet`` (default ``~/.cache/cardiotone/physionet``)."""
    root = os.environ.get("CARDIOTONE_CACHE")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = str(Path(xdg) / "cardiotone")
    return Path(root).expanduser() / "physionet"


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _record_files(db: str, record: str) -> list[str]:
    d = _database(db)
    files = [f"{record}.{d.annotator}"]
    if d.has_header:
        files.append(f"{record}.hea")
    return files


def _candidate_dirs(db: str, data_dir) -> list[tuple[str, Path]]:
    out = []
    if data_dir is not None:
        p = Path(data_dir).expanduser()
        out += [("data_dir", p / db), ("data_dir", p)]
    env = os.environ.get("CARDIOTONE_DATA")
    if env:
        out.append(("CARDIOTONE_DATA", Path(env).expanduser() / db))
    out.append(("cache", cache_dir() / db))
    return out


def _http_get(url: str, timeout: float = 60.0) -> bytes:
    try:
        with urllib.request.urlopen(url, timeout=timeout) as resp:
            return resp.read()
    except (urllib.error.URLError, OSError) as exc:
        raise DownloadError(f"download of {url} failed: {exc}") from None


def download_record(
    name: str,
    *,
    db: str | None = None,
    folder: str | os.PathLike | None = None,
    base_url: str | None = None,
    fetch=None,
) -> Path:
    """Download a record's files from PhysioNet into the cache and return their folder.

    Each file is verified against the registry's sha256 before it is written; it is written to a
    temporary file in the cache folder and renamed into place, so an interrupted or refused
    download leaves nothing behind. Files already cached with the right hash are kept.

    Parameters
    ----------
    name : str
        Record name (``"nsr001"``).
    db : str, optional
        Database; inferred from ``name`` when omitted.
    folder : path, optional
        Folder to download into (default ``cache_dir() / db``).
    base_url : str, optional
        Server root (default ``$CARDIOTONE_PHYSIONET_URL`` or ``https://physionet.org/files``);
        files are fetched from ``{base_url}/{db}/{version}/{file}``.
    fetch : callable, optional
        ``fetch(url) -> bytes`` (default: urllib with a 60 s timeout).

    Raises
    ------
    DownloadError
        The server could not be reached or answered with an error.
    ChecksumMismatch
        A downloaded file's sha256 differs from the registry's (nothing is written).
    """
    from ._io import atomic_write  # temporary file + rename

    db, record = find_db(name, db)
    d = _database(db)
    target = Path(folder) if folder is not None else cache_dir() / db
    base = (base_url or os.environ.get("CARDIOTONE_PHYSIONET_URL") or DEFAULT_BASE_URL).rstrip("/")
    fetch = fetch or _http_get
    hashes = _db_entry(db)["files"]
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DownloadError(f"cannot create the cache folder {target}: {exc}") from None
    for fname in _record_files(db, record):
        dest = target / fname
        want = hashes.get(fname)
        if want is None:
            raise ChecksumMismatch(f"the registry has no sha256 for {db}/{fname}; not downloading")
        if dest.is_file() and _sha256_file(dest) == want:
            continue
        url = f"{base}/{db}/{d.version}/{fname}"
        data = fetch(url)
        got = hashlib.sha256(data).hexdigest()
        if got != want:
            raise ChecksumMismatch(
                f"{url}: sha256 {got[:16]}... differs from the registry's {want[:16]}...; "
                "download refused, nothing written"
            )
        atomic_write(dest, data)
    return target


def _locate(db: str, record: str, data_dir, download: bool) -> tuple[str, Path]:
    files = _record_files(db, record)
    searched, partial = [], []
    for origin, folder in _candidate_dirs(db, data_dir):
        present = [(folder / f).is_file() for f in files]
        if all(present):
            return origin, folder
        if any(present):
            gone = [f for f, ok in zip(files, present, strict=True) if not ok]
            partial.append(f"{', '.join(gone)} missing in {folder}")
        searched.append(str(folder))
    if download:
        return "download", download_record(record, db=db)
    where = "; ".join(partial) if partial else f"not found in {'; '.join(searched)}"
    raise RecordNotFound(
        f"record {db}/{record} ({', '.join(files)}): {where} "
        "(set CARDIOTONE_DATA or allow download)"
    )


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------


_AGE_SEX = (
    re.compile(r"Age:\s*(?P<age>\d+|\?)\s+Sex:\s*(?P<sex>[MF?])", re.IGNORECASE),
    re.compile(r"^\s*(?P<age>\d+)\s+(?P<sex>[MF])\s*$"),
)
_NYHA = re.compile(r"NYHA class:\s*(?P<nyha>[IV]+)", re.IGNORECASE)


def parse_comments(comments) -> dict:
    """Age, sex (``"M"``/``"F"`` or None) and NYHA class from header comments such as
    ``"Age: 64 Sex: F"``, ``"Age: 55  Sex: M  NYHA class: III"`` or ``"32 M"``."""
    out = {"age": None, "sex": None}
    for line in comments:
        for rx in _AGE_SEX:
            m = rx.search(line)
            if m and out["age"] is None and out["sex"] is None:
                out["age"] = int(m["age"]) if m["age"].isdigit() else None
                out["sex"] = m["sex"].upper() if m["sex"] in "MFmf" else None
        m = _NYHA.search(line)
        if m:
            out["nyha"] = m["nyha"].upper()
    return out


@contextmanager
def _wfdb():
    """Import wfdb and silence the pandas deprecation warnings it triggers (wfdb 4.3 calls
    ``DataFrame.set_index(inplace=True)``, deprecated in pandas 3.1) while it runs."""
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="The inplace keyword", category=DeprecationWarning
        )
        import wfdb

        yield wfdb


def read_header(path: Path) -> tuple[float, tuple[str, ...], str | None]:
    """Sampling frequency, comment lines and base time (``"HH:MM:SS"``, or None when the
    header gives none) of a WFDB header ``path`` (``.hea``)."""
    path = Path(path)
    try:
        with _wfdb() as wfdb:
            h = wfdb.rdheader(str(path.with_suffix("")))
    except Exception as exc:  # wfdb raises many types on a bad header
        raise BadRecord(f"cannot read the header {path}: {exc}") from None
    if not (h.fs and h.fs > 0):
        raise BadRecord(f"header {path} gives no positive sampling frequency")
    base = h.base_time.strftime("%H:%M:%S") if h.base_time is not None else None
    return float(h.fs), tuple(h.comments or ()), base


@lru_cache(maxsize=4)
def _read_annotations_cached(path: str, size: int, mtime_ns: int):
    p = Path(path)
    raw = p.read_bytes()
    # A WFDB MIT-format annotation file is a sequence of 16-bit words ending with a 0 word.
    if len(raw) < 2 or len(raw) % 2 or raw[-2:] != b"\x00\x00":
        raise BadRecord(
            f"annotation file {p} is truncated or corrupt (no end-of-file marker); "
            "replace it with a fresh copy"
        )
    try:
        with _wfdb() as wfdb:
            ann = wfdb.rdann(str(p.with_suffix("")), p.suffix[1:])
    except Exception as exc:  # wfdb raises many types on a bad file
        raise BadRecord(f"cannot read the annotation file {p}: {exc}") from None
    samples = np.asarray(ann.sample, dtype=np.int64)
    symbols = np.asarray(ann.symbol, dtype="U1") if len(samples) else np.array([], "U1")
    if samples.size and (samples[0] < 0 or np.any(np.diff(samples) < 0)):
        raise BadRecord(f"annotation file {p} is corrupt: sample numbers are not increasing")
    samples.setflags(write=False)
    symbols.setflags(write=False)
    return samples, symbols


def read_annotations(path) -> tuple[np.ndarray, np.ndarray]:
    """Sample numbers (int64) and symbols of every annotation in a WFDB annotation file.

    Raises
    ------
    BadRecord
        The file is truncated (no end-of-file marker) or cannot be parsed.
    """
    p = Path(path)
    st = p.stat()
    return _read_annotations_cached(str(p.resolve()), st.st_size, st.st_mtime_ns)


# --------------------------------------------------------------------------------------------
# the public loader
# --------------------------------------------------------------------------------------------


def load_record(
    name: str,
    *,
    db: str | None = None,
    data_dir: str | os.PathLike | None = None,
    clean: str | None = "nn",
    rr_range=None,
    download: bool = True,
) -> RRSeries:
    """Load a PhysioNet record's RR intervals as an :class:`~cardiotone.RRSeries`.

    The header (``.hea``: sampling frequency, age, sex, comments) and the beat annotations
    (``.ecg`` for nsr2db, chf2db and chfdb; ``.atr`` for nsrdb) are read with wfdb.

    Parameters
    ----------
    name : str
        Record name, e.g. ``"nsr001"`` (nsr2db), ``"chf201"`` (chf2db), ``"16265"`` (nsrdb),
        ``"chf01"`` (chfdb), or ``"db/record"``.
    db : str, optional
        Database; inferred from ``name`` when omitted.
    data_dir : path, optional
        Folder searched first: the record's own folder or one holding ``<db>/`` folders.
        Then ``$CARDIOTONE_DATA``, the user cache and (``download=True``) PhysioNet.
    clean : {"nn", None}
        ``"nn"`` (default): intervals between consecutive ``N`` beats that span no non-beat
        annotation; ``None`` (or ``"none"``): every beat-to-beat interval. See
        :func:`~cardiotone.cleaning.clean_intervals` for the exact rules.
    rr_range : (float, float), optional
        Keep only intervals with ``lo <= rr <= hi`` seconds.
    download : bool
        Download a record found nowhere locally (verified against the registry's sha256).

    Returns
    -------
    RRSeries
        ``times`` (s from the start of the recording) of the beat ending each interval, ``rr``
        (s; exact multiples of ``1/fs``), ``symbols``, ``fs``, ``resolution = 1/fs``, ``meta``
        (age, sex, comments, source folder and origin, sha256 of each file and whether it
        matches the registry) and ``cleaning`` (the :class:`~cardiotone.records.CleaningReport`).

    Raises
    ------
    RecordNotFound
        Unknown record or database (closest names suggested), or its files are missing.
    BadRecord
        A file is truncated or corrupt.
    ChecksumMismatch
        A cached or downloaded file's sha256 differs from the registry's.
    TooFewIntervals
        Fewer than 2 intervals remain after cleaning.

    Examples
    --------
    >>> rr = load_record("nsr001")                                  # doctest: +SKIP
    >>> rr.window(beats=1000).summary().min_rr                      # doctest: +SKIP
    0.53125
    """
    db, record = find_db(name, db)
    if clean is not None and clean not in ("nn", "none"):
        raise BadInput(f"clean must be 'nn' or None, got {clean!r}")
    d = _database(db)
    origin, folder = _locate(db, record, data_dir, download)
    registered = _db_entry(db)["files"]
    sha, ok = {}, {}
    for fname in _record_files(db, record):
        sha[fname] = _sha256_file(folder / fname)
        want = registered.get(fname)
        ok[fname] = None if want is None else sha[fname] == want
        if origin == "cache" and ok[fname] is False:
            raise ChecksumMismatch(
                f"cached file {folder / fname} has sha256 {sha[fname][:16]}..., not the "
                f"registry's {want[:16]}...; delete it to download it again"
            )
    fs, comments, base_time = d.fs, (), None
    if d.has_header:
        fs, comments, base_time = read_header(folder / f"{record}.hea")
    samples, symbols = read_annotations(folder / f"{record}.{d.annotator}")
    end, length, report = clean_intervals(samples, symbols, fs, clean=clean, rr_range=rr_range)
    if report.n_kept < 2:
        raise TooFewIntervals(
            f"record {db}/{record}: {report.n_kept} interval(s) left after cleaning "
            f"({report.rule}); at least 2 are needed"
        )
    meta = {
        **parse_comments(comments),
        "comments": comments,
        "base_time": base_time,
        "source": str(folder),
        "origin": origin,
        "files": tuple(str(folder / f) for f in sha),
        "sha256": sha,
        "sha256_ok": ok,
        "physionet": f"{db} {d.version}",
    }
    return RRSeries(
        times=samples[end] / fs,
        rr=length / fs,
        symbols=symbols[end],
        fs=fs,
        resolution=1.0 / fs,
        db=db,
        record=record,
        meta=meta,
        cleaning=report,
    )
