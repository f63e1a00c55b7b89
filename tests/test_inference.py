"""cardiotone.fit: recovery of known parameters, the DataTree against independent recomputation,
save/load, PSIS-LOO comparison, resume after SIGKILL, bad input."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pandas as pd
import pytest
import scipy.stats as st
from scipy.special import logsumexp

import cardiotone
from cardiotone import priors as priors_mod
from cardiotone.errors import BadInput, OutputExists, TooFewIntervals
from cardiotone.inference import ConvergenceWarning, Fit, LooWarning, compare, fit, load_fit
from cardiotone.models import ConstantRates
from cardiotone.records import RRSeries

# thresholds at bin centres (multiples of RES), so that no truth sits on a bin edge
TRUTH = {
    "lam_sym": 3.0,
    "lam_int": 2.0,
    "lam_vag": 1.5,
    "T_sym": 58 / 128,
    "T_int": 77 / 128,
    "T_vag": 96 / 128,
}
RES = 1 / 128


def _simulate(model, theta, n, seed):
    """n intervals, each rounded to its bin of width RES: the data the censored likelihood
    describes. (Rounding beat times instead, as sample-index annotations do, makes the RR
    error triangular on (-RES, RES), which that likelihood does not model.)"""
    rr = model.simulate(model.as_theta(theta), n, rng=seed).rr
    return RRSeries.from_rr(np.round(rr / RES) * RES, resolution=RES)


def _covers(f, truth):
    s = f.summary()
    return {p: bool(s.loc[p, "hdi94_lb"] <= v <= s.loc[p, "hdi94_ub"]) for p, v in truth.items()}


@pytest.fixture(scope="module")
def small():
    """One converged fit of 1000 simulated intervals (fixed thresholds, censored)."""
    model = ConstantRates()
    data = _simulate(model, TRUTH, 1000, 101)
    return fit(model, data, rng=7, nwalkers=16, chains=2, progress=False)


# ------------------------------------------------------------------ recovery
def test_recovers_truth_n1000(small):
    assert small.convergence.converged, small.convergence.failed
    assert all(_covers(small, TRUTH).values()), small.summary()
    assert max(small.convergence.rhat.values()) < 1.01
    assert min(small.convergence.ess_bulk.values()) >= 400
    c = small.convergence
    assert c.n_steps - c.burn > 50 * max(c.tau.values())
    assert c.burn >= 2 * max(c.tau.values()) - 1


def test_prior_edges_flag_a_truncating_prior(small):
    assert small.prior_edges() == {}  # default priors: every posterior well inside
    draws = small.posterior["posterior"]["lam_vag"].values.ravel()
    hi = float(np.quantile(draws, 0.6))  # a prior bound cutting through the posterior
    narrow = priors_mod.resolve(small.model, {"lam_vag": st.loguniform(0.01, hi)})
    edges = dataclasses.replace(small, priors=narrow).prior_edges()
    assert list(edges) == ["lam_vag"] and edges["lam_vag"]["edge"] == "upper"
    assert 0.38 < edges["lam_vag"]["share"] < 0.7  # the 40% above the bound, and a few below
    lo = float(np.quantile(draws, 0.1))
    low = priors_mod.resolve(small.model, {"lam_vag": st.loguniform(lo, 100)})
    assert dataclasses.replace(small, priors=low).prior_edges()["lam_vag"]["edge"] == "lower"


@pytest.mark.slow
@pytest.mark.parametrize(("thresholds", "n"), [("fixed", 20_000), ("inverse_gaussian", 20_000)])
def test_recovers_truth_slow(thresholds, n):
    """Every truth within 3 posterior SD; the 94% HDIs miss 6% of truths by design (over these
    3 x 6-9 truths at least one miss is likely), so their coverage is checked in aggregate
    by SBC (checks.sbc) rather than truth by truth. At seed 202, N = 20 000, T_sym sits at the
    1.2% posterior quantile because the lowest bin holds 194 intervals where 232 are expected."""
    model = ConstantRates(thresholds=thresholds)
    truth = dict(TRUTH)
    if thresholds == "inverse_gaussian":
        truth |= {"kappa_sym": 200.0, "kappa_int": 300.0, "kappa_vag": 400.0}
    f = fit(model, _simulate(model, truth, n, 202), rng=8, nwalkers=24, chains=4, progress=False)
    assert f.convergence.converged, f.convergence.failed
    post = f.posterior["posterior"]
    z = {p: float((v - post[p].mean()) / post[p].std()) for p, v in truth.items()}
    assert all(abs(v) < 3 for v in z.values()), z
    assert max(f.convergence.rhat.values()) < 1.01


@pytest.mark.slow
def test_ig_thresholds_at_n1000_are_reported_unidentified():
    """At N = 1000 the IG-threshold posterior has separate modes of near-equal density (the
    channels trade roles: with broad thresholds which one fires first is not determined).
    Measured with 3000 steps: the 4 ensembles' lam_vag medians 0.30, 0.64, 4.6, 4.6, log
    densities within 0.5, tau ~190. The fit must say so (ensembles disagree), not report
    convergence, and still hold every truth within 3 sd of the pooled draws."""
    model = ConstantRates(thresholds="inverse_gaussian")
    truth = dict(TRUTH) | {"kappa_sym": 200.0, "kappa_int": 300.0, "kappa_vag": 400.0}
    data = _simulate(model, truth, 1000, 202)
    with pytest.warns(ConvergenceWarning):
        f = fit(model, data, rng=8, nwalkers=24, chains=4, max_steps=1500, progress=False)
    assert not f.convergence.converged
    assert any(m.startswith("ensembles disagree") for m in f.convergence.failed), f.convergence
    post = f.posterior["posterior"]
    z = {p: float((v - post[p].mean()) / post[p].std()) for p, v in truth.items()}
    assert all(abs(v) < 3 for v in z.values()), z


# ------------------------------------------------------------------ DataTree
def test_datatree_groups_and_layout(small):
    tree = small.posterior
    assert {"posterior", "log_likelihood", "sample_stats", "observed_data"} <= set(tree.children)
    post = tree["posterior"]
    names = set(small.model.param_names) | {"P_sym", "P_int", "P_vag", "mean_rr", "mean_hr"}
    assert names <= set(post.data_vars)
    c = small.convergence
    assert post.sizes["chain"] == c.chains * c.nwalkers == 2 * 16  # one chain per walker
    np.testing.assert_array_equal(post["ensemble"].values, np.repeat([0, 1], 16))
    np.testing.assert_array_equal(post["walker"].values, np.tile(np.arange(16), 2))
    np.testing.assert_array_equal(post["step"].values, np.arange(c.burn, c.n_steps, c.thin))
    assert post.sizes["draw"] * c.nwalkers == c.n_draws
    assert c.n_draws == c.nwalkers * len(range(c.burn, c.n_steps, c.thin))
    np.testing.assert_array_equal(tree["observed_data"]["rr"].values, small.data.rr)
    p = post["P_sym"] + post["P_int"] + post["P_vag"]
    np.testing.assert_allclose(p.values, 1.0, rtol=1e-12)
    acc = tree["sample_stats"]["acceptance"].values
    assert np.all((acc >= 0) & (acc <= 1)) and 0.05 < acc.mean() < 0.9


def test_arviz_on_the_stored_posterior_gives_the_reported_figures(small):
    """az.rhat / az.ess on the stored posterior are exactly what Convergence (and the report)
    print: the posterior is laid out as ArviZ expects for an ensemble sampler."""
    import arviz as az

    post = small.posterior
    c = small.convergence
    rhat, ess = az.rhat(post), az.ess(post, method="bulk")
    for p in small.model.param_names:
        np.testing.assert_allclose(float(rhat[p]), c.rhat[p], rtol=1e-12)
        np.testing.assert_allclose(float(ess[p]), c.ess_bulk[p], rtol=1e-12)


def _ar1_chains(rng, drift, c=4, n=1000, w=16, phi=0.5):
    """AR(1) walkers (unit stationary sd) of one parameter plus a drift common to every walker
    of every ensemble, ``drift`` stationary sd from the first step to the last."""
    eps = rng.standard_normal((c, n, w, 1)) * np.sqrt(1 - phi**2)
    z = np.empty_like(eps)
    z[:, 0] = rng.standard_normal((c, w, 1))
    for t in range(1, n):
        z[:, t] = phi * z[:, t - 1] + eps[:, t]
    z += drift * np.linspace(-0.5, 0.5, n)[None, :, None, None]
    return z, -0.5 * np.sum(z**2, axis=-1)


@pytest.mark.parametrize(("drift", "fails"), [(0.0, False), (1.0, True), (2.0, True)])
def test_rhat_splits_in_time(rng, drift, fails):
    """A drift common to all walkers fails split R-hat (the walker-major layout gave 1.000 at
    1 sd and 1.0001 at 2 sd); stationary chains pass."""
    from cardiotone import _mcmc

    pri = priors_mod.Priors(("a",), (st.norm(0, 10),))
    d = _mcmc.diagnose(*_ar1_chains(rng, drift), pri, ["a"])
    assert any(f.startswith("R-hat") for f in d.failed) == fails, (d.rhat, d.failed)
    if fails:
        assert d.rhat[0] > 1.02
    else:
        assert d.rhat[0] < 1.005 and d.converged, d.failed


def test_ensembles_that_disagree_are_named(rng):
    """One ensemble offset by 0.5 sd fails the between-ensemble R-hat, and the message gives
    each ensemble's median; one in a mode of the same mass sitting 13 below the others in
    log density fails it by that gap; one holding e^-30 of the mass is set aside."""
    from cardiotone import _mcmc

    pri = priors_mod.Priors(("a",), (st.norm(0, 10),))
    z, lp = _ar1_chains(rng, 0.0)
    assert _mcmc.diagnose(z, lp, pri, ["a"]).converged
    shifted = z.copy()
    shifted[3] += 0.5
    d = _mcmc.diagnose(shifted, -0.5 * np.sum(shifted**2, axis=-1), pri, ["a"])
    msg = [f for f in d.failed if f.startswith("ensembles disagree")]
    assert msg and "ensemble medians" in msg[0], d.failed
    assert d.ensemble_rhat[0] > 1.01 and d.ensemble_medians.shape == (4, 1)
    assert d.ensemble_medians[3, 0] - d.ensemble_medians[:3, 0].mean() > 0.4
    # ensemble 2 in a mode of the same mass but 13 lower in log density (e^13 times wider)
    broad, wide_lp = z.copy(), lp.copy()
    broad[2] *= np.exp(13.0)
    wide_lp[2] -= 13.0
    d = _mcmc.diagnose(broad, wide_lp, pri, ["a"])
    assert d.kept.all() and abs(d.log_mass[2]) < 0.3, d.log_mass
    assert any("ensemble 2 is 13.0 below" in f for f in d.failed), d.failed
    # the same draws 30 lower: a minor mode (mass e^-30), set aside; the other three agree
    low = lp.copy()
    low[2] -= 30.0
    d = _mcmc.diagnose(z, low, pri, ["a"])
    assert d.kept.tolist() == [True, True, False, True] and d.converged, d.failed


def test_posterior_mean_rr_matches_sample_mean(small):
    """The model's mean RR [30] under the posterior against the data's own mean."""
    rr = small.data.rr
    post_mean = float(small.posterior["posterior"]["mean_rr"].mean())
    assert abs(post_mean - rr.mean()) < 3 * rr.std() / np.sqrt(rr.size)


def test_stored_lp_and_pointwise_loglik_recomputed(small):
    """sample_stats.lp = log prior + log likelihood and the pointwise group, recomputed."""
    tree = small.posterior
    ll = tree["log_likelihood"]["rr"]
    rng = np.random.default_rng(0)
    for _ in range(5):
        ch = int(rng.integers(ll.sizes["chain"]))
        dr = int(rng.choice(ll["draw"].values))
        x = np.array([float(tree["posterior"][p][ch, dr]) for p in small.model.param_names])
        total = small.model.log_likelihood(x, small.data)
        want_lp = total + small.priors.logpdf(x)
        np.testing.assert_allclose(float(tree["sample_stats"]["lp"][ch, dr]), want_lp, rtol=1e-9)
        point = ll.sel(chain=ch, draw=dr).values
        np.testing.assert_allclose(point.sum(), total, rtol=1e-9)


def test_provenance(small):
    prov = small.provenance
    assert prov["model"]["class"] == "cardiotone.models.constant.ConstantRates"
    assert prov["model"]["config"] == small.model.config()
    assert prov["likelihood"]["likelihood"] == "censored"
    assert prov["priors"]["lam_vag"] == "loguniform(0.01, 50)"
    assert prov["data"]["sha256"] == small.data.sha256
    assert prov["sampler"]["seed_entropy"] == "7"
    assert prov["sampler"]["chain_layout"].startswith("chain = walker")
    starts = prov["sampler"]["ensemble_starts"]
    assert [s["search"] for s in starts] == [0, 1]  # each ensemble from its own search
    assert starts[0]["log_density"] == prov["sampler"]["mode_log_density"]
    assert {"numpy", "emcee", "arviz", "cardiotone"} <= set(prov["versions"])
    assert prov["convergence"]["converged"] is True
    assert prov["wall_time_s"] > 0


def test_summary_columns(small):
    s = small.summary()
    assert list(s.columns) == [
        "mean",
        "median",
        "sd",
        "hdi94_lb",
        "hdi94_ub",
        "ess_bulk",
        "ess_tail",
        "r_hat",
        "mcse_mean",
        "tau",
    ]
    assert np.all(s["hdi94_lb"] < s["median"]) and np.all(s["median"] < s["hdi94_ub"])
    assert np.all(s.loc[list(small.model.param_names), "tau"] > 0)
    assert s.loc["P_sym", "tau"] != s.loc["P_sym", "tau"]  # NaN for derived quantities


# ------------------------------------------------------------------ save / load
def test_save_load_round_trip(small, tmp_path):
    path = small.save(tmp_path / "fit.nc")
    back = load_fit(path)
    pd.testing.assert_frame_equal(back.summary(), small.summary())
    assert back.data.sha256 == small.data.sha256
    assert back.model.config() == small.model.config()
    assert back.priors.describe() == small.priors.describe()
    assert back.convergence == small.convergence
    with pytest.raises(OutputExists, match="fit.nc exists"):
        small.save(path)
    small.save(path, overwrite=True)
    assert [p.name for p in tmp_path.iterdir()] == ["fit.nc"]  # no temporary left behind


def test_load_refuses_the_old_walker_major_layout(small, tmp_path):
    """A fit saved before the posterior took ArviZ's ensemble layout (one chain per ensemble,
    draws walker by walker) is refused with a message saying why and what to do."""
    import json

    tree = small.posterior.copy()
    prov = json.loads(tree.attrs["cardiotone_provenance"])
    prov["sampler"]["chain_layout"] = "chain = ensemble; draw = walker * n_kept + kept step"
    tree.attrs = {**tree.attrs, "cardiotone_provenance": json.dumps(prov)}
    old = Fit(posterior=tree, model=small.model, data=small.data, priors=small.priors,
              convergence=small.convergence)  # fmt: skip
    path = old.save(tmp_path / "old.nc")
    with pytest.raises(BadInput, match="older cardiotone .* Refit it"):
        load_fit(path)


def test_save_unwritable_and_load_garbage(small, tmp_path):
    with pytest.raises(BadInput, match="does not exist"):
        small.save(tmp_path / "missing" / "fit.nc")
    (tmp_path / "file").write_text("x")
    with pytest.raises(BadInput):
        small.save(tmp_path / "file" / "fit.nc")
    with pytest.raises(BadInput, match="cannot read"):
        load_fit(tmp_path / "file")
    with pytest.raises(BadInput, match="no fit file"):
        load_fit(tmp_path / "nothing.nc")


# ------------------------------------------------------------------ LOO comparison
class _Conditioned(ConstantRates):
    """ConstantRates conditioning on its first 3 intervals (as history-dependent models do)."""

    @property
    def n_conditioning(self) -> int:
        return 3

    def log_likelihood(self, theta, data, *, pointwise=False, method="auto"):
        terms = super().log_likelihood(theta, data, pointwise=True, method=method)[..., 3:]
        return terms if pointwise else terms.sum(axis=-1)


def test_compare_aligns_intervals_and_warns_on_short_runs(small):
    with pytest.warns(ConvergenceWarning, match="did not converge in max_steps=300"):
        short = fit(
            _Conditioned(),
            small.data,
            rng=3,
            nwalkers=12,
            chains=2,
            max_steps=300,
            progress=False,
            max_loglik_bytes=8 * 997 * 2 * 40,
        )
    ll = short.posterior["log_likelihood"]["rr"]
    assert ll.sizes["interval"] == len(small.data) - 3
    assert ll.sizes["chain"] == 24 and ll.sizes["draw"] == 3  # 2 * 40 draws // 24 chains
    assert ll.nbytes <= 8 * 997 * 2 * 40
    assert small.posterior["log_likelihood"]["rr"].nbytes <= 2**29
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LooWarning)
        table = compare({"constant": small, "conditioned": short})
    n_bad = table["k_bad"] + table["k_very_bad"]
    warned = [w for w in caught if issubclass(w.category, LooWarning)]
    assert bool(warned) == bool((n_bad > 0.01 * (len(small.data) - 3)).any())
    assert set(table.index) == {"constant", "conditioned"}
    assert {"elpd", "se", "dse", "k_good", "k_bad", "k_very_bad"} <= set(table.columns)
    n = len(small.data) - 3
    assert (table["n_intervals"] == n).all()
    assert (table[["k_good", "k_bad", "k_very_bad"]].sum(axis=1) == n).all()
    # PSIS-LOO against plain importance-sampling LOO (harmonic mean of the likelihood), interval
    # by interval where the importance weights are reliable (Pareto k < 0.5: there the
    # smoothing changes little); intervals at the support's edge (RR next to T_sym) have
    # heavy-tailed weights, where the two are expected to differ.
    ll = small.posterior["log_likelihood"]["rr"].sel(interval=np.arange(3, len(small.data)))
    a = ll.values.reshape(-1, n)
    is_i = -(logsumexp(-a, axis=0) - np.log(a.shape[0]))
    psis = small.loo(intervals=np.arange(3, len(small.data)))
    k = np.asarray(psis.pareto_k).ravel()
    psis_i = np.asarray(psis.elpd_i).ravel()
    good = k < 0.5
    assert good.mean() > 0.9
    np.testing.assert_allclose(psis_i[good], is_i[good], atol=0.02)
    assert 3 < table.loc["constant", "p"] < 10  # ~6 parameters
    # the table carries the full-precision elpd (ArviZ's default rounds to 2 digits)
    np.testing.assert_allclose(table.loc["constant", "elpd"], psis_i.sum(), rtol=1e-12)


def test_compare_refuses_other_data_or_likelihood(small):
    other = dataclasses.replace(small, data=RRSeries.from_rr(small.data.rr[::-1], resolution=RES))
    with pytest.raises(BadInput, match="same data"):
        compare({"a": small, "b": other})
    tree = small.posterior.copy()
    tree.attrs["likelihood"] = "density"
    with pytest.raises(BadInput, match="same kind of likelihood"):
        compare({"a": small, "b": dataclasses.replace(small, posterior=tree)})
    with pytest.raises(BadInput, match="at least two"):
        compare({"a": small})
    assert issubclass(LooWarning, UserWarning)


# ------------------------------------------------------------------ resume after SIGKILL
_SCRIPT = """
import sys
import numpy as np
from cardiotone.inference import fit
from cardiotone.models import ConstantRates
from cardiotone.records import RRSeries
m = ConstantRates()
theta = m.as_theta({truth!r})
rr = m.simulate(theta, 400, rng=5).rr
data = RRSeries.from_rr(np.round(rr / {res!r}) * {res!r}, resolution={res!r})
f = fit(m, data, rng=11, nwalkers=12, chains=2, progress=False, backend=sys.argv[1])
np.save(sys.argv[2], f.draws())
print(f.provenance["sampler"].get("resumed_at_step", 0), f.convergence.converged)
"""


def _iterations(path):
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return min(int(f[g].attrs["iteration"]) for g in f if g.startswith("ensemble_"))
    except (OSError, ValueError):
        return 0


def _kill_and_resume(tmp_path):
    """Run the script, SIGKILL it once the backend holds a checkpoint, run it again; returns
    (iterations at the kill, the resumed run's stdout fields, the backend path)."""
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(_SCRIPT.format(truth=TRUTH, res=RES)))
    h5 = tmp_path / "run.h5"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    args = [sys.executable, str(script), str(h5), str(tmp_path / "a.npy")]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while _iterations(h5) == 0 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = _iterations(h5)
    done = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    return killed_at, done.stdout.split(), h5


