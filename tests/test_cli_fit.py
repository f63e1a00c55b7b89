"""The user-facing commands: fit, report, compare, simulate, hurst, demo (tiny sampler settings)."""

from __future__ import annotations

import io
import json
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest

from cardiotone.cli import main
from cardiotone.textfiles import load_rr_file
from cardiotone.workflow import DEMO_TRUTH

TINY = ["--walkers", "12", "--chains", "2", "--max-steps", "200", "--quiet"]
PARAMS = [f"--param={k}={v}" for k, v in DEMO_TRUTH.items()]


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def sim_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("sim") / "sim.csv"
    assert main(["simulate", "--model", "constant", *PARAMS, "-n", "400", "--seed", "5",
                 "--out", str(path)]) == 0  # fmt: skip
    return path


@pytest.fixture(scope="module")
def fitted(sim_csv, tmp_path_factory):
    """One tiny fit: its folder and what it printed on stdout and stderr."""
    out = tmp_path_factory.mktemp("runs") / "a"
    stdout, stderr = io.StringIO(), io.StringIO()
    with redirect_stdout(stdout), redirect_stderr(stderr):
        code = main(["fit", str(sim_csv), "--seed", "1", "--out", str(out), *TINY])
    assert code == 0
    return out, stdout.getvalue(), stderr.getvalue()


@pytest.fixture(scope="module")
def run_dir(fitted):
    return fitted[0]


def test_simulate_writes_a_readable_csv(sim_csv):
    rr = load_rr_file(sim_csv, resolution=1 / 128)
    assert len(rr) == 400
    assert np.allclose(rr.rr * 128, np.round(rr.rr * 128), atol=1e-6)  # 128 Hz like nsr2db
    lam = np.array([DEMO_TRUTH[f"lam_{c}"] for c in ("sym", "int", "vag")])
    T = np.array([DEMO_TRUTH[f"T_{c}"] for c in ("sym", "int", "vag")])
    mean = (1 + lam @ T) / lam.sum()  # [30]
    assert rr.rr.mean() == pytest.approx(mean, abs=4 * rr.rr.std() / np.sqrt(400))
    assert sim_csv.read_text().startswith("# cardiotone simulate")


def test_fit_writes_the_run_folder(run_dir):
    names = {p.name for p in run_dir.iterdir()}
    assert {"fit.nc", "summary.csv", "report.html", "report.json", "figures"} <= names
    assert len(list((run_dir / "figures").glob("*.png"))) == 8
    content = json.loads((run_dir / "report.json").read_text())
    assert content["reproducibility"]["command"].startswith("cardiotone fit ")
    assert "--seed 1" in content["reproducibility"]["command"]


def test_fit_prints_tones_and_report_path(fitted):
    run, out, err = fitted
    lines = out.splitlines()
    assert lines[0].split()[:2] == ["quantity", "median"]
    assert any(ln.startswith("lam_sym") and "spikes/s" in ln for ln in lines)
    assert any(ln.startswith("T_vag") and ln.rstrip().endswith("ms") for ln in lines)
    assert lines[-1] == f"report: {run / 'report.html'}"
    # an unconverged tiny run says so in one line per warning, never a traceback
    assert all(ln.startswith("cardiotone: warning: ") for ln in err.splitlines())


def test_fit_refuses_a_non_empty_folder(sim_csv, run_dir, capsys):
    before = (run_dir / "report.json").read_bytes()
    code, out, err = _run(capsys, "fit", str(sim_csv), "--out", str(run_dir), *TINY)
    assert code == 2
    assert err.count("\n") == 1 and "--force" in err and str(run_dir) in err
    assert (run_dir / "report.json").read_bytes() == before


