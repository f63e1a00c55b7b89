"""The resumable state of :func:`cardiotone.track`: the static estimate, the walk sd, the
tracked names and the filter's progress, saved atomically to a checkpoint (``.npz``) and read
back only by the run whose fingerprint (data, model, tracked, settings, priors) it carries."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._io import atomic_path
from .errors import BadInput
from .trackresult import QUANTILES

__all__ = ["TrackState"]


@dataclass
class TrackState:
    fingerprint: str
    static: np.ndarray | None = None
    sigma: np.ndarray | None = None
    alpha: list = field(default_factory=list)
    n_forward: int = 0
    n_backward: int = 0
    beta: np.ndarray | None = None
    u: np.ndarray | None = None
    q: np.ndarray | None = None
    logml: float = 0.0
    impossible: int = 0
    tracked: tuple | None = None  # the tracked names, resolved by the static search

    @property
    def done(self) -> int:
        return self.n_forward + self.n_backward

    def init(self, n: int, p: int) -> None:
        if self.u is None:
            self.u = np.full(n, np.nan)
            self.q = np.full((p, n, len(QUANTILES)), np.nan)

    @classmethod
    def load(cls, path, fingerprint: str) -> TrackState:
        if path is None or not Path(path).exists():
            return cls(fingerprint)
        try:
            with np.load(path, allow_pickle=False) as z:
                stored = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise BadInput(f"tracking checkpoint {path} is unreadable ({exc}); delete it") from None
        if str(stored.get("fingerprint")) != fingerprint:
            raise BadInput(
                f"tracking checkpoint {path} belongs to another run (other data, model or "
                "settings); delete it or use another output folder"
            )
        st = cls(fingerprint)
        st.static = stored.get("static")
        st.sigma = stored.get("sigma")
        st.alpha = list(stored["alpha"]) if "alpha" in stored else []
        st.n_forward, st.n_backward = int(stored["n_forward"]), int(stored["n_backward"])
        st.beta = stored.get("beta")
        st.u, st.q = stored.get("u"), stored.get("q")
        st.logml = float(stored["logml"])
        st.impossible = int(stored["impossible"])
        if "tracked" in stored:
            st.tracked = tuple(str(n) for n in stored["tracked"])
        return st

    def save(self, path) -> None:
        if path is None:
            return
        arrays = {
            "fingerprint": np.array(self.fingerprint),
            "n_forward": np.array(self.n_forward),
            "n_backward": np.array(self.n_backward),
            "logml": np.array(self.logml),
            "impossible": np.array(self.impossible),
        }
        for name in ("static", "sigma", "beta", "u", "q"):
            if getattr(self, name) is not None:
                arrays[name] = getattr(self, name)
        if self.tracked is not None:
            arrays["tracked"] = np.array(self.tracked)
        if self.alpha:
            arrays["alpha"] = np.array(self.alpha)
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