@pytest.mark.slow
def test_resumed_run_equals_uninterrupted_pool_run(tmp_path):
    """A run SIGKILLed once its backend holds a checkpoint resumes from there, converges, and
    draws exactly the numbers of an uninterrupted one (here with the ensembles in a process
    pool); a backend holding another run is refused. (The fast suite resumes through the
    CLI: test_cli_fit.py.)"""
    import multiprocessing

    killed_at, (resumed_at, converged), h5 = _kill_and_resume(tmp_path)
    assert killed_at > 0
    assert int(resumed_at) == killed_at and converged == "True"
    assert _iterations(h5) > killed_at
    model = ConstantRates()
    data = _simulate(model, TRUTH, 400, 5)
    with pytest.raises(BadInput, match="holds a different run"):
        fit(model, data, rng=11, nwalkers=14, backend=h5)
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        ref = fit(model, data, rng=11, nwalkers=12, chains=2, progress=False, pool=pool)
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"), ref.draws())


# ------------------------------------------------------------------ bad input
@pytest.fixture(scope="module")
def tiny():
    return RRSeries.from_rr(np.random.default_rng(3).uniform(0.5, 1.0, 40), resolution=RES)


def test_too_few_intervals():
    with pytest.raises(TooFewIntervals, match="at least 10"):
        fit(ConstantRates(), RRSeries.from_rr(np.full(9, 0.8), resolution=RES))
    with pytest.raises(BadInput):
        fit(ConstantRates(), RRSeries.from_rr(np.array([]), resolution=RES))