def test_fit_resume_continues_the_stored_run(sim_csv, run_dir, capsys):
    from cardiotone.inference import load_fit

    before = load_fit(run_dir / "fit.nc").draws()
    code, _, err = _run(capsys, "fit", str(sim_csv), "--seed", "1", "--out", str(run_dir),
                        "--resume", *TINY)  # fmt: skip
    assert code == 0, err
    after = load_fit(run_dir / "fit.nc").draws()
    np.testing.assert_array_equal(after, before)  # the stored run had ended: same draws


def test_report_rebuilds_from_fit_nc(run_dir, capsys):
    (run_dir / "report.html").unlink()
    for p in (run_dir / "figures").glob("*.png"):
        p.unlink()
    code, out, _ = _run(capsys, "report", str(run_dir))
    assert code == 0 and out.strip() == f"report: {run_dir / 'report.html'}"
    assert (run_dir / "report.html").stat().st_size > 10_000
    assert len(list((run_dir / "figures").glob("*.png"))) == 8


def test_compare_prints_and_writes_loo_table(sim_csv, run_dir, tmp_path, capsys):
    other = tmp_path / "c"
    assert main(["fit", str(sim_csv), "--seed", "3", "--out", str(other), *TINY]) == 0
    capsys.readouterr()
    table = tmp_path / "loo.csv"
    code, out, _ = _run(capsys, "compare", str(run_dir), str(other), "--out", str(table))
    assert code == 0
    assert "elpd" in out and "a" in out and "c" in out
    text = table.read_text()
    assert "elpd" in text.splitlines()[0] and len(text.splitlines()) == 3


def test_hurst_matches_the_library(sim_csv, capsys):
    from cardiotone.checks.fractal import dfa, hurst_rs

    rr = load_rr_file(sim_csv).rr
    for method, expected in (
        ("rs", hurst_rs(rr).H),
        ("rs-corrected", hurst_rs(rr, corrected=True).H),
        ("dfa", dfa(rr).alpha),
    ):
        code, out, _ = _run(capsys, "hurst", str(sim_csv), "--method", method)
        assert code == 0
        assert f"= {float(expected):.4f}" in out


def test_demo_shows_truth_against_posterior(tmp_path, capsys):
    out = tmp_path / "demo"
    code, text, _ = _run(capsys, "demo", "--beats", "300", "--out", str(out), *TINY)
    assert code == 0 and text.splitlines()[-1] == f"report: {out / 'report.html'}"
    content = json.loads((out / "report.json").read_text())
    rows = content["posterior"]["rows"]
    for name, value in DEMO_TRUTH.items():
        f = 1e3 if name.startswith("T_") else 1.0
        assert rows[name]["truth"] == pytest.approx(value * f)
    assert "truth in HDI" in (out / "report.html").read_text()
    assert json.loads((out / "truth.json").read_text()) == DEMO_TRUTH


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["fit", "nsr999", "--no-download"], "nsr999"),
        (["fit", "nsr001", "--beats", "5", "--no-download"], "5"),
        (["simulate", "--param", "lam_sym=2", "-n", "10", "--out", "x.csv"], "missing"),
        (["simulate", *PARAMS, "--param", "bogus=1", "-n", "10", "--out", "x.csv"], "bogus"),
        (["simulate", "--param", "lam_sym", "-n", "10", "--out", "x.csv"], "name=value"),
        (["simulate", *PARAMS, "--param", "T_sym=abc", "-n", "10", "--out", "x.csv"], "abc"),
        (["simulate", *PARAMS, "-n", "10", "--fs", "-1", "--out", "x.csv"], "--fs"),
        (["report", "no/such/folder"], "fit.nc"),
        (["compare", "no/such/folder"], "two"),
        (["compare", "no/such/a", "no/such/b"], "fit.nc"),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _run(capsys, *argv)
    assert code == 2
    assert err.startswith("cardiotone: error: ") and err.count("\n") == 1
    assert needle in err
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("command", ["fit", "report", "compare", "simulate", "hurst", "demo"])
def test_help_has_an_example(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "example:" in out and f"cardiotone {command}" in out
