"""Run every ``analyses/NN_*.py`` script and write ``analyses/RESULTS.md``.

    python analyses/run_all.py                 # full settings (slow: see each script)
    python analyses/run_all.py --quick         # tiny settings (smoke run)
    python analyses/run_all.py --report-only   # rewrite RESULTS.md from the existing outputs
    python analyses/run_all.py --only 01 03    # run some scripts, then rewrite RESULTS.md

RESULTS.md is built only from the files the scripts wrote (``summary.json``, tables ``*.md``,
figures ``*.png`` in ``output/<stem>/``), so it can be regenerated without rerunning anything.
For each claim of the paper it states one verdict -- holds, does not hold, or cannot be
decided -- with the numbers behind it.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time
import traceback
from datetime import UTC, datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tools"))

import provenance  # noqa: E402
from _common import (  # noqa: E402
    OUTPUT,
    SBC_RULE,
    sbc_convergence_text,
    sbc_verdict,
    write_json,
)


def scripts() -> list[Path]:
    """The analysis scripts ``analyses/NN_*.py`` in numeric order (the order of RESULTS.md)."""
    return sorted(p for p in HERE.glob("[0-9][0-9]_*.py"))


def run_order(paths: list[Path]) -> list[Path]:
    """Numeric order, except that a script declaring ``RUN_AFTER = "<stem>"`` (a module-level
    line) runs right after that script, whose outputs it reads."""
    after = {p: provenance.run_after(p) for p in paths}
    after = {p: stem for p, stem in after.items() if stem is not None}
    order = [p for p in paths if p not in after]
    for p, stem in after.items():
        idx = next((i for i, q in enumerate(order) if q.stem == stem), len(order) - 1)
        order.insert(idx + 1, p)
    return order


def load(path: Path):
    """Import a script (its name starts with a digit) as a module."""
    spec = importlib.util.spec_from_file_location(f"analysis_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # so that worker processes can unpickle its functions
    spec.loader.exec_module(module)
    return module


PROVENANCE = "provenance.json"  # in each output folder: the code that wrote it


def run(path: Path, out: Path, quick: bool, extra: tuple[str, ...] = ()) -> dict:
    """Run one script's ``main`` (with the arguments ``extra`` besides ``--out``); never
    raises (the failure is recorded). After a successful run, ``out/provenance.json``
    records the code state it ran with (:func:`provenance.code_state`: commit, src/ tree,
    uncommitted src/ changes)."""
    argv = ["--out", str(out)] + (["--quick"] if quick else []) + list(extra)
    state = provenance.code_state()
    t0 = time.perf_counter()
    try:
        load(path).main(argv)
        status, error = "ok", ""
    except Exception as exc:  # one failing analysis must not stop the others
        status, error = "failed", f"{type(exc).__name__}: {exc}"
        traceback.print_exc()
    entry = {
        "script": path.name,
        "status": status,
        "error": error,
        "wall_s": round(time.perf_counter() - t0, 2),
        "quick": quick,
        "args": list(extra),
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    if status == "ok":
        write_json(out / PROVENANCE, state | {"quick": quick, "finished": entry["finished"]})
    return entry


def recorded_code(root: Path) -> dict[str, dict | None]:
    """Each analysis' recorded code state (``<stem>/provenance.json``), None where missing."""
    out = {}
    for path in scripts():
        f = root / path.stem / PROVENANCE
        out[path.stem] = json.loads(f.read_text()) if f.is_file() else None
    return out


def stale_outputs(root: Path, current: dict) -> dict[str, tuple[dict | None, str]]:
    """The analyses whose outputs were made before a change to the src/ files their script
    uses (:func:`provenance.dependencies`): ``{stem: (recorded state, why)}``."""
    out, recorded = {}, recorded_code(root)
    for path in scripts():
        rec = recorded[path.stem]
        why = provenance.staleness(rec, current, provenance.dependencies([path]))
        if why is not None:
            out[path.stem] = (rec, why)
    return out


# ------------------------------------------------------------------------------ claims
def _summary(root: Path, stem: str):
    path = root / stem / "summary.json"
    return json.loads(path.read_text()) if path.is_file() else None


HOLDS, FAILS, UNDECIDED = "holds", "does not hold", "cannot be decided"
MAX_INLINE_ROWS = 40


