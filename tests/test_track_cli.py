"""`cardiotone track`, its report (night band, segment-wise KS) and `cardiotone cohort --track`.

Runs are short windows on a coarse grid (1500 intervals, 12 points per axis): they test the
command, the folder rules and the report, not the trajectories (tests/test_tracking.py does).
The night band is checked on synthetic series with a known answer.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from cardiotone.cli import main
from cardiotone.track_report import tracking_night_band
from cardiotone.trackresult import Track, load_track

FAST = ["--model", "history-fixed", "--beats", "1500", "--grid", "12", "--no-progress"]


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    """One CLI track of nsr001's first 1500 intervals: its folder and its exit status."""
    out = tmp_path_factory.mktemp("track") / "nsr001"
    return out, main(["track", "nsr001", "--no-download", "--seed", "3", "--out", str(out), *FAST])


def test_track_writes_the_folder(tracked):
    out, code = tracked
    assert code == 0
    assert {p.name for p in out.iterdir()} == {"track.nc", "report.html", "track.json", "figures"}
    assert {p.name for p in (out / "figures").iterdir()} == {"track.png", "segment_ks.png"}
    tr = load_track(out / "track.nc")
    assert tr.rr.size == 1500 and tr.meta["settings"]["grid"] == 12
    summary = json.loads((out / "track.json").read_text())
    assert summary["record"] == "nsr2db/nsr001"
    assert summary["sigma"] == pytest.approx(tr.sigma)
    assert summary["static"] == pytest.approx(tr.static)
    assert summary["segment_ks"]["n_segments"] == len(tr.segment_ks())
    assert summary["segment_ks"]["share_inside"] == pytest.approx(tr.segment_ks()["inside"].mean())
    assert summary["night_band"]["rule"] == "lowest-hr"  # nsr2db headers give no start time
    assert summary["command"].startswith("cardiotone track nsr001")
    assert "--grid 12" in summary["command"] and "--seed 3" in summary["command"]
    assert summary["timings"]["track_s"] > 0 and "numpy" in summary["versions"]


def test_report_states_night_band_segment_share_and_identification(tracked):
    out, _ = tracked
    page = (out / "report.html").read_text()
    summary = json.loads((out / "track.json").read_text())
    assert '<p id="night-band">Night band by the lowest heart rate' in page
    n = summary["segment_ks"]["n_segments"]
    inside = round(summary["segment_ks"]["share_inside"] * n)
    assert f"{inside} of {n} segments of 1000 intervals" in page
    assert 'id="identification"' in page and "walk sd" in page
    for name in ("grid", "span", "fit_beats", "max_gap", "min_segment", "entropy (seed)"):
        assert f'<td class="l">{name}</td>' in page
    assert page.count("data:image/png;base64,") == 2


def test_rerun_into_the_folder_is_refused(tracked, capsys):
    out, _ = tracked
    before = (out / "track.json").read_bytes()
    code, _, err = _run(capsys, "track", "nsr001", "--no-download", "--out", str(out), *FAST)
    assert code == 2
    assert err.startswith("cardiotone: error: ") and err.count("\n") == 1
    assert "--force" in err and str(out) in err
    assert (out / "track.json").read_bytes() == before


def test_a_checkpoint_of_another_run_is_refused(tracked, tmp_path, capsys):
    # a folder holding a checkpoint resumes it; one of other arguments is refused, kept
    out = tmp_path / "run"
    out.mkdir()
    ckpt = out / "track.ckpt.npz"
    np.savez(ckpt, fingerprint=np.array("another run"), n_forward=0, n_backward=0, logml=0.0,
             impossible=0)  # fmt: skip
    code, _, err = _run(capsys, "track", "nsr001", "--no-download", "--out", str(out), *FAST)
    assert code == 2 and "another run" in err and err.count("\n") == 1
    assert ckpt.is_file() and not (out / "track.nc").exists()


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["track", "nsr999", "--no-download", "--out", "o"], "nsr999"),
        (["track", "nsr001", "--no-download", "--grid", "5", "--out", "o", *FAST[2:4]], "grid"),
        (["track", "nsr001", "--no-download", "--out", "/proc/no/such", *FAST], "/proc"),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = _run(capsys, *argv)
    assert code == 2
    assert err.startswith("cardiotone: error: ") and err.count("\n") == 1
    assert needle in err and "Traceback" not in err


def _series(rr, base_time=None, series_start_s=0.0) -> Track:
    rr = np.asarray(rr, dtype=float)
    n = rr.size
    meta = {"base_time": base_time, "series_start_s": series_start_s}
    return Track(np.cumsum(rr), rr, ("lam_vag",), np.full((1, n, 3), np.nan), np.full(n, np.nan),
                 np.array([[0, n]]), {}, {}, meta)  # fmt: skip


@pytest.mark.parametrize(
    "base, offset, expected_h",
    [
        ("08:04:00", 0.0, (15 + 56 / 60, 21 + 56 / 60)),  # nsr-like: the night mid-record
        ("02:00:00", 0.0, (0.0, 4.0)),  # after midnight: 0-4 h and 22-24 h, the longer kept
        ("21:00:00", 0.0, (3.0, 9.0)),
        ("23:00:00", 3600.0, (0.0, 6.0)),  # a window starting 1 h into the record
    ],
)
def test_night_band_by_the_clock_wraps_midnight(base, offset, expected_h):
    band = tracking_night_band(_series(np.ones(86400), base, offset))
    assert band["rule"] == "clock"
    assert (band["start_s"] / 3600, band["stop_s"] / 3600) == pytest.approx(expected_h)
    assert base in band["description"] and "00:00:00-06:00:00" in band["description"]


