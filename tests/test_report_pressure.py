"""The report of a pressure-driven fit: the pressures the fit used and the fitted sigmoids,
against the data and Ottesen's formula; the fit is saved and read back first, so the pressure
must survive Fit.save / load_fit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from _reportfit import pressure_record, small_pressure_fit
from cardiotone.models.pressure_feedback import sensed_pressure
from cardiotone.report import write_report
from test_report import _parse


@pytest.fixture(scope="module")
def fit(tmp_path_factory):
    return small_pressure_fit(tmp_path_factory.mktemp("pfit") / "fit.nc")


@pytest.fixture(scope="module")
def written(fit, tmp_path_factory):
    return write_report(fit, tmp_path_factory.mktemp("preport"), ppc_draws=40, rng=2)


def test_saved_fit_keeps_the_pressure(fit):
    _, data = pressure_record()
    for kind in ("systolic", "mean"):
        np.testing.assert_array_equal(sensed_pressure(fit.data, kind), sensed_pressure(data, kind))


def test_report_shows_the_pressure_series(fit, written):
    content = json.loads(written.json.read_text())
    series = content["pressure"]["series"]
    assert set(series) == {"systolic", "mean"} and series["systolic"]["sensed"]
    for kind, row in series.items():
        p = sensed_pressure(fit.data, kind)
        assert row["n"] == len(fit.data) == p.size
        assert row["min"] == pytest.approx(p.min()) and row["max"] == pytest.approx(p.max())
        assert row["median"] == pytest.approx(np.median(p))
    page = _parse(written.html)
    assert [r[0] for r in page.tables["pressure-series"][1:]] == ["systolic", "mean"]
    assert len(page.tables["pressure-sigmoids"]) == 1 + 4 * 3
    assert "pressure" in {p.stem for p in written.figures}
    imgs = {p.stem: p for p in written.figures}
    import matplotlib.image as mpimg

    img = mpimg.imread(imgs["pressure"])
    assert img.shape[1] > 1000 and img.std() > 0.05


def test_sigmoids_against_ottesen(fit, written):
    """The tones at the sensed pressure's quantiles are Ottesen's sigmoids at 93 mmHg, slope 7
    (fixed); the rates' medians and bands lie within those of SYM T_S and PARASYM T_P over all
    posterior draws."""
    content = json.loads(written.json.read_text())["pressure"]
    p = sensed_pressure(fit.data, "systolic")
    at = np.quantile(p, [0.05, 0.5, 0.95])
    rows = content["rows"]
    assert [r["pressure_mmHg"] for r in rows[:3]] == pytest.approx(at)
    t_s, t_p = 1 / (1 + (at / 93.0) ** 7), 1 / (1 + (at / 93.0) ** -7)
    for r, want in zip(rows[0:3], t_s, strict=True):
        assert r["curve"].startswith("T_S") and r["median"] == pytest.approx(want, rel=1e-12)
    for r, want in zip(rows[3:6], t_p, strict=True):
        assert r["curve"].startswith("T_P") and r["median"] == pytest.approx(want, rel=1e-12)
    post = fit.posterior["posterior"]
    for rate, tone, lines in (("sym", t_s, rows[6:9]), ("parasym", t_p, rows[9:12])):
        x = np.asarray(post[rate].values).ravel()[:, None] * tone[None, :]
        lo, hi = x.min(axis=0), x.max(axis=0)
        for j, r in enumerate(lines):
            assert lo[j] <= r["lower"] <= r["median"] <= r["upper"] <= hi[j]
            assert r["median"] == pytest.approx(np.median(x[:, j]), rel=0.15)
    assert content["sigmoid_parameters"] == {
        "pref_sym": 93.0,
        "beta_sym": 7.0,
        "pref_vag": 93.0,
        "beta_vag": 7.0,
    }


def test_checks_run_on_replicates_of_the_record(fit, written):
    """Posterior-predictive records of a pressure-driven fit replicate the record on its
    pressures (a continuation has none): the PPC and predictive goodness are computed."""
    content = json.loads(written.json.read_text())
    assert all(v["q03"] is not None for v in content["ppc"]["rows"].values())
    assert content["goodness"]["rows"]["posterior-predictive p, KS distance"] is not None
    pp = fit.posterior["posterior_predictive"]
    assert pp["rr"].shape[-1] == len(fit.data)
    n0 = fit.model.n_conditioning
    np.testing.assert_array_equal(
        pp["rr"].values[0, :, :n0], np.broadcast_to(fit.data.rr[:n0], (40, n0))
    )
