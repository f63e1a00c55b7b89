"""The verdicts of RESULTS.md come from stated rules applied to the numbers shown: each rule
gives every verdict it can give on suitable numbers, and on the recorded outputs the verdict
is the one its numbers imply."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pandas as pd
import pytest

ANALYSES = Path(__file__).resolve().parents[1] / "analyses"
OUTPUT = ANALYSES / "output"


def _load(name: str):
    path = ANALYSES / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"verdicts_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(ANALYSES))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ANALYSES))
    return module


@pytest.fixture(scope="module")
def run_all():
    return _load("run_all")


PAPER = (0.5799, 0.4682, 0.4492, 0.4985, 0.5609, 0.4684)


def _six_summary(root: Path, means, percentiles):
    cases = [
        {"N": 1000, "estimator": est, "generator": "pooled", "thresholds": "fixed",
         "mean": m, "paper": p, "paper_percentile": q, "paper_in_95": 2.5 <= q <= 97.5,
         "sd": 0.03}
        for est in ("rs_plain", "rs_corrected", "dfa")
        for m, p, q in zip(means, PAPER, percentiles, strict=True)
    ]  # fmt: skip
    folder = root / "03_hurst_generators"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "summary.json").write_text(json.dumps({"lengths": [1000], "cases": cases}))


def test_claim_six_can_hold_and_fail(run_all, tmp_path):
    """Six paper values typical of their cases, whose means spread like the paper's: holds;
    the same values as scatter around cases that do not differ: does not hold."""
    _six_summary(tmp_path, PAPER, [50, 40, 60, 45, 55, 50])
    assert run_all.claim_six(tmp_path)[1] == run_all.HOLDS
    _six_summary(tmp_path, [0.5] * 6, [97, 20, 5, 48, 90, 20])
    _, verdict, text = run_all.claim_six(tmp_path)
    assert verdict == run_all.FAILS and "rule:" in text and "reproduced" in text
    _six_summary(tmp_path, PAPER, [99.9, 40, 60, 45, 55, 50])  # one value beyond its case
    assert run_all.claim_six(tmp_path)[1] == run_all.FAILS


def test_claim_six_on_the_recorded_outputs(run_all):
    """Corrected R/S at N = 1000 reproduces the six values (5 of 6 inside, Bonferroni p 0.12),
    but the case means spread 0.008 against the paper's 0.131: does not hold, by the rule."""
    _, verdict, text = run_all.claim_six(OUTPUT)
    assert verdict == run_all.FAILS
    assert "N = 1000, rs_corrected: paper's value inside the 2.5-97.5% replicate range in 5/6 " \
        "cases, Bonferroni p 0.12 (reproduced)" in text  # fmt: skip


def test_claim_histogram_states_its_rule(run_all):
    _, verdict, text = run_all.claim_histogram(OUTPUT)
    assert verdict == run_all.UNDECIDED and text.startswith("rule: numbers reported for a")


def test_feedback_verdicts_count_only_what_they_show():
    """A claim that holds on plain R/S only does not hold (plain R/S is neither counted nor
    shown); on the recorded table, 'both nerves cut ~0.5' holds: 4 of 4 shown rows say yes."""
    sweeps = _load("04_feedback_sweeps")
    rows = [
        {"lam_int": li, "claim": "c", "estimator": sweeps.LABEL[e], "holds": e == "rs_plain",
         "numbers": f"{e} numbers"}
        for li in (5.481, 1.0) for e in sweeps.ESTIMATORS
    ]  # fmt: skip
    (out,) = sweeps.verdicts(pd.DataFrame(rows))
    assert out["verdict"] == "does not hold" and "holds in 0 of 4" in out["numbers"]
    assert "rs_plain numbers" not in out["numbers"]
    recorded = sweeps.verdicts(pd.read_csv(OUTPUT / "04_feedback_sweeps" / "claims.csv"))
    both = next(c for c in recorded if c["claim"].startswith("both nerves cut"))
    assert both["verdict"] == "holds" and both["numbers"].count(": yes") == 4


def test_sbc_verdict_rule():
    common = _load("_common")
    assert common.sbc_verdict(0.3, 0) == "holds"
    assert common.sbc_verdict(0.3, 33, 0.027) == "cannot be decided"  # converged-only p decides
    assert common.sbc_verdict(0.3, 0, 0.004) == "does not hold"
    assert common.sbc_verdict(0.005, 0) == "does not hold"


