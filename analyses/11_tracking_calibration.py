"""Tracking calibration: do the 90% bands of :func:`cardiotone.track` cover known moving tones?

Series of N intervals are simulated from HistoryRates(order=2, thresholds="fixed") (a race whose
three channels all win a share of beats, history filter a = (0.3, 0.1)) with lam_vag moving in
time in one of three shapes, every other parameter fixed:

- ``sine``: lam_vag = 3 exp(0.6 sin(2 pi t / 30 min)) (1.6 to 5.5 /s);
- ``step``: 2 /s in the first half, 5 /s in the second;
- ``drift``: 2 exp(t / t_end) (2 to 5.4 /s), a slow drift.

and, for the package's default tracking (lam_int, jitter and T_int of the jittered race), one
more shape from HistoryRates(order=2, thresholds="gaussian") with nsr001-like values
(:data:`DAY_TRUTH`) and all three moving at once:

- ``day``: T_int = 0.745 s + 12 ms sin(2 pi t / 30 min), the jitter stepping from 12 to 22 ms
  half-way, lam_int drifting from 40 to 89 /s (P_vag moves with lam_int).

Beat times are rounded to 1/128 s as sample-index annotations are. Each series is tracked with
the simulating configuration (:func:`tracking_model`: ``cardiotone track --model
history-fixed``, tracked lam_sym and lam_vag; for ``day`` the jittered race of order 2 with
its default tracked lam_int, jitter and T_int) and the package's default settings (phi and
sigma by empirical Bayes on a subsample), and per run the share of intervals whose true
parameters (:data:`SCORED`: lam_vag, lam_sym (constant) and P_vag; for ``day`` lam_int, the
jitter, T_int and P_vag) lie inside their 90% bands is recorded, with the segment-KS share of
the one-step PIT and the tracked names (a parameter neither tracked nor derived, when the
static search makes another channel the dominant one, is scored NaN).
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
SHAPES = ("sine", "step", "drift", "day")
SEEDS = 4
N = 4000
RESOLUTION = 1 / 128
CENTER = 0.9
TRUTH = {"lam_sym": 1.0, "lam_int": 0.8, "lam_vag": 3.0, "T_sym": 0.35, "T_int": 0.55,
         "T_vag": 0.75, "a_1": 0.3, "a_2": 0.1}  # fmt: skip
#: the "day" shape: the jittered race (nsr001-like values) with the three parameters the
#: package's default tracks moving at once, tracked by default_tracked (lam_int, jitter, T_int)
DAY_TRUTH = {"lam_sym": 1.3, "lam_int": 60.0, "lam_vag": 0.7, "T_sym": 0.68, "T_int": 0.745,
             "T_vag": 0.86, "a_1": 0.5, "a_2": 0.2, "jitter": 0.016}  # fmt: skip
DAY_CENTER = 0.76
#: tracking settings of the study (the defaults; None: the default grid for the tracked count)
TRACK = {"grid": None, "fit_beats": 4000}
#: the parameters whose coverage is scored, per shape
SCORED = {"sine": ("lam_vag", "lam_sym", "P_vag"), "day": ("lam_int", "jitter", "T_int", "P_vag")}


def scored(shape: str) -> tuple[str, ...]:
    return SCORED.get(shape, SCORED["sine"])


def simulating_model(shape: str):
    """HistoryRates(2) with fixed thresholds (lam_vag shapes) or jittered ones ("day")."""
    from cardiotone.models import HistoryRates

    if shape == "day":
        return HistoryRates(2, thresholds="gaussian", center=DAY_CENTER)
    return HistoryRates(2, thresholds="fixed", center=CENTER)


def day_path(n: int, rr_mean: float = 0.76) -> np.ndarray:
    """theta (n, ndim) of the "day" shape: T_int = 0.745 s + 12 ms sin(2 pi t / 30 min), the
    jitter 12 ms in the first half and 22 ms in the second, lam_int drifting from 40 to 89 /s."""
    t = np.arange(n) * rr_mean
    names = simulating_model("day").param_names
    theta = np.tile([DAY_TRUTH[k] for k in names], (n, 1))
    theta[:, names.index("T_int")] = 0.745 + 0.012 * np.sin(2 * np.pi * t / 1800.0)
    theta[:, names.index("jitter")] = np.where(t < t[-1] / 2, 0.012, 0.022)
    theta[:, names.index("lam_int")] = 40.0 * np.exp(0.8 * t / t[-1])
    return theta


def truth_path(n: int, shape: str, rr_mean: float = 0.8) -> np.ndarray:
    """theta (n, ndim) of HistoryRates(2): lam_vag moving with ``shape`` over time t, taken
    at a nominal mean RR (the simulated mean RR is close to it); "day": :func:`day_path`."""
    from cardiotone.models import HistoryRates

    t = np.arange(n) * rr_mean
    if shape == "day":
        return day_path(n)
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


def tracking_model(shape: str = "sine"):
    """The model the series are tracked with: the simulating configuration, its center taken
    from the data (``cardiotone track --model history-fixed``; "day": the jittered race of
    order 2, whose default tracked parameters are those of the package's default)."""
    from cardiotone.models import HistoryRates
    from cardiotone.workflow import make_track_model

    if shape == "day":
        return HistoryRates(2, thresholds="gaussian")
    return make_track_model("history-fixed")


def one_run(shape: str, rep: int, n: int, settings: dict) -> dict:
    """Simulate, track, and score the bands of one replicate."""
    import cardiotone
    from cardiotone.tracking import simulate_path

    theta = truth_path(n, shape)
    model = simulating_model(shape)
    data = simulate_path(model, theta, rng=np.random.default_rng([SEED, rep, SHAPES.index(shape)]),
                         resolution=RESOLUTION)  # fmt: skip
    t0 = time.perf_counter()
    tr = cardiotone.track(data, tracking_model(shape), rng=SEED + rep, progress=False, **settings)
    wall = time.perf_counter() - t0
    lam = theta[:, :3]
    names = list(model.param_names)
    truth = {n: theta[:, names.index(n)] for n in scored(shape) if n in names}
    truth["P_vag"] = lam[:, 2] / lam.sum(axis=1)
    row = {"shape": shape, "replicate": rep, "n": n, "wall_s": wall}
    row["tracked"] = ",".join(tr.meta["tracked"])
    for name, x in truth.items():
        if name not in tr.parameters:  # the static search chose another dominant channel
            row[f"cover_{name}"] = row[f"width_{name}"] = np.nan
            continue
        q = tr.quantiles[tr.parameters.index(name)]
        ok = np.isfinite(q[:, 1])
        row[f"cover_{name}"] = float(np.mean((q[ok, 0] <= x[ok]) & (x[ok] <= q[ok, 2])))
        row[f"width_{name}"] = float(np.median(np.log(q[ok, 2] / q[ok, 0])))
    ks = tr.segment_ks(1000)
    row["segments_inside"] = float(ks.inside.mean()) if len(ks) else np.nan
    row.update({f"sigma_{k}": v for k, v in tr.sigma.items()})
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
            first = scored(shape)[0]
            print(f"{shape} {rep}: coverage {first} {row[f'cover_{first}']:.3f}, "
                  f"{row['wall_s']:.1f} s", file=sys.stderr, flush=True)  # fmt: skip
    return pd.DataFrame(rows)


def coverage_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Mean coverage of the 90% bands per shape and parameter, with a bootstrap 95% CI over
    replicates (the intervals of one run are autocorrelated; replicates are independent)."""
    out = []
    for shape, g in runs.groupby("shape", sort=False):
        for name in scored(shape):
            x = g[f"cover_{name}"].to_numpy(dtype=float)
            x = x[np.isfinite(x)]  # runs that tracked or derived the parameter
            _, lo, hi = bootstrap_ci(np.mean, x, rng=SEED) if x.size > 1 else (0, np.nan, np.nan)
            out.append({
                "shape": shape, "parameter": name, "runs": int(x.size),
                "coverage": float(x.mean()) if x.size else np.nan, "ci_lo": lo, "ci_hi": hi,
                "min_run": float(x.min()) if x.size else np.nan,
                "median_log_width": float(g[f"width_{name}"].median()),
                "segments_inside": float(g["segments_inside"].mean()),
            })  # fmt: skip
    return pd.DataFrame(out)


def plot(table: pd.DataFrame, out: Path) -> None:
    fig, axes = figure(1, 2, size=(11.0, 3.6))
    panels = (
        (axes[0, 0], [s for s in SHAPES if s != "day"], "moving lam_vag (history-fixed)"),
        (axes[0, 1], ["day"], "lam_int, jitter and T_int moving (jittered race, default tracking)"),
    )
    for ax, shapes, title in panels:
        names = list(scored(shapes[0]))
        x = np.arange(len(names))
        for j, shape in enumerate(shapes):
            g = table[table["shape"] == shape].set_index("parameter").reindex(names)
            err = [g["coverage"] - g["ci_lo"], g["ci_hi"] - g["coverage"]]
            dx = (j - (len(shapes) - 1) / 2) * 0.2
            ax.errorbar(x + dx, g["coverage"], yerr=err, fmt="o", label=shape)
        ax.axhspan(0.85, 0.95, color="0.9", label="goal 85-95%")
        ax.axhline(0.9, color="k", lw=0.8, ls="--")
        ax.set_xticks(x, names)
        ax.set_ylabel("share of intervals inside the 90% band")
        ax.set_ylim(0.4, 1.02)
        ax.legend(fontsize=8)
        ax.set_title(f"track(): {title}", fontsize=9)
    fig.suptitle("Coverage of the truth by the 90% bands; bootstrap 95% CIs over replicates",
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
    settings = {"grid": 8, "fit_beats": 800} if args.quick else TRACK
    runs = runs_part(args, n_seeds, n, settings)
    table = coverage_table(runs)
    caption = "Coverage of track()'s 90% bands of the truth (share of intervals), per shape"
    write_table(table, args.out, "coverage", caption)
    plot(table, args.out)
    plot_example(n, settings, args.out)
    vag = table[table.parameter == "lam_vag"]
    day = table[table["shape"] == "day"]
    write_json(args.out / "summary.json", {
        "quick": bool(args.quick), "seeds": n_seeds, "intervals": n, "shapes": list(SHAPES),
        "truth": TRUTH, "settings": settings, "resolution": RESOLUTION,
        "coverage_lam_vag": dict(zip(vag["shape"], vag["coverage"], strict=True)),
        "coverage_day": dict(zip(day["parameter"], day["coverage"], strict=True)),
        "day_truth": DAY_TRUTH,
        "all_in_goal": bool(((table.coverage >= 0.85) & (table.coverage <= 0.95)).all()),
        "mean_wall_s": float(runs["wall_s"].mean()),
    })  # fmt: skip


if __name__ == "__main__":
    main()
