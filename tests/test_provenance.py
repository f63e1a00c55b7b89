"""Recorded outputs say which code made them: RESULTS.md and benchmarks/results.md carry a
STALE banner exactly when their outputs were made by a src/ other than the one checked out."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))
import provenance  # noqa: E402

sys.path.remove(str(REPO / "tools"))

CURRENT = provenance.code_state()
in_git = pytest.mark.skipif(CURRENT["src_tree"] is None, reason="not a git checkout")


def _run_all():
    path = REPO / "analyses" / "run_all.py"
    spec = importlib.util.spec_from_file_location("provenance_run_all", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_fresh_only_for_the_same_clean_src_tree():
    now = {"commit": "a" * 40, "src_tree": "t1", "src_dirty": False}
    assert provenance.is_fresh(dict(now, commit="b" * 40), now)  # other commit, same src/
    assert not provenance.is_fresh(dict(now, src_tree="t0"), now)  # src/ changed since
    assert not provenance.is_fresh(dict(now, src_dirty=True), now)  # uncommitted src/ then
    assert not provenance.is_fresh(None, now)  # nothing recorded


def test_mark_adds_and_drops_the_banner(tmp_path):
    f = tmp_path / "results.md"
    old = {"commit": "c" * 40, "src_tree": "t0", "src_dirty": False}
    now = {"commit": "d" * 40, "src_tree": "t1", "src_dirty": False}
    f.write_text(f"# Bench\n\n{provenance.stamp_line(old)}\n\n| a |\n")
    assert provenance.mark(f, now)
    text = f.read_text()
    assert text.splitlines()[2].startswith(provenance.STALE_MARK) and "git cccccccccc" in text
    assert provenance.mark(f, now) and f.read_text() == text  # idempotent
    f.write_text(text.replace("t0", "t1"))
    assert not provenance.mark(f, now) and provenance.STALE_MARK not in f.read_text()


def test_dependencies_follow_imports_and_nothing_else(tmp_path):
    """The static closure holds every src/ module that importing the code loads (checked in a
    fresh interpreter: the independent route), and leaves out modules it never imports."""
    import subprocess

    probe = (
        "import sys, cardiotone.tracking, cardiotone.signals.detect; "
        "print('\\n'.join(m.__file__ for n, m in sys.modules.items() "
        "if n.startswith('cardiotone') and getattr(m, '__file__', None)))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    loaded = {Path(f).resolve().relative_to(REPO).as_posix() for f in out.stdout.split()}
    script = tmp_path / "probe.py"
    script.write_text("import cardiotone.tracking\nimport cardiotone.signals.detect\n")
    deps = provenance.dependencies([script])
    assert loaded <= deps, sorted(loaded - deps)
    cohort = provenance.dependencies([REPO / "analyses" / "05_cohort.py"])
    assert "src/cardiotone/inference.py" in cohort and "src/cardiotone/models/feedback.py" in cohort
    assert not {"src/cardiotone/tracking.py", "src/cardiotone/signals/detect.py"} & cohort
    # models are imported one by one (the package is lazy): a ConstantRates user does not
    # depend on the race with history, a user of cardiotone.models.HistoryRates does
    assert "src/cardiotone/models/history.py" not in cohort
    script.write_text("import cardiotone\nm = cardiotone.models.HistoryRates()\n")
    assert "src/cardiotone/models/history.py" in provenance.dependencies([script])
    script.write_text("from cardiotone import models\nm = models.HistoryRates()\n")
    assert "src/cardiotone/models/history.py" in provenance.dependencies([script])
    # a script that uses another's code or outputs (RUN_AFTER, loaded by path) depends on it
    (tmp_path / "10_other.py").write_text("import cardiotone.tracking\n")
    script.write_text('RUN_AFTER = "10_other"\nimport cardiotone.signals.detect\n')
    deps = provenance.dependencies([script])
    assert {"src/cardiotone/tracking.py", "src/cardiotone/signals/detect.py"} <= deps
    script.write_text("import cardiotone.signals.detect\n")
    assert "src/cardiotone/tracking.py" not in provenance.dependencies([script])


def test_docstrings_and_comments_are_not_code():
    """A change to docstrings, comments or layout leaves an output fresh; a change to any
    statement, a string a statement uses included, does not."""
    src = '"""Module."""\nX = 1\n\n\ndef f(a):\n    """Doc."""\n    return a + X  # sum\n'
    same = [
        src.replace('"""Doc."""', '"""Another doc,\n    on two lines."""'),
        src.replace("# sum", "# the sum").replace('"""Module."""', ""),
        src.replace("return a + X", "return (a\n            + X)"),
    ]
    assert all(provenance.code_of(s) == provenance.code_of(src) for s in same)
    changed = [
        src.replace("X = 1", "X = 2"),
        src.replace("return a + X", "return X + a"),
        src.replace('    """Doc."""\n', '    """Doc."""\n    print("Doc.")\n'),
        src.replace('"""Module."""', 'NAME = "Module."'),
    ]
    assert all(provenance.code_of(s) != provenance.code_of(src) for s in changed)
    assert provenance.code_of('def f():\n    """Only a docstring."""\n') == provenance.code_of(
        "def f():\n    pass\n"
    )
    assert provenance.code_of(None) is None


@in_git
def test_fresh_unless_a_used_file_changed_since_the_recorded_commit():
    """An output made before the last src/ commit that changed code is stale for a dependency
    changed since and fresh for a file that was not."""
    commits = (provenance._git("log", "-20", "--format=%H", "--", "src") or "").split()
    parent, changed = None, None
    for commit in commits:
        parent = provenance._git("rev-parse", f"{commit}^")
        changed = provenance.changed_since(parent)
        if changed:
            break
    if not changed:
        pytest.skip("no src/ history in this clone")
    untouched = sorted(
        f.relative_to(REPO).as_posix()
        for f in (REPO / "src" / "cardiotone").rglob("*.py")
        if f.relative_to(REPO).as_posix() not in changed
    )
    rec = {"commit": parent, "src_tree": "t-old", "src_dirty": False}
    hit = sorted(changed)[0]
    why = provenance.staleness(rec, CURRENT, {hit, *untouched[:3]})
    assert why is not None and hit.removeprefix("src/cardiotone/") in why
    assert provenance.is_fresh(rec, CURRENT, set(untouched[:3]))
    assert not provenance.is_fresh(rec, CURRENT)  # without deps: any src/ change counts
    assert not provenance.is_fresh(dict(rec, src_dirty=True), CURRENT, set(untouched[:3]))
    assert not provenance.is_fresh(dict(rec, commit="0" * 40), CURRENT, set(untouched[:3]))


@in_git
def test_results_md_banner_matches_the_recorded_code():
    """Every analysis whose provenance.json does not match the checked-out src/ is named in
    RESULTS.md's STALE banner; with none, there is no banner. Fix: rerun the analyses, or
    `python analyses/run_all.py --report-only` to refresh the banner."""
    stale = _run_all().stale_outputs(REPO / "analyses" / "output", CURRENT)
    text = (REPO / "analyses" / "RESULTS.md").read_text()
    lines = [ln for ln in text.splitlines() if ln.startswith(provenance.STALE_MARK)]
    hint = "run `python analyses/run_all.py --report-only` (or `make analyses`)"
    if not stale:
        assert not lines, f"RESULTS.md says stale but every output is current; {hint}"
        return
    assert lines, f"outputs of {sorted(stale)} are older than src/ but unmarked; {hint}"
    missing = [k for k in stale if k not in lines[0]]
    assert not missing, f"stale but not named in the banner: {missing}; {hint}"


@in_git
def test_benchmark_results_banners_match_the_recorded_code():
    """Each module's section of benchmarks/results.md has a STALE banner exactly when a src/
    file that module uses changed since the code its section records."""
    _, sections = provenance.split_sections((REPO / "benchmarks" / "results.md").read_text())
    assert sections, "benchmarks/results.md has no module sections; run `make bench`"
    hint = (
        "run `python benchmarks/run.py --write --only NAME`, "
        "or `python tools/provenance.py benchmarks/results.md`"
    )
    for name, body in sections.items():
        stale = not provenance.is_fresh(
            provenance.read_stamp(body), CURRENT, provenance.bench_dependencies(name)
        )
        has = any(ln.startswith(provenance.STALE_MARK) for ln in body.splitlines())
        assert has == stale, (
            f"{name}: " + ("stale" if stale else "fresh") + f", banner {has}; {hint}"
        )


def test_a_bench_run_replaces_only_its_own_section(tmp_path):
    """``run.py --write --only NAME`` rewrites NAME's section and keeps the others with their
    own stamps and banners; each section is judged by its own stamp."""
    spec = importlib.util.spec_from_file_location("bench_run", REPO / "benchmarks" / "run.py")
    run = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run)
    from _harness import Figure

    out = tmp_path / "results.md"
    old = {"commit": "c" * 40, "src_tree": "t0", "src_dirty": False}
    now = {"commit": "d" * 40, "src_tree": "t1", "src_dirty": False}
    fig = Figure("a figure", 1.5, None, None, "none", None)
    run.write_section(out, "bench_b", [fig], old, quick=False)
    run.write_section(out, "bench_a", [Figure("other", 2.0, None, None, "none", None)], now, True)
    _, sections = provenance.split_sections(out.read_text())
    assert list(sections) == ["bench_a", "bench_b"]
    assert provenance.read_stamp(sections["bench_b"]) == old and "a figure" in sections["bench_b"]
    assert (
        provenance.read_stamp(sections["bench_a"]) == now and "(quick sizes)" in sections["bench_a"]
    )
    marked = provenance.mark_sections(out, now, deps_of=lambda name: None)
    assert marked == {"bench_a": False, "bench_b": True}
    _, sections = provenance.split_sections(out.read_text())
    assert provenance.STALE_MARK in sections["bench_b"] and "git cccccccccc" in sections["bench_b"]
    assert provenance.STALE_MARK not in sections["bench_a"]
    run.write_section(out, "bench_b", [fig], now, quick=False)  # refreshed: banner gone
    assert provenance.mark_sections(out, now, deps_of=lambda name: None) == {
        "bench_a": False,
        "bench_b": False,
    }
    assert provenance.STALE_MARK not in out.read_text()


def test_analysis_runs_record_their_code(tmp_path):
    run_all = _run_all()
    folder = tmp_path / "03_hurst_generators"
    entry = run_all.run(REPO / "analyses" / "03_hurst_generators.py", folder, quick=True)
    assert entry["status"] == "ok"
    rec = json.loads((folder / run_all.PROVENANCE).read_text())
    assert {k: rec[k] for k in CURRENT} == CURRENT and rec["quick"] is True


def test_run_passes_script_args_and_logs_them(tmp_path):
    """``run_all --script-args`` reaches the script's argv after ``--out`` and is logged."""
    run_all = _run_all()
    script = tmp_path / "99_probe.py"
    script.write_text(
        "import json, pathlib\n"
        "def main(argv):\n"
        "    pathlib.Path(argv[1] + '.argv.json').write_text(json.dumps(argv))\n"
    )
    out = tmp_path / "out"
    out.mkdir()
    entry = run_all.run(script, out, quick=False, extra=("--summary-only",))
    assert entry["status"] == "ok" and entry["args"] == ["--summary-only"]
    assert json.loads((tmp_path / "out.argv.json").read_text()) == [
        "--out",
        str(out),
        "--summary-only",
    ]