def test_claim_calibration_reports_convergence(run_all):
    """The recorded SBC (most fits stopped unconverged) is not 'holds'; the text gives each
    model's recorded unconverged count and says the feedback SBC skipped the censored
    likelihood."""
    _, verdict, text = run_all.claim_calibration(OUTPUT)
    summary = json.loads((OUTPUT / "06_calibration" / "summary.json").read_text())
    counts = [m["unconverged_fits"] for m in summary["models"].values()]
    assert len(counts) == 2 and min(counts) > 0
    assert verdict == run_all.UNDECIDED
    for n in counts:
        assert f"{n} stopped unconverged" in text
    assert "censored feedback likelihood that every real-data fit uses is NOT calibrated" in text


def test_claim_feedback_applies_the_rule_to_the_recorded_table(run_all):
    _, verdict, text = run_all.claim_feedback(OUTPUT)
    assert "both nerves cut gives ~0.5 (paper 0.4996): holds (holds in 4 of 4" in text
    assert "R/S plain" not in text
    assert verdict == run_all.FAILS  # 'H rises toward 1 at SYM = 1' holds in 0 of 4


def _adequacy_summary(root: Path, *, records=83, both=0.93, edge=0.0, ahead=59, shares=None):
    shares = shares or {"lam_sym": 0.07, "lam_vag": 0.12, "P_vag": 0.17, "jitter": 0.96}
    folder = root / "10_model_adequacy"
    folder.mkdir(parents=True, exist_ok=True)
    summary = {
        "records": records, "records_planned": 83, "loo_winners": {},
        "history_ahead_of_igar": {"ahead": ahead, "n": records},
        "models": [{"model": "history8_gauss", "windows": records, "both_inside": both,
                    "tone_at_prior_edge": edge}],
        "tones": [{"model": "history8_gauss", "quantity": q, "share_identified": v}
                  for q, v in shares.items()],
    }  # fmt: skip
    (folder / "summary.json").write_text(json.dumps(summary))


def test_claim_adequacy_rule(run_all, tmp_path):
    """The adequacy goal: both bands on >= 90%, no prior edge, LOO ahead of IG-AR on half."""
    _adequacy_summary(tmp_path)
    assert run_all.claim_adequacy(tmp_path)[1] == run_all.HOLDS
    _adequacy_summary(tmp_path, ahead=41)  # behind IG-AR on more than half
    assert run_all.claim_adequacy(tmp_path)[1] == run_all.FAILS
    _adequacy_summary(tmp_path, both=0.89)
    assert run_all.claim_adequacy(tmp_path)[1] == run_all.FAILS
    _adequacy_summary(tmp_path, edge=0.01)
    assert run_all.claim_adequacy(tmp_path)[1] == run_all.FAILS
    _adequacy_summary(tmp_path, records=55)
    assert run_all.claim_adequacy(tmp_path)[1] == run_all.UNDECIDED
    _adequacy_summary(tmp_path, both=0.5)  # a variant passing on the few windows it was fitted to
    summary = json.loads((tmp_path / "10_model_adequacy" / "summary.json").read_text())
    summary["models"].append({"model": "history8_gauss_rf", "windows": 8, "both_inside": 1.0,
                              "tone_at_prior_edge": 0.0})  # fmt: skip
    (tmp_path / "10_model_adequacy" / "summary.json").write_text(json.dumps(summary))
    assert run_all.claim_adequacy(tmp_path)[1] == run_all.FAILS


def test_claim_identified_rule(run_all, tmp_path):
    """Passing time rescaling is not identifying the channel tones: a separate verdict."""
    _adequacy_summary(tmp_path)
    _, verdict, text = run_all.claim_identified(tmp_path)
    assert verdict == run_all.FAILS and "lam_vag 12%" in text and "jitter 96%" in text
    _adequacy_summary(tmp_path, shares={"lam_sym": 0.9, "lam_vag": 0.95, "P_vag": 1.0})
    assert run_all.claim_identified(tmp_path)[1] == run_all.HOLDS
    _adequacy_summary(tmp_path, records=55, shares={"lam_sym": 1, "lam_vag": 1, "P_vag": 1})
    assert run_all.claim_identified(tmp_path)[1] == run_all.UNDECIDED
