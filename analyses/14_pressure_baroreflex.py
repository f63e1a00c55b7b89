"""Pressure-driven baroreflex on challenge2014/1003: beats detected from the ECG (with the ART
pulses voting), per-beat systolic pressure, then FeedbackRates driven by the pressure
(Ottesen's sigmoids in mmHg) against the RR-driven form with the same delays, ConstantRates
and the race with history (HistoryRates of order 2, fixed and jittered thresholds), by
PSIS-LOO on the intervals every model models and by time rescaling (median KS distance of the
PIT and lag-1 ACF of Phi^-1(u) over 50 posterior draws, each against its 95% band).

Full run: five fits of ~940 intervals with ``_common.FIT_SETTINGS["cohort"]``, the jittered
race ~10 min of them, ~30 min in all on a loaded 2-core machine.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import DPI, describe_fit, parse, rescaling, run_fit, write_json, write_table

STEM = "14_pressure_baroreflex"
RECORD = "challenge2014/1003"
DELAYS = {"tau_sym": 2, "tau_vag": 1}


def main(argv=None) -> int:
    from cardiotone import compare, detect_beats, plotting
    from cardiotone._report_pressure import pressure_section
    from cardiotone.fitresult import LooWarning
    from cardiotone.models import ConstantRates, FeedbackRates, HistoryRates

    args = parse(STEM, __doc__.splitlines()[0], argv)
    det = detect_beats(RECORD)
    data = det.rr()
    if args.quick:
        data = data.window(0, beats=80)
    models = {
        "constant": ConstantRates(),
        "feedback (RR)": FeedbackRates(fixed=DELAYS),
        "feedback (pressure)": FeedbackRates(drive="pressure", fixed=DELAYS),
        "history2": HistoryRates(order=2, thresholds="fixed"),
        "history2_gauss": HistoryRates(order=2, thresholds="gaussian"),
    }
    fits, rows = {}, []
    for i, (name, model) in enumerate(models.items()):
        print(f"{STEM}: fitting {name}", file=sys.stderr, flush=True)
        f = run_fit(model, data, seed=1000 + i, quick=args.quick)
        fits[name] = f
        med = dict(zip(model.param_names, np.median(f.draws(), axis=0).tolist(), strict=True))
        rows.append(
            {
                "model": name,
                "converged": bool(f.convergence.converged),
                "failed": "; ".join(f.convergence.failed) or "-",
                **rescaling(f, draws=10 if args.quick else 50, seed=i),
                **{f"{k} median": v for k, v in med.items()},
            }
        )
    with warnings.catch_warnings():  # the Pareto-k counts are in the table
        warnings.simplefilter("ignore", LooWarning)
        loo = compare(fits).reset_index(names="model")
    table = pd.DataFrame(rows)
    write_table(
        table,
        args.out,
        "fits",
        f"Fits of {RECORD} ({len(data)} detected NN intervals; feedback delays {DELAYS} "
        f"beats; {describe_fit(args.quick)}): convergence (and the criteria a fit failed), "
        "time rescaling over the modelled intervals (median over posterior draws of the KS "
        "distance of the randomised PIT and of the lag-1 ACF of Phi^-1(u), each with its 95% "
        "band and whether it lies inside) and posterior medians.",
    )
    write_table(
        loo[["model", "elpd", "elpd_diff", "dse", "weight", "n_intervals", "k_bad", "k_very_bad"]],
        args.out,
        "loo",
        "PSIS-LOO comparison on the intervals every model models (the history and feedback "
        "models condition on their first intervals and on those after a gap the cleaning "
        "left); dse: standard error of the difference to the best; k_bad, k_very_bad: "
        "intervals with Pareto k in (0.7, 1] and > 1.",
    )
    # the pressure and the fitted sigmoids, as the fit's report shows them
    fp = fits["feedback (pressure)"]
    sigmoids, drawn = pressure_section(fp, fp.draws()[:: max(1, len(fp.draws()) // 400)])
    write_table(
        pd.DataFrame(sigmoids["rows"]),
        args.out,
        "sigmoids",
        f"The pressure-driven fit's sigmoids and rates at quantiles of the sensed pressure: "
        f"{sigmoids['note']}",
    )
    png = plotting.png_bytes(plotting.pressure_plot(**drawn), dpi=DPI)
    (args.out / "pressure_sigmoids.png").write_bytes(png)
    elpd = dict(zip(loo["model"], loo["elpd"], strict=True))
    added = {m: elpd["feedback (pressure)"] - v for m, v in elpd.items() if "pressure" not in m}
    best = loo.iloc[0]["model"]
    write_json(args.out / "summary.json", {
        "quick": args.quick,
        "record": RECORD,
        "n": len(data),
        "best_by_loo": best,
        "elpd_pressure_minus": added,
        "settings": describe_fit(args.quick),
        "loo": loo[["model", "elpd", "elpd_diff", "dse"]].to_dict(orient="records"),
        "fits": rows,
    })  # fmt: skip
    print(table.to_string(index=False))
    print(loo.to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
