"""Night and day: do the tracked functions of the race behave as vagal physiology does?

Vagal tone dominates in sleep. Per record of nsr2db, nsrdb (healthy) and chf2db (heart
failure), the whole cleaned record is tracked with :func:`cardiotone.track` (package defaults:
``HistoryRates()``, order 8 with jittered thresholds; the rate and threshold of the channel
carrying most beats at the static estimate and the jitter tracked on a 12 x 12 x 12 grid, phi
and sigma by empirical Bayes; the other parameters static) and the night band is taken as the
tracking report takes it (:func:`cardiotone.track_report.tracking_night_band`: 00:00-06:00 by
the header's clock where it gives a start time (nsrdb), else the 4-h window of lowest mean HR).
Per record and per quantity (the tracked ``rate``, ``jitter`` and ``threshold``, named by role
since the dominant channel differs between records and is recorded per record as ``channel``;
P_vag, which moves only through the tracked rate; and the mean RR as the sanity check), the
night value is the median over the night band's intervals of the posterior median, the day
value the same over the rest of the record. Reported per database: the share of records with
night > day, an exact two-sided sign test, the median log ratio night / day, and per record
whether each tracked parameter was identified (its band off the grid edge for >= 95% of the
record) and the segment-KS share of the one-step PIT.

Vagal dominance in sleep predicts a longer RR, a larger beat-to-beat variability (here the
jitter: the threshold noise left after the history filter) and, were lam_vag identified, a
larger P_vag at night. A cached track made with another model is redone.

Tracks are cached per record in ``tracks/`` (the run resumes after a kill: finished records
are read back, the record in flight resumes from its checkpoint; each track is stored beside
the code state that made it, and one made by code whose change could alter it is redone;
a ``--quick`` run's tracks and rows are never reused by a full run, nor replace its tracks).
``--jobs N`` tracks N records at once, one process and one thread each: track()'s static
search and the filter's recursions are serial, so records side by side use the cores better
than one record split over threads.
Writes ``records.csv``, ``night_day.csv/.md``, ``night_day.png`` and ``summary.json``; a run
that did not reach every record says how many it covers.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import (
    code_stamp,
    figure,
    parse,
    read_json,
    reusable,
    reusable_row,
    save_figure,
    stamp_columns,
    write_json,
    write_table,
)

STEM = "12_night_day"
SEED = 20261216
DATABASES = ("nsrdb", "chf2db", "nsr2db")
ROLES = ("rate", "jitter", "threshold")  # tracking.default_tracked: (lam_X, jitter, T_X)
QUANTITIES = (*ROLES, "P_vag", "RR")


def _extra(p):
    hint = "stop after this many records in total (interleaved over databases)"
    p.add_argument("--max-records", type=int, default=None, help=hint)
    p.add_argument("--budget-s", type=float, default=None,
                   help="start no new record after this many seconds")  # fmt: skip
    p.add_argument("--jobs", type=int, default=1,
                   help="records tracked at once, one process and one thread each")  # fmt: skip


def record_order() -> list[tuple[str, str]]:
    """Records of the three databases interleaved (so a partial run covers all three)."""
    import cardiotone

    lists = [[(db, r) for r in cardiotone.list_records(db)] for db in DATABASES]
    out = []
    for i in range(max(len(x) for x in lists)):
        out += [x[i] for x in lists if i < len(x)]
    return out


def one_record(db: str, rec: str, out: Path, quick: bool) -> dict:
    """Track one record (or read its cached track) and compare night with day."""
    import cardiotone
    from cardiotone.track_report import EDGE_THRESHOLD, tracking_night_band
    from cardiotone.tracking import default_model

    # a quick run's tracks have names of their own: it never replaces, nor is taken for, a full one
    path = out / "tracks" / f"{'quick_' if quick else ''}{db}_{rec}.nc"
    path.parent.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    model = default_model()
    ckpt, stamp = path.with_suffix(".ckpt.npz"), path.with_suffix(".code.json")
    if quick or not (stamp.is_file() and reusable(read_json(stamp), __file__)):
        path.unlink(missing_ok=True)  # made by code whose change could alter it: redone
        ckpt.unlink(missing_ok=True)
    tr = cardiotone.load_track(path) if path.is_file() else None
    if tr is not None and (
        tr.meta["model"]["name"] != model.config()["name"] or len(tr.meta["tracked"]) != len(ROLES)
    ):
        tr = None  # a track of an earlier default
    if tr is None:
        data = cardiotone.load_record(rec, db=db, download=False)
        settings = {"grid": 10, "fit_beats": 800} if quick else {}
        if quick:
            data = data.window(0, beats=30000)  # ~7 h: a 4-h night band and a day
        write_json(stamp, code_stamp())  # the code of the track and of its checkpoint
        tr = cardiotone.track(data, rng=SEED, progress=False, checkpoint=ckpt, **settings)
        tr.save(path)
        ckpt.unlink(missing_ok=True)
    night = tracking_night_band(tr)
    in_night = (tr.time_s > night["start_s"]) & (tr.time_s <= night["stop_s"])
    ok = np.isfinite(tr.quantiles[0, :, 1])
    names = dict(zip(ROLES, tr.meta["tracked"], strict=True))  # role -> e.g. lam_vag
    row = {"db": db, "record": rec, "channel": names["rate"].removeprefix("lam_"),
           "rule": night["rule"], "night_h":
           (night["stop_s"] - night["start_s"]) / 3600, "seconds": tr.meta.get("seconds"),
           "wall_s": time.perf_counter() - t0, "quick": quick, **stamp_columns()}  # fmt: skip
    for q in QUANTITIES:
        x = tr.rr if q == "RR" else tr.quantiles[tr.parameters.index(names.get(q, q)), :, 1]
        row[f"{q}_night"] = float(np.median(x[ok & in_night]))
        row[f"{q}_day"] = float(np.median(x[ok & ~in_night]))
    edge = tr.meta["edge_mass"]
    for role, name in names.items():
        row[f"{role}_identified"] = bool(edge[name]["low"] + edge[name]["high"] <= EDGE_THRESHOLD)
        row[f"sigma_{role}"] = tr.sigma[name]
    ks = tr.segment_ks(1000)
    row["segments_inside"] = float(ks.inside.mean()) if len(ks) else np.nan
    return row


def reusable_rows(path: Path) -> list[dict]:
    """The rows of an earlier full run's ``records.csv`` that this run may keep: not a quick
    run's, not of an earlier default's tracks, and made by code whose change could not alter
    them."""
    if not path.is_file():
        return []
    # record names as text: nsrdb's are digits, which pandas would read back as integers
    done = pd.read_csv(path, dtype={"record": str})
    if not {f"{q}_night" for q in QUANTITIES} <= set(done.columns):
        return []  # rows of an earlier default's tracks
    if "quick" in done:
        done = done[~done["quick"].astype("boolean").fillna(False).to_numpy(bool)]
    return [r for r in done.to_dict(orient="records") if reusable_row(r, __file__)]


def record_job(job) -> dict | None:
    """One record in a worker process (``--jobs``): single-threaded, as the cohort executors
    run it (:func:`cardiotone._gridterms.threads`); None when the budget's deadline passed
    before it started."""
    db, rec, out, quick, deadline, single = job
    if deadline is not None and time.time() > deadline:
        return None
    if single:
        os.environ["NUMBA_NUM_THREADS"] = "1"
    return one_record(db, rec, Path(out), quick)


def night_day_table(records: pd.DataFrame) -> pd.DataFrame:
    from scipy.stats import binomtest

    out = []
    for db, g in records.groupby("db", sort=False):
        for q in QUANTITIES:
            both = np.isfinite(g[f"{q}_night"]) & np.isfinite(g[f"{q}_day"])
            up = g.loc[both, f"{q}_night"] > g.loc[both, f"{q}_day"]
            k, n = int(up.sum()), int(both.sum())
            out.append({
                "db": db, "quantity": q, "records": n, "night_higher": k,
                "share": k / n if n else np.nan,
                "sign_test_p": binomtest(k, n).pvalue if n else np.nan,
                "median_log_ratio": float(np.median(np.log(g.loc[both, f"{q}_night"]
                                                           / g.loc[both, f"{q}_day"]))),
                "identified_records": int(g[f"{q}_identified"].sum()) if q in ROLES
                else np.nan,
                "segments_inside_mean": float(g["segments_inside"].mean()),
            })  # fmt: skip
    return pd.DataFrame(out)


def plot(records: pd.DataFrame, out: Path) -> None:
    fig, axes = figure(1, 4, size=(12.0, 3.4))
    for ax, q in zip(axes[0], ("jitter", "rate", "threshold", "P_vag"), strict=True):
        for j, (_, g) in enumerate(records.groupby("db", sort=False)):
            r = np.log(g[f"{q}_night"] / g[f"{q}_day"])
            ax.plot(np.full(r.size, j) + np.linspace(-0.15, 0.15, r.size), r, "o", ms=3)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xticks(range(records.db.nunique()), list(records.groupby("db", sort=False).groups))
        ax.set_ylabel(f"log({q} night / day)")
    fig.suptitle("track() posterior medians, night band vs rest of the record (rate, threshold:"
                 " the tracked channel's)", fontsize=9)  # fmt: skip
    save_figure(fig, out, "night_day")


def main(argv=None):
    args = parse(STEM, __doc__.splitlines()[0], argv, extra=_extra)
    code_stamp()  # the code this run is, read before any track
    order = record_order()
    limit = 1 if args.quick else args.max_records
    if limit is not None:
        order = order[:limit]
    path = args.out / "records.csv"
    rows = [] if args.quick else reusable_rows(path)
    have = {(r["db"], r["record"]) for r in rows}
    deadline = None if args.budget_s is None else time.time() + args.budget_s
    single = args.jobs > 1  # a record per core, not threads per record: the static search
    # and the filter's recursions are serial, so two records at once beat one on two threads
    todo = [(db, rec, str(args.out), args.quick, deadline, single)
            for db, rec in order if (db, rec) not in have]  # fmt: skip
    if args.jobs > 1 and len(todo) > 1:
        import multiprocessing as mp

        pool = mp.get_context("fork").Pool(args.jobs)
        results = pool.imap_unordered(record_job, todo)
    else:
        pool, results = None, map(record_job, todo)
    for row in results:
        if row is None:
            continue
        rows.append(row)
        pd.DataFrame(rows).to_csv(path, index=False)
        night_day = f"{row['jitter_night']:.3g}/{row['jitter_day']:.3g}"
        print(f"{row['db']}/{row['record']}: jitter night/day {night_day}, {row['wall_s']:.0f} s",
              file=sys.stderr, flush=True)  # fmt: skip
    if pool is not None:
        pool.close()
        pool.join()
    records = pd.DataFrame(rows)
    table = night_day_table(records)
    caption = "Night band vs rest of the record, per database (posterior medians of track())"
    write_table(table, args.out, "night_day", caption)
    plot(records, args.out)
    total = len(record_order())
    write_json(args.out / "summary.json", {
        "quick": bool(args.quick), "records_done": len(records), "records_total": total,
        "complete": len(records) == total and not args.quick,
        "tracked_roles": list(ROLES),
        "channels": {str(k): int(v) for k, v in records["channel"].value_counts().items()},
        "share_night_higher": {q: {r.db: r.share for r in table[table.quantity == q].itertuples()}
                               for q in QUANTITIES},
        "sign_test_p": {q: {r.db: r.sign_test_p for r in table[table.quantity == q].itertuples()}
                        for q in QUANTITIES},
    })  # fmt: skip


if __name__ == "__main__":
    main()
