"""Fit a cohort of records: one result folder per record and one cohort table.

Layout of the output folder ``out``::

    out/<db>/<record>/   fit.nc, summary.csv, report.html, report.json, figures/  (exactly what
                         ``cardiotone fit`` writes) and cohort.json (the settings it was fitted
                         with; the mark of a complete cohort result)
    out/<stem>/          the same for an RR text file given by path
    out/.partial/        records in flight (each is fitted into a temporary folder here and
                         renamed into place when complete, so a killed run loses only these)
    out/cohort.csv       one row per record: status, error, posterior medians and 94% HDIs,
    out/cohort.html      convergence flags and PSIS-LOO (elpd) -- see :data:`TABLE_COLUMNS`

``track=True`` (``cardiotone cohort --track``) tracks every record instead, writing what
``cardiotone track`` writes (track.nc, report.html, track.json, figures/); the table's columns
are then :data:`TRACK_COLUMNS`. A record in flight when a run is killed is tracked afresh.

Runs are resumable: a record whose folder holds a complete result fitted with the same settings
is skipped (its row is rebuilt from its ``fit.nc``); a record that fails is recorded in the
table with its error and does not stop the others (it is retried by the next run). Only one
cohort run may write into a given ``out`` at a time.

Executors: ``process`` runs ``jobs`` local worker processes (``jobs=1`` fits in this process,
one record after another: the sequential baseline); ``dask`` submits every record to a Dask
distributed cluster: the one at ``scheduler``, or a LocalCluster of ``jobs`` single-threaded
worker processes when none is given (optional extra ``cardiotone[dask]``). Workers of a remote
cluster must have cardiotone installed and see ``out`` and the data on a shared file system.
Worker processes run with ``OMP_NUM_THREADS=1`` (and the MKL/OpenBLAS equivalents) so that
numpy's threads do not compete with the other workers.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import tempfile
import time
import warnings
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._io import atomic_write
from .errors import BadInput, CardiotoneError, OutputExists

__all__ = ["EXECUTORS", "TRACK_COLUMNS", "CohortResult", "cohort_records", "fit_cohort"]

EXECUTORS = ("process", "dask")
MARKER = "cohort.json"
PARTIAL = ".partial"
SINGLE_THREAD_ENV = (
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "NUMBA_NUM_THREADS",
)

#: Leading columns of the cohort table; per posterior variable ``v`` (tones, thresholds and
#: derived quantities) follow ``v_median``, ``v_hdi_low`` and ``v_hdi_high``.
TABLE_COLUMNS = (
    "db",
    "record",
    "status",
    "error",
    "n_intervals",
    "converged",
    "rhat_max",
    "ess_bulk_min",
    "elpd_loo",
    "elpd_loo_se",
    "p_loo",
    "pareto_k_over_0.7",
    "wall_s",
    "folder",
)

#: Leading columns of a tracking cohort's table (``track=True``); ``sigma_<p>`` follow.
TRACK_COLUMNS = (*TABLE_COLUMNS[:5], "segment_ks_inside", "track_s", "wall_s", "folder")


@dataclass(frozen=True)
class CohortResult:
    """Outcome of :func:`fit_cohort`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per record (columns :data:`TABLE_COLUMNS` then the posterior summaries).
    csv, html : Path
        Where the table was written.
    n_fitted, n_skipped, n_failed : int
        Records fitted in this run, skipped as already complete, and failed.
    wall_s : float
        Wall time of the run.
    """

    table: Any
    csv: Path
    html: Path
    n_fitted: int
    n_skipped: int
    n_failed: int
    wall_s: float


@dataclass(frozen=True)
class _Task:
    """One record's job: picklable, self-contained (it runs in a worker process)."""

    source: str  # "db/record" or the path of an RR text file
    db: str | None
    record: str
    folder: Path
    partial: Path  # where the temporary folder of a record in flight is made
    settings: Mapping[str, Any]


