"""Tracking calibration: do the 90% bands of :func:`cardiotone.track` cover known moving tones?

Series of N intervals are simulated from HistoryRates(order=2, thresholds="fixed") (a race whose
three channels all win a share of beats, history filter a = (0.3, 0.1)) with lam_vag moving in
time in one of three shapes, every other parameter fixed:

- ``sine``: lam_vag = 3 exp(0.6 sin(2 pi t / 30 min)) (1.6 to 5.5 /s);
- ``step``: 2 /s in the first half, 5 /s in the second;
- ``drift``: 2 exp(t / t_end) (2 to 5.4 /s), a slow drift.

Beat times are rounded to 1/128 s as sample-index annotations are. Each series is tracked with
the simulating configuration (:func:`tracking_model`: ``cardiotone track --model
history-fixed``, tracked lam_sym and lam_vag; the package default follows lam_int, the
jitter and T_int of the jittered race instead) and the package's default settings (phi and
sigma by empirical Bayes on a subsample), and per run the share of intervals whose true lam_vag,
lam_sym (constant) and P_vag lie inside their 90% bands is recorded, with the segment-KS share
of the one-step PIT.
Runs are appended to ``runs.csv`` as they finish, so an interrupted run resumes (not with
--quick). Writes ``runs.csv``, ``coverage.csv/.md``, ``coverage.png``, ``example.png`` and
``summary.json``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import (
    bootstrap_ci,
    code_stamp,
    figure,
    parse,
    reusable_row,
    save_figure,
    stamp_columns,
    write_json,
    write_table,
)

STEM = "11_tracking_calibration"
SEED = 20261216
SHAPES = ("sine", "step", "drift")
SEEDS = 4
N = 4000
RESOLUTION = 1 / 128
CENTER = 0.9
TRUTH = {"lam_sym": 1.0, "lam_int": 0.8, "lam_vag": 3.0, "T_sym": 0.35, "T_int": 0.55,
         "T_vag": 0.75, "a_1": 0.3, "a_2": 0.1}  # fmt: skip
#: tracking settings of the study (the defaults but for the grid, kept at the default 40)
TRACK = {"grid": 40, "fit_beats": 4000}


def truth_path(n: int, shape: str, rr_mean: float = 0.8) -> np.ndarray:
    """theta (n, ndim) of HistoryRates(2): lam_vag moving with ``shape`` over time t, taken
    at a nominal mean RR (the simulated mean RR is close to it)."""
    from cardiotone.models import HistoryRates

    t = np.arange(n) * rr_mean
    if shape == "sine":
        lv = 3.0 * np.exp(0.6 * np.sin(2 * np.pi * t / 1800.0))
    elif shape == "step":
        lv = np.where(t < t[-1] / 2, 2.0, 5.0)
    elif shape == "drift":
        lv = 2.0 * np.exp(t / t[-1])
    else:
        raise ValueError(shape)
    names = HistoryRates(2, thresholds="fixed", center=CENTER).param_names
    theta = np.tile([TRUTH[k] for k in names], (n, 1))
    theta[:, names.index("lam_vag")] = lv
    return theta


def tracking_model():
    """The model the series are tracked with: the simulating configuration, its center taken
    from the data (``cardiotone track --model history-fixed``)."""
    from cardiotone.workflow import make_track_model

    return make_track_model("history-fixed")


def one_run(shape: str, rep: int, n: int, settings: dict) -> dict:
    """Simulate, track, and score the bands of one replicate."""
    import cardiotone
    from cardiotone.models import HistoryRates
    from cardiotone.tracking import simulate_path

    theta = truth_path(n, shape)
    model = HistoryRates(2, thresholds="fixed", center=CENTER)
    data = simulate_path(model, theta, rng=np.random.default_rng([SEED, rep, SHAPES.index(shape)]),
                         resolution=RESOLUTION)  # fmt: skip
    t0 = time.perf_counter()
    tr = cardiotone.track(data, tracking_model(), rng=SEED + rep, progress=False, **settings)
    wall = time.perf_counter() - t0
    lam = theta[:, :3]
    truth = {"lam_vag": lam[:, 2], "lam_sym": lam[:, 0], "P_vag": lam[:, 2] / lam.sum(axis=1)}
    row = {"shape": shape, "replicate": rep, "n": n, "wall_s": wall}
    for name, x in truth.items():
        q = tr.quantiles[tr.parameters.index(name)]
        ok = np.isfinite(q[:, 1])
        row[f"cover_{name}"] = float(np.mean((q[ok, 0] <= x[ok]) & (x[ok] <= q[ok, 2])))
        row[f"width_{name}"] = float(np.median(np.log(q[ok, 2] / q[ok, 0])))
    ks = tr.segment_ks(1000)
    row["segments_inside"] = float(ks.inside.mean()) if len(ks) else np.nan
    row["sigma_vag"] = tr.sigma["lam_vag"]
    row["sigma_sym"] = tr.sigma["lam_sym"]
    return row


def runs_part(args, n_seeds: int, n: int, settings: dict) -> pd.DataFrame:
    path = args.out / "runs.csv"
    done = pd.read_csv(path) if path.is_file() and not args.quick else pd.DataFrame()
    # a run made by code whose change could alter it is redone
    rows = [r for r in done.to_dict(orient="records") if reusable_row(r, __file__)]
    have = {(r["shape"], int(r["replicate"])) for r in rows}
    for rep in range(n_seeds):
        for shape in SHAPES:
            if (shape, rep) in have:
                continue
            row = {**one_run(shape, rep, n, settings), **stamp_columns()}
            rows.append(row)
            pd.DataFrame(rows).to_csv(path, index=False)
            print(f"{shape} {rep}: coverage lam_vag {row['cover_lam_vag']:.3f}, "
                  f"{row['wall_s']:.1f} s", file=sys.stderr, flush=True)  # fmt: skip
    return pd.DataFrame(rows)


def coverage_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Mean coverage of the 90% bands per shape and parameter, with a bootstrap 95% CI over
    replicates (the intervals of one run are autocorrelated; replicates are independent)."""
    out = []
    for shape, g in runs.groupby("shape", sort=False):
        for name in ("lam_vag", "lam_sym", "P_vag"):
            x = g[f"cover_{name}"].to_numpy()
            _, lo, hi = bootstrap_ci(np.mean, x, rng=SEED) if x.size > 1 else (0, np.nan, np.nan)
            out.append({
                "shape": shape, "parameter": name, "runs": int(x.size),
                "coverage": float(x.mean()), "ci_lo": lo, "ci_hi": hi,
                "min_run": float(x.min()), "median_log_width": float(g[f"width_{name}"].median()),
                "segments_inside": float(g["segments_inside"].mean()),
            })  # fmt: skip
    return pd.DataFrame(out)


