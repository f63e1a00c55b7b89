"""The command line: records, info, errors as one line with exit status 2."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from cardiotone import __version__, cli


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"cardiotone {__version__}"


def test_records_table(capsys):
    code, out, _ = run(capsys, "records", "nsr2db")
    lines = out.splitlines()
    assert code == 0 and len(lines) == 1 + 54
    assert lines[0].split() == ["db", "record", "beats", "hours", "age", "sex"]
    assert lines[1].split() == ["nsr2db", "nsr001", "106460", "22.49", "64", "F"]
    code, out, _ = run(capsys, "records")
    assert len(out.splitlines()) == 1 + 54 + 29 + 18 + 15
    assert "chf01          -      -    -   -" in out


def test_info_prints_summary_and_cleaning(capsys, nsr001):
    code, out, err = run(
        capsys, "info", "nsr001", "--no-download", "--start", "0", "--beats", "1000"
    )
    assert code == 0 and err == ""
    assert "record nsr2db/nsr001 (age 64, sex F)" in out
    assert "window intervals 0..999" in out
    assert "N = 1000 intervals" in out and "min 531.25 ms, max 851.56 ms" in out
    assert "cleaning rule: nn" in out and "removed     375  spans non-beat annotation '~'" in out


def test_info_duration_and_rr_file(capsys, tmp_path):
    p = tmp_path / "rr.txt"
    p.write_text("800\n810\n790\n805\n")
    code, out, _ = run(capsys, "info", str(p), "--duration", "1.7")
    assert code == 0 and "N = 2 intervals" in out and "-> milliseconds" in out


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["info", "nsr01"], "record 'nsr01' is not in any known database; closest: nsr001"),
        (["records", "nsr3db"], "unknown database 'nsr3db'"),
        (["info", "nsr001", "--no-download", "--rr-range", "5", "6"], "0 interval(s) left"),
        (["info", "nsr001", "--no-download", "--start", "200000"], "window start=200000"),
    ],
)
def test_errors_are_one_line_and_exit_2(capsys, argv, match):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.startswith("cardiotone: error: ") and match in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_bad_rr_file_is_one_line(capsys, tmp_path):
    p = tmp_path / "rr.txt"
    p.write_text("0.8\nnan\n0.8\n")
    code, _, err = run(capsys, "info", str(p))
    assert (
        code == 2 and err == f"cardiotone: error: RR file {p}, line 2: value 'nan' is not finite\n"
    )


def test_debug_shows_the_traceback():
    from cardiotone.errors import RecordNotFound

    with pytest.raises(RecordNotFound):
        cli.main(["--debug", "info", "nsr01"])


def test_every_subcommand_help_has_an_example(capsys):
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert {"records", "info"} <= set(sub.choices)
    for name, p in sub.choices.items():
        assert "example:\n  cardiotone " + name in p.format_help(), name


def test_console_script_exit_status():
    """The installed entry point: error line on stderr and status 2, no traceback."""
    out = subprocess.run(
        [sys.executable, "-m", "cardiotone.cli", "info", "nsr01"], capture_output=True, text=True
    )
    assert out.returncode == 2 and out.stderr.startswith("cardiotone: error: record 'nsr01'")
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize(
    "argv, expected",
    [
        (
            ["fit", "nsr001", "--beats", "1000", "--seed", "3", "--quiet", "--out", "x"],
            "cardiotone fit nsr001 --beats 1000 --model constant --likelihood censored "
            "--seed 3 --chains 4",
        ),
        (
            ["fit", "r.csv", "--rr-range", "0.3", "2", "--clean", "none", "--walkers", "12",
             "--model", "feedback", "--force", "--max-steps", "50", "--duration", "60.5"],
            "cardiotone fit r.csv --clean none --rr-range 0.3 2.0 --duration 60.5 --model "
            "feedback --likelihood censored --walkers 12 --chains 4 --max-steps 50",
        ),
        (["demo", "--seed", "7", "--out", "d"], "cardiotone demo --beats 1000 --seed 7 --chains 4"),
    ],
)  # fmt: skip
def test_replay_writes_the_options_that_change_the_result(argv, expected):
    parser = cli.build_parser()
    args = parser.parse_args(argv)
    line = cli.replay(args)
    assert line == expected
    # the replayed line parses back to the same values of every option it carries
    again = parser.parse_args(line.split()[1:])
    for o in args._command.options:
        if o.replay != "never":
            assert getattr(again, o.dest) == getattr(args, o.dest), o.flags


def test_replay_takes_the_seed_drawn_for_the_run():
    args = cli.build_parser().parse_args(["fit", "nsr001"])
    assert "--seed" not in cli.replay(args)
    assert cli.replay(args, seed=11).endswith("--seed 11 --chains 4")
