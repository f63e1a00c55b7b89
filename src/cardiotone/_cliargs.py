"""The command line's options, each defined once: flags, argparse settings and how it replays.

A subcommand lists the options it takes (see :func:`cardiotone.cli.subcommand`); the groups
below (:data:`RECORD`, :data:`WINDOW`, :data:`SAMPLER`, ...) are what most of them share, and
:meth:`Option.but` adapts one option to a subcommand (another default or help text) without
repeating the rest. :func:`replay` writes the command line that reproduces a run from the same
table, so a new option is recorded in reports as soon as it is declared.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any, Literal

from .cohort import EXECUTORS
from .workflow import MODEL_NAMES, TRACK_MODEL_NAMES

__all__ = [
    "BEATS",
    "ENSEMBLE",
    "EXECUTOR",
    "FORCE",
    "GRID",
    "LIKELIHOOD",
    "MODEL",
    "QUIET",
    "RECORD",
    "SAMPLER",
    "SEED",
    "START",
    "WINDOW",
    "Option",
    "add_options",
    "option",
    "positive_int",
    "record_from_args",
    "replay",
]


def positive_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return v


@dataclass(frozen=True)
class Option:
    """One command-line option (or positional argument).

    Attributes
    ----------
    flags : tuple of str
        ``("--beats",)``, or the name of a positional argument (``("record",)``).
    settings : Mapping
        Keyword arguments of :meth:`argparse.ArgumentParser.add_argument`.
    replay : {"changed", "always", "never"}
        Whether :func:`replay` writes the option into the reproducing command line: when its
        value differs from the default, always (when not None), or never (output places,
        progress bars and other settings that do not change the result).
    exclusive : str, optional
        Options of one subcommand sharing this name are mutually exclusive.
    """

    flags: tuple[str, ...]
    settings: Mapping[str, Any]
    replay: Literal["changed", "always", "never"] = "changed"
    exclusive: str | None = None

    def but(self, **settings) -> Option:
        """The same option with some argparse settings changed (``help``, ``default``, ...)."""
        return replace(self, settings={**self.settings, **settings})

    @property
    def positional(self) -> bool:
        return not self.flags[0].startswith("-")

    @property
    def dest(self) -> str:
        if "dest" in self.settings:
            return self.settings["dest"]
        long = next((f for f in self.flags if f.startswith("--")), self.flags[0])
        return long.lstrip("-").replace("-", "_")


def option(*flags: str, replay="changed", exclusive=None, **settings) -> Option:
    """An :class:`Option` from argparse's own spelling: ``option("--beats", type=int)``."""
    return Option(flags, settings, replay, exclusive)


# --------------------------------------------------------------------------------------------
# the shared options
# --------------------------------------------------------------------------------------------

#: A PhysioNet record or an RR file and how it is read and cleaned (see :func:`record_from_args`).
RECORD = (
    option(
        "record",
        replay="always",
        help="PhysioNet record (nsr001, chf201, 16265, chf01) or an RR text/CSV file",
    ),
    option("--db", help="database (default: inferred from the record name)"),
    option("--data-dir", replay="never", help="folder searched first for the record's files"),
    option(
        "--no-download",
        replay="never",
        action="store_true",
        help="never download from PhysioNet",
    ),
    option(
        "--clean",
        choices=("nn", "none"),
        default="nn",
        help="nn: intervals between consecutive N beats spanning no non-beat annotation "
        "(default); none: every beat-to-beat interval",
    ),
    option(
        "--rr-range",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="keep only intervals with LO <= rr <= HI seconds",
    ),
    option("--units", choices=("auto", "s", "ms"), default="auto", help="RR file units"),
    option("--column", help="RR file column (name or 0-based index)"),
)

START = option("--start", type=positive_int, default=0, help="first interval (0-based)")
BEATS = option("--beats", exclusive="size", type=positive_int, help="number of intervals")
#: A window of the record: a first interval and a number of intervals or a duration.
WINDOW = (
    START,
    BEATS,
    option("--duration", exclusive="size", type=float, help="seconds of recording"),
)

