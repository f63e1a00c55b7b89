"""Shared fixtures. The PhysioNet mirror is found through $CARDIOTONE_DATA (set by .ci/run);
when unset, the shared mirror beside the checkout is used."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

_DEFAULT_MIRROR = Path(__file__).resolve().parents[2] / "shared" / "data" / "physionet"
if "CARDIOTONE_DATA" not in os.environ and _DEFAULT_MIRROR.is_dir():
    os.environ["CARDIOTONE_DATA"] = str(_DEFAULT_MIRROR)

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def rng():
    """A fresh, fixed-seed generator for each test (no global random state)."""
    return np.random.default_rng(20261214)


@pytest.fixture(scope="session")
def mirror() -> Path:
    """Path to the PhysioNet mirror (nsr2db, chf2db, nsrdb)."""
    path = Path(os.environ["CARDIOTONE_DATA"])
    if not (path / "nsr2db").is_dir():
        pytest.fail(f"CARDIOTONE_DATA={path} does not hold the PhysioNet mirror")
    return path


@pytest.fixture(scope="session")
def nsr001():
    """The whole cleaned nsr001 record (nsr2db), loaded once per session."""
    from cardiotone import load_record

    return load_record("nsr001", download=False)