@in_git
def test_summaries_leave_out_what_changed_code_made():
    """The summaries of 05 and 10 count only the cached results made by the code now (as a
    resumed run recomputes the others): a part or model stamped by unknown code is left out,
    and 05's feedback part goes with a stale window fit (it is compared by its LOO terms)."""
    run_all = _run_all()
    cohort = run_all.load(REPO / "analyses" / "05_cohort.py")
    common = sys.modules["_common"]
    old = {"commit": "0" * 40, "src_tree": "t-old", "src_dirty": False}
    now = common.code_stamp()
    res = {
        "record": "x",
        "fractal": {"code": now},
        "window": {"code": old},
        "feedback": {"code": now},
    }
    assert set(cohort.without_stale(res)) == {"record", "fractal"}
    res["window"] = {"code": now}
    assert set(cohort.without_stale(res)) == set(res)
    adequacy = run_all.load(REPO / "analyses" / "10_model_adequacy.py")
    res = {"record": "x", "constant": {"code": now}, "igar9": {"code": old}, "pointprocess": {}}
    assert set(adequacy.fresh(res)) == {"record", "constant"}


@in_git
def test_a_resumed_analysis_recomputes_what_changed_code_made(tmp_path):
    """05_cohort's resume keeps a cached part made by the current src/ and recomputes one
    made by a commit git does not know; the recomputed part carries the current stamp."""
    run_all = _run_all()
    cohort = run_all.load(REPO / "analyses" / "05_cohort.py")
    common = sys.modules["_common"]
    stale = {"commit": "0" * 40, "src_tree": "t-old", "src_dirty": False}
    key = cohort.settings_key(True)
    folder = tmp_path / "records"
    folder.mkdir()
    common.write_json(
        folder / "nsr001.json",
        {
            "settings": key,
            "fractal": {"marker": 1, "code": stale},
            "window": {"marker": 2, "code": common.code_stamp()},
        },
    )
    job = ("nsr001", str(folder), key, ("fractal", "window"), str(tmp_path / "cache"))
    res = cohort.record_job(job)
    assert "error" not in res, res.get("error")
    assert "marker" not in res["fractal"] and res["fractal"]["code"] == CURRENT
    assert res["window"]["marker"] == 2  # made by this code: reused, not refitted


