"""The result of :func:`cardiotone.track`: posterior trajectories, their PIT, NetCDF I/O."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._io import atomic_path
from .errors import BadInput

__all__ = ["QUANTILES", "Track", "load_track"]

QUANTILES = (0.05, 0.5, 0.95)


@dataclass(frozen=True)
class Track:
    """Posterior trajectories of a model's parameters through a record (:func:`track`).

    Attributes
    ----------
    time_s : ndarray (N,)
        End of every interval, s since the series start (the start of its first interval).
    rr : ndarray (N,)
    parameters : tuple of str
        Tracked parameters, then derived ones (``P_sym``, ``P_vag``, ...).
    quantiles : ndarray (len(parameters), N, 3)
        q05, median, q95 of the smoothed posterior; NaN outside the tracked segments.
    u : ndarray (N,)
        One-step-ahead PIT; NaN where an interval is conditioned on.
    segments : ndarray (S, 2)
        [start, stop) interval ranges tracked, each with its own filter run.
    static : dict
        The static parameters phi (plug-in).
    sigma : dict
        The per-beat walk sd of each tracked parameter (log units).
    meta : dict
        Model, settings, grid, marginal log-likelihood, data provenance, versions, timing.
    """

    time_s: np.ndarray
    rr: np.ndarray
    parameters: tuple
    quantiles: np.ndarray
    u: np.ndarray
    segments: np.ndarray
    static: dict
    sigma: dict
    meta: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        return (
            f"Track({self.meta.get('record', 'unnamed')}, N={self.rr.size}, "
            f"tracked={self.meta.get('tracked')}, segments={len(self.segments)})"
        )

    def to_dataframe(self):
        """Long format: columns time_s, parameter, median, q05, q95 (tracked intervals only)."""
        import pandas as pd

        ok = np.isfinite(self.quantiles[0, :, 1])
        frames = [
            pd.DataFrame(
                {
                    "time_s": self.time_s[ok],
                    "parameter": name,
                    "median": self.quantiles[j, ok, 1],
                    "q05": self.quantiles[j, ok, 0],
                    "q95": self.quantiles[j, ok, 2],
                }
            )
            for j, name in enumerate(self.parameters)
        ]
        return pd.concat(frames, ignore_index=True)

    def pit(self) -> np.ndarray:
        """u_k of every interval from the one-step-ahead predictive law (NaN where conditioned
        on or outside the tracked segments)."""
        return self.u.copy()

    def segment_ks(self, size: int = 1000):
        """KS distance of u over consecutive ``size``-interval segments (finite u only, in
        order; the last partial segment dropped), with the 95% band 1.36/sqrt(n).

        Returns a DataFrame: start_s, stop_s, n, ks, band, inside."""
        import pandas as pd

        from .checks.goodness import ks_test

        idx = np.flatnonzero(np.isfinite(self.u))
        rows = []
        for i in range(0, idx.size - size + 1, size):
            sel = idx[i : i + size]
            res = ks_test(self.u[sel])
            rows.append(
                {
                    "start_s": float(self.time_s[sel[0]] - self.rr[sel[0]]),
                    "stop_s": float(self.time_s[sel[-1]]),
                    "n": int(sel.size),
                    "ks": res.distance,
                    "band": res.band,
                    "inside": bool(res.passed),
                }
            )
        return pd.DataFrame(rows, columns=["start_s", "stop_s", "n", "ks", "band", "inside"])

    def save(self, path) -> Path:
        """Write the track as NetCDF (h5netcdf), atomically; :func:`load_track` reads it."""
        import xarray as xr

        ds = xr.Dataset(
            {
                "rr": ("interval", self.rr),
                "u": ("interval", self.u),
                "quantiles": (("parameter", "interval", "quantile"), self.quantiles),
                "segments": (("segment", "bound"), self.segments.reshape(-1, 2)),
            },
            coords={
                "time_s": ("interval", self.time_s),
                "parameter": list(self.parameters),
                "quantile": list(QUANTILES),
            },
            attrs={
                "cardiotone_track": json.dumps(
                    {"static": self.static, "sigma": self.sigma, "meta": self.meta}, default=str
                )
            },
        )
        path = Path(path)
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine="h5netcdf")
        return path


def load_track(path) -> Track:
    """Read a track written by :meth:`Track.save`."""
    import xarray as xr

    path = Path(path)
    if not path.is_file():
        raise BadInput(f"no track file at {path}")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds = ds.load()
        extra = json.loads(ds.attrs["cardiotone_track"])
    except (OSError, KeyError, ValueError) as exc:
        raise BadInput(f"{path} is not a cardiotone track file ({exc})") from None
    return Track(
        time_s=ds["time_s"].values,
        rr=ds["rr"].values,
        parameters=tuple(str(p) for p in ds["parameter"].values),
        quantiles=ds["quantiles"].values,
        u=ds["u"].values,
        segments=ds["segments"].values.astype(int).reshape(-1, 2),
        static=extra["static"],
        sigma=extra["sigma"],
        meta=extra["meta"],
    )
