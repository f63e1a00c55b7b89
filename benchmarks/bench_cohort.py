"""Cohort fitting: the first RECORDS_PER_DB records of nsr2db and of chf2db, first 1000
cleaned intervals of each, constant model, as ``cardiotone cohort nsr2db chf2db --beats 1000
--chains 2`` runs them: sequential (``--jobs 1``, one record after another in one process)
against ``--jobs 2`` (a process pool of two single-threaded workers), each into a fresh output
folder, in the same run.

Every record writes its full result folder (fit.nc, summary, report with figures and its
posterior-predictive checks), so the figure is the wall time of the product, not of the
sampler alone. That costs about 45 s per record sequentially (nsr2db's 54 records took 41 min
on 2026-12-17, 4 of them unconverged at the 20 000-step limit), so all 83 records twice would
take about 100 minutes; the figure is a property of the executor, which 10 records measure.
The fits use 2 ensembles (``CHAINS``) instead of the default 4; quick mode fits two records.
The note gives the 5-minute load average at the end of each run: the two-job run can only be
faster if both cores are free for it.
"""

from __future__ import annotations

import os
import tempfile
import time

from _harness import Figure

BEATS = 1000
DBS = ("nsr2db", "chf2db")
CHAINS = 2
RECORDS_PER_DB = 5
QUICK_RECORDS = 2


def _records(quick: bool) -> list[str]:
    from cardiotone.cohort import cohort_records

    if quick:
        return cohort_records(DBS)[:QUICK_RECORDS]
    return [r for db in DBS for r in cohort_records((db,))[:RECORDS_PER_DB]]


def _run(records: list[str], jobs: int):
    from cardiotone.cohort import fit_cohort

    with tempfile.TemporaryDirectory(prefix="bench_cohort.") as out:
        t0 = time.perf_counter()
        res = fit_cohort(records, out=out, beats=BEATS, chains=CHAINS, jobs=jobs, progress=False)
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
            name=f"cohort: {len(records)} records x {BEATS} intervals, constant, {CHAINS} "
            "ensembles, --jobs 2",
            ours_s=par_s,
            baseline="sequential (--jobs 1)",
            baseline_s=seq_s,
            target=">= 1.5x faster than sequential on 2 cores, no record failed",
            passed=ok and seq_s / par_s >= 1.5,
            note=f"{seq_s / len(records):.1f} s/record sequential, {par_s / len(records):.1f} "
            f"s/record with 2 jobs ({seq_s / 60:.1f} min vs {par_s / 60:.1f} min); failed "
            f"{seq.n_failed} (seq) / {par.n_failed} (jobs 2); converged {converged}/"
            f"{len(records)}; {cores} cores, 5-min load average {seq_load:.1f} "
            f"(seq) / {par_load:.1f} (jobs 2) at the end of each run{first_error}",
        )
    ]
