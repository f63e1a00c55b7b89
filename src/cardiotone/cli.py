"""The ``cardiotone`` command line: thin wrappers that parse, call the library and print.

Adding a subcommand takes one function decorated with :func:`subcommand`, listing the options it
takes; the shared ones are defined once in :mod:`cardiotone._cliargs` (``RECORD``, ``WINDOW``,
``SAMPLER``, ``MODEL``, ...), and :meth:`~cardiotone._cliargs.Option.but` adapts one::

    @subcommand(
        "hurst",
        help="Hurst exponent of a record",
        example="cardiotone hurst nsr001",
        options=(*RECORD, *WINDOW, option("--method", choices=("rs", "dfa"), default="rs")),
    )
    def _hurst(args):
        rr = record_from_args(args)
        print(...)

``replay(args)`` is the command line that repeats the run (written into reports). Every
:class:`~cardiotone.errors.CardiotoneError` (and an ``OSError``, e.g. an unwritable output path)
is printed as one line ``cardiotone: error: <message>`` on stderr with exit status 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from . import __version__
from ._cliargs import (
    BEATS,
    ENSEMBLE,
    EXECUTOR,
    FORCE,
    GRID,
    LIKELIHOOD,
    MODEL,
    QUIET,
    RECORD,
    SAMPLER,
    SEED,
    START,
    TRACK_MODEL,
    WINDOW,
    Option,
    add_options,
    option,
    positive_int,
    record_from_args,
)
from ._cliargs import replay as _replay
from .errors import CardiotoneError

__all__ = ["build_parser", "main", "record_from_args", "replay", "subcommand"]


@dataclass(frozen=True)
class _Command:
    name: str
    help: str
    example: str
    options: tuple[Option, ...]
    run: Callable[[argparse.Namespace], int | None]


_COMMANDS: list[_Command] = []


def subcommand(name: str, *, help: str, example: str, options: Sequence[Option] = ()):
    """Register ``run(args) -> int | None`` as the subcommand ``name`` taking ``options``.

    ``example`` is shown by its ``--help``.
    """

    def register(run):
        _COMMANDS.append(_Command(name, help, example, tuple(options), run))
        return run

    return register


def replay(args: argparse.Namespace, **values) -> str:
    """The command line that repeats the subcommand run with ``args`` (``values`` override
    parsed ones, e.g. a seed drawn for the run)."""
    cmd = args._command
    merged = argparse.Namespace(**(vars(args) | values))
    return _replay(f"cardiotone {cmd.name}", merged, cmd.options)


def _fmt(value, spec: str = "") -> str:
    return "-" if value is None else format(value, spec)


# --------------------------------------------------------------------------------------------
# records
# --------------------------------------------------------------------------------------------


@subcommand(
    "records",
    help="list the records of the known PhysioNet databases",
    example="cardiotone records nsr2db",
    options=(option("db", nargs="?", help="database (nsr2db, chf2db, nsrdb, chfdb); default all"),),
)
def _records(args: argparse.Namespace) -> int:
    from .physionet import databases, list_records, record_stats

    names = [args.db] if args.db else [d.name for d in databases()]
    stats = {db: record_stats(db) for db in names}
    rows = [(db, rec, stats[db].get(rec, {})) for db in names for rec in list_records(db)]
    print(f"{'db':<7} {'record':<8} {'beats':>7} {'hours':>6} {'age':>4} {'sex':>3}")
    for db, rec, s in rows:
        print(
            f"{db:<7} {rec:<8} {_fmt(s.get('beats'), 'd'):>7} "
            f"{_fmt(s.get('hours'), '.2f'):>6} {_fmt(s.get('age')):>4} {_fmt(s.get('sex')):>3}"
        )
    return 0


@subcommand(
    "info",
    help="summary and cleaning report of a record",
    example="cardiotone info nsr001 --start 0 --beats 1000",
    options=(*RECORD, *WINDOW),
)
def _info(args: argparse.Namespace) -> int:
    rr = record_from_args(args)
    meta = rr.meta
    name = f"{rr.db}/{rr.record}" if rr.db else str(meta.get("source"))
    who = ", ".join(f"{k} {meta[k]}" for k in ("age", "sex", "nyha") if meta.get(k) is not None)
    print(f"record {name}" + (f" ({who})" if who else ""))
    print(f"source {meta.get('source')}" + (f" [{meta['origin']}]" if "origin" in meta else ""))
    if "units" in meta:
        print(f"units  {meta['units']}")
    if "detection_summary" in meta:
        print(meta["detection_summary"])
    bad = [f for f, ok in meta.get("sha256_ok", {}).items() if ok is False]
    if bad:
        print(f"WARNING: sha256 differs from the registry for {', '.join(bad)}")
    if "window" in meta:
        w = meta["window"]
        print(f"window intervals {w['start']}..{w['stop'] - 1}")
    print(rr.summary())
    if rr.cleaning is not None:
        print(rr.cleaning)
    return 0


# --------------------------------------------------------------------------------------------
# fitting, reports and simulation (logic in cardiotone.workflow and cardiotone.report)
# --------------------------------------------------------------------------------------------


def _seed(args) -> int:
    import secrets

    return args.seed if args.seed is not None else secrets.randbelow(2**31)


def _sampler_settings(args) -> dict:
    """The workflow's keyword arguments that ``ENSEMBLE`` and ``QUIET`` set."""
    return {
        "walkers": args.walkers,
        "chains": args.chains,
        "max_steps": args.max_steps,
        "progress": not args.quiet,
    }