def claim_counts(root: Path):
    s = _summary(root, "01_nsr001_dissection")
    title = "nsr001, first 1000 intervals, T = (.508, .65, .80): n, l, m = 589, 409, 2; "
    title += "RRmin = .531, RRmax = .852 (Eq. 26 example)"
    if s is None:
        return title, UNDECIDED, "01_nsr001_dissection has not been run."
    rows = [r for r in s["counts"] if r["cleaning"] == "nn"]
    ours = {r["quantity"]: r["ours"] for r in rows}
    ok = all(r["agrees"] for r in rows)
    text = (
        f"we count n, l, m = {int(ours['n'])}, {int(ours['l'])}, {int(ours['m'])} and "
        "RRmin, RRmax = "
        f"{ours['RRmin']:.4f}, {ours['RRmax']:.4f} s on the NN-cleaned record (raw intervals: "
        f"{'same' if all(r['agrees'] for r in s['counts']) else 'different, see table'})."
    )
    mle = s["mle"][0]
    text += (
        f" The MLE of the rates at those T (closed form, density [16]) is lambda = "
        f"({mle['lam_sym']:.3f}, {mle['lam_int']:.3f}, {mle['lam_vag']:.3f}) /s"
        + (", i.e. no vagal tone at T_vag = .80 s" if mle["lam_vag"] < 1e-9 else "")
        + "."
    )
    return title, HOLDS if ok else FAILS, text


def claim_histogram(root: Path):
    s = _summary(root, "02_histogram_method")
    title = (
        "Appendix II: the histogram method gives lambda = (5, 5.481, 2.159) for T = (.55, .63, "
        ".72) on a 24,400-beat record and (0.01, 1.997, 5.192) for T = (.64, .82, 1.08)"
    )
    if s is None:
        return title, UNDECIDED, "02_histogram_method has not been run."
    rec = s.get("recovery", {})
    text = (
        "rule: numbers reported for a particular record are decided on that record; the "
        "paper names the record of neither parameter set, so the claim cannot be decided "
        "whatever the simulations show (they test the method, not the claim). The method "
        "itself: on simulated data with the paper's first parameter set "
        f"({rec.get('n', '?')} beats, {rec.get('replicates', '?')} replicates) it returns "
        f"median lambda = {_tuple(rec.get('median_lam'))} with T read off the histogram "
        f"(median T = {_tuple(rec.get('median_T'))}) and {_tuple(rec.get('median_lam_trueT'))} "
        "with the true T. "
        f"On the {s.get('n_records', '?')} nsr2db+chf2db records ({s.get('data', '')}) the three "
        f"equations had a positive solution in {s.get('positive_text', '?')}."
    )
    if "vs_bayes" in s:
        text += " " + s["vs_bayes"]
    return title, UNDECIDED, text


def _tuple(x, fmt="{:.3g}"):
    if x is None:
        return "?"
    return "(" + ", ".join("nan" if v is None else fmt.format(v) for v in x) + ")"


def claim_pooled(root: Path):
    s = _summary(root, "03_hurst_generators")
    title = "pooled and de-pooled generators give different Hurst exponents (.5799 vs .4682)"
    if s is None:
        return title, UNDECIDED, "03_hurst_generators has not been run."
    d = [r for r in s["differences"] if r["thresholds"] == "fixed"]
    parts = [
        f"N = {r['N']}, {r['estimator']}: pooled - de-pooled = {r['diff']:+.4f} "
        f"[{r['diff_lo95']:+.4f}, {r['diff_hi95']:+.4f}] (permutation p = {r['perm_p']:.2g})"
        for r in d
    ]
    allsig = [r for r in s["differences"] if r.get("holm_p", r["perm_p"]) < 0.05]
    far = all(not r["paper_diff_in_95"] for r in d)
    text = (
        f"with {s['replicates']} replicates per case ({s['settings']}) the difference is "
        + "; ".join(parts)
        + f". The paper's +0.1117 is {'outside' if far else 'inside'} every interval of the mean "
        "difference; as a gap between two single runs it occurs with probability "
        + ", ".join(f"{r['p_single_runs']:.3f} ({r['estimator']}, N = {r['N']})" for r in d)
        + f". Over all "
        f"{len(s['differences'])} generator comparisons (3 threshold laws x 3 estimators x 2 N), "
        f"{len(allsig)} are significant after Holm correction. Both generators draw iid "
        "intervals from the same law [16], so no difference is expected."
    )
    return title, FAILS if far and not allsig else UNDECIDED, text


