"""Shared plumbing of the ``analyses/NN_*.py`` scripts: arguments, output folder, tables, figures.

Every script writes into its own folder (``analyses/output/<stem>/`` unless ``--out``): CSV and
Markdown tables, PNG figures and a ``summary.json`` of the headline numbers that
``run_all.py`` reads to write ``RESULTS.md``.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
OUTPUT = ROOT / "output"
DEFAULT_MIRROR = ROOT.parents[1] / "shared" / "data" / "physionet"
if "CARDIOTONE_DATA" not in os.environ and DEFAULT_MIRROR.is_dir():
    os.environ["CARDIOTONE_DATA"] = str(DEFAULT_MIRROR)
os.environ.setdefault("MPLBACKEND", "Agg")

DPI = 80
#: The "daytime" window of a 24 h record: WINDOW intervals from the first one starting at least
#: DAYTIME_OFFSET_S after the recording start (the headers hold no clock time).
DAYTIME_OFFSET_S = 2 * 3600.0
WINDOW = 1000


def parse(stem: str, description: str, argv=None, extra=None) -> argparse.Namespace:
    """Parse the common ``--quick`` / ``--out`` options (plus ``extra(parser)`` ones) and create
    the output folder; the namespace gains ``out`` as a :class:`Path`."""
    p = argparse.ArgumentParser(prog=f"{stem}.py", description=description)
    p.add_argument("--quick", action="store_true", help="tiny settings for a smoke test")
    p.add_argument("--out", type=Path, default=OUTPUT / stem, help="output folder")
    if extra is not None:
        extra(p)
    args = p.parse_args(argv)
    args.out = Path(args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        a = abs(v)
        if a != 0 and (a < 1e-3 or a >= 1e5):
            return f"{v:.3e}"
        return f"{v:.4g}"
    return str(v)


def markdown_table(df) -> str:
    """A pipe table of a pandas DataFrame (index dropped), floats to 4 significant digits."""
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_fmt(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def write_table(df, out: Path, name: str, caption: str) -> None:
    """Write ``<name>.csv`` and ``<name>.md`` (caption, then the table) into ``out``."""
    df.to_csv(out / f"{name}.csv", index=False)
    (out / f"{name}.md").write_text(f"{caption}\n\n{markdown_table(df)}")


def figure(nrows=1, ncols=1, *, size=(6.0, 4.0)):
    """A matplotlib (Agg) figure and axes, imported lazily."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(nrows, ncols, figsize=size, squeeze=False)


def save_figure(fig, out: Path, name: str) -> None:
    """Save ``fig`` as ``<name>.png`` at a modest dpi and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=DPI)
    plt.close(fig)


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating, float)):
        o = float(o)
        return o if math.isfinite(o) else None
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return o


def write_json(path: Path, obj) -> None:
    """Write ``obj`` as JSON (numpy scalars/arrays converted, non-finite floats as null)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_jsonable(obj), indent=1, sort_keys=True))
    tmp.replace(path)


def read_json(path: Path):
    """Read a JSON file written by :func:`write_json`."""
    return json.loads(Path(path).read_text())


def _provenance():
    """``tools/provenance.py`` (the staleness rules of every recorded output), imported."""
    tools = str(ROOT.parent / "tools")
    if tools not in sys.path:
        sys.path.insert(0, tools)
    import provenance

    return provenance


@functools.cache
def code_stamp() -> dict:
    """The code state this process runs (``provenance.code_state``: commit, src/ tree,
    uncommitted src/ changes), read once, at the first call: a script calls it before it
    computes anything, so a commit made while it runs does not relabel what it computes.
    Stored beside every result a resumable analysis caches (see :func:`reusable`)."""
    return _provenance().code_state()


@functools.cache
def _script_deps(script: str) -> frozenset[str]:
    return frozenset(_provenance().dependencies([Path(script)]))


@functools.cache
def _fresh(commit, src_tree, src_dirty, script: str) -> bool:
    recorded = {"commit": commit, "src_tree": src_tree, "src_dirty": src_dirty}
    return _provenance().is_fresh(recorded, code_stamp(), set(_script_deps(script)))


def reusable(stamp, script) -> bool:
    """Whether a cached result made by code ``stamp`` (a :func:`code_stamp`) may be reused
    by ``script`` now: True when no file under src/ that the script imports changed since
    (``provenance.staleness``). A result with no stamp, or made from uncommitted changes, is
    not reusable. This is what lets ``run_all`` label a resumed output with the code it runs:
    a resumed run recomputes every cached result older code could have changed."""
    if not isinstance(stamp, dict):
        return False
    key = (stamp.get("commit"), stamp.get("src_tree"), stamp.get("src_dirty"))
    return _fresh(*key, str(Path(script).resolve()))


def stamp_columns() -> dict:
    """:func:`code_stamp` as the ``code_*`` columns of a row of a resumable CSV table."""
    return {f"code_{k}": v for k, v in code_stamp().items()}


