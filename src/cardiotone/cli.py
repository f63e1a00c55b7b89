"""The ``cardiotone`` command line: thin wrappers that parse, call the library and print.

Adding a subcommand takes one function decorated with :func:`subcommand`::

    def _hurst_arguments(p):
        add_record_arguments(p)

    @subcommand("hurst", help="Hurst exponent of a record", example="cardiotone hurst nsr001",
                arguments=_hurst_arguments)
    def _hurst(args):
        rr = record_from_args(args)
        print(...)

Every :class:`~cardiotone.errors.CardiotoneError` (and an ``OSError``, e.g. an unwritable
output path) is printed as one line ``cardiotone: error: <message>`` on stderr with exit
status 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass

from . import __version__
from .errors import CardiotoneError

__all__ = ["add_record_arguments", "main", "record_from_args", "subcommand"]


@dataclass(frozen=True)
class _Command:
    name: str
    help: str
    example: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int | None]


_COMMANDS: list[_Command] = []


def subcommand(
    name: str,
    *,
    help: str,
    example: str,
    arguments: Callable[[argparse.ArgumentParser], None] | None = None,
):
    """Register ``run(args) -> int | None`` as the subcommand ``name``.

    ``arguments(parser)`` adds the subcommand's options; ``example`` is shown by its
    ``--help``.
    """

    def register(run):
        _COMMANDS.append(_Command(name, help, example, arguments or (lambda p: None), run))
        return run

    return register


# --------------------------------------------------------------------------------------------
# shared options for commands that take one record
# --------------------------------------------------------------------------------------------


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return v


def add_record_arguments(p: argparse.ArgumentParser) -> None:
    """Options that select a record and a window of it (see :func:`record_from_args`)."""
    p.add_argument(
        "record", help="PhysioNet record (nsr001, chf201, 16265, chf01) or an RR text/CSV file"
    )
    p.add_argument("--db", help="database (default: inferred from the record name)")
    p.add_argument("--data-dir", help="folder searched first for the record's files")
    p.add_argument("--no-download", action="store_true", help="never download from PhysioNet")
    p.add_argument(
        "--clean",
        choices=("nn", "none"),
        default="nn",
        help="nn: intervals between consecutive N beats spanning no non-beat annotation "
        "(default); none: every beat-to-beat interval",
    )
    p.add_argument(
        "--rr-range",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="keep only intervals with LO <= rr <= HI seconds",
    )
    p.add_argument("--units", choices=("auto", "s", "ms"), default="auto", help="RR file units")
    p.add_argument("--column", help="RR file column (name or 0-based index)")
    p.add_argument("--start", type=_positive_int, default=0, help="first interval (0-based)")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--beats", type=_positive_int, help="number of intervals")
    size.add_argument("--duration", type=float, help="seconds of recording")


def record_from_args(args: argparse.Namespace):
    """Load the record (or RR file) and window that :func:`add_record_arguments` describe."""
    from pathlib import Path

    if Path(args.record).is_file():
        from .errors import BadInput
        from .textfiles import load_rr_file

        if args.rr_range is not None or args.clean != "nn":
            raise BadInput(f"--clean and --rr-range apply to PhysioNet records, not {args.record}")
        rr = load_rr_file(args.record, units=args.units, column=args.column)
    else:
        from .physionet import load_record

        rr = load_record(
            args.record,
            db=args.db,
            data_dir=args.data_dir,
            clean=args.clean,
            rr_range=args.rr_range,
            download=not args.no_download,
        )
    if args.start or args.beats is not None or args.duration is not None:
        rr = rr.window(args.start, beats=args.beats, duration=args.duration)
    return rr


def _fmt(value, spec: str = "") -> str:
    return "-" if value is None else format(value, spec)


# --------------------------------------------------------------------------------------------
# subcommands
# --------------------------------------------------------------------------------------------


def _records_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", nargs="?", help="database (nsr2db, chf2db, nsrdb, chfdb); default all")


@subcommand(
    "records",
    help="list the records of the known PhysioNet databases",
    example="cardiotone records nsr2db",
    arguments=_records_arguments,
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
    arguments=add_record_arguments,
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
        cmd.arguments(p)
        p.set_defaults(_run=cmd.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 2 error)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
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