def _print_run(result) -> None:
    """The tone posteriors as a small table, the convergence line and the report's path."""
    from .units import display_unit

    table = result.summary
    print(f"{'quantity':<10} {'median':>10} {'94% HDI':>23}  unit")
    for name in table.index:
        unit, f = display_unit(name)
        r = table.loc[name]
        hdi = f"{r['hdi94_lb'] * f:.4g} .. {r['hdi94_ub'] * f:.4g}"
        print(f"{name:<10} {r['median'] * f:>10.4g} {hdi:>23}  {unit}")
    print(result.fit.convergence)
    print(f"report: {result.report.html}")


def _warnings_as_lines(run):
    """Run ``run()`` printing its warnings as one line each on stderr."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = run()
    for w in caught:
        print(f"cardiotone: warning: {' '.join(str(w.message).split())}", file=sys.stderr)
    return out


@subcommand(
    "fit",
    help="fit a model to a record and write a posterior report (fit.nc, summary.csv, "
    "report.html, report.json, figures/)",
    example="cardiotone fit nsr001 --beats 1000 --out results/nsr001",
    options=(
        *RECORD,
        *WINDOW,
        MODEL.but(help="model to fit"),
        LIKELIHOOD,
        option(
            "--detect",
            action="store_true",
            help="detect beats in the record's ECG even when it has annotations",
        ),
        *SAMPLER,
        FORCE,
        QUIET,
        option(
            "--resume",
            replay="never",
            action="store_true",
            help="continue the run stored in --out",
        ),
        option("--out", replay="never", help="output folder (default results/<record>-<model>)"),
    ),
)
def _fit(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .workflow import make_model, run_fit

    data = record_from_args(args)
    model = make_model(args.model, likelihood=args.likelihood)
    name = data.record or Path(args.record).stem
    out = args.out or f"results/{name}-{args.model}"
    seed = _seed(args)
    result = _warnings_as_lines(
        lambda: run_fit(
            model,
            data,
            out,
            seed=seed,
            force=args.force,
            resume=args.resume,
            command=replay(args, seed=seed),
            **_sampler_settings(args),
        )
    )
    _print_run(result)
    return 0


@subcommand(
    "track",
    help="tone trajectories through a record (cardiotone.track): writes track.nc, "
    "report.html, track.json and figures/ into --out; a killed run resumes when rerun with "
    "the same arguments (the folder keeps its checkpoint track.ckpt.npz until the run ends)",
    example="cardiotone track nsr001 --out results/nsr001-track",
    options=(
        *RECORD,
        *WINDOW,
        TRACK_MODEL,
        GRID,
        SEED.but(default=0, help="seed of the static mode search and the PIT (default 0)"),
        FORCE.but(help="overwrite a non-empty --out folder (a checkpoint in it is dropped)"),
        QUIET,
        option("--out", replay="never", required=True, help="output folder"),
    ),
)
def _track(args: argparse.Namespace) -> int:
    from .workflow import run_track

    data = record_from_args(args)
    report = _warnings_as_lines(
        lambda: run_track(
            data,
            args.out,
            seed=args.seed,
            grid=args.grid,
            model=args.model,
            force=args.force,
            progress=not args.quiet,
            command=replay(args),
        )
    )
    c = report.content
    print(f"{c['title']}: {c['duration_h']:.2f} h in {c['timings']['track_s']:.1f} s")
    print("walk sd per beat: " + ", ".join(f"{k} {v:.3g}" for k, v in c["sigma"].items()))
    print(c["segment_ks"]["sentence"])
    print(c["night_band"]["description"])
    print(f"report: {report.html}")
    return 0


@subcommand(
    "detect",
    help="detect the beats of an ECG record (consensus of XQRS and NeuroKit2 detectors over "
    "the leads, arterial pulses where present) and write them with their interval classes",
    example="cardiotone detect mitdb/100 --out beats.csv",
    options=(
        option("source", help="WFDB record path (no extension) or EDF/EDF+ file"),
        option("--channels", nargs="+", help="ECG leads by name or index (default: by name)"),
        option("--out", required=True, help="CSV file for the beats (one row per beat)"),
        FORCE.but(help="overwrite --out"),
    ),
)
def _detect(args: argparse.Namespace) -> int:
    from .signals.detect import detect_beats
    from .signals.load import write_beats_csv

    chans = [int(c) if c.isdigit() else c for c in args.channels] if args.channels else None
    det = detect_beats(args.source, channels=chans)
    path = write_beats_csv(det, args.out, force=args.force)
    print(det.summary())
    print(f"beats: {path}")
    return 0


@subcommand(
    "report",
    help="rebuild report.html, report.json and figures/ of a fit folder from its fit.nc",
    example="cardiotone report results/nsr001",
    options=(
        option("folder", help="a folder written by 'cardiotone fit'"),
        SEED.but(default=0, help="seed of the report's draws"),
    ),
)
def _report(args: argparse.Namespace) -> int:
    from .workflow import rebuild_report

    report = _warnings_as_lines(lambda: rebuild_report(args.folder, seed=args.seed))
    print(f"report: {report.html}")
    return 0


@subcommand(
    "compare",
    help="compare fits of the same data by PSIS-LOO (prints and writes the table)",
    example="cardiotone compare results/nsr001-constant results/nsr001-feedback",
    options=(
        option("folders", nargs="+", help="two or more folders written by 'cardiotone fit'"),
        option("--out", default="compare.csv", help="CSV file for the table"),
    ),
)
def _compare(args: argparse.Namespace) -> int:
    from .workflow import compare_runs

    table = _warnings_as_lines(lambda: compare_runs(args.folders, out=args.out))
    print(table.to_string())
    print(f"table: {args.out}")
    return 0


@subcommand(
    "simulate",
    help="simulate RR intervals from a model with given parameters into a CSV file",
    example="cardiotone simulate --model constant --param lam_sym=2 --param lam_int=3 "
    "--param lam_vag=1.5 --param T_sym=0.55 --param T_int=0.7 --param T_vag=0.85 "
    "-n 1000 --seed 1 --out sim.csv",
    options=(
        MODEL,
        option(
            "--param",
            action="append",
            metavar="NAME=VALUE",
            default=[],
            help="a parameter value (rates 1/s, times s); repeat for each",
        ),
        option("-n", type=positive_int, required=True, help="number of intervals"),
        SEED.but(help="random seed"),
        option(
            "--fs",
            type=float,
            default=128.0,
            help="annotation sampling rate: RR become multiples of 1/fs (default 128 Hz, "
            "as nsr2db); 0 keeps exact values",
        ),
        option("--out", required=True, help="CSV file to write (columns time_s, rr_s)"),
    ),
)
def _simulate(args: argparse.Namespace) -> int:
    from .errors import BadInput
    from .workflow import make_model, parse_params, simulate_csv

    if not args.fs >= 0:
        raise BadInput(f"--fs {args.fs} must be >= 0 (0: exact values)")
    model = make_model(args.model)
    path = simulate_csv(
        model,
        parse_params(args.param),
        args.n,
        args.out,
        seed=args.seed,
        resolution=1.0 / args.fs if args.fs else None,
    )
    print(f"wrote {args.n} intervals to {path}")
    return 0


@subcommand(
    "hurst",
    help="Hurst exponent (R/S) or DFA exponent of a record",
    example="cardiotone hurst nsr001 --beats 10000 --method dfa",
    options=(
        *RECORD,
        *WINDOW,
        option(
            "--method",
            choices=("rs", "rs-corrected", "dfa"),
            default="rs",
            help="rs: rescaled range; rs-corrected: with the Anis-Lloyd-Peters "
            "correction; dfa: detrended fluctuation analysis, order 1",
        ),
    ),
)
def _hurst(args: argparse.Namespace) -> int:
    from .checks import fractal

    data = record_from_args(args)
    if args.method == "dfa":
        res = fractal.dfa(data.rr)
        sizes, value, label = res.scales, res.alpha, "DFA alpha (order 1)"
    else:
        res = fractal.hurst_rs(data.rr, corrected=args.method == "rs-corrected")
        sizes, value, label = (
            res.windows,
            res.H,
            "Hurst H (R/S" + (", Anis-Lloyd-Peters corrected)" if res.corrected else ")"),
        )
    print(f"{data!r}")
    print(
        f"{label} = {float(value):.4f}  (window sizes {sizes.min()}..{sizes.max()}, "
        f"{sizes.size} sizes, N = {len(data)})"
    )
    return 0


DEMO_SEED = 20261214


@subcommand(
    "demo",
    help="simulate a record from known tones, fit it and write a report showing truth against "
    "posterior (needs no data)",
    example="cardiotone demo --out results/demo",
    options=(
        option(
            "--beats",
            replay="always",
            type=positive_int,
            default=1000,
            help="intervals to simulate",
        ),
        SEED.but(help=f"random seed (default {DEMO_SEED})"),
        *ENSEMBLE,
        FORCE,
        QUIET,
        option(
            "--out",
            replay="never",
            default="results/demo",
            help="output folder (default results/demo, overwritten by each demo)",
        ),
    ),
)
def _demo(args: argparse.Namespace) -> int:
    from .workflow import demo

    seed = args.seed if args.seed is not None else DEMO_SEED
    result = _warnings_as_lines(
        lambda: demo(
            args.out,
            beats=args.beats,
            seed=seed,
            force=args.force or args.out == "results/demo",
            command=replay(args, seed=seed),
            **_sampler_settings(args),
        )
    )
    _print_run(result)
    return 0


@subcommand(
    "cohort",
    help="fit (or with --track, track) many records (one result folder each, as 'fit' or "
    "'track' writes) and tabulate them in cohort.csv/.html; resumable, in parallel with --jobs "
    "or on a Dask cluster; exit 1 if any record failed",
    example="cardiotone cohort nsr2db chf2db --beats 1000 --out results/cohort --jobs 2",
    options=(
        option("db", nargs="+", metavar="DB", help="databases to fit (nsr2db chf2db ...)"),
        option("--records", nargs="+", metavar="R", help="only these records of the DBs"),
        MODEL.but(
            default=None,
            help="model to fit (default constant); with --track, the tracking model: history "
            "(default) or history-fixed",
        ),
        LIKELIHOOD,
        START.but(help="first interval of each window"),
        BEATS.but(help="intervals per record (default: all)"),
        option(
            "--out", required=True, help="output folder: one folder per record, cohort.csv/.html"
        ),
        option("--jobs", type=positive_int, default=1, help="worker processes (1: sequential)"),
        EXECUTOR,
        option(
            "--scheduler",
            metavar="ADDRESS",
            help="Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster of --jobs workers)",
        ),
        SEED.but(default=0, help="base seed (each record's derives from it)"),
        *ENSEMBLE,
        QUIET,
        option(
            "--track",
            replay="always",
            action="store_true",
            help="track each record's tones as 'cardiotone track' does instead of fitting",
        ),
        GRID.but(help="with --track: grid points per tracked parameter (default as for track)"),
    ),
)
def _cohort(args: argparse.Namespace) -> int:
    from .cohort import cohort_records, fit_cohort

    res = fit_cohort(
        cohort_records(args.db, args.records),
        out=args.out,
        model=args.model,
        likelihood=args.likelihood,
        start=args.start,
        beats=args.beats,
        seed=args.seed,
        jobs=args.jobs,
        executor=args.executor,
        scheduler=args.scheduler,
        track=args.track,
        grid=args.grid,
        **_sampler_settings(args),
    )
    for _, row in res.table[res.table["status"] == "failed"].iterrows():
        print(f"cardiotone: failed {row['record']}: {row['error']}", file=sys.stderr)
    print(
        f"{len(res.table)} records: {res.n_fitted} {'tracked' if args.track else 'fitted'}, "
        f"{res.n_skipped} skipped (complete), "
        f"{res.n_failed} failed in {res.wall_s:.1f} s\ntable: {res.csv}\n       {res.html}"
    )
    return 1 if res.n_failed else 0


# --------------------------------------------------------------------------------------------
# entry point
# --------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="cardiotone",
        description="Bayesian inference of autonomic-nervous-system tones from RR intervals.",
    )
    parser.add_argument("--version", action="version", version=f"cardiotone {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for cmd in _COMMANDS:
        p = sub.add_parser(
            cmd.name,
            help=cmd.help,
            description=cmd.help,
            epilog=f"example:\n  {cmd.example}",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        add_options(p, cmd.options)
        p.set_defaults(_command=cmd)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 2 error)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args._command.run(args) or 0)
    except BrokenPipeError:  # e.g. `cardiotone records | head`: stop quietly
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115  (swallow the flush at exit)
        return 0
    except (CardiotoneError, OSError) as exc:
        if args.debug:
            raise
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"cardiotone: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.debug:
            raise
        print("cardiotone: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
