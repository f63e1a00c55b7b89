"""Cohort fitting (cardiotone.cohort and `cardiotone cohort`): result folders, the table,
resume/skip, failures recorded, the process pool and a Dask LocalCluster.

Fits are tiny (200 intervals, 2 ensembles x 12 walkers x 60 steps): they test the engine, not
the posterior. The independent routes: each table value is recomputed from the record's own
``fit.nc``; the process pool and Dask give exactly the sequential numbers (per-record seeds do
not depend on the executor or the order).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from cardiotone.cohort import MARKER, PARTIAL, cohort_records, fit_cohort
from cardiotone.errors import BadInput, RecordNotFound

TINY = {"beats": 200, "walkers": 12, "chains": 2, "max_steps": 60, "seed": 7, "progress": False}
RUN_FILES = ("fit.nc", "summary.csv", "report.html", "report.json", MARKER)


@pytest.fixture(scope="module")
def bad_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rr") / "garbled.txt"
    path.write_text("0.81\n0.79\nnot-a-number\n0.80\n")
    return path


@pytest.fixture(scope="module")
def sequential(tmp_path_factory, bad_file):
    """nsr001, a garbled RR file and an unknown record, fitted one after another in-process."""
    out = tmp_path_factory.mktemp("cohort_seq")
    res = fit_cohort(["nsr001", str(bad_file), "nsr999"], out=out, **TINY)
    return out, res


def _by_record(table: pd.DataFrame) -> dict[str, pd.Series]:
    return {r["record"]: r for _, r in table.iterrows()}


def _posterior_columns(table: pd.DataFrame) -> list[str]:
    return [c for c in table.columns if c.endswith(("_median", "_hdi_low", "_hdi_high"))]


def test_cohort_records_lists_the_databases():
    names = cohort_records(["nsr2db", "chf2db"])
    assert len(names) == 54 + 29
    assert names[0] == "nsr2db/nsr001" and "chf2db/chf201" in names
    assert cohort_records(["chf2db", "nsr2db"], ["nsr002", "chf203"]) == [
        "chf2db/chf203",
        "nsr2db/nsr002",
    ]
    with pytest.raises(RecordNotFound, match="nsr999"):
        cohort_records(["nsr2db"], ["nsr001", "nsr999"])


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"executor": "spark"}, "executor"),
        ({"jobs": 0}, "jobs"),
        ({"scheduler": "tcp://127.0.0.1:8786"}, "scheduler"),
    ],
)
def test_bad_options_raise(tmp_path, options, match):
    with pytest.raises(BadInput, match=match):
        fit_cohort(["nsr001"], out=tmp_path, **options)


def test_folders_and_table(sequential):
    from cardiotone.inference import load_fit

    out, res = sequential
    assert (res.n_fitted, res.n_skipped, res.n_failed) == (1, 0, 2)
    rows = _by_record(res.table)
    assert list(rows) == ["nsr001", "garbled", "nsr999"]  # the order given
    ok = rows["nsr001"]
    assert ok["status"] == "fitted" and ok["db"] == "nsr2db"
    folder = out / "nsr2db" / "nsr001"
    for name in RUN_FILES:
        assert (folder / name).is_file(), name
    assert any((folder / "figures").glob("*.png"))
    assert json.loads((folder / MARKER).read_text())["beats"] == 200
    assert not any((out / PARTIAL).iterdir())  # nothing left in flight

    # every value of the row, recomputed from the folder's own fit.nc
    fit = load_fit(folder / "fit.nc")
    assert ok["n_intervals"] == len(fit.data) == 200
    post = fit.posterior["posterior"]
    for p in fit.model.param_names:
        assert ok[f"{p}_median"] == pytest.approx(float(np.median(post[p].values)), rel=1e-12)
        assert ok[f"{p}_hdi_low"] <= ok[f"{p}_median"] <= ok[f"{p}_hdi_high"]
    summary = pd.read_csv(folder / "summary.csv", index_col=0)
    assert ok["T_sym_hdi_low"] == pytest.approx(summary.loc["T_sym", "hdi94_lb"], rel=1e-9)
    assert ok["elpd_loo"] == pytest.approx(float(fit.loo().elpd), rel=1e-12)
    assert ok["rhat_max"] == pytest.approx(max(fit.convergence.rhat.values()))
    assert ok["converged"] == fit.convergence.converged

    # failures: recorded with their error, no folder left behind
    assert rows["garbled"]["status"] == "failed"
    assert "BadInput" in rows["garbled"]["error"] and "garbled" in rows["garbled"]["error"]
    assert not (out / "garbled").exists()
    assert rows["nsr999"]["status"] == "failed"
    assert rows["nsr999"]["error"].startswith("RecordNotFound")

    # CSV and HTML
    csv = pd.read_csv(res.csv)
    assert list(csv["record"]) == ["nsr001", "garbled", "nsr999"]
    assert csv.loc[0, "lam_vag_median"] == pytest.approx(ok["lam_vag_median"], rel=1e-12)
    page = res.html.read_text()
    assert 'href="nsr2db/nsr001/report.html"' in page
    assert "RecordNotFound" in page and "fitted 1" in page


def test_resume_skips_complete_records(sequential, bad_file):
    out, first = sequential
    fit_nc = out / "nsr2db" / "nsr001" / "fit.nc"
    stamp = fit_nc.stat().st_mtime_ns
    res = fit_cohort(["nsr001", str(bad_file), "nsr999"], out=out, **TINY)
    assert (res.n_fitted, res.n_skipped, res.n_failed) == (0, 1, 2)
    assert fit_nc.stat().st_mtime_ns == stamp
    cols = _posterior_columns(first.table)
    again, before = _by_record(res.table)["nsr001"], _by_record(first.table)["nsr001"]
    np.testing.assert_array_equal(again[cols].astype(float), before[cols].astype(float))


def test_killed_run_loses_only_the_record_in_flight(sequential, monkeypatch):
    """A record whose fit dies half-written leaves no result folder; the leftovers of a killed
    run are cleared by the next run; complete records stay skipped."""
    from cardiotone import cohort

    out, _ = sequential
    stale = out / PARTIAL / "nsr002.killed"
    stale.mkdir(parents=True)
    (stale / "fit.nc").write_bytes(b"half")

    def dies_midway(task, folder):
        (folder / "fit.nc").write_bytes(b"half a fit")
        raise RuntimeError("killed midway")

    monkeypatch.setattr(cohort, "_write_fit", dies_midway)
    res = fit_cohort(["nsr001", "nsr002"], out=out, **TINY)
    rows = _by_record(res.table)
    assert rows["nsr001"]["status"] == "skipped"
    assert rows["nsr002"]["status"] == "failed" and "killed midway" in rows["nsr002"]["error"]
    assert not (out / "nsr2db" / "nsr002").exists()
    assert not any((out / PARTIAL).iterdir())


def test_other_settings_are_refused_not_overwritten(sequential):
    out, _ = sequential
    fit_nc = out / "nsr2db" / "nsr001" / "fit.nc"
    stamp = fit_nc.stat().st_mtime_ns
    res = fit_cohort(["nsr001"], out=out, **(TINY | {"beats": 150}))
    row = _by_record(res.table)["nsr001"]
    assert row["status"] == "failed" and row["error"].startswith("OutputExists")
    assert fit_nc.stat().st_mtime_ns == stamp


@pytest.fixture(scope="module")
def pooled(tmp_path_factory):
    out = tmp_path_factory.mktemp("cohort_pool")
    return fit_cohort(["nsr001", "chf201"], out=out, jobs=2, **TINY)


def test_process_pool_gives_the_sequential_numbers(sequential, pooled):
    assert (pooled.n_fitted, pooled.n_failed) == (2, 0)
    cols = _posterior_columns(pooled.table) + ["elpd_loo", "rhat_max"]
    one = _by_record(pooled.table)["nsr001"][cols].astype(float)
    np.testing.assert_allclose(one, _by_record(sequential[1].table)["nsr001"][cols].astype(float))


@pytest.mark.slow  # ~100 s: worker processes start and import the stack (the pool test is fast)
def test_dask_local_cluster(tmp_path, sequential, pooled):
    pytest.importorskip("distributed", reason="dask.distributed not installed (cardiotone[dask])")
    res = fit_cohort(["nsr001", "nsr002", "chf201"], out=tmp_path, executor="dask", jobs=2, **TINY)
    assert (res.n_fitted, res.n_skipped, res.n_failed) == (3, 0, 0), res.table["error"]
    rows = _by_record(res.table)
    cols = _posterior_columns(res.table) + ["elpd_loo"]
    for name, ref in (("nsr001", sequential[1]), ("chf201", pooled)):
        np.testing.assert_allclose(
            rows[name][cols].astype(float), _by_record(ref.table)[name][cols].astype(float)
        )
    assert (tmp_path / "chf2db" / "chf201" / "fit.nc").is_file()

    # --scheduler: a running cluster (here one the test owns); the records are now complete,
    # so its workers rebuild the same rows from the folders
    import logging

    from distributed import LocalCluster

    cluster = LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    try:
        again = fit_cohort(
            ["nsr001", "nsr002", "chf201"],
            out=tmp_path,
            executor="dask",
            scheduler=cluster.scheduler_address,
            **TINY,
        )
    finally:
        cluster.close()
    assert (again.n_fitted, again.n_skipped, again.n_failed) == (0, 3, 0)
    np.testing.assert_array_equal(again.table[cols].astype(float), res.table[cols].astype(float))


def test_cli_cohort(sequential, capsys):
    from cardiotone.cli import main

    out, _ = sequential
    argv = ["cohort", "nsr2db", "--records", "nsr001", "--out", str(out), "--quiet"]
    argv += ["--beats", "200", "--walkers", "12", "--chains", "2", "--max-steps", "60"]
    assert main([*argv, "--seed", "7"]) == 0
    printed = capsys.readouterr().out
    assert "1 skipped" in printed and "cohort.csv" in printed
    assert main(["cohort", "nsr2db", "--records", "nsr999", "--out", str(out)]) == 2
    assert "nsr999" in capsys.readouterr().err
