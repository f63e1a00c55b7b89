"""Smoke test of the analyses: every ``analyses/NN_*.py`` runs with ``--quick`` and writes its
tables and figures; ``run_all.py --report-only`` then composes RESULTS.md from those outputs.

The quick settings are tiny (the whole file should take well under a minute); the numbers they
produce are not meaningful, only that every script runs end to end.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ANALYSES = Path(__file__).resolve().parents[1] / "analyses"
SCRIPTS = sorted(ANALYSES.glob("[0-9][0-9]_*.py"))


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"smoke_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # so that worker processes can unpickle its functions
    sys.path.insert(0, str(ANALYSES))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ANALYSES))
    return module


@pytest.fixture(scope="module")
def out_root(tmp_path_factory):
    return tmp_path_factory.mktemp("analyses")


def test_scripts_found():
    stems = {p.stem[:2] for p in SCRIPTS}
    assert {"01", "02", "03", "05"} <= stems


#: Scripts whose quick run alone takes more than half a minute on 2 cores (several fits, or
#: ECG detection): their smoke runs are in the slow suite (`make test-slow`).
SLOW = {
    "05_cohort",
    "10_model_adequacy",
    "12_night_day",
    "14_pressure_baroreflex",
    "15_rounded_coverage",
}


@pytest.mark.parametrize(
    "script",
    [pytest.param(p, marks=pytest.mark.slow) if p.stem in SLOW else p for p in SCRIPTS],
    ids=[p.stem for p in SCRIPTS],
)
def test_quick_run(script, out_root):
    out = out_root / script.stem
    _load(script).main(["--quick", "--out", str(out)])
    produced = {p.suffix for p in out.iterdir()}
    assert ".csv" in produced and ".md" in produced, f"{script.name} wrote {sorted(produced)}"
    assert (out / "summary.json").is_file(), f"{script.name} wrote no summary.json"
    failed = json.loads((out / "summary.json").read_text()).get("failed")
    assert not failed, f"{script.name}: {failed}"  # e.g. 05's per-record errors


def test_report_from_outputs(out_root):
    run_all = _load(ANALYSES / "run_all.py")
    results = out_root / "RESULTS.md"
    assert (
        run_all.main(["--report-only", "--out-root", str(out_root), "--results", str(results)]) == 0
    )
    text = results.read_text()
    assert "## Claims of the paper" in text
    for fn in run_all.CLAIMS:
        title, verdict, _ = fn(out_root)
        assert f"**{title}** -- **{verdict}**" in text
    for script in SCRIPTS:
        assert f"## {script.stem}" in text
    # every figure link resolves relative to RESULTS.md
    for line in text.splitlines():
        if line.startswith("![") and "](" in line:
            target = line.split("](", 1)[1].rstrip(")")
            assert (results.parent / target).is_file(), target


def test_adequacy_reads_the_samplers_disagreement_message():
    # analysis 10's ensembles table parses cardiotone._mcmc's message: a change of its wording
    # must fail here, not silently empty the table
    import numpy as np

    from cardiotone import _mcmc

    adequacy = _load(ANALYSES / "10_model_adequacy.py")
    names = ["lam_sym", "lam_int", "T_int"]
    med = np.array([[2.0, 475.2, 0.7], [2.0, 0.6178, 0.7]])
    msg = _mcmc._disagreement(np.array([1.0, 1.83, 1.0]), med, np.array([-10.0, -23.2]), names,
                              3, ["0", "1"])  # fmt: skip
    assert msg.startswith("ensembles disagree")
    records = [
        {"record": "chf203", "group": "CHF", "history8_gauss": {"failed": [msg, "R-hat: 1.8"]}},
        {"record": "nsr001", "group": "healthy", "history8_gauss": {"failed": []}},
    ]
    table = adequacy.ensemble_disagreement(records, "history8_gauss")
    assert table.to_dict(orient="records") == [{
        "record": "chf203", "group": "CHF", "parameter": "lam_int", "rhat_between": 1.83,
        "ensemble_medians": "475.2, 0.6178", "ratio": 475.2 / 0.6178, "log_density_gap": 13.2,
    }]  # fmt: skip
    records[0]["history8_gauss"]["failed"] = ["ensembles disagree: in other words"]
    with pytest.raises(ValueError, match="unparsed convergence message"):
        adequacy.ensemble_disagreement(records, "history8_gauss")


def test_night_day_never_reuses_a_quick_runs_rows(tmp_path, monkeypatch):
    # a quick run writes into the same folder as a full one: its rows (and tracks, under names
    # of their own) must not stand in for a full run's records
    import pandas as pd

    night_day = _load(ANALYSES / "12_night_day.py")
    monkeypatch.setattr(night_day, "reusable_row", lambda row, script: True)  # code: not here
    values = {f"{q}_{part}": 1.0 for q in night_day.QUANTITIES for part in ("night", "day")}
    rows = [
        {"db": "nsrdb", "record": "16265", "quick": True, **values},
        {"db": "chf2db", "record": "chf201", "quick": False, **values},
        {"db": "nsr2db", "record": "nsr001", **values},  # a row from before the flag
    ]
    path = tmp_path / "records.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    kept = night_day.reusable_rows(path)
    assert [(r["db"], r["record"]) for r in kept] == [("chf2db", "chf201"), ("nsr2db", "nsr001")]
    assert night_day.reusable_rows(tmp_path / "absent.csv") == []