def test_night_band_falls_back_to_lowest_heart_rate():
    # 24 h at 75 beats/min with a 4-h dip to 50 beats/min from 10 h: the band is the dip
    t_end = np.cumsum(np.full(int(24 * 3600 / 0.8), 0.8))
    rr = np.where((t_end > 10 * 3600) & (t_end <= 14 * 3600), 1.2, 0.8)
    band = tracking_night_band(_series(rr))
    assert band["rule"] == "lowest-hr" and "no start time" in band["description"]
    assert band["start_s"] == pytest.approx(10 * 3600, abs=2.0)
    assert band["stop_s"] - band["start_s"] == pytest.approx(4 * 3600)
    # the clock night outside a short daytime window: lowest HR too; shorter than 4 h: all
    short = tracking_night_band(_series(np.ones(3600), "10:00:00"))
    assert short["rule"] == "lowest-hr" and "does not fall into" in short["description"]
    assert (short["start_s"], short["stop_s"]) == (0.0, 3600.0)


def test_cohort_track_writes_track_folders_and_the_table(tmp_path, capsys):
    out = tmp_path / "cohort"
    argv = ["cohort", "nsr2db", "--records", "nsr001", "nsr002", "--track", "--grid", "10",
            "--model", "history-fixed",
            "--beats", "1200", "--quiet", "--out", str(out)]  # fmt: skip
    code, stdout, err = _run(capsys, *argv)
    assert code == 0, err
    assert "2 records: 2 tracked, 0 skipped (complete), 0 failed" in stdout
    import pandas as pd

    table = pd.read_csv(out / "cohort.csv")
    assert list(table["record"]) == ["nsr001", "nsr002"]
    assert set(table["status"]) == {"fitted"}
    for _, row in table.iterrows():
        folder = out / "nsr2db" / row["record"]
        summary = json.loads((folder / "track.json").read_text())
        assert row["n_intervals"] == 1200 == load_track(folder / "track.nc").rr.size
        assert row["segment_ks_inside"] == pytest.approx(summary["segment_ks"]["share_inside"])
        assert row["sigma_lam_vag"] == pytest.approx(summary["sigma"]["lam_vag"])
        assert row["track_s"] > 0 and (folder / "report.html").is_file()
    assert "segment_ks_inside" in (out / "cohort.html").read_text()
    # rerun: both complete, skipped
    code, stdout, _ = _run(capsys, *argv)
    assert code == 0 and "0 tracked, 2 skipped" in stdout


def test_identification_names_the_rates_held_static_and_the_channel_label():
    # a jittered race tracking lam_int and the jitter: the page must say lam_sym and lam_vag
    # stayed at their static values, that P_vag moves only through the tracked pair, and that
    # the tracked rate's channel name is a label, not a measured tone
    from cardiotone.track_report import _identified

    n = 50
    meta = {
        "tracked": ["lam_int", "jitter"],
        "grid": {"lam_int": [1.0, 100.0, 40], "jitter": [0.001, 0.1, 40]},
        "edge_mass": {"lam_int": {"low": 0.67, "high": 0.0}, "jitter": {"low": 0.0, "high": 0.0}},
        "settings": {"max_gap": 30.0},
        "impossible_intervals": 0,
        "long_gaps": [],
    }
    tr = Track(np.arange(1.0, n + 1), np.ones(n), ("lam_int", "jitter", "P_vag"),
               np.full((3, n, 3), np.nan), np.full(n, np.nan), np.array([[0, n]]),
               {"lam_sym": 978.7, "lam_vag": 1.585, "T_sym": 0.757},
               {"lam_int": 7e-4, "jitter": 0.043}, meta)  # fmt: skip
    lines = _identified(tr)["lines"]
    held = [x for x in lines if x.startswith("Not tracked:")]
    assert len(held) == 1
    assert "lam_sym = 978.7 /s, lam_vag = 1.585 /s, held at their static" in held[0]
    assert "P_vag moves only through the tracked lam_int and jitter." in held[0]
    label = [x for x in lines if x.startswith("The tracked rate lam_int is")]
    assert len(label) == 1 and "not a measured sympathetic or vagal tone" in label[0]
    assert any(x.startswith("lam_int: for 67% of the tracked intervals") for x in lines)
    # a track of the nerve rates themselves (no jitter): only lam_int is held, no nerve line
    meta2 = dict(meta, tracked=["lam_sym", "lam_vag"])
    meta2["edge_mass"] = {k: {"low": 0.0, "high": 0.0} for k in ("lam_sym", "lam_vag")}
    meta2["grid"] = {k: [0.1, 10.0, 40] for k in ("lam_sym", "lam_vag")}
    sigma2 = {"lam_sym": 0.01, "lam_vag": 0.01}
    tr2 = Track(tr.time_s, tr.rr, ("lam_sym", "lam_vag", "P_vag"), tr.quantiles, tr.u,
                tr.segments, {"lam_int": 2.0}, sigma2, meta2)  # fmt: skip
    lines2 = _identified(tr2)["lines"]
    assert [x for x in lines2 if x.startswith("Not tracked:")] == [
        "Not tracked: lam_int = 2 /s, held at their static estimates through the whole record. "
        "P_vag moves only through the tracked lam_sym and lam_vag."
    ]
    assert not any("says nothing about" in x for x in lines2)