#: claim_six's rule. The table is reproduced by an estimator at a length N when all six of the
#: paper's values are typical single runs of their cases: two-sided replicate percentile p,
#: Bonferroni-corrected over the six cases, above SIX_ALPHA. Its pattern is a property of the
#: generators when the six case means spread over at least SIX_SPREAD of the paper's spread
#: (.4492-.5799); otherwise the table's differences are single-run scatter.
SIX_ALPHA = 0.05
SIX_SPREAD = 0.5


def six_rule(cases: list[dict]) -> dict:
    """claim_six's rule on the six cases of one (N, estimator): their Bonferroni p, whether
    the paper's values are reproduced, the spread of the case means and of the paper's, and
    whether the pattern is the generators' own."""
    two_sided = [2 * min(r["paper_percentile"], 100 - r["paper_percentile"]) / 100 for r in cases]
    p = min(1.0, len(cases) * min(two_sided))
    means = [r["mean"] for r in cases]
    paper = [r["paper"] for r in cases]
    spread, paper_spread = max(means) - min(means), max(paper) - min(paper)
    return {
        "p_bonferroni": p,
        "reproduced": p > SIX_ALPHA,
        "spread": spread,
        "paper_spread": paper_spread,
        "pattern": spread >= SIX_SPREAD * paper_spread,
    }


def _p_text(p: float) -> str:
    return f"{p:.2g}" if p > 0 else "0 (a value beyond every replicate)"


def claim_six(root: Path):
    s = _summary(root, "03_hurst_generators")
    title = (
        "six-case table: .5799 / .4682 / .4492 / .4985 / .5609 / .4684 (pooled/de-pooled x "
        "fixed/inverse-Gaussian/Pareto thresholds)"
    )
    if s is None:
        return title, UNDECIDED, "03_hurst_generators has not been run."
    parts, rules = [], []
    for n in s["lengths"]:
        for est in ("rs_plain", "rs_corrected", "dfa"):
            rows = [r for r in s["cases"] if r["N"] == n and r["estimator"] == est]
            rule = six_rule(rows)
            rules.append(rule)
            inside = sum(r["paper_in_95"] for r in rows)
            parts.append(
                f"N = {n}, {est}: paper's value inside the 2.5-97.5% replicate range in "
                f"{inside}/6 cases, Bonferroni p {_p_text(rule['p_bonferroni'])} "
                f"({'reproduced' if rule['reproduced'] else 'not reproduced'}); case means "
                f"spread {rule['spread']:.3f}"
            )
    reproduced = [r for r in rules if r["reproduced"]]
    if any(r["pattern"] for r in reproduced):
        verdict = HOLDS
    elif not reproduced or not any(r["pattern"] for r in rules):
        verdict = FAILS
    else:
        verdict = UNDECIDED
    sd = {(r["N"], r["estimator"]): r["sd"] for r in s["cases"] if r["generator"] == "pooled"}
    text = (
        f"rule: the table holds if, for some estimator and N, all six paper values are "
        f"typical single runs (two-sided replicate percentile, Bonferroni over the six cases, "
        f"p > {SIX_ALPHA}) and the six case means spread over at least {SIX_SPREAD:g} of the "
        f"paper's spread ({rules[0]['paper_spread']:.3f}); it does not hold if no estimator "
        "and N reproduces the values, or if no case means spread that far (then the table's "
        "differences are single-run scatter, not properties of the cases); otherwise it "
        "cannot be decided. "
        + "; ".join(parts)
        + ". The single-run SD (pooled, fixed T) is "
        + ", ".join(f"{v:.3f} ({e}, N = {n})" for (n, e), v in sorted(sd.items()))
        + "."
    )
    return title, verdict, text


