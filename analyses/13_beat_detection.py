"""Beat detection from the ECG: the consensus of ``cardiotone.detect_beats`` beside wfdb's XQRS
and NeuroKit2's default detector run alone on the first lead, in the same script, on every
annotated mitdb record given and on challenge2014/1003 (Se / +P, 150 ms, 10 s margins); the
ectopic validation on the expert labels; and the end-to-end agreement of the detected NN
series with the annotation-based one on mitdb 100 and 103.

Full run: about 15 minutes on a loaded 2-core machine (XQRS dominates).
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parse, write_json, write_table

STEM = "13_beat_detection"
RECORDS = [f"mitdb/{r}" for r in ("100", "101", "103", "105", "106", "108", "208")]
RECORDS.append("challenge2014/1003")
GOAL = {"mitdb/108": 0.98}


def _alone(sig, which):
    """XQRS or NeuroKit2's default on the first ECG lead, as the anchors ran them."""
    from cardiotone.signals import detect

    x = sig.data[:, 0]
    if which == "xqrs":
        return detect._xqrs(x, sig.fs)
    return detect._neurokit(x, sig.fs, "neurokit")


def run_record(name: str, seconds: float | None):
    from cardiotone import detect_beats
    from cardiotone.signals.evaluate import interval_labels, reference_beats, score_beats
    from cardiotone.signals.formats import read_signal

    sig = read_signal(name)
    ref, sym = reference_beats(sig.annotations["sample"], sig.annotations["symbol"])
    if seconds is not None:
        n = int(seconds * sig.fs)
        sig = replace(sig, data=sig.data[:n])
        keep = ref < n
        ref, sym = ref[keep], sym[keep]
    t0 = time.perf_counter()
    det = detect_beats(sig)
    wall = time.perf_counter() - t0
    rows = []
    for method, beats in (
        ("consensus", det.samples),
        ("XQRS alone", _alone(sig, "xqrs")),
        ("NeuroKit2 alone", _alone(sig, "neurokit")),
    ):
        s = score_beats(ref, beats, sig.fs, sig.n_samples)
        rows.append(
            {
                "record": name,
                "method": method,
                "Se_%": 100 * s.se,
                "+P_%": 100 * s.ppv,
                "TP": s.tp,
                "FN": s.fn,
                "FP": s.fp,
            }
        )
    nn, tv = interval_labels(det.samples, ref, sym, sig.fs)
    ect = {
        "record": name,
        "intervals": int(det.excluded.size),
        "excluded": int(det.excluded.sum()),
        "V-touching": int(tv.sum()),
        "V-touching excluded_%": 100 * float(det.excluded[tv].mean()) if tv.any() else np.nan,
        "N-N": int(nn.sum()),
        "N-N wrongly excluded_%": 100 * float(det.excluded[nn].mean()) if nn.any() else np.nan,
        **{f"class {k}": v for k, v in det.counts.items()},
    }
    return rows, ect, det, wall


def agreement(name: str, det):
    """Detected-and-cleaned NN against the annotation-based NN series of the same record."""
    from cardiotone.signals.formats import _resolve_wfdb
    from cardiotone.signals.load import _from_annotations

    ann = _from_annotations(_resolve_wfdb(name), clean="nn", rr_range=None)
    rr = det.rr()
    a, d = ann.rr, rr.rr
    return {
        "record": name,
        "N annotated": a.size,
        "N detected": d.size,
        "mean RR annotated_ms": 1e3 * a.mean(),
        "mean RR detected_ms": 1e3 * d.mean(),
        "mean RR diff_ms": 1e3 * (d.mean() - a.mean()),
        "SDNN annotated_ms": 1e3 * a.std(ddof=1),
        "SDNN detected_ms": 1e3 * d.std(ddof=1),
        "SDNN diff_%": 100 * (d.std(ddof=1) / a.std(ddof=1) - 1),
    }


def main(argv=None) -> int:
    args = parse(STEM, __doc__.splitlines()[0], argv)
    records = ["challenge2014/1003"] if args.quick else RECORDS
    seconds = 120.0 if args.quick else None
    det_rows, ect_rows, agree_rows, walls = [], [], [], {}
    for name in records:
        print(f"{STEM}: {name}", file=sys.stderr, flush=True)
        rows, ect, det, wall = run_record(name, seconds)
        det_rows += rows
        ect_rows.append(ect)
        walls[name] = wall
        if name in ("mitdb/100", "mitdb/103"):
            agree_rows.append(agreement(name, det))
    table = pd.DataFrame(det_rows)
    gross = []
    for method, g in table.groupby("method", sort=False):
        tp, fn, fp = g["TP"].sum(), g["FN"].sum(), g["FP"].sum()
        gross.append(
            {
                "record": "gross",
                "method": method,
                "Se_%": 100 * tp / (tp + fn),
                "+P_%": 100 * tp / (tp + fp),
                "TP": tp,
                "FN": fn,
                "FP": fp,
            }
        )
    table = pd.concat([table, pd.DataFrame(gross)], ignore_index=True)
    write_table(
        table,
        args.out,
        "detection",
        "Se / +P (%) of the beats, 150 ms window, 10 s margins; the consensus beside "
        "XQRS and NeuroKit2 (default) alone on the first lead.",
    )
    write_table(
        pd.DataFrame(ect_rows),
        args.out,
        "ectopic",
        "Interval classes of the detected beats against the expert labels.",
    )
    if agree_rows:
        write_table(
            pd.DataFrame(agree_rows),
            args.out,
            "agreement",
            "Detected-and-cleaned NN vs the annotation-based NN series.",
        )
    cons = table[table["method"] == "consensus"].set_index("record")
    short = {
        r: {"Se_%": float(cons.loc[r, "Se_%"]), "+P_%": float(cons.loc[r, "+P_%"])}
        for r in records
        if min(cons.loc[r, "Se_%"], cons.loc[r, "+P_%"]) < 100 * GOAL.get(r, 0.995)
    }
    write_json(
        args.out / "summary.json",
        {
            "quick": args.quick,
            "records": records,
            "consensus": cons[["Se_%", "+P_%"]].to_dict(orient="index"),
            "below_goal": short,
            "detect_wall_s": walls,
            "ectopic": ect_rows,
            "agreement": agree_rows,
        },
    )
    print(table.to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