@in_git
def test_a_resumed_window_part_without_its_loo_cache_is_redone(tmp_path, monkeypatch):
    """05_cohort keeps the window fit's pointwise LOO terms in a cache that is not committed;
    a record resumed on another machine, with its window part stamped but that cache gone,
    redoes the window part before the feedback comparison reads it (chf216 failed on it).
    The parts are stand-ins that record their calls: what is tested is the resume logic."""
    run_all = _run_all()
    cohort = run_all.load(REPO / "analyses" / "05_cohort.py")
    common = sys.modules["_common"]
    calls = []

    def window(rec, seed, quick, cache):
        calls.append("window")
        np.savez(cache / f"{rec.record}_constant_loo.npz", interval=[0], elpd=[0.0])
        return {"marker": 3}

    def feedback(rec, seed, quick, cache):
        calls.append("feedback")
        assert (cache / f"{rec.record}_constant_loo.npz").is_file()
        return {"marker": 4}

    monkeypatch.setitem(cohort.PARTS, "window", window)
    monkeypatch.setitem(cohort.PARTS, "feedback", feedback)
    key = cohort.settings_key(True)
    folder, cache = tmp_path / "records", tmp_path / "cache"
    folder.mkdir()
    stamped = {"settings": key, "window": {"marker": 2, "code": common.code_stamp()}}
    common.write_json(folder / "nsr001.json", stamped)
    job = ("nsr001", str(folder), key, ("window", "feedback"), str(cache))
    res = cohort.record_job(job)
    assert "error" not in res, res.get("error")
    assert calls == ["window", "feedback"] and res["window"]["marker"] == 3
    calls.clear()  # with the cache present, a stamped window part is reused
    common.write_json(folder / "nsr001.json", stamped)
    res = cohort.record_job(job)
    assert calls == ["feedback"] and res["window"]["marker"] == 2
    calls.clear()  # both parts made by changed code: each redone once (it raised KeyError)
    old = {"commit": "0" * 40, "src_tree": "t-old", "src_dirty": False}
    both = {"settings": key, "window": {"code": old}, "feedback": {"code": old}}
    common.write_json(folder / "nsr001.json", both)
    res = cohort.record_job(job)
    assert calls == ["window", "feedback"] and res["feedback"]["marker"] == 4, res


