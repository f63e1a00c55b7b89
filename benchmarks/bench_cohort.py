"""Cohort fitting: records of nsr2db + chf2db, first 1000 cleaned intervals of each, constant
model, as ``cardiotone cohort nsr2db chf2db --beats 1000`` runs them: sequential (``--jobs 1``,
one record after another in one process) against ``--jobs 2`` (a process pool of two
single-threaded workers), each into a fresh output folder, in the same run.

The issue asks for the whole cohort (83 records). One record costs a fit to convergence plus
its full report (about 2-4 minutes of wall time on this shared 2-core machine), so the whole
cohort twice does not fit in a benchmark run here: full mode fits the first ``PER_DB`` records
of each database and the note extrapolates to 83 records from the measured time per record;
quick mode fits one record (of nsr2db). The machine is shared, so the note gives the load average
of each run (the two runs need not see the same load). ``fit_cohort`` itself has no such limit.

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
PER_DB = 1


def _records(quick: bool) -> list[str]:
    from cardiotone.cohort import cohort_records

    names = cohort_records(DBS)
    dbs = DBS[:1] if quick else DBS
    return [n for db in dbs for n in [m for m in names if m.startswith(f"{db}/")][:PER_DB]]


def _run(records: list[str], jobs: int):
    from cardiotone.cohort import fit_cohort

    with tempfile.TemporaryDirectory(prefix="bench_cohort.") as out:
        t0 = time.perf_counter()
        res = fit_cohort(records, out=out, beats=BEATS, jobs=jobs, progress=False)
        return time.perf_counter() - t0, res, os.getloadavg()[1]  # 5-minute load average


def figures(quick: bool) -> list[Figure]:
    """Wall time of the cohort fit, --jobs 2 against sequential."""
    records = _records(quick)
    seq_s, seq, seq_load = _run(records, jobs=1)
    par_s, par, par_load = _run(records, jobs=2)
    cores = os.cpu_count() or 1
    ok = par.n_failed == 0 and seq.n_failed == 0
    converged = int(seq.table["converged"].eq(True).sum())
    errors = sorted({e for e in seq.table["error"].dropna() if e})
    first_error = f"; first error: {errors[0][:200]}" if errors else ""
    return [
        Figure(
            name=f"cohort: {len(records)} records x {BEATS} intervals, constant, --jobs 2",
            ours_s=par_s,
            baseline="sequential (--jobs 1)",
            baseline_s=seq_s,
            target=">= 1.5x faster than sequential on 2 cores, no record failed",
            passed=ok and seq_s / par_s >= 1.5,
            note=f"{seq_s / len(records):.1f} s/record sequential, {par_s / len(records):.1f} "
            f"s/record with 2 jobs (83 records: ~{83 * seq_s / len(records) / 60:.0f} min vs "
            f"~{83 * par_s / len(records) / 60:.0f} min, extrapolated); failed {seq.n_failed} "
            f"(seq) / {par.n_failed} (jobs 2); converged {converged}/{len(records)}; "
            f"{cores} cores shared with other sessions, 5-min load average {seq_load:.1f} "
            f"(seq) / {par_load:.1f} (jobs 2) at the end of each run{first_error}",
        )
    ]