def reusable_row(row: dict, script) -> bool:
    """:func:`reusable` for a row read back from a CSV table with :func:`stamp_columns`
    (pandas reads the flag back as numpy.bool_, and a missing one as NaN)."""
    dirty = row.get("code_src_dirty")
    stamp = {
        "commit": row.get("code_commit"),
        "src_tree": row.get("code_src_tree"),
        "src_dirty": bool(dirty) if isinstance(dirty, (bool, np.bool_)) else None,
    }
    return reusable(stamp, script)


def drop_stale(stamp: Path, *paths: Path, script) -> None:
    """Delete the cached ``paths`` (a checkpoint, a stored result) unless the code stamp in
    ``stamp`` (a ``.code.json`` beside them) is :func:`reusable` by ``script``, and then stamp
    them afresh with :func:`code_stamp`: what is computed next into them is labelled with the
    code computing it, and a later run (another session included, once they are committed)
    resumes from them only while that code's src/ files are unchanged."""
    if stamp.is_file() and reusable(read_json(stamp), script):
        return
    for path in paths:
        path.unlink(missing_ok=True)
    write_json(stamp, code_stamp())


def bootstrap_ci(stat, *samples, n_boot=2000, rng=0, level=0.95):
    """Percentile bootstrap interval of ``stat(*samples)``, resampling each sample independently.

    Returns (estimate, lo, hi)."""
    rng = np.random.default_rng(rng)
    samples = [np.asarray(s, dtype=float) for s in samples]
    import warnings

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # degenerate resamples give NaN
        est = float(stat(*samples))
        reps = np.empty(n_boot)
        for b in range(n_boot):
            reps[b] = stat(*(s[rng.integers(0, s.size, s.size)] for s in samples))
        a = (1 - level) / 2
        lo, hi = np.nanquantile(reps, [a, 1 - a])
    return est, float(lo), float(hi)


def permutation_pvalue(x, y, *, n_perm=10000, rng=0) -> float:
    """Two-sided permutation p-value for a difference of means between samples x and y."""
    rng = np.random.default_rng(rng)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    pooled = np.concatenate([x, y])
    obs = abs(x.mean() - y.mean())
    idx = np.argsort(rng.random((n_perm, pooled.size)), axis=1)
    perm = pooled[idx]
    d = np.abs(perm[:, : x.size].mean(axis=1) - perm[:, x.size :].mean(axis=1))
    return float((1 + np.sum(d >= obs - 1e-15)) / (n_perm + 1))


def holm(p) -> np.ndarray:
    """Holm step-down adjusted p-values (family-wise error over all entries of ``p``)."""
    p = np.asarray(p, dtype=float)
    order = np.argsort(p)
    m = p.size
    adj = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.minimum(adj, 1.0)
    return out


# ------------------------------------------------------------------ records and fits
def daytime_window(rec):
    """WINDOW intervals from the first one starting >= 2 h after the recording start; returns
    (window, index of its first interval). Cleaning gaps inside are allowed (and counted)."""
    starts = rec.times - rec.rr
    k = int(np.searchsorted(starts, DAYTIME_OFFSET_S, side="left"))
    return rec.window(k, beats=WINDOW), k


def interleave(a, b) -> list[str]:
    """Records of the two groups alternated (a partial run then covers both groups evenly)."""
    out = []
    for i in range(max(len(a), len(b))):
        out += [x[i] for x in (a, b) if i < len(x)]
    return out


def modelled_intervals(fit) -> np.ndarray:
    """Interval indices of the fit's stored pointwise log likelihood: the intervals its model
    models (history-dependent models condition on their first intervals and on those after a
    cleaning gap; :func:`cardiotone.fit` stores only the modelled ones)."""
    return fit.posterior["log_likelihood"]["interval"].values


#: Sampler settings of the scripts. The package default (4 ensembles x 32 walkers, up to
#: 20 000 steps) took ~470 s for one 1000-interval constant fit on the shared, loaded 2-core machine
#: the cohort (83 records x 3 fits) uses a fixed, smaller budget and records convergence.
FIT_SETTINGS = {
    "quick": {"nwalkers": 12, "chains": 2, "max_steps": 50},
    "cohort": {"nwalkers": 32, "chains": 2, "max_steps": 5000},
    "single": {"nwalkers": 32, "chains": 4, "max_steps": 4000},
}


def fit_settings(mode) -> dict:
    """Sampler settings for :func:`cardiotone.fit`: ``mode`` is a key of :data:`FIT_SETTINGS`
    (True/False mean "quick"/"cohort")."""
    if isinstance(mode, bool):
        mode = "quick" if mode else "cohort"
    return dict(FIT_SETTINGS[mode])