def claim_feedback(root: Path):
    s = _summary(root, "04_feedback_sweeps")
    title = (
        "with feedback, Hurst rises toward 1 with PARASYM at SYM = 1, falls with SYM at "
        "PARASYM = 30, stays ~0.5 with the vagus cut, rises with PARASYM with the sympathetic "
        "nerve cut, ~0.5 with both cut; weaker trends with equal delays"
    )
    if s is None:
        return title, UNDECIDED, "04_feedback_sweeps has written no summary.json."
    table = root / "04_feedback_sweeps" / "claims.csv"
    if table.is_file():  # verdicts by 04's current rule, from the rows its table holds
        import pandas as pd

        claims = load(HERE / "04_feedback_sweeps.py").verdicts(pd.read_csv(table))
    else:
        claims = s.get("claims")
    if not claims:
        return title, UNDECIDED, "04_feedback_sweeps' summary.json states no verdicts; see below."
    verdicts = {c.get("verdict") for c in claims}
    overall = HOLDS if verdicts == {HOLDS} else FAILS if FAILS in verdicts else UNDECIDED
    text = " ".join(
        f"{c.get('claim', '')}: {c.get('verdict')} ({c.get('numbers', '')})." for c in claims
    )
    return title, overall, text


def claim_cohort(root: Path):
    s = _summary(root, "05_cohort")
    title = (
        "healthy vs heart failure: the tones (lam_sym, lam_vag, P_vag, lam_sym/lam_vag) and the "
        "fractal exponents separate the groups (the paper's premise: vagal tone and Hurst high "
        "in health, sympathetic dominance in disease)"
    )
    if s is None:
        return title, UNDECIDED, "05_cohort has not been run."
    rows = s.get("all_effects") or s.get("effects", [])
    if not rows:
        return title, UNDECIDED, "05_cohort produced no group comparison."
    parts = [
        f"{r['quantity']} ({r['window']}): AUC {r['auc']:.2f} [{r['auc_lo']:.2f}, "
        f"{r['auc_hi']:.2f}], Cliff's delta {r['cliff']:+.2f}"
        for r in rows
    ]
    done = s.get("records_done", {})
    wall = s.get("cpu_s_per_part_total", {})
    text = (
        f"{s.get('n_nsr', '?')} nsr2db vs {s.get('n_chf', '?')} chf2db records "
        f"({s.get('settings', '')}; records done per part: "
        + ", ".join(f"{k} {v} ({wall.get(k, 0) / 60:.0f} worker-min)" for k, v in done.items())
        + "): "
        + "; ".join(parts)
        + ". "
        + s.get("verdict_text", "")
    )
    conv = s.get("convergence") or {}
    if conv:
        text += (
            " Sampler convergence (all criteria met / worst R-hat > 1.1, of fits): "
            + ", ".join(
                f"{k} {v['converged']} / {v['rhat_over_1.1']} of {v['fits']}"
                for k, v in conv.items()
            )
            + "; tone medians of unconverged fits are indicative only."
        )
    bound = {k: v for k, v in (s.get("near_prior_bound") or {}).items() if v["healthy"] + v["CHF"]}
    if bound:
        text += (
            " Posterior medians above 0.9 x the prior's upper bound (the prior, not the data, "
            "sets them; healthy / CHF of records): "
            + ", ".join(
                f"{k} {v['healthy']} / {v['CHF']} of {v['records']}" for k, v in bound.items()
            )
            + "."
        )
    loo = s.get("loo") or {}
    if loo:
        text += (
            f" PSIS-LOO on the window (constant vs feedback): wins {loo.get('winner_counts')}, "
            f"clear wins (|elpd diff| > 2 SE) {loo.get('clear_winner_counts')}."
        )
    return title, s.get("verdict", UNDECIDED), text