def test_bad_arguments(tiny, tmp_path):
    m = ConstantRates()
    with pytest.raises(BadInput, match="RRSeries"):
        fit(m, np.full(100, 0.8))
    with pytest.raises(BadInput, match="must be in seconds"):
        fit(m, RRSeries.from_rr(tiny.rr * 1000, resolution=1.0))
    with pytest.raises(BadInput, match="not parameters"):
        fit(m, tiny, priors={"lam_x": st.uniform(0, 1)})
    with pytest.raises(BadInput, match="no mass inside the support"):
        fit(ConstantRates(likelihood="density"), tiny, priors={"T_sym": st.uniform(1.2, 0.1)})
    with pytest.raises(BadInput, match="nwalkers=4"):
        fit(m, tiny, nwalkers=4)
    with pytest.raises(BadInput, match="chains=1"):
        fit(m, tiny, chains=1)
    with pytest.raises(BadInput, match="max_steps=10"):
        fit(m, tiny, max_steps=10)
    with pytest.raises(BadInput, match="does not exist"):
        fit(m, tiny, backend=tmp_path / "missing" / "run.h5")


def test_public_names():
    assert cardiotone.fit is fit and cardiotone.load_fit is load_fit
    assert cardiotone.compare is compare and cardiotone.Fit.__name__ == "Fit"


