"""Per-beat arterial pressure aligned to the detected beats.

Beat ``k`` ejects the pressure pulse that follows it, so its pressures are read over
``[t_k, t_{k+1})``, from its R apex to the next one: systolic = the largest sample, diastolic =
the smallest (the end-diastolic foot lies just after the R wave, before the pulse arrives),
mean = the time average over the whole beat (the mean arterial pressure of that cycle). The last
beat has no following beat: its window is the median beat length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BadInput

__all__ = ["PressureBeats", "per_beat_pressure"]


@dataclass(frozen=True, eq=False)
class PressureBeats:
    """Systolic, mean and diastolic pressure (mmHg) of each beat, aligned to the beats."""

    times: np.ndarray
    systolic: np.ndarray
    mean: np.ndarray
    diastolic: np.ndarray

    def per_interval(self, kind: str = "systolic") -> np.ndarray:
        """The pressure of the beat that starts each interval (len(times) - 1): the pulse
        ejected during that interval."""
        if kind not in ("systolic", "mean", "diastolic"):
            raise BadInput(f"kind={kind!r}; choose 'systolic', 'mean' or 'diastolic'")
        return getattr(self, kind)[:-1]


def per_beat_pressure(p, beats, fs: float) -> PressureBeats:
    """Pressures of every beat from an arterial-pressure channel ``p`` (mmHg) and the beat
    sample indices ``beats``."""
    p = np.asarray(p, dtype=np.float64)
    beats = np.asarray(beats, dtype=np.int64)
    if beats.size < 2:
        raise BadInput("per-beat pressure needs at least 2 beats")
    if np.any(np.diff(beats) <= 0):
        raise BadInput("beat samples must be strictly increasing")
    last = int(np.median(np.diff(beats)))
    ends = np.minimum(np.r_[beats[1:], beats[-1] + last], p.size)
    c = np.r_[0.0, np.cumsum(p)]
    mean = (c[ends] - c[beats]) / np.maximum(ends - beats, 1)
    if beats[0] < 0 or beats[-1] >= p.size:
        raise BadInput("beat samples lie outside the pressure signal")
    sys_ = np.maximum.reduceat(p, beats)
    dia = np.minimum.reduceat(p, beats)
    # reduceat runs to the next index; the last beat's window must stop at ``ends[-1]``
    sys_[-1] = p[beats[-1] : ends[-1]].max()
    dia[-1] = p[beats[-1] : ends[-1]].min()
    return PressureBeats(times=beats / fs, systolic=sys_, mean=mean, diastolic=dia)