def claim_feedback_fits(root: Path):
    s = _summary(root, "09_feedback_nsr001")
    title = (
        "baroreflex feedback with nerve delays (Case III) accounts for real beats better than "
        "constant rates (Case I), by PSIS-LOO, and describes them (time-rescaling KS)"
    )
    if s is None:
        return title, UNDECIDED, "09_feedback_nsr001 has not been run."
    grid, day = s["grid"], s["day"]
    rows = {r["model"]: r for r in grid["table"]}
    best, const = rows[grid["best"]], rows["constant"]
    gap = const["elpd_diff"]  # constant's elpd below the best (negative)
    d_elpd, d_se = day["elpd_feedback_minus_constant"], day["dse"]
    good = {g["model"]: g for g in day["goodness"]}
    ks = "; ".join(
        f"{m}: KS median {g['ks_median']:.3f} (band {g['band']:.4f}), lag-1 ACF of Phi^-1(u) "
        f"{g['acf1_median']:.2f}"
        for m, g in good.items()
    )
    better = best["model"] != "constant" and -gap > 2 * const["dse"] and d_elpd > 2 * d_se
    failing = [m for m, g in good.items() if g["fraction_inside"] <= 0.5]
    verdict = UNDECIDED if s.get("quick") else HOLDS if better and not failing else FAILS
    text = (
        f"nsr001 ({s['sampler']}). First 1000 intervals: the best of the delay grid is "
        f"{grid['best']} (stacking weight {grid['best_weight']:.2f}); constant rates are "
        f"{-gap:.1f} +- {const['dse']:.1f} elpd below it on {grid['intervals']} intervals. "
        f"Whole record ({day['intervals']} intervals): feedback (8, 2) minus constant = "
        f"{d_elpd:.0f} +- {d_se:.0f} elpd. Better by LOO: {'yes' if better else 'no'}. "
        f"Time rescaling (100 posterior draws): {ks}; a model that describes the beats keeps "
        "the KS distance inside the band for most draws. Outside it for most draws: "
        + (", ".join(failing) if failing else "none")
        + "."
    )
    c = _summary(root, "05_cohort") or {}
    if c.get("loo"):
        text += (
            f" Cohort windows (05_cohort): LOO winners {c['loo'].get('winner_counts')}, clear "
            f"wins {c['loo'].get('clear_winner_counts')}."
        )
    return title, verdict, text


def claim_calibration(root: Path):
    s = _summary(root, "06_calibration")
    title = "fit() is calibrated: SBC ranks uniform (constant and feedback models)"
    if s is None:
        return title, UNDECIDED, "06_calibration has not been run."
    models = {}
    for name, m in s["models"].items():
        models[name] = m | {
            "verdict": UNDECIDED if m.get("quick") else sbc_verdict(
                m["min_p_bonferroni"], m["unconverged_fits"], m["min_p_bonferroni_converged_only"]
            )
        }  # fmt: skip
    verdicts = {m["verdict"] for m in models.values()}
    overall = verdicts.pop() if len(verdicts) == 1 else FAILS if FAILS in verdicts else UNDECIDED
    text = (
        f"rule: {SBC_RULE}. "
        + "; ".join(sbc_convergence_text(k, v) for k, v in models.items()) + "."
    )  # fmt: skip
    return title, overall, text


COHORT_WINDOWS = 83  # the cohort windows of 05 and 10 (54 nsr2db, 29 chf2db)


def _adequacy_coverage(s: dict) -> tuple[bool, str]:
    """Whether analysis 10's summary ``s`` covers every cohort window (outside a quick run),
    and the sentence saying how many it covers."""
    complete = s["records"] == COHORT_WINDOWS and not s.get("quick")
    text = f"{s['records']} of {s['records_planned']} windows fitted"
    return complete, text + ("" if complete else f" (the rule needs all {COHORT_WINDOWS})")