def _gaussian_chains(rng, c=2, n=400, w=16, d=3):
    """Independent N(0, I) 'chains' and their log densities: a sampler at stationarity."""
    z = rng.standard_normal((c, n, w, d))
    return z, -0.5 * np.sum(z**2, axis=-1)


def test_lagging_walkers_found_moved_and_burnt(rng):
    """A walker held in a minor mode 60 below the bulk fails the diagnosis; one that leaves it
    at step 150 sets the burn-in; replace_lagging moves it onto another walker, but not when
    more than a quarter of the ensemble lags."""
    from cardiotone import _mcmc

    pri = priors_mod.Priors(("a", "b", "c"), tuple(st.norm(0, 1) for _ in range(3)))
    z, lp = _gaussian_chains(rng)
    assert not _mcmc.lagging_walkers(lp, 3).any()
    assert _mcmc._lag_burn(lp, 3) == 0
    stuck_z, stuck_lp = z.copy(), lp.copy()
    stuck_z[1, :, 5] += 11.0
    stuck_lp[1, :, 5] -= 60.0
    lag = _mcmc.lagging_walkers(stuck_lp, 3)
    assert lag.sum() == 1 and lag[1, 5]
    d = _mcmc.diagnose(stuck_z, stuck_lp, pri, ["a", "b", "c"])
    assert any(f.startswith("lagging walkers: 1 walker") for f in d.failed), d.failed
    left = lp.copy()
    left[1, :150, 5] -= 60.0
    d = _mcmc.diagnose(z, left, pri, ["a", "b", "c"])
    assert d.burn >= 150 and not any(f.startswith("lagging") for f in d.failed)
    assert _mcmc.diagnose(z, lp, pri, ["a", "b", "c"], min_burn=180).burn >= 180
    z1, lp1, moved = _mcmc.replace_lagging(stuck_z[1, -1], stuck_lp[1, -1], lag[1], rng)
    assert moved == 1 and np.isclose(lp1[5], -0.5 * np.sum(z1[5] ** 2))
    assert any(np.array_equal(z1[5], stuck_z[1, -1, j]) for j in range(16) if j != 5)
    many = np.zeros(16, dtype=bool)
    many[:5] = True
    assert _mcmc.replace_lagging(z1, lp1, many, rng)[2] == 0


