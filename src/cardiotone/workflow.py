"""Runs into folders: what the ``cardiotone fit / report / compare / simulate / demo`` commands do.

A fit folder holds ``fit.nc`` (the posterior DataTree), ``summary.csv``, ``report.html``,
``report.json``, ``figures/*.png``, the sampler's ``run.h5`` (emcee backend, so that an
interrupted run can be resumed) and, for simulated data, ``truth.json``. Every file is written
atomically (temporary file, then rename).

A track folder (``cardiotone track``, :func:`run_track`) holds ``track.nc`` (the
:class:`~cardiotone.tracking.Track`), ``report.html``, ``track.json`` and ``figures/*.png``;
while the run is under way also ``track.ckpt.npz``, its checkpoint. The rule: a folder that
is absent or empty is written; one holding a checkpoint is resumed (the same arguments
continue the killed run; other arguments are refused, as the checkpoint belongs to another
run); any other non-empty folder is refused unless ``force``, which starts afresh. The
checkpoint is removed when the run completes, so a finished folder is not rerun by mistake.
(``cardiotone fit`` asks for ``--resume`` instead: its sampler can also be extended.)
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import BadInput, OutputExists
from .report import Report, atomic_write, write_report

__all__ = [
    "DEMO_TRUTH",
    "MODEL_NAMES",
    "TRACK_MODEL_NAMES",
    "RunResult",
    "compare_runs",
    "demo",
    "make_model",
    "make_track_model",
    "prepare_output",
    "rebuild_report",
    "run_fit",
    "run_track",
    "simulate_csv",
]

#: Command-line model names and what they build.
MODEL_NAMES = (
    "constant",
    "constant-ig",
    "constant-pareto",
    "feedback",
    "modulated",
    "history",
    "history-fixed",
    "igar",
)

#: The models ``cardiotone track`` (and ``cohort --track``) can follow (:func:`make_track_model`).
TRACK_MODEL_NAMES = ("history", "history-fixed")

#: Known tones of ``cardiotone demo`` (rates 1/s, thresholds s): mean RR 0.842 s (71 beats/min).
DEMO_TRUTH = {
    "lam_sym": 2.0,
    "lam_int": 3.0,
    "lam_vag": 1.5,
    "T_sym": 0.55,
    "T_int": 0.70,
    "T_vag": 0.85,
}

_OUTPUTS = ("fit.nc", "summary.csv", "report.html", "report.json", "truth.json", "run.h5")
TRACK_CHECKPOINT = "track.ckpt.npz"
_TRACK_OUTPUTS = ("track.nc", "report.html", "track.json", TRACK_CHECKPOINT)


@dataclass(frozen=True)
class RunResult:
    """A finished run: its folder, fit, ``Fit.summary()`` table, report and sampling wall
    time (s)."""

    out: Path
    fit: Any
    summary: Any
    report: Report
    seconds: float


def make_model(name: str, *, likelihood: str = "censored"):
    """The model a command-line name stands for (see :data:`MODEL_NAMES`)."""
    from . import models

    if name == "constant":
        return models.ConstantRates("fixed", likelihood=likelihood)
    if name == "constant-ig":
        return models.ConstantRates("inverse_gaussian", likelihood=likelihood)
    if name == "constant-pareto":
        return models.ConstantRates("pareto", likelihood=likelihood)
    if name == "feedback":
        return models.FeedbackRates(likelihood=likelihood)
    if name == "modulated":
        return models.ModulatedRates(likelihood=likelihood)
    if name == "history":  # the study's configuration: order 8, Gaussian thresholds
        return models.HistoryRates(likelihood=likelihood)
    if name == "history-fixed":  # order 2, fixed thresholds: the tracking default, fast
        return models.HistoryRates(order=2, thresholds="fixed", likelihood=likelihood)
    if name == "igar":
        return models.InverseGaussianAR(likelihood=likelihood)
    raise BadInput(f"unknown model {name!r}; choose one of {', '.join(MODEL_NAMES)}")


def make_track_model(name: str):
    """The tracking model a command-line name stands for (see :data:`TRACK_MODEL_NAMES`):
    ``history``, :func:`cardiotone.tracking.default_model`, or ``history-fixed``."""
    if name == "history":
        from .tracking import default_model

        return default_model()
    if name == "history-fixed":
        return make_model(name)
    raise BadInput(f"unknown tracking model {name!r}; choose one of {', '.join(TRACK_MODEL_NAMES)}")


def prepare_output(
    out,
    *,
    force: bool = False,
    resume: bool = False,
    outputs: tuple[str, ...] = _OUTPUTS,
    resume_hint: str = "--resume to continue its run, ",
) -> Path:
    """Create the run folder ``out``; refuse an existing non-empty one unless ``force``
    (remove the run's files ``outputs``) or ``resume`` (continue the run stored in it).

    ``resume_hint`` is the refusal's advice on resuming (``cardiotone track`` resumes
    without a flag, so it gives none).

    Raises
    ------
    OutputExists
        ``out`` exists and is not empty, and neither option was given; or it is a file.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputExists(f"output {out} exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()) and not (force or resume):
        raise OutputExists(
            f"output folder {out} is not empty; use --force to overwrite it, {resume_hint}"
            "or choose another --out"
        )
    if force and not resume:
        for name in outputs:
            (out / name).unlink(missing_ok=True)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    return out


def _write_truth(out: Path, truth: Mapping[str, float] | None) -> None:
    if truth is not None:
        atomic_write(out / "truth.json", json.dumps({k: float(v) for k, v in truth.items()}))


def run_fit(
    model,
    data,
    out,
    *,
    seed=None,
    walkers: int | None = None,
    chains: int = 4,
    max_steps: int | None = None,
    force: bool = False,
    resume: bool = False,
    progress: bool = True,
    command: str | None = None,
    truth: Mapping[str, float] | None = None,
    ppc_draws: int = 200,
) -> RunResult:
    """Fit ``model`` to ``data`` and write the run folder ``out`` (see the module docstring).

    Sampling goes through :func:`cardiotone.fit` with the emcee backend ``out/run.h5``, so
    ``resume=True`` continues an interrupted run. ``seed`` seeds the sampler and the report.
    """
    from .inference import fit as fit_model

    out = prepare_output(out, force=force, resume=resume)
    options = {"chains": chains, "rng": seed, "progress": progress, "backend": out / "run.h5"}
    if walkers is not None:
        options["nwalkers"] = walkers
    if max_steps is not None:
        options["max_steps"] = max_steps
    t0 = time.perf_counter()
    result = fit_model(model, data, **options)
    seconds = time.perf_counter() - t0
    result.save(out / "fit.nc", overwrite=True)  # prepare_output decided what may be replaced
    summary = result.summary()
    atomic_write(out / "summary.csv", summary.to_csv())
    _write_truth(out, truth)
    report = write_report(result, out, truth=truth, command=command, ppc_draws=ppc_draws, rng=seed)
    return RunResult(out=out, fit=result, summary=summary, report=report, seconds=seconds)


def rebuild_report(out, *, command: str | None = None, seed=None, ppc_draws: int = 200) -> Report:
    """Rebuild ``report.html``, ``report.json`` and ``figures/`` of a run folder from its
    ``fit.nc`` (and ``truth.json`` if present)."""
    from .inference import load_fit

    out = Path(out)
    path = out / "fit.nc"
    if not path.is_file():
        raise BadInput(f"{out} holds no fit.nc; give a folder written by 'cardiotone fit'")
    truth_path = out / "truth.json"
    truth = json.loads(truth_path.read_text()) if truth_path.is_file() else None
    fit = load_fit(path)
    return write_report(fit, out, truth=truth, command=command, ppc_draws=ppc_draws, rng=seed)


def compare_runs(folders, *, out=None):
    """PSIS-LOO comparison (:func:`cardiotone.compare`) of the fits in run folders, named by
    folder; the table is also written as CSV to ``out`` when given."""
    from .inference import compare, load_fit

    folders = [Path(f) for f in folders]
    if len(folders) < 2:
        raise BadInput("compare needs at least two run folders")
    fits = {}
    for f in folders:
        if not (f / "fit.nc").is_file():
            raise BadInput(f"{f} holds no fit.nc; give folders written by 'cardiotone fit'")
        name = f.name if f.name not in fits else str(f)
        fits[name] = load_fit(f / "fit.nc")
    table = compare(fits)
    if out is not None:
        atomic_write(out, table.to_csv())
    return table


def parse_params(pairs) -> dict[str, float]:
    """``["lam_sym=2", "T_sym=0.55"]`` -> ``{"lam_sym": 2.0, "T_sym": 0.55}``."""
    params = {}
    for pair in pairs or ():
        name, sep, value = pair.partition("=")
        if not sep or not name:
            raise BadInput(f"--param {pair!r} must look like name=value, e.g. lam_sym=2.0")
        try:
            params[name.strip()] = float(value)
        except ValueError:
            raise BadInput(f"--param {pair!r}: {value!r} is not a number") from None
    return params


def simulate_csv(
    model, params: Mapping[str, float], n: int, out, *, seed=None, resolution: float | None = None
) -> Path:
    """Simulate ``n`` intervals of ``model`` at ``params`` and write them as CSV (columns
    ``time_s``, ``rr_s``; readable by :func:`cardiotone.load_rr_file`)."""
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise BadInput(f"-n {n!r} must be a positive number of intervals")
    series = model.simulate(model.as_theta(dict(params)), int(n), rng=seed, resolution=resolution)
    header = f"# cardiotone simulate: {model.name}, " + ", ".join(
        f"{k}={v:g}" for k, v in params.items()
    )
    lines = [header, f"# seed={seed}, resolution={resolution}", "time_s,rr_s"]
    lines += [f"{t:.9f},{r:.9f}" for t, r in zip(series.times, series.rr, strict=True)]
    return atomic_write(out, "\n".join(lines) + "\n")


def demo(
    out,
    *,
    beats: int = 1000,
    seed=20261214,
    walkers: int | None = None,
    chains: int = 4,
    max_steps: int | None = None,
    force: bool = False,
    progress: bool = True,
    command: str | None = None,
    ppc_draws: int = 200,
) -> RunResult:
    """Simulate ``beats`` intervals from the known tones :data:`DEMO_TRUTH` (constant model,
    128 Hz resolution like nsr2db), fit them and write a report showing truth against
    posterior."""
    from .models import ConstantRates

    model = ConstantRates("fixed", likelihood="censored")
    data = model.simulate(model.as_theta(DEMO_TRUTH), beats, rng=seed, resolution=1.0 / 128)
    data = replace(data, db="simulated", record="demo", fs=128.0)
    return run_fit(
        model,
        data,
        out,
        seed=seed,
        walkers=walkers,
        chains=chains,
        max_steps=max_steps,
        force=force,
        progress=progress,
        command=command,
        truth=DEMO_TRUTH,
        ppc_draws=ppc_draws,
    )


def run_track(
    data,
    out,
    *,
    seed=0,
    grid: int | None = None,
    model: str = "history",
    force: bool = False,
    progress: bool = True,
    command: str | None = None,
):
    """Track the tones of ``data`` (:func:`cardiotone.track`, default settings but ``grid``)
    with the tracking model named ``model`` (:func:`make_track_model`:
    ``history``, the default, or ``history-fixed``) and write the track folder ``out`` (see
    the module docstring for the files and the resume rule).

    Returns
    -------
    Report
        Of the written ``report.html`` and ``track.json``; ``report.content`` holds the
        summary.
    """
    from .track_report import write_track_report
    from .tracking import track

    tracking_model = make_track_model(model)
    out = Path(out)
    ckpt = out / TRACK_CHECKPOINT
    resume = ckpt.is_file() and not force
    prepare_output(out, force=force, resume=resume, outputs=_TRACK_OUTPUTS, resume_hint="")
    t0 = time.perf_counter()
    result = track(data, tracking_model, grid=grid, rng=seed, progress=progress, checkpoint=ckpt)
    seconds = time.perf_counter() - t0
    result.save(out / "track.nc")
    report = write_track_report(result, out, command=command, timings={"track_s": seconds})
    ckpt.unlink()
    return report
