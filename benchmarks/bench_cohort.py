"""Cohort fitting: the whole nsr2db + chf2db cohort (83 records), first 1000 cleaned intervals
of each, constant model, as ``cardiotone cohort nsr2db chf2db --beats 1000`` runs it: sequential
(``--jobs 1``, one record after another in one process) against ``--jobs 2`` (a process pool of
two single-threaded workers), each into a fresh output folder, in the same run. Quick mode fits
a handful of records (the first two of each database).

Every record writes its full result folder (fit.nc, summary, report with figures), so the
figure is the wall time of the product, not of the sampler alone.
"""

from __future__ import annotations

import os
import tempfile
import time

from _harness import Figure

BEATS = 1000
DBS = ("nsr2db", "chf2db")


def _records(quick: bool) -> list[str]:
    from cardiotone.cohort import cohort_records

    names = cohort_records(DBS)
    if quick:
        names = [n for db in DBS for n in [m for m in names if m.startswith(db)][:2]]
    return names


def _run(records: list[str], jobs: int):
    from cardiotone.cohort import fit_cohort

    with tempfile.TemporaryDirectory(prefix="bench_cohort.") as out:
        t0 = time.perf_counter()
        res = fit_cohort(records, out=out, beats=BEATS, jobs=jobs, progress=False)
        return time.perf_counter() - t0, res


def figures(quick: bool) -> list[Figure]:
    """Wall time of the cohort fit, --jobs 2 against sequential."""
    records = _records(quick)
    seq_s, seq = _run(records, jobs=1)
    par_s, par = _run(records, jobs=2)
    cores = os.cpu_count() or 1
    ok = par.n_failed == 0 and seq.n_failed == 0
    converged = int(seq.table["converged"].eq(True).sum())
    return [
        Figure(
            name=f"cohort: {len(records)} records x {BEATS} intervals, constant, --jobs 2",
            ours_s=par_s,
            baseline="sequential (--jobs 1)",
            baseline_s=seq_s,
            target=">= 1.5x faster than sequential on 2 cores, no record failed",
            passed=ok and seq_s / par_s >= 1.5,
            note=f"{seq_s / len(records):.1f} s/record sequential; failed {seq.n_failed} "
            f"(seq) / {par.n_failed} (jobs 2); converged {converged}/{len(records)}; "
            f"{cores} cores shared with other sessions",
        )
    ]
