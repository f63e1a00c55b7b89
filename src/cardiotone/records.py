"""RR-interval records: the immutable :class:`RRSeries` every other module consumes."""

from __future__ import annotations

import hashlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ._validate import finite_array
from .errors import BadInput, TooFewIntervals

__all__ = ["CleaningReport", "FrozenMap", "RRSeries", "RecordSummary"]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


class FrozenMap(Mapping):
    """A read-only mapping (a copy of the one given) that pickles, as
    :class:`types.MappingProxyType` does not: so records cross process pools as they are."""

    __slots__ = ("_items",)

    def __init__(self, items: Mapping | None = None):
        object.__setattr__(self, "_items", dict(items or {}))

    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is read-only")

    def __getitem__(self, key):
        return self._items[key]

    def __iter__(self) -> Iterator:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._items!r})"

    def __getstate__(self):
        return self._items

    def __setstate__(self, items):
        object.__setattr__(self, "_items", items)


@dataclass(frozen=True)
class CleaningReport:
    """What the cleaning of a record kept and removed.

    Attributes
    ----------
    rule : str
        The cleaning rule applied (``"nn"`` or ``"none"``), with any range filter.
    n_annotations : int
        Annotations in the source file (beats and non-beat marks).
    n_beats : int
        Beat annotations among them.
    n_raw : int
        Beat-to-beat intervals before cleaning (``n_beats - 1``).
    n_kept : int
        Intervals kept.
    removed : Mapping[str, int]
        Intervals removed, by reason.
    """

    rule: str
    n_annotations: int
    n_beats: int
    n_raw: int
    n_kept: int
    removed: Mapping[str, int] = field(default_factory=FrozenMap)

    def __post_init__(self):
        object.__setattr__(self, "removed", FrozenMap(self.removed))

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for JSON)."""
        return {
            "rule": self.rule,
            "n_annotations": self.n_annotations,
            "n_beats": self.n_beats,
            "n_raw": self.n_raw,
            "n_kept": self.n_kept,
            "removed": dict(self.removed),
        }

    def __str__(self) -> str:
        lines = [
            f"cleaning rule: {self.rule}",
            f"  annotations {self.n_annotations}, beats {self.n_beats}, "
            f"raw intervals {self.n_raw}, kept {self.n_kept} "
            f"({100.0 * self.n_kept / max(self.n_raw, 1):.2f}%)",
        ]
        for reason, count in self.removed.items():
            lines.append(f"  removed {count:>7d}  {reason}")
        return "\n".join(lines)


@dataclass(frozen=True)
class RecordSummary:
    """Summary figures of an :class:`RRSeries` (times in seconds, HR in beats/min)."""

    n: int
    duration_s: float
    mean_rr: float
    mean_hr: float
    min_rr: float
    max_rr: float
    sdnn: float
    rmssd: float

    def to_dict(self) -> dict[str, float]:
        """Plain-dict form (for JSON and tables)."""
        return dict(self.__dict__)

    def __str__(self) -> str:
        return (
            f"N = {self.n} intervals over {self.duration_s / 3600:.3f} h\n"
            f"mean RR {self.mean_rr * 1e3:.1f} ms (HR {self.mean_hr:.1f} /min), "
            f"min {self.min_rr * 1e3:.2f} ms, max {self.max_rr * 1e3:.2f} ms\n"
            f"SDNN {self.sdnn * 1e3:.1f} ms, RMSSD {self.rmssd * 1e3:.1f} ms"
        )


@dataclass(frozen=True, eq=False)
class RRSeries:
    """An immutable series of RR intervals.

    Interval ``k`` ends at the beat at ``times[k]`` and lasts ``rr[k]`` seconds, so it starts at
    ``times[k] - rr[k]``. After cleaning, consecutive intervals need not be contiguous; see
    :attr:`contiguous`.

    Attributes
    ----------
    times : ndarray of float64, shape (N,)
        Time (s, from the start of the recording) of the beat ending each interval.
    rr : ndarray of float64, shape (N,)
        Interval lengths in seconds.
    symbols : ndarray of str, shape (N,)
        Annotation symbol of the beat ending each interval (``"N"`` normal, ...).
    fs : float or None
        Sampling frequency of the annotations (Hz), or None if unknown.
    resolution : float or None
        Measurement resolution of ``rr`` (``1/fs`` s) or None if unknown.
    db, record : str or None
        PhysioNet database and record name, where the series comes from one.
    meta : Mapping
        Age, sex, header comments, sha256 of the source files, the source path.
    cleaning : CleaningReport or None
        What cleaning removed.
    """

    times: np.ndarray
    rr: np.ndarray
    symbols: np.ndarray
    fs: float | None = None
    resolution: float | None = None
    db: str | None = None
    record: str | None = None
    meta: Mapping[str, Any] = field(default_factory=FrozenMap)
    cleaning: CleaningReport | None = None

    def __post_init__(self):
        rr = finite_array(self.rr, "rr", ndim=1, positive=True)
        times = finite_array(self.times, "times", ndim=1)
        if times.shape != rr.shape:
            raise BadInput(f"times has shape {times.shape} but rr has shape {rr.shape}")
        symbols = np.asarray(self.symbols, dtype=str)
        if symbols.shape != rr.shape:
            raise BadInput(f"symbols has shape {symbols.shape} but rr has shape {rr.shape}")
        if rr.size > 1 and np.any(np.diff(times) <= 0):
            raise BadInput("times must be strictly increasing")
        if self.resolution is not None and not self.resolution > 0:
            raise BadInput(f"resolution must be > 0 or None, got {self.resolution!r}")
        object.__setattr__(self, "rr", _frozen(rr))
        object.__setattr__(self, "times", _frozen(times))
        object.__setattr__(self, "symbols", _frozen(symbols))
        object.__setattr__(self, "meta", FrozenMap(self.meta))

    @classmethod
    def from_rr(
        cls,
        rr,
        *,
        resolution: float | None = None,
        fs: float | None = None,
        t0: float = 0.0,
        symbol: str = "N",
        **kwargs,
    ) -> RRSeries:
        """Build a contiguous series from intervals alone (beat times are their cumulative sum)."""
        rr = finite_array(rr, "rr", ndim=1, positive=True)
        if fs is not None and resolution is None:
            resolution = 1.0 / fs
        return cls(
            times=t0 + np.cumsum(rr),
            rr=rr,
            symbols=np.full(rr.shape, symbol),
            fs=fs,
            resolution=resolution,
            **kwargs,
        )

    def __setstate__(self, state):  # unpickled arrays come back writeable: read-only again
        for name, value in state.items():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return int(self.rr.size)

    def __repr__(self) -> str:
        name = f"{self.db}/{self.record}" if self.record else "unnamed"
        return f"RRSeries({name}, N={len(self)}, resolution={self.resolution})"

    @property
    def contiguous(self) -> np.ndarray:
        """Boolean array, True where interval ``k`` starts at the beat that ended ``k - 1``.

        ``contiguous[0]`` is False. A False entry marks a gap left by cleaning.
        """
        out = np.zeros(len(self), dtype=bool)
        if len(self) > 1:
            tol = 1e-9 + (0.25 * self.resolution if self.resolution else 1e-6)
            out[1:] = np.abs((self.times[1:] - self.rr[1:]) - self.times[:-1]) < tol
        return out

    @property
    def sha256(self) -> str:
        """sha256 of the interval values (float64 bytes): identifies exactly the data fitted."""
        return hashlib.sha256(self.rr.tobytes()).hexdigest()

    def window(
        self, start: int = 0, beats: int | None = None, duration: float | None = None
    ) -> RRSeries:
        """A sub-series: from interval index ``start``, either ``beats`` intervals or the
        intervals ending within ``duration`` seconds of the start of interval ``start``.

        Raises
        ------
        BadInput
            ``start`` out of range, both ``beats`` and ``duration`` given, or non-positive sizes.
        TooFewIntervals
            The window would be empty.
        """
        n = len(self)
        if not isinstance(start, (int, np.integer)) or not 0 <= start < n:
            raise BadInput(f"window start={start!r} is outside 0..{n - 1}")
        if beats is not None and duration is not None:
            raise BadInput("give beats or duration to window(), not both")
        if beats is not None:
            if not isinstance(beats, (int, np.integer)) or beats < 1:
                raise BadInput(f"window beats={beats!r} must be a positive integer")
            stop = min(n, start + int(beats))
        elif duration is not None:
            if not duration > 0:
                raise BadInput(f"window duration={duration!r} must be > 0 seconds")
            t_start = self.times[start] - self.rr[start]
            stop = int(np.searchsorted(self.times, t_start + duration, side="right"))
        else:
            stop = n
        if stop <= start:
            raise TooFewIntervals(f"window(start={start}, ...) of {self!r} is empty")
        sl = slice(start, stop)
        meta = dict(self.meta)
        meta["window"] = {"start": int(start), "stop": int(stop)}
        return replace(
            self, times=self.times[sl], rr=self.rr[sl], symbols=self.symbols[sl], meta=meta
        )

    def to_frame(self):
        """A pandas DataFrame with columns ``time`` (s), ``rr`` (s) and ``symbol``."""
        import pandas as pd

        return pd.DataFrame({"time": self.times, "rr": self.rr, "symbol": self.symbols})

    def successive_differences(self) -> np.ndarray:
        """Differences ``rr[k] - rr[k-1]`` over contiguous pairs only (gaps excluded)."""
        return np.diff(self.rr)[self.contiguous[1:]]

    def summary(self) -> RecordSummary:
        """N, duration, mean RR and HR, min, max, SDNN and RMSSD (contiguous pairs only)."""
        from .checks.hrv import rmssd, sdnn

        rr = self.rr
        d = self.successive_differences()
        return RecordSummary(
            n=len(self),
            duration_s=float(rr.sum()),
            mean_rr=float(rr.mean()),
            mean_hr=float(60.0 / rr.mean()),
            min_rr=float(rr.min()),
            max_rr=float(rr.max()),
            sdnn=float(sdnn(rr)) if rr.size > 1 else float("nan"),
            rmssd=float(rmssd(d, differences=True)) if d.size else float("nan"),
        )

    def require(self, n_min: int, what: str = "this operation") -> RRSeries:
        """Return self, or raise :class:`TooFewIntervals` if it has fewer than ``n_min``."""
        if len(self) < n_min:
            raise TooFewIntervals(
                f"{what} needs at least {n_min} RR intervals; {self!r} has {len(self)}"
            )
        return self