def claim_adequacy(root: Path):
    """Rule (the adequacy issue's goal): the race with history describes the beats of the cohort
    windows when, for its best configuration fitted to all of them, the median KS distance and
    |lag-1 ACF of Phi^-1(u)| are both inside their 95% bands on >= 90% of the 83 windows with no
    tone at a prior edge, and the race PSIS-LOO chooses is ahead of IG-AR(9) on at least half
    of them; decided only when every window was fitted. Whether its tones are identified is
    :func:`claim_identified`'s."""
    s = _summary(root, "10_model_adequacy")
    title = (
        "a race model with history describes real beats (time rescaling: KS and lag-1 ACF "
        "inside their bands on >= 90% of the 83 cohort windows, no tone at a prior edge, and "
        "ahead of IG-AR(9) by PSIS-LOO on at least half)"
    )
    if s is None:
        return title, UNDECIDED, "10_model_adequacy has not been run."
    rows = {r["model"]: r for r in s["models"]}
    parts = []
    for m, r in rows.items():
        if r.get("both_inside") is None:  # e.g. pointprocess refused every window
            parts.append(f"{m}: no window computed")
            continue
        text = f"{m}: both inside on {r['both_inside']:.0%} of {r['windows']}"
        if r.get("refused"):
            text += f" ({r['refused']:.0f} refused)"
        if r.get("tone_at_prior_edge") is not None:
            text += f" (a tone at a prior edge on {r['tone_at_prior_edge']:.0%})"
        parts.append(text)
    # a configuration fitted to a subset of the windows cannot meet a rule over all 83
    hist = [r for m, r in rows.items()
            if m.startswith("history") and r["windows"] == COHORT_WINDOWS]  # fmt: skip
    best = max(hist, key=lambda r: r["both_inside"], default=None)
    complete, covered = _adequacy_coverage(s)
    ahead = s["history_ahead_of_igar"]
    if best is None or not complete:
        verdict = UNDECIDED
    else:
        ok = best["both_inside"] >= 0.9 and best["tone_at_prior_edge"] == 0
        verdict = HOLDS if ok and ahead["ahead"] >= ahead["n"] / 2 else FAILS
    text = (
        f"{covered}. " + "; ".join(parts) + f". LOO winners: {s['loo_winners']}. The race LOO "
        f"chooses is ahead of IG-AR(9) on {ahead['ahead']} of {ahead['n']} windows."
    )
    return title, verdict, text


#: The tones named after the race's channels, and the share of windows on which each must be
#: identified for the claim to hold (the share the adequacy goal asks of time rescaling).
CHANNEL_TONES, IDENTIFIED_SHARE = ("lam_sym", "lam_vag", "P_vag"), 0.9


def claim_identified(root: Path):
    """Rule: the race's channel tones are identified by the RR intervals of the cohort windows
    when each of lam_sym, lam_vag and P_vag is identified (posterior contraction >= 0.99, no
    prior edge: ``checks.identification``) by the default ``HistoryRates()`` on >= 90% of all
    83 windows; decided only when every window was fitted. The other quantities the study
    tabulates (mean wait, jitter) are shown beside them."""
    s = _summary(root, "10_model_adequacy")
    title = (
        "the RR intervals identify the race's channel tones (lam_sym, lam_vag, P_vag of the "
        f"default HistoryRates() identified on >= {IDENTIFIED_SHARE:.0%} of the 83 cohort windows)"
    )
    if s is None:
        return title, UNDECIDED, "10_model_adequacy has not been run."
    shares = {t["quantity"]: t["share_identified"] for t in s.get("tones", [])
              if t["model"] == "history8_gauss"}  # fmt: skip
    complete, covered = _adequacy_coverage(s)
    if not complete or not set(CHANNEL_TONES) <= set(shares):
        verdict = UNDECIDED
    else:
        ok = all(shares[q] >= IDENTIFIED_SHARE for q in CHANNEL_TONES)
        verdict = HOLDS if ok else FAILS
    listed = ", ".join(f"{q} {v:.0%}" for q, v in shares.items())
    text = f"{covered}. Identified on: {listed} of the windows."
    return title, verdict, text


CLAIMS = (
    claim_counts,
    claim_histogram,
    claim_pooled,
    claim_six,
    claim_feedback,
    claim_feedback_fits,
    claim_cohort,
    claim_calibration,
    claim_adequacy,
    claim_identified,
)


# ------------------------------------------------------------------------------ report
def _first_paragraph(path: Path) -> str:
    import ast

    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    return doc.split("\n\n")[0].replace("\n", " ")