@in_git
def test_csv_rows_reusable_only_when_stamped_by_current_code(tmp_path):
    import pandas as pd

    run_all = _run_all()
    run_all.load(REPO / "analyses" / "15_rounded_coverage.py")
    common = sys.modules["_common"]
    script = REPO / "analyses" / "15_rounded_coverage.py"
    rows = [
        {"replicate": 0, **common.stamp_columns()},
        {"replicate": 1, **common.stamp_columns(), "code_src_dirty": True},
        {"replicate": 2, **common.stamp_columns(), "code_commit": "0" * 40, "code_src_tree": "x"},
    ]
    pd.DataFrame([*rows, {"replicate": 3}]).to_csv(tmp_path / "fits.csv", index=False)
    back = pd.read_csv(tmp_path / "fits.csv").to_dict(orient="records")  # numpy.bool_, NaN
    assert [common.reusable_row(r, script) for r in back] == [True, False, False, False]
    assert not common.reusable(None, script)


@in_git
def test_a_checkpoint_made_by_changed_code_is_dropped(tmp_path):
    """06_calibration's SBC checkpoints (committed between sessions) are kept while their
    stamp is the current code's and dropped, then stamped afresh, when it is not."""
    run_all = _run_all()
    run_all.load(REPO / "analyses" / "06_calibration.py")
    common = sys.modules["_common"]
    script = REPO / "analyses" / "06_calibration.py"
    ckpt, stamp = tmp_path / "sbc.ckpt.npz", tmp_path / "sbc.code.json"
    ckpt.write_bytes(b"fits")
    common.write_json(stamp, common.code_stamp())
    common.drop_stale(stamp, ckpt, script=script)
    assert ckpt.read_bytes() == b"fits"
    common.write_json(stamp, {"commit": "0" * 40, "src_tree": "t-old", "src_dirty": False})
    common.drop_stale(stamp, ckpt, script=script)
    assert not ckpt.exists() and common.read_json(stamp) == CURRENT
    ckpt.write_bytes(b"fits")
    stamp.unlink()
    common.drop_stale(stamp, ckpt, script=script)  # no stamp: not reusable
    assert not ckpt.exists() and common.read_json(stamp) == CURRENT
