"""RR intervals from plain-text and CSV files."""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import numpy as np

from .errors import BadInput, RecordNotFound
from .records import RRSeries

__all__ = ["load_rr_file"]

#: Plausible medians of human RR intervals: seconds and milliseconds.
SECONDS_RANGE = (0.2, 3.0)
MILLISECONDS_RANGE = (200.0, 3000.0)

_SPLIT = {",": ",", "\t": "\t", ";": ";"}


def _float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _rows(path: Path) -> list[tuple[int, list[str]]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise RecordNotFound(f"RR file {path} not found") from None
    except UnicodeDecodeError:
        raise BadInput(f"RR file {path} is not a UTF-8 text file") from None
    rows = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        sep = next((s for s in _SPLIT if s in line), None)
        fields = [f.strip() for f in (line.split(sep) if sep else line.split())]
        rows.append((lineno, fields))
    if not rows:
        raise BadInput(f"RR file {path} holds no values")
    return rows


def _pick_column(path: Path, header: list[str] | None, width: int, column) -> int:
    if column is None:
        if width == 1:
            return 0
        if header is not None:
            rr_like = [i for i, h in enumerate(header) if re.fullmatch(r"rr(_?(s|ms))?", h.lower())]
            if len(rr_like) == 1:
                return rr_like[0]
        names = header if header is not None else list(range(width))
        raise BadInput(f"RR file {path} has {width} columns {names}; choose one with column=")
    if isinstance(column, str) and not column.lstrip("-").isdigit():
        if header is None or column not in header:
            raise BadInput(f"RR file {path} has no column {column!r} (columns: {header})")
        return header.index(column)
    idx = int(column)
    if not -width <= idx < width:
        raise BadInput(f"column={column!r} is out of range for RR file {path} ({width} columns)")
    return idx % width


def _decide_units(path: Path, values: np.ndarray, units: str) -> tuple[float, str]:
    """Scale to seconds and a note saying how the units were decided."""
    med = float(np.median(values))
    if units == "auto":
        if SECONDS_RANGE[0] <= med <= SECONDS_RANGE[1]:
            return 1.0, f"auto: median {med:g} in {SECONDS_RANGE} -> seconds"
        if MILLISECONDS_RANGE[0] <= med <= MILLISECONDS_RANGE[1]:
            return 1e-3, f"auto: median {med:g} in {MILLISECONDS_RANGE} -> milliseconds"
        raise BadInput(
            f"RR file {path}: median value {med:g} looks neither like seconds {SECONDS_RANGE} nor "
            f"milliseconds {MILLISECONDS_RANGE}; pass units='s' or units='ms'"
        )
    if units == "s":
        if med > SECONDS_RANGE[1]:
            raise BadInput(
                f"RR file {path}: median value {med:g} is too long for seconds (looks like "
                "milliseconds); pass units='ms'"
            )
        return 1.0, "given: seconds"
    if units == "ms":
        if med < SECONDS_RANGE[1]:
            raise BadInput(
                f"RR file {path}: median value {med:g} is too short for milliseconds (looks "
                "like seconds); pass units='s'"
            )
        return 1e-3, "given: milliseconds"
    raise BadInput(f"units must be 'auto', 's' or 'ms', got {units!r}")


def load_rr_file(
    path, *, units: str = "auto", column=None, resolution: float | None = None
) -> RRSeries:
    """Read RR intervals from a text file: one number per line, or a delimited table.

    Blank lines and lines starting with ``#`` are skipped. Fields are split on ``,``, tab or
    ``;`` (whichever the line holds) or else on white space. A first row that is not all
    numbers is a header.

    Parameters
    ----------
    path : path
        The file.
    units : {"auto", "s", "ms"}
        ``"auto"`` decides from the median: in 0.2-3 it is seconds, in 200-3000 milliseconds,
        otherwise :class:`BadInput` asks for ``units``. The decision is in
        ``meta["units"]``. Explicit units are checked against the same ranges (milliseconds
        given as ``units="s"`` are refused).
    column : str or int, optional
        Column to read, by header name or 0-based index. Needed when there are several columns
        unless exactly one header is ``rr``, ``rr_s`` or ``rr_ms`` (any case).
    resolution : float, optional
        Measurement resolution of the intervals in seconds (e.g. ``1/128``); None if unknown.

    Returns
    -------
    RRSeries
        Contiguous intervals in seconds; ``times`` are their cumulative sums. ``meta`` holds the
        source path, its sha256, the column and the units decision.

    Raises
    ------
    RecordNotFound
        The file does not exist.
    BadInput
        Non-numeric, NaN/infinite, zero or negative values (the message gives the line), fewer
        than 2 intervals, ambiguous units, or a bad ``column``.
    """
    path = Path(path)
    rows = _rows(path)
    header = None
    if any(_float(f) is None for f in rows[0][1]):
        header = rows[0][1]
        rows = rows[1:]
    width = len(header) if header is not None else len(rows[0][1]) if rows else 1
    idx = _pick_column(path, header, width, column)
    values = []
    for lineno, fields in rows:
        if idx >= len(fields):
            raise BadInput(f"RR file {path}, line {lineno}: no column {idx} in {fields}")
        v = _float(fields[idx])
        if v is None:
            raise BadInput(f"RR file {path}, line {lineno}: {fields[idx]!r} is not a number")
        if not math.isfinite(v):
            raise BadInput(f"RR file {path}, line {lineno}: value {fields[idx]!r} is not finite")
        if v <= 0:
            raise BadInput(
                f"RR file {path}, line {lineno}: value {fields[idx]!r} is not a positive interval"
            )
        values.append(v)
    if len(values) < 2:
        raise BadInput(f"RR file {path} holds {len(values)} interval(s); at least 2 are needed")
    raw = np.asarray(values, dtype=np.float64)
    scale, decided = _decide_units(path, raw, units)
    meta = {
        "source": str(path),
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "column": header[idx] if header is not None else idx,
        "units": decided,
    }
    return RRSeries.from_rr(raw * scale, resolution=resolution, record=path.stem, meta=meta)