def plot(table: pd.DataFrame, out: Path) -> None:
    fig, axes = figure(size=(7.0, 3.6))
    ax = axes[0, 0]
    names = ["lam_vag", "lam_sym", "P_vag"]
    x = np.arange(len(names))
    for j, (shape, g) in enumerate(table.groupby("shape", sort=False)):
        g = g.set_index("parameter").loc[names]
        ax.errorbar(x + (j - 1) * 0.2, g["coverage"], fmt="o", label=shape,
                    yerr=[g["coverage"] - g["ci_lo"], g["ci_hi"] - g["coverage"]])  # fmt: skip
    ax.axhspan(0.85, 0.95, color="0.9", label="goal 85-95%")
    ax.axhline(0.9, color="k", lw=0.8, ls="--")
    ax.set_xticks(x, names)
    ax.set_ylabel("share of intervals inside the 90% band")
    ax.set_ylim(0.4, 1.02)
    ax.legend(fontsize=8)
    ax.set_title("track(): simulated moving lam_vag, bootstrap 95% CIs over replicates",
                 fontsize=9)  # fmt: skip
    save_figure(fig, out, "coverage")


def plot_example(n: int, settings: dict, out: Path) -> None:
    """The first sine replicate's lam_vag band against the truth."""
    import cardiotone
    from cardiotone.models import HistoryRates
    from cardiotone.tracking import simulate_path

    theta = truth_path(n, "sine")
    rng = np.random.default_rng([SEED, 0, 0])
    data = simulate_path(
        HistoryRates(2, thresholds="fixed", center=CENTER), theta, rng=rng, resolution=RESOLUTION
    )
    tr = cardiotone.track(data, tracking_model(), rng=SEED, progress=False, **settings)
    q = tr.quantiles[tr.parameters.index("lam_vag")]
    fig, axes = figure(size=(7.0, 3.0))
    ax = axes[0, 0]
    t = tr.time_s / 60
    ax.fill_between(t, q[:, 0], q[:, 2], color="C0", alpha=0.3, label="90% band")
    ax.plot(t, q[:, 1], color="C0", lw=0.8, label="median")
    ax.plot(t, theta[:, 2], color="k", lw=1.0, ls="--", label="truth")
    ax.set_xlabel("time (min)")
    ax.set_ylabel("lam_vag (1/s)")
    ax.legend(fontsize=8)
    save_figure(fig, out, "example")


def main(argv=None):
    args = parse(STEM, __doc__.splitlines()[0], argv)
    code_stamp()  # the code this run is, read before any run
    n_seeds, n = (1, 1500) if args.quick else (SEEDS, N)
    settings = {"grid": 12, "fit_beats": 800} if args.quick else TRACK
    runs = runs_part(args, n_seeds, n, settings)
    table = coverage_table(runs)
    caption = "Coverage of track()'s 90% bands of the truth (share of intervals), per shape"
    write_table(table, args.out, "coverage", caption)
    plot(table, args.out)
    plot_example(n, settings, args.out)
    vag = table[table.parameter == "lam_vag"]
    write_json(args.out / "summary.json", {
        "quick": bool(args.quick), "seeds": n_seeds, "intervals": n, "shapes": list(SHAPES),
        "truth": TRUTH, "settings": settings, "resolution": RESOLUTION,
        "coverage_lam_vag": dict(zip(vag["shape"], vag["coverage"], strict=True)),
        "all_in_goal": bool(((table.coverage >= 0.85) & (table.coverage <= 0.95)).all()),
        "mean_wall_s": float(runs["wall_s"].mean()),
    })  # fmt: skip


if __name__ == "__main__":
    main()