def run_fit(model, data, *, seed: int, quick, max_loglik_bytes: int = 2**30):
    """:func:`cardiotone.fit` with :func:`fit_settings`, walkers raised to 2 ndim + 2 where a
    model has more parameters than the budget allows (the quick one), silent; convergence and
    PSIS warnings are caught (the fit's own ``convergence`` and the Pareto-k counts record
    them)."""
    import warnings

    from cardiotone.inference import fit

    options = fit_settings(quick)
    options["nwalkers"] = max(options["nwalkers"], 2 * model.ndim + 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fit(
            model,
            data,
            rng=seed,
            progress=False,
            max_loglik_bytes=max_loglik_bytes,
            **options,
        )


def rescaling(fit, *, draws: int, seed: int) -> dict:
    """Time rescaling of one fit over ``draws`` posterior draws
    (:func:`cardiotone.checks.goodness.goodness`): the median KS distance of the randomised
    PIT against its 95% band 1.36/sqrt(M), the median lag-1 autocorrelation of Phi^-1(u)
    against 1.96/sqrt(M) (M = modelled intervals), and whether each lies inside its band."""
    from cardiotone.checks.goodness import goodness

    g = goodness(fit, draws=draws, rng=seed)
    out = {
        "n_modelled": int(g.n),
        "ks_median": float(np.median(g.distance)),
        "ks_band": float(g.band),
        "ks_fraction_inside": float(np.mean(g.distance <= g.band)),
        "acf1_median": float(np.median(g.acf1)),
        "acf_band": float(g.acf_band),
    }
    out["ks_inside"] = out["ks_median"] <= out["ks_band"]
    out["acf_inside"] = abs(out["acf1_median"]) <= out["acf_band"]
    return out


def describe_fit(quick) -> str:
    """The sampler settings in words, for table captions."""
    s = fit_settings(quick)
    text = ", ".join(f"{k}={v}" for k, v in s.items())
    return f"cardiotone.fit (emcee, {text}; stops early at R-hat < 1.01, bulk ESS > 400, 50 tau)"


def posterior_medians(fit, prefix: str = "", *, loo: bool = True) -> dict:
    """Posterior medians of every parameter and derived quantity (and of lam_sym/lam_vag
    per draw), worst R-hat, smallest bulk ESS, convergence flag and PSIS-LOO of one fit."""
    import warnings

    table = fit.summary()
    out = {prefix + str(v): float(table.loc[v, "median"]) for v in table.index}
    post = fit.posterior["posterior"].to_dataset()
    if "lam_sym" in post and "lam_vag" in post:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = (post["lam_sym"] / post["lam_vag"]).to_numpy()
        out[prefix + "sym_vag_ratio"] = float(np.median(ratio))
    params = list(fit.model.param_names)
    out[prefix + "rhat_max"] = float(table.loc[params, "r_hat"].max())
    out[prefix + "ess_bulk_min"] = float(table.loc[params, "ess_bulk"].min())
    out[prefix + "converged"] = bool(fit.convergence.converged)
    if not loo:
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        loo = fit.loo(intervals=modelled_intervals(fit))
    out[prefix + "elpd_loo"] = float(loo.elpd)
    out[prefix + "elpd_loo_se"] = float(loo.se)
    return out


#: Family-wise level of the SBC uniformity test (chi-square per parameter, Bonferroni).
SBC_ALPHA = 0.01


SBC_RULE = (
    f'"does not hold" when the ranks of all fits, or of the converged fits alone (when there '
    f"are enough for the test), are not uniform (Bonferroni min p <= {SBC_ALPHA}); "
    '"holds" when they are uniform and every fit converged; otherwise "cannot be decided": '
    "uniform ranks from fits stopped at max_steps calibrate the truncated runs, not fit() as "
    "it is used"
)


def sbc_verdict(min_p: float, unconverged: int, min_p_converged=None) -> str:
    """The verdict of a simulation-based calibration by :data:`SBC_RULE`, from the
    Bonferroni min p of all fits, the number of unconverged fits and the min p of the
    converged fits alone (None when too few to test)."""
    if min_p <= SBC_ALPHA or (min_p_converged is not None and min_p_converged <= SBC_ALPHA):
        return "does not hold"
    return "holds" if unconverged == 0 else "cannot be decided"


def sbc_convergence_text(model: str, m: dict) -> str:
    """One model's SBC numbers with its convergence beside them (06_calibration's summary)."""
    conv = m["min_p_bonferroni_converged_only"]
    s = m["settings"]
    return (
        f"{model}: {m['verdict']} (min Bonferroni p {m['min_p_bonferroni']:.3g} over "
        f"{s['n_sims']} fits, of which {m['unconverged_fits']} stopped unconverged at "
        f"max_steps = {s['max_steps']}; on the converged fits alone "
        + ("not tested (too few)" if conv is None else f"{conv:.3g}")
        + f"; {m.get('likelihood') or _sbc_likelihood(s)})"
    )


def _sbc_likelihood(settings: dict) -> str:
    """What an SBC run's likelihood was, from its settings (summaries written before the
    likelihood was recorded beside the verdict)."""
    lik = settings.get("model", {}).get("likelihood", "?")
    if lik == "censored":
        return "censored likelihood, as real-data fits use"
    return f"{lik} likelihood; NOT the censored likelihood that real-data fits use"
