"""Posterior reports: the numbers of report.json against independent computations, the HTML
self-contained and consistent with the JSON, and the figures."""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from _reportfit import TRUTH, small_fit
from cardiotone import plotting
from cardiotone.report import (
    _goodness,
    _histogram_edges,
    _jsonable,
    _origin,
    _ppc,
    _rr_band,
    atomic_write,
    write_report,
)
from cardiotone.units import display_unit


@pytest.fixture(scope="module")
def fit():
    return small_fit()


@pytest.fixture(scope="module")
def written(fit, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return write_report(fit, out, truth=TRUTH, command="cardiotone test", ppc_draws=60, rng=3)


class _Tables(HTMLParser):
    """Rows of every <table id=...> and the src of every <img>, <script>, <link> of a page."""

    def __init__(self):
        super().__init__()
        self.tables, self.srcs, self.tags = {}, [], []
        self._table = self._row = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "table":
            self._table = self.tables.setdefault(a.get("id"), [])
        elif tag == "tr" and self._table is not None:
            self._row = []
            self._table.append(self._row)
        elif tag in ("img", "script", "link", "iframe"):
            self.srcs.append((tag, a.get("src") or a.get("href") or ""))

    def handle_endtag(self, tag):
        if tag == "table":
            self._table = None
        elif tag == "tr":
            self._row = None

    def handle_data(self, data):
        if self._row is not None and data.strip():
            self._row.append(data.strip())


def _parse(path: Path) -> _Tables:
    p = _Tables()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def test_outputs_written(written):
    out = written.html.parent
    assert written.html == out / "report.html" and written.json == out / "report.json"
    stems = {p.stem for p in written.figures}
    assert stems == {"rr_histogram", "trace", "rank", "pair", "origin", "ks", "acf", "ppc"}
    assert all(p.parent == out / "figures" and p.stat().st_size > 1000 for p in written.figures)
    assert not list(out.rglob("*.tmp")), "atomic writes left temporary files"


def test_json_numbers_match_the_draws(fit, written):
    """Posterior medians and HDIs in report.json recomputed from the raw draws with numpy."""
    content = json.loads(written.json.read_text())
    post = fit.posterior["posterior"]
    for name, row in content["posterior"]["rows"].items():
        x = np.asarray(post[name].values).ravel()
        unit, f = display_unit(name)
        assert row["unit"] == unit
        assert row["median"] == pytest.approx(f * np.median(x), rel=1e-12)
        assert row["mean"] == pytest.approx(f * np.mean(x), rel=1e-9)
        inside = np.mean((f * x >= row["hdi94_lb"]) & (f * x <= row["hdi94_ub"]))
        assert inside == pytest.approx(0.94, abs=0.01)
        if name in TRUTH:
            assert row["truth"] == pytest.approx(f * TRUTH[name])
            assert row["truth_in_hdi"] == (row["hdi94_lb"] <= f * TRUTH[name] <= row["hdi94_ub"])
    rows = content["posterior"]["rows"]
    inside = sum(rows[k]["truth_in_hdi"] for k in TRUTH)
    assert content["posterior"]["recovery"].startswith(f"Truth against posterior: {inside} of 6")
    # thresholds are reported in ms, rates in spikes/s
    assert content["posterior"]["rows"]["T_sym"]["unit"] == "ms"
    assert 500 < content["posterior"]["rows"]["T_sym"]["median"] < 600
    assert content["posterior"]["rows"]["lam_sym"]["unit"] == "spikes/s"
    conv = content["convergence"]
    assert conv["converged"] == fit.convergence.converged
    assert conv["table"]["T_int"]["r_hat"] == pytest.approx(fit.convergence.rhat["T_int"])
    assert ("NOT converged" in conv["verdict"]) != fit.convergence.converged
    assert content["reproducibility"]["data_sha256"] == fit.data.sha256
    assert content["reproducibility"]["command"] == "cardiotone test"


def test_html_is_self_contained_and_matches_json(written):
    page = _parse(written.html)
    content = json.loads(written.json.read_text())
    assert "script" not in page.tags and "iframe" not in page.tags
    imgs = [s for t, s in page.srcs if t == "img"]
    assert len(imgs) == len(written.figures)
    assert all(s.startswith("data:image/png;base64,") for s in imgs)
    assert all(s.startswith("data:") for t, s in page.srcs if t == "link")
    by_stem = {p.stem: p.read_bytes() for p in written.figures}
    decoded = {base64.b64decode(s.split(",", 1)[1]) for s in imgs}
    assert decoded == set(by_stem.values()), "embedded images differ from figures/*.png"
    tones = page.tables["tones"]
    assert tones[0][:3] == ["quantity", "unit", "median"] and "truth" in tones[0]
    rows = {r[0]: r for r in tones[1:]}
    assert set(rows) == set(content["posterior"]["rows"])
    for name, r in content["posterior"]["rows"].items():
        assert float(rows[name][2]) == pytest.approx(r["median"], rel=5e-4)
    for table_id in ("record", "hrv", "priors", "convergence", "goodness", "ppc"):
        assert len(page.tables[table_id]) > 1, table_id


def test_hrv_and_ppc_numbers_independent(fit, written):
    content = json.loads(written.json.read_text())
    rr = fit.data.rr
    d = np.diff(rr)
    assert content["hrv"]["sdnn_ms"]["value"] == pytest.approx(1e3 * np.std(rr, ddof=1))
    assert content["hrv"]["rmssd_ms"]["value"] == pytest.approx(1e3 * np.sqrt(np.mean(d * d)))
    assert content["hrv"]["pnn50_percent"]["value"] == pytest.approx(
        100 * np.mean(np.abs(d) > 0.05)
    )
    assert content["ppc"]["rows"]["mean"]["observed"] == pytest.approx(rr.mean())
    for row in content["ppc"]["rows"].values():
        assert row["q03"] <= row["predictive_mean"] <= row["q97"]
        assert 0 <= row["p_value"] <= 1
    # every number is labelled with how it was produced
    assert all(v["estimator"] for v in content["hrv"].values())
    for section in ("posterior", "convergence", "ppc", "goodness", "origin"):
        sec = content[section]
        assert sec["note"] if "note" in sec else sec["rows"], section


def test_origin_share_estimates_P(fit, written):
    """For iid Case I data, E_RR[w_i(RR)] = P_i = lambda_i / Lambda [21]: the mean per-beat
    origin probability must track the posterior of P_i."""
    content = json.loads(written.json.read_text())
    share = content["origin"]["mean_share"]
    rows = content["posterior"]["rows"]
    lam = np.array([TRUTH[f"lam_{c}"] for c in ("sym", "int", "vag")])
    for j, c in enumerate(("sym", "int", "vag")):
        assert share[c] == pytest.approx(rows[f"P_{c}"]["median"], abs=0.05)
        assert share[c] == pytest.approx(lam[j] / lam.sum(), abs=0.08)


def test_histogram_edges_align_with_resolution(rng):
    d = 1 / 128
    rr = d * rng.integers(60, 140, size=500)
    edges = _histogram_edges(rr, d)
    k = (edges / d) - 0.5
    assert np.allclose(k, np.round(k)), "edges must sit half-way between measurable values"
    assert edges[0] < rr.min() and edges[-1] > rr.max()
    widths = np.diff(edges)
    assert np.allclose(widths, widths[0])
    assert np.histogram(rr, bins=edges)[0].sum() == rr.size


def test_band_median_matches_exact_bin_probability(fit, rng):
    """The predictive band (histograms of simulated records) against the model's own CDF."""
    theta = fit.model.as_theta(TRUTH)
    sims = fit.model.simulate(np.tile(theta, (200, 1)), 2000, rng=rng, resolution=1 / 128)
    series = np.stack([s.rr for s in sims])
    edges = _histogram_edges(series[0], 1 / 128)
    band = _rr_band(edges, series)
    exact = np.diff(fit.model.cdf(edges, theta)) / np.diff(edges)
    big = exact > 0.2
    assert np.all(band[0] <= band[2])
    assert np.allclose(band[1][big], exact[big], rtol=0.15)
    inside = np.mean((exact >= band[0]) & (exact <= band[2]))
    assert inside > 0.9


def test_plot_functions_render_nonblank(rng):
    import matplotlib.image as mpimg

    draws = {"lam_sym": rng.normal(2, 0.1, (2, 50)), "T_sym": rng.normal(0.55, 0.01, (2, 50))}
    probs = rng.dirichlet([1, 1, 1], size=300)
    u = rng.uniform(size=300)
    figs = [
        plotting.trace_plot(draws, truth={"lam_sym": 2.0}),
        plotting.rank_plot(draws),
        plotting.pair_plot(draws, rng=rng),
        plotting.origin_plot(np.cumsum(np.full(300, 0.8)), np.full(300, 0.8), probs),
        plotting.ks_plot(u, distances=rng.uniform(0, 0.1, 50)),
        plotting.acf_plot(np.arange(1, 6), rng.normal(0, 0.05, 5), 0.1),
        plotting.ppc_plot({"mean": rng.normal(size=40)}, {"mean": 0.0}),
    ]
    for fig in figs:
        png = plotting.png_bytes(fig)
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(__import__("io").BytesIO(png))
        assert img.std() > 0.01


def test_report_numbers_are_deterministic_given_rng(fit):
    """The seeded parts of a report (predictive checks, goodness of fit, origin
    probabilities) repeat exactly for the same rng."""
    for part in (_ppc, _goodness, _origin):
        a = json.dumps(_jsonable(part(fit, 20, np.random.default_rng(11))))
        b = json.dumps(_jsonable(part(fit, 20, np.random.default_rng(11))))
        c = json.dumps(_jsonable(part(fit, 20, np.random.default_rng(12))))
        assert a == b and a != c, part.__name__


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "x.txt"
    atomic_write(target, "first")
    with pytest.raises(TypeError):
        atomic_write(target, 123)  # not bytes or str
    assert target.read_text() == "first"
    assert [p.name for p in tmp_path.iterdir()] == ["x.txt"]
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600


def test_import_does_not_load_matplotlib():
    code = (
        "import sys, cardiotone, cardiotone.report, cardiotone.workflow, cardiotone.cli; "
        "sys.exit('matplotlib' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_posterior_against_a_prior_edge_is_flagged(fit, written):
    import dataclasses

    import scipy.stats

    from cardiotone import _report_html
    from cardiotone import priors as priors_mod
    from cardiotone.report import _posterior_section

    assert json.loads(written.json.read_text())["posterior"]["at_edge"] is None
    assert 'id="prior-edge"' not in written.html.read_text(encoding="utf-8")
    hi = float(np.quantile(fit.posterior["posterior"]["lam_int"].values, 0.5))
    narrow = priors_mod.resolve(fit.model, {"lam_int": scipy.stats.loguniform(0.01, hi)})
    sec = _posterior_section(dataclasses.replace(fit, priors=narrow), None)
    assert list(sec["prior_edges"]) == ["lam_int"]
    assert sec["at_edge"].startswith("Against the edge of the prior: lam_int (")
    assert 'class="verdict bad" id="prior-edge"' in _report_html._posterior(sec, None)
