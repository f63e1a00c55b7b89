"""RR intervals from text and CSV files: units, columns and bad values."""

from __future__ import annotations

import numpy as np
import pytest

from cardiotone import load_rr_file
from cardiotone.errors import BadInput, RecordNotFound

RR_S = [0.8125, 0.7890625, 0.8046875, 0.796875, 0.83]


def _write(tmp_path, text, name="rr.txt"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_one_column_seconds(tmp_path):
    p = _write(tmp_path, "# a comment\n" + "\n".join(map(str, RR_S)) + "\n\n")
    r = load_rr_file(p)
    np.testing.assert_array_equal(r.rr, RR_S)
    np.testing.assert_allclose(r.times, np.cumsum(RR_S))
    assert r.resolution is None and r.record == "rr"
    assert r.meta["units"].startswith("auto: median 0.804688 in (0.2, 3.0)") and r.meta[
        "units"
    ].endswith("seconds")
    assert r.contiguous[1:].all()


def test_one_column_milliseconds_auto(tmp_path):
    p = _write(tmp_path, "\n".join(f"{1000 * v!r}" for v in RR_S))
    r = load_rr_file(p, resolution=1 / 128)
    np.testing.assert_allclose(r.rr, RR_S, rtol=0, atol=1e-12)
    assert r.meta["units"].endswith("-> milliseconds") and r.resolution == 1 / 128


def test_csv_with_header_by_name_index_and_default(tmp_path):
    rows = "\n".join(f"{i},{1000 * v!r},N" for i, v in enumerate(RR_S))
    p = _write(tmp_path, "beat,RR_ms,label\n" + rows, "rr.csv")
    for column in ("RR_ms", 1, "1", None):  # None: the one header named like rr
        r = load_rr_file(p, column=column)
        np.testing.assert_allclose(r.rr, RR_S, rtol=0, atol=1e-12)
        assert r.meta["column"] == "RR_ms"
    with pytest.raises(BadInput, match=r"no column 'rr'"):
        load_rr_file(p, column="rr")
    with pytest.raises(BadInput, match=r"column=5 is out of range"):
        load_rr_file(p, column=5)


def test_several_columns_without_choice(tmp_path):
    p = _write(tmp_path, "\n".join(f"{i}\t{v}" for i, v in enumerate(RR_S, start=1)))
    with pytest.raises(BadInput, match="2 columns.*column="):
        load_rr_file(p)
    np.testing.assert_array_equal(load_rr_file(p, column=1).rr, RR_S)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ("nan", r"line 3: value 'nan' is not finite"),
        ("-0.8", r"line 3: value '-0.8' is not a positive interval"),
        ("0", r"line 3: value '0' is not a positive interval"),
        ("0.8s", r"line 3: '0.8s' is not a number"),
    ],
)
def test_bad_values_name_the_line(tmp_path, bad, match):
    p = _write(tmp_path, f"0.8\n0.81\n{bad}\n0.79\n")
    with pytest.raises(BadInput, match=match) as info:
        load_rr_file(p)
    assert str(p) in str(info.value)


def test_milliseconds_given_as_seconds_refused(tmp_path):
    p = _write(tmp_path, "812\n790\n805\n")
    with pytest.raises(BadInput, match=r"median value 805 .*looks like milliseconds.*units='ms'"):
        load_rr_file(p, units="s")
    q = _write(tmp_path, "0.8\n0.79\n", "s.txt")
    with pytest.raises(BadInput, match=r"looks like seconds.*units='s'"):
        load_rr_file(q, units="ms")


def test_ambiguous_units_ask_for_units(tmp_path):
    p = _write(tmp_path, "40\n41\n39\n")
    with pytest.raises(BadInput, match=r"median value 40 .*pass units='s' or units='ms'"):
        load_rr_file(p)
    np.testing.assert_allclose(load_rr_file(p, units="ms").rr, [0.04, 0.041, 0.039])


def test_too_few_and_missing(tmp_path):
    with pytest.raises(BadInput, match="holds 1 interval"):
        load_rr_file(_write(tmp_path, "0.8\n"))
    with pytest.raises(BadInput, match="holds no values"):
        load_rr_file(_write(tmp_path, "# nothing\n", "e.txt"))
    with pytest.raises(RecordNotFound, match=r"nope\.txt not found"):
        load_rr_file(tmp_path / "nope.txt")
    with pytest.raises(BadInput, match="units must be"):
        load_rr_file(_write(tmp_path, "0.8\n0.9\n", "u.txt"), units="min")
