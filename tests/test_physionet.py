"""The registry, record lookup, the verified download (against a loopback HTTP server) and the
errors of :mod:`cardiotone.physionet`. No test touches the network."""

from __future__ import annotations

import hashlib
import http.server
import re
import shutil
import struct
import subprocess
import sys
import threading
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from cardiotone import databases, list_records, load_record
from cardiotone.errors import (
    BadInput,
    BadRecord,
    ChecksumMismatch,
    DownloadError,
    RecordNotFound,
    TooFewIntervals,
)
from cardiotone.physionet import (
    _registry,
    cache_dir,
    download_record,
    find_db,
    parse_comments,
    read_header,
)


def _sums(path: Path) -> dict[str, str]:
    return {
        name.strip(): digest
        for digest, name in (line.split(maxsplit=1) for line in path.read_text().splitlines())
    }


@pytest.fixture
def isolated(monkeypatch, tmp_path):
    """No $CARDIOTONE_DATA, an empty cache in tmp_path; returns the cache root."""
    monkeypatch.delenv("CARDIOTONE_DATA", raising=False)
    monkeypatch.delenv("CARDIOTONE_PHYSIONET_URL", raising=False)
    monkeypatch.setenv("CARDIOTONE_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


# ---------------------------------------------------------------------------------------------
# registry
# ---------------------------------------------------------------------------------------------


def test_databases_and_record_lists():
    dbs = {d.name: d for d in databases()}
    assert sorted(dbs) == ["chf2db", "chfdb", "nsr2db", "nsrdb"]
    assert {n: d.n_records for n, d in dbs.items()} == {
        "nsr2db": 54,
        "chf2db": 29,
        "nsrdb": 18,
        "chfdb": 15,
    }
    assert {n: d.fs for n, d in dbs.items()} == {
        "nsr2db": 128.0,
        "chf2db": 128.0,
        "nsrdb": 128.0,
        "chfdb": 250.0,
    }
    assert {n: d.annotator for n, d in dbs.items()} == {
        "nsr2db": "ecg",
        "chf2db": "ecg",
        "nsrdb": "atr",
        "chfdb": "ecg",
    }
    assert list_records("nsr2db")[:2] == ("nsr001", "nsr002") and list_records("nsr2db")[-1] == (
        "nsr054"
    )
    assert list_records("chfdb") == tuple(f"chf{k:02d}" for k in range(1, 16))


def test_registry_hashes_match_the_mirror(mirror):
    reg = _registry()
    for db, ext in (("nsr2db", "ecg"), ("chf2db", "ecg"), ("nsrdb", "atr")):
        sums = _sums(mirror / db / "SHA256SUMS")
        assert list_records(db) == tuple((mirror / db / "RECORDS").read_text().split())
        for rec in list_records(db):
            assert reg[db]["files"][f"{rec}.{ext}"] == sums[f"{rec}.{ext}"]
            hea = reg[db]["files"][f"{rec}.hea"]
            assert hea == hashlib.sha256((mirror / db / f"{rec}.hea").read_bytes()).hexdigest()
            # nsrdb's SHA256SUMS predates PhysioNet's header edit; the others agree
            assert (hea == sums[f"{rec}.hea"]) == (db != "nsrdb")
    assert "predates" in reg["nsrdb"]["notes"] or "older" in reg["nsrdb"]["notes"]


def test_registry_chfdb_hashes_match_sources_md(mirror):
    table = dict(
        re.findall(r"\| (chf\d\d\.ecg) \| `([0-9a-f]{64})`", (mirror / "SOURCES.md").read_text())
    )
    assert len(table) == 15
    assert _registry()["chfdb"]["files"] == table


@pytest.mark.parametrize(
    ("name", "db"),
    [
        ("nsr001", "nsr2db"),
        ("chf201", "chf2db"),
        ("16265", "nsrdb"),
        ("chf01", "chfdb"),
        ("nsr2db/nsr054", "nsr2db"),
    ],
)
def test_db_inferred_from_record_name(name, db):
    assert find_db(name)[0] == db


def test_unknown_record_suggests_closest_names():
    with pytest.raises(RecordNotFound, match=r"'nsr01'.*closest: nsr001"):
        load_record("nsr01")
    with pytest.raises(RecordNotFound, match=r"not in database 'chf2db'.*closest: chf201"):
        load_record("chf20l", db="chf2db")


def test_unknown_db():
    with pytest.raises(RecordNotFound, match=r"unknown database 'nsr3db'.*nsr2db"):
        load_record("nsr001", db="nsr3db")


def test_header_comments_parsed():
    assert parse_comments(["Age: 64 Sex: F"]) == {"age": 64, "sex": "F"}
    assert parse_comments(["Age: 55  Sex: M  NYHA class: III"]) == {
        "age": 55,
        "sex": "M",
        "nyha": "III",
    }
    assert parse_comments(["Age: 79  Sex: ?  NYHA class: II"]) == {
        "age": 79,
        "sex": None,
        "nyha": "II",
    }
    assert parse_comments([" 32 M"]) == {"age": 32, "sex": "M"}
    assert parse_comments(["unrelated"]) == {"age": None, "sex": None}


def test_registry_stats_agree_with_headers(mirror):
    clock = {"nsr001": None, "chf201": None, "16265": "08:04:00"}  # nsrdb's line: 8:04:00
    for db, rec in (("nsr2db", "nsr001"), ("chf2db", "chf201"), ("nsrdb", "16265")):
        fs, comments, base = read_header(mirror / db / f"{rec}.hea")
        assert base == clock[rec]
        stats = _registry()[db]["stats"][rec]
        who = parse_comments(comments)
        assert (stats["age"], stats["sex"], fs) == (who["age"], who["sex"], 128.0)


def test_import_cardiotone_does_not_import_wfdb():
    code = "import sys, cardiotone; cardiotone.databases(); print('wfdb' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ---------------------------------------------------------------------------------------------
# local files
# ---------------------------------------------------------------------------------------------


def _copy_record(mirror: Path, dest: Path, rec="nsr001", db="nsr2db", ext="ecg") -> Path:
    dest.mkdir(parents=True, exist_ok=True)
    for suffix in (ext, "hea"):
        shutil.copy(mirror / db / f"{rec}.{suffix}", dest / f"{rec}.{suffix}")
    return dest


def test_missing_annotation_file(mirror, isolated, tmp_path):
    d = _copy_record(mirror, tmp_path / "local")
    (d / "nsr001.ecg").unlink()
    with pytest.raises(RecordNotFound, match=r"nsr001\.ecg missing in .*local"):
        load_record("nsr001", data_dir=d, download=False)


def test_truncated_annotation_file(mirror, isolated, tmp_path):
    d = _copy_record(mirror, tmp_path / "local")
    data = (d / "nsr001.ecg").read_bytes()
    for cut in (len(data) // 2, len(data) // 2 + 1):
        (d / "nsr001.ecg").write_bytes(data[:cut])
        with pytest.raises(BadRecord, match=r"nsr001\.ecg is truncated or corrupt"):
            load_record("nsr001", data_dir=d, download=False)


def test_corrupt_annotation_file(isolated, tmp_path, mirror):
    """A well-formed file whose SKIP goes backwards in time: sample numbers decrease."""
    d = _copy_record(mirror, tmp_path / "local")
    words = [(1 << 10) | 100, 59 << 10, 0xFFFF, 0xFF00, (1 << 10) | 10, (1 << 10) | 10, 0]
    (d / "nsr001.ecg").write_bytes(struct.pack(f"<{len(words)}H", *words))
    with pytest.raises(BadRecord, match=r"nsr001\.ecg"):
        load_record("nsr001", data_dir=d, download=False)


def test_local_file_with_unexpected_hash_is_reported(mirror, isolated, tmp_path):
    """A local file that differs from the registry is read; meta says it does not match."""
    d = _copy_record(mirror, tmp_path / "local")
    (d / "nsr001.hea").write_text("nsr001 0 128 0\n# Age: 65 Sex: F\n")
    r = load_record("nsr001", data_dir=d, download=False)
    assert r.meta["sha256_ok"] == {"nsr001.ecg": True, "nsr001.hea": False}
    assert r.meta["age"] == 65 and r.meta["origin"] == "data_dir"


def test_data_dir_may_hold_db_folders(mirror, isolated):
    r = load_record("16265", data_dir=mirror, download=False)
    assert r.meta["origin"] == "data_dir" and r.db == "nsrdb"


def test_too_few_intervals_after_cleaning(mirror):
    with pytest.raises(TooFewIntervals, match=r"nsr2db/nsr001: 0 interval\(s\) left"):
        load_record("nsr001", download=False, rr_range=(5.0, 6.0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"clean": "strict"}, "clean must be"),
        ({"rr_range": (1.0, 0.5)}, "rr_range must satisfy"),
        ({"rr_range": "wide"}, "rr_range must be two numbers"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(BadInput, match=match):
        load_record("nsr001", download=False, **kwargs)


def test_cache_dir_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("CARDIOTONE_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "cardiotone" / "physionet"
    monkeypatch.setenv("CARDIOTONE_CACHE", str(tmp_path / "mine"))
    assert cache_dir() == tmp_path / "mine" / "physionet"


# ---------------------------------------------------------------------------------------------
# download, against a loopback server serving <root>/<db>/<version>/<file>
# ---------------------------------------------------------------------------------------------


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture
def server(tmp_path, mirror):
    """A loopback HTTP server over a copy of nsr001 laid out as PhysioNet serves it."""
    root = tmp_path / "served"
    _copy_record(mirror, root / "nsr2db" / "1.0.0")
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), partial(_Quiet, directory=str(root)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}", root / "nsr2db" / "1.0.0"
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join()


def test_download_into_cache_then_cached(server, isolated, monkeypatch, nsr001):
    url, _ = server
    monkeypatch.setenv("CARDIOTONE_PHYSIONET_URL", url)
    r = load_record("nsr001")
    assert r.meta["origin"] == "download"
    assert sorted(p.name for p in (isolated / "physionet" / "nsr2db").iterdir()) == [
        "nsr001.ecg",
        "nsr001.hea",
    ]
    np.testing.assert_array_equal(r.rr, nsr001.rr)
    assert r.meta["sha256"] == nsr001.meta["sha256"]
    again = load_record("nsr001", download=False)
    assert again.meta["origin"] == "cache"


def test_download_with_corrupted_file_is_refused_and_leaves_nothing(server, isolated):
    url, served = server
    data = bytearray((served / "nsr001.ecg").read_bytes())
    data[1000] ^= 0x01
    (served / "nsr001.ecg").write_bytes(bytes(data))
    with pytest.raises(ChecksumMismatch, match=r"nsr001\.ecg: sha256 .* refused"):
        download_record("nsr001", base_url=url)
    left = sorted(p.name for p in (isolated / "physionet" / "nsr2db").iterdir())
    assert "nsr001.ecg" not in left and not [n for n in left if n.startswith(".")]


def test_tampered_cache_file_is_refused(server, isolated):
    url, _ = server
    folder = download_record("nsr001", base_url=url)
    (folder / "nsr001.hea").write_text("nsr001 0 128 0\n")
    with pytest.raises(ChecksumMismatch, match=r"cached file .*nsr001\.hea.*delete it"):
        load_record("nsr001", download=False)


def test_download_error_when_server_lacks_the_file(server, isolated):
    url, _ = server
    with pytest.raises(DownloadError, match=r"chfdb/1\.0\.0/chf01\.ecg"):
        download_record("chf01", base_url=url)


def test_injected_fetch_function(isolated, mirror):
    seen = []

    def fetch(url):
        seen.append(url)
        return (mirror / "nsrdb" / url.rsplit("/", 1)[1]).read_bytes()

    folder = download_record("16265", base_url="http://example.invalid/files", fetch=fetch)
    assert seen == [
        "http://example.invalid/files/nsrdb/1.0.0/16265.atr",
        "http://example.invalid/files/nsrdb/1.0.0/16265.hea",
    ]
    assert (folder / "16265.atr").read_bytes() == (mirror / "nsrdb" / "16265.atr").read_bytes()


def test_beat_symbols_are_wfdbs_qrs_set():
    from cardiotone.cleaning import BEAT_SYMBOLS
    from cardiotone.physionet import _wfdb

    with _wfdb() as wfdb:
        table = wfdb.io.annotation.ann_label_table
        is_qrs = wfdb.io.annotation.is_qrs
    qrs = {s for code, s in zip(table.label_store, table.symbol, strict=True) if is_qrs[code]}
    assert qrs == BEAT_SYMBOLS


def test_db_prefix_conflicting_with_db_argument():
    assert find_db("nsr001", "nsr2db") == find_db("nsr2db/nsr001", "nsr2db") == ("nsr2db", "nsr001")
    with pytest.raises(BadInput, match="give one database"):
        find_db("nsr2db/nsr001", "chf2db")