# --------------------------------------------------------------------------------------------
# which records
# --------------------------------------------------------------------------------------------


def cohort_records(dbs: Sequence[str], records: Sequence[str] | None = None) -> list[str]:
    """The records of databases ``dbs`` as ``"db/record"`` names, in registry order.

    Parameters
    ----------
    dbs : sequence of str
        Database names (``"nsr2db"``, ``"chf2db"``, ...).
    records : sequence of str, optional
        Keep only these record names; each must belong to one of ``dbs``.

    Raises
    ------
    RecordNotFound
        An unknown database, or a name in ``records`` that none of ``dbs`` lists.
    """
    from .errors import RecordNotFound
    from .physionet import list_records

    if not dbs:
        raise BadInput("give at least one database (e.g. nsr2db chf2db)")
    names = [f"{db}/{r}" for db in dbs for r in list_records(db)]
    if records is None:
        return names
    wanted = set(records)
    known = {n.split("/", 1)[1] for n in names}
    missing = sorted(wanted - known)
    if missing:
        raise RecordNotFound(f"record(s) {missing} are not in {', '.join(dbs)}")
    return [n for n in names if n.split("/", 1)[1] in wanted]


def _task(source: str, out: Path, settings: Mapping[str, Any]) -> _Task:
    """Resolve a record name or RR-file path to its result folder (raises if unknown)."""
    path = Path(source)
    if path.is_file():
        return _Task(str(path), None, path.stem, out / path.stem, out / PARTIAL, settings)
    from .physionet import find_db

    db, record = find_db(source)
    return _Task(f"{db}/{record}", db, record, out / db / record, out / PARTIAL, settings)


def _record_seed(seed: int, source: str) -> int:
    """A seed per record that depends only on ``seed`` and the record (not on order or
    executor), so every record is reproducible on its own."""
    ss = np.random.SeedSequence([seed, zlib.crc32(source.encode())])
    return int(ss.generate_state(1)[0])


# --------------------------------------------------------------------------------------------
# one record (runs in a worker)
# --------------------------------------------------------------------------------------------


def _load_valid(folder: Path, tracking: bool = False):
    """The Fit in ``folder`` (``tracking``: its track.json), None if not a complete result."""
    from .inference import load_fit
    from .trackresult import load_track

    report, result = ("track.json", "track.nc") if tracking else ("report.json", "fit.nc")
    if not (folder / report).is_file() or not (folder / result).is_file():
        return None
    try:
        if tracking:
            load_track(folder / result)
            return json.loads((folder / report).read_text())
        return load_fit(folder / result)
    except Exception:  # any unreadable result means "not complete": it is redone
        return None


def _stored_settings(folder: Path) -> dict | None:
    try:
        return json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        return None


def _load(task: _Task):
    """The task's record (or RR file) and window, as ``cardiotone fit`` loads it."""
    s = task.settings
    if task.db is None:
        from .textfiles import load_rr_file

        data = load_rr_file(task.source)
    else:
        from .physionet import load_record

        data = load_record(task.record, db=task.db)
    if s["start"] or s["beats"] is not None:
        data = data.window(s["start"], beats=s["beats"])
    return data


def _write_track(task: _Task, folder: Path) -> None:
    """Track one record and write its folder exactly as ``cardiotone track`` does."""
    from .workflow import run_track

    s = task.settings
    seed = _record_seed(s["seed"], task.source)
    command = f"cardiotone track {task.source} --model {s['model']} --seed {seed}" + "".join(
        f" --{k} {s[k]}" for k in ("grid", "start", "beats") if s[k]
    )
    run_track(_load(task), folder, seed=seed, grid=s["grid"], model=s["model"], force=True,
              progress=False, command=command)  # fmt: skip