def write_results(root: Path, results: Path, log: list[dict]) -> str:
    """Compose RESULTS.md from the outputs under ``root``; returns its text."""
    rel = Path(os.path.relpath(root, results.parent))
    current = provenance.code_state()
    stale = stale_outputs(root, current)
    lines = ["# Results: the paper's claims tested", ""]
    if stale:
        lines += [provenance.banner(stale, current), ""]
    lines += [
        f"Written by `analyses/run_all.py` on {datetime.now(UTC):%Y-%m-%d %H:%M} UTC from the "
        f"outputs in `{rel}/` ({provenance.describe(current)}). Regenerate with `make "
        "analyses` (reruns everything) or `python analyses/run_all.py --report-only` (only "
        "this file). Code that wrote each analysis' outputs: "
        + ", ".join(f"{k} {provenance.describe(v)}" for k, v in recorded_code(root).items())
        + ".",
        "",
    ]
    if log:
        lines += [
            "| script | status | wall time (s) | settings | finished |",
            "|---|---|---|---|---|",
        ]
        for r in log:
            err = f" ({r['error']})" if r["error"] else ""
            mode = ("quick" if r["quick"] else "full") + "".join(f" {a}" for a in r.get("args", ()))
            lines.append(
                f"| {r['script']} | {r['status']}{err} | {r['wall_s']} | {mode} | {r['finished']} |"
            )
        lines.append("")
    lines += ["## Claims of the paper", ""]
    for fn in CLAIMS:
        title, verdict, text = fn(root)
        lines.append(f"- **{title}** -- **{verdict}**: {text}")
    lines.append("")
    for path in scripts():
        folder = root / path.stem
        lines += [f"## {path.stem}", "", _first_paragraph(path), ""]
        files = [f for f in folder.iterdir() if f.is_file()] if folder.is_dir() else []
        if not files:
            lines += ["_No outputs yet._", ""]
            continue
        newest = datetime.fromtimestamp(max(f.stat().st_mtime for f in files), UTC)
        lines += [f"_Outputs last written {newest:%Y-%m-%d %H:%M} UTC._", ""]
        for table in sorted(folder.glob("*.md")):
            text = table.read_text().strip()
            rows = sum(line.startswith("|") for line in text.splitlines()) - 2
            link = (rel / path.stem / table.name).as_posix()
            if rows > MAX_INLINE_ROWS:  # long per-record tables: caption and a link
                caption = text.split("\n|", 1)[0].strip()
                text = f"{caption}\n\n{rows} rows: [{table.name}]({link})"
            lines += [f"### {table.stem}", "", text, ""]
            csv = table.with_suffix(".csv")
            if csv.is_file():
                lines += [f"CSV: [{csv.name}]({(rel / path.stem / csv.name).as_posix()})", ""]
        for png in sorted(folder.glob("*.png")):
            lines += [f"![{png.stem}]({(rel / path.stem / png.name).as_posix()})", ""]
    text = "\n".join(lines)
    results.write_text(text)
    return text


def read_log(path: Path) -> dict[str, dict]:
    """The run log (``run_log.json``) by script name; empty when there is none."""
    return {r["script"]: r for r in (json.loads(path.read_text()) if path.is_file() else [])}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="pass --quick to every script")
    p.add_argument("--report-only", action="store_true", help="only rewrite RESULTS.md")
    p.add_argument("--only", nargs="*", help="script numbers or stems to run (e.g. 01 03)")
    p.add_argument("--out-root", type=Path, default=OUTPUT, help="folder of <stem>/ outputs")
    p.add_argument("--results", type=Path, default=HERE / "RESULTS.md", help="file to write")
    p.add_argument(
        "--script-args",
        default="",
        help="further arguments for the scripts run, e.g. --only 10 --script-args=--summary-only "
        "(summarise a resumable analysis' cached results without computing more)",
    )
    args = p.parse_args(argv)
    root = args.out_root
    root.mkdir(parents=True, exist_ok=True)
    log_path = root / "run_log.json"
    log = read_log(log_path)
    if not args.report_only:
        for path in run_order(scripts()):
            if args.only and not any(path.stem.startswith(o) for o in args.only):
                continue
            print(f"== {path.name}", flush=True)
            entry = run(path, root / path.stem, args.quick, tuple(args.script_args.split()))
            print(f"   {entry['status']} in {entry['wall_s']} s", flush=True)
            # re-read before writing: another run_all (--only other scripts) may share the log
            log = read_log(log_path) | {path.name: entry}
            write_json(log_path, sorted(log.values(), key=lambda r: r["script"]))
    ordered = sorted(log.values(), key=lambda r: r["script"])
    write_results(root, args.results, ordered)
    print(f"wrote {args.results}")
    return 0 if all(r["status"] == "ok" for r in ordered) else 1


if __name__ == "__main__":
    sys.exit(main())