@pytest.mark.slow
def test_no_walker_left_in_a_minor_mode_on_nsr001():
    """nsr001's first 1000 intervals with the feedback model and a wide PARASYM prior (seed 1):
    before lagging walkers were moved and before the grouped path's NaN at extreme rates was
    fixed, one walker of 32 stayed about 100 below the others for the whole run. No draw may lie
    below the bulk by more than the lag threshold (about a minute)."""
    from cardiotone import _mcmc
    from cardiotone.models import FeedbackRates

    data = cardiotone.load_record("nsr001", download=False).window(0, beats=1000)
    wide = {"sym": st.loguniform(0.01, 1e4), "parasym": st.loguniform(0.01, 1e4)}
    f = fit(FeedbackRates(), data, priors=wide, rng=1, progress=False)
    lp = f.posterior["sample_stats"]["lp"].values
    assert f.convergence.converged
    assert lp.min() > np.median(lp) - _mcmc.lag_threshold(6)


def test_the_second_opinion_finds_the_basin_every_first_search_missed():
    """nsr001's whole record (ConstantRates): with seeds 1 and 6 all three currenttobest1bin
    searches of find_mode end in basins 229 and 533 nats below the best (log posterior
    -468 914 and -469 218 against -468 685), where seed 0's reach it; the rand1bin check finds
    it. Where the first searches found the best basin (seed 0), the check changes no end."""
    from cardiotone import _mcmc

    data = cardiotone.load_record("nsr001", download=False)
    model = ConstantRates().bind(data)
    post = _mcmc.LogPosterior(model, data, priors_mod.resolve(model, None))
    best = {s: _mcmc.find_mode(post, np.random.default_rng(s))[1][0] for s in (0, 1, 6)}
    assert best[1] > best[0] - 1.0 and best[6] > best[0] - 1.0, best
    with pytest.MonkeyPatch.context() as mp:  # no check: seed 0's ends are the same
        mp.setattr(_mcmc, "CHECK_SEARCHES", 0)
        assert _mcmc.find_mode(post, np.random.default_rng(0))[1][0] == best[0]
        assert _mcmc.find_mode(post, np.random.default_rng(1))[1][0] < best[0] - 100