def _track_row(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The cohort row of one track (from its track.json)."""
    return {
        "n_intervals": summary["n_intervals"],
        "segment_ks_inside": summary["segment_ks"]["share_inside"],
        "track_s": summary["timings"]["track_s"],
    } | {f"sigma_{k}": v for k, v in summary["sigma"].items()}


def _write_fit(task: _Task, folder: Path) -> None:
    """Fit one record and write its result folder exactly as ``cardiotone fit`` does (a fit
    that does not converge is kept: the table flags it)."""
    from .inference import ConvergenceWarning
    from .workflow import make_model, run_fit

    s = task.settings
    seed = _record_seed(s["seed"], task.source)
    options = {
        "--start": s["start"] or None,
        "--beats": s["beats"],
        "--walkers": s["walkers"],
        "--chains": s["chains"],
        "--max-steps": s["max_steps"],
    }
    command = (
        f"cardiotone fit {task.source} --model {s['model']} --likelihood {s['likelihood']} "
        f"--seed {seed}"
    ) + "".join(f" {k} {v}" for k, v in options.items() if v is not None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        run_fit(
            make_model(s["model"], likelihood=s["likelihood"]),
            _load(task),
            folder,
            seed=seed,
            walkers=s["walkers"],
            chains=s["chains"],
            max_steps=s["max_steps"],
            force=True,
            progress=False,
            command=command,
        )


def _run_task(task: _Task) -> dict[str, Any]:
    """Skip, or fit into a temporary folder and rename it into place; never raises."""
    t0 = time.perf_counter()
    base = {"db": task.db, "record": task.record, "folder": str(task.folder)}
    tracking = task.settings.get("mode") == "track"
    write, summarise = (_write_track, _track_row) if tracking else (_write_fit, _summary_row)
    try:
        stored = _stored_settings(task.folder)
        if task.folder.exists() and stored is None:
            raise OutputExists(
                f"{task.folder} exists but was not written by `cardiotone cohort`; "
                "move it away or choose another --out"
            )
        if stored is not None and stored != dict(task.settings):
            raise OutputExists(
                f"{task.folder} holds a fit with other settings ({stored}); "
                "choose another --out to fit with these"
            )
        fit = _load_valid(task.folder, tracking) if stored is not None else None
        status = "skipped"
        if fit is None:
            status = "fitted"
            task.partial.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f"{task.record}.", dir=task.partial))
            try:
                write(task, tmp)
                (tmp / MARKER).write_text(json.dumps(dict(task.settings), indent=1))
                fit = _load_valid(tmp, tracking)
                if fit is None:
                    raise CardiotoneError(f"{task.source}: the run wrote no loadable result")
                if task.folder.exists():  # our own earlier result whose fit.nc does not load
                    shutil.rmtree(task.folder)
                task.folder.parent.mkdir(parents=True, exist_ok=True)
                tmp.rename(task.folder)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
        row = base | {"status": status, "error": ""} | summarise(fit)
    except Exception as exc:  # one record's failure must not stop the cohort
        row = base | {"status": "failed", "error": _error(exc)}
    return row | {"wall_s": time.perf_counter() - t0}


def _summary_row(fit) -> dict[str, Any]:
    """Posterior medians and 94% HDIs, convergence figures and PSIS-LOO of one fit."""
    conv = fit.convergence
    loo = fit.loo()
    row: dict[str, Any] = {
        "n_intervals": len(fit.data),
        "converged": bool(conv.converged),
        "rhat_max": max(conv.rhat.values()),
        "ess_bulk_min": min(conv.ess_bulk.values()),
        "elpd_loo": float(loo.elpd),
        "elpd_loo_se": float(loo.se),
        "p_loo": float(loo.p),
        "pareto_k_over_0.7": int((loo.pareto_k > 0.7).sum()),
    }
    for name, r in fit.summary().iterrows():
        row[f"{name}_median"] = float(r["median"])
        row[f"{name}_hdi_low"] = float(r["hdi94_lb"])
        row[f"{name}_hdi_high"] = float(r["hdi94_ub"])
    return row


# --------------------------------------------------------------------------------------------
# executors
# --------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _single_threaded_env():
    """Set OMP/MKL/OpenBLAS threads and the threads of tracking's grid rows (numba) to 1 for
    the worker processes started inside: the cohort runs one record per core."""
    saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
    os.environ.update(dict.fromkeys(SINGLE_THREAD_ENV, "1"))
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _error(exc: BaseException) -> str:
    """One line: the exception's type and message (for the table and the console)."""
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def _failed(task: _Task, exc: BaseException) -> dict[str, Any]:
    return {"db": task.db, "record": task.record, "status": "failed", "error": _error(exc)}


def _process_rows(tasks: list[_Task], jobs: int) -> Iterator[tuple[_Task, dict[str, Any]]]:
    if jobs == 1:
        for t in tasks:
            yield t, _run_task(t)
        return
    import multiprocessing

    # spawn: fresh interpreters that read OMP_NUM_THREADS at numpy import, and no fork of a
    # process that may hold threads
    ctx = multiprocessing.get_context("spawn")
    with _single_threaded_env():
        pool = ProcessPoolExecutor(jobs, mp_context=ctx)
        try:
            futures = {pool.submit(_run_task, t): t for t in tasks}
            for fut in as_completed(futures):
                task = futures[fut]
                try:
                    yield task, fut.result()
                except Exception as exc:  # a worker that died (killed, out of memory)
                    yield task, _failed(task, exc)
        finally:  # on an interrupt, drop the records not started instead of running them
            pool.shutdown(wait=True, cancel_futures=True)


def _dask_rows(
    tasks: list[_Task], jobs: int, scheduler: str | None
) -> Iterator[tuple[_Task, dict[str, Any]]]:
    try:
        from distributed import Client, LocalCluster
        from distributed import as_completed as dask_completed
    except ImportError:
        raise CardiotoneError(
            "--executor dask needs dask.distributed: pip install 'cardiotone[dask]'"
        ) from None
    cluster = None
    if scheduler is None:
        # the nanny starts workers with OMP/MKL/OpenBLAS threads = 1 (distributed's
        # "distributed.nanny.pre-spawn-environ" default)
        cluster = LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    try:
        client = Client(cluster if cluster is not None else scheduler)
    except Exception:
        if cluster is not None:
            cluster.close()
        raise
    try:
        futures = {client.submit(_run_task, t, key=f"cardiotone-{t.source}"): t for t in tasks}
        for fut in dask_completed(list(futures)):
            task = futures[fut]
            try:
                yield task, fut.result()
            except Exception as exc:  # a worker lost or the task cancelled
                yield task, _failed(task, exc)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------------------------
# the cohort
# --------------------------------------------------------------------------------------------


def fit_cohort(
    records: Iterable[str],
    *,
    out: str | os.PathLike,
    model: str | None = None,
    likelihood: str = "censored",
    start: int = 0,
    beats: int | None = None,
    seed: int = 0,
    walkers: int | None = None,
    chains: int = 4,
    max_steps: int | None = None,
    jobs: int = 1,
    executor: str = "process",
    scheduler: str | None = None,
    progress: bool = True,
    track: bool = False,
    grid: int | None = None,
) -> CohortResult:
    """Fit every record and write one result folder per record plus the cohort table.

    Parameters
    ----------
    records : iterable of str
        Record names (``"nsr001"``, ``"chf2db/chf201"``; see :func:`cohort_records`) or paths
        of RR text files.
    out : path
        Output folder (created); see the module docstring for its layout.
    model : str, optional
        The model name as for ``cardiotone fit`` (default ``constant``); with ``track``, the
        tracking model (:data:`~cardiotone.workflow.TRACK_MODEL_NAMES`, default ``history``).
    likelihood, start, beats, walkers, chains, max_steps
        As for ``cardiotone fit``: the likelihood, the window (first interval
        and number of intervals; ``beats=None`` fits the whole record) and the sampler
        settings (walkers and max_steps None: the defaults of :func:`cardiotone.fit`).
    seed : int
        Base seed; each record's seed is derived from it and the record's name.
    jobs : int
        Worker processes (``process``) or LocalCluster workers (``dask``); ``jobs=1`` with
        ``process`` fits sequentially in this process.
    executor : {"process", "dask"}
    scheduler : str, optional
        Address of a running Dask scheduler (``dask`` only; default: a LocalCluster).
    progress : bool
        A progress bar over records (stderr).
    track : bool
        Track every record (:func:`cardiotone.track` on the window, as ``cardiotone track``
        does) instead of fitting it; ``likelihood`` and the sampler settings are then unused.
    grid : int, optional
        Tracking grid points per tracked parameter (``track`` only; None: track's default).

    Returns
    -------
    CohortResult

    Raises
    ------
    BadInput
        Unknown executor, ``jobs < 1``, ``scheduler`` with the process executor, no records.
    CardiotoneError
        ``dask`` requested but not installed.
    """
    import pandas as pd

    if executor not in EXECUTORS:
        raise BadInput(f"executor={executor!r}; choose one of {EXECUTORS}")
    if not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise BadInput(f"jobs={jobs!r} must be a positive integer")
    if scheduler is not None and executor != "dask":
        raise BadInput("--scheduler needs --executor dask")
    from ._cohort_page import cohort_page
    from .workflow import TRACK_MODEL_NAMES

    model = model or ("history" if track else "constant")
    if track and model not in TRACK_MODEL_NAMES:
        raise BadInput(
            f"cohort --track follows one of {', '.join(TRACK_MODEL_NAMES)}, not {model!r}"
        )
    records = list(records)
    if not records:
        raise BadInput("the cohort has no records")
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(out / PARTIAL, ignore_errors=True)  # leftovers of a killed run
    settings = {
        "model": model,
        "likelihood": likelihood,
        "start": int(start),
        "beats": None if beats is None else int(beats),
        "seed": int(seed),
        "walkers": walkers,
        "chains": chains,
        "max_steps": max_steps,
    }
    if track:  # the settings a track depends on (a fit cohort's marker stays as it was)
        settings = {k: settings[k] for k in ("model", "start", "beats", "seed")}
        settings |= {"mode": "track", "grid": None if grid is None else int(grid)}
    rows: dict[str, dict[str, Any]] = {}  # by source, in the order given
    tasks = []
    for source in records:
        try:
            tasks.append(_task(source, out, settings))
            rows[tasks[-1].source] = {}
        except CardiotoneError as exc:  # an unknown record fails alone
            rows[source] = {"record": source, "status": "failed", "error": _error(exc)}
    if executor == "process":
        results = _process_rows(tasks, jobs)
    else:
        results = _dask_rows(tasks, jobs, scheduler)
    with _progress(len(tasks), progress) as bar:
        for task, row in results:
            rows[task.source] = row
            bar.set_postfix_str(f"{task.source} {row['status']}")
            bar.update()
    table = pd.DataFrame(list(rows.values()))
    lead = TRACK_COLUMNS if track else TABLE_COLUMNS
    table = table.reindex(columns=[*lead, *[c for c in table if c not in lead]])
    csv, page = out / "cohort.csv", out / "cohort.html"
    atomic_write(csv, table.to_csv(index=False))
    atomic_write(page, cohort_page(table, settings, out, track))
    counts = table["status"].value_counts()
    return CohortResult(
        table=table,
        csv=csv,
        html=page,
        n_fitted=int(counts.get("fitted", 0)),
        n_skipped=int(counts.get("skipped", 0)),
        n_failed=int(counts.get("failed", 0)),
        wall_s=time.perf_counter() - t0,
    )


def _progress(total: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="cohort", unit="record", disable=not enabled)