MODEL = option("--model", replay="always", choices=MODEL_NAMES, default="constant", help="model")
TRACK_MODEL = option(
    "--model",
    replay="always",
    choices=TRACK_MODEL_NAMES,
    default="history",
    help="tracking model: history (HistoryRates(), order 8 with jittered thresholds, tracking "
    "the rate and threshold of the channel carrying most beats and the jitter; default) or "
    "history-fixed (order 2, fixed thresholds, tracking lam_sym and lam_vag; faster, fails time "
    "rescaling on real records)",
)
LIKELIHOOD = option(
    "--likelihood",
    replay="always",
    choices=("censored", "density", "rounded"),
    default="censored",
    help="censored: each RR known to its sampling bin (default); density: [16]; rounded: "
    "the exact likelihood of beat times rounded to their samples (constant and history models)",
)
SEED = option(
    "--seed",
    replay="always",
    type=positive_int,
    help="random seed (default: a fresh one, recorded in the report)",
)
FORCE = option(
    "--force", replay="never", action="store_true", help="overwrite a non-empty --out folder"
)
EXECUTOR = option(
    "--executor", replay="never", choices=EXECUTORS, default="process", help="where fits run"
)

#: The ensemble sampler's settings but the seed (whose default and help vary by subcommand).
ENSEMBLE = (
    option("--walkers", type=positive_int, help="walkers per ensemble"),
    option("--chains", replay="always", type=positive_int, default=4, help="independent ensembles"),
    option("--max-steps", type=positive_int, help="largest chain length per walker"),
)
QUIET = option(
    "--quiet", "--no-progress", replay="never", action="store_true", help="no progress bar"
)
#: Grid points per tracked parameter of :func:`cardiotone.track`.
GRID = option(
    "--grid",
    type=positive_int,
    default=None,
    help="tracking grid points per tracked parameter, 8-80 (default: 40 with one or two "
    "tracked parameters, 12 with three)",
)
#: The seed and the ensemble sampler's settings.
SAMPLER = (SEED, *ENSEMBLE)


# --------------------------------------------------------------------------------------------
# using them
# --------------------------------------------------------------------------------------------


def add_options(parser: argparse.ArgumentParser, options: Iterable[Option]) -> None:
    """Add ``options`` to ``parser`` (one mutually exclusive group per ``exclusive`` name)."""
    groups: dict[str, Any] = {}
    for o in options:
        target = parser
        if o.exclusive is not None:
            if o.exclusive not in groups:
                groups[o.exclusive] = parser.add_mutually_exclusive_group()
            target = groups[o.exclusive]
        target.add_argument(*o.flags, **o.settings)


def replay(prog: str, args: argparse.Namespace, options: Iterable[Option]) -> str:
    """The command line ``prog ...`` that repeats a run with the values in ``args``.

    Positional arguments come first, then each option as its :attr:`Option.replay` says, in
    the order of ``options``; values are shown as argparse parsed them.
    """
    words = [prog]
    flags = []
    for o in options:
        value = getattr(args, o.dest)
        if o.replay == "never" or value is None or value is False:
            continue
        if o.replay == "changed" and value == o.settings.get("default"):
            continue
        values = [] if value is True else value if isinstance(value, list) else [value]
        (words if o.positional else flags).append(
            " ".join(map(str, values if o.positional else [o.flags[-1], *values]))
        )
    return " ".join(words + flags)


def record_from_args(args: argparse.Namespace):
    """Load the record (or RR file) and window that :data:`RECORD` and :data:`WINDOW` describe."""
    from pathlib import Path

    from .signals.load import load_signal_record

    rr = load_signal_record(
        args.record,
        detect=getattr(args, "detect", False),
        clean=args.clean,
        rr_range=args.rr_range,
    )
    if rr is None and Path(args.record).is_file():
        from .errors import BadInput
        from .signals.formats import load_beats_file
        from .textfiles import load_rr_file

        if args.rr_range is not None or args.clean != "nn":
            raise BadInput(f"--clean and --rr-range apply to PhysioNet records, not {args.record}")
        if args.column is not None:
            rr = load_rr_file(args.record, units=args.units, column=args.column)
        else:
            rr = load_beats_file(args.record, units=args.units)
    elif rr is None:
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
