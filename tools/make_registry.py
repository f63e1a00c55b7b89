"""Build src/cardiotone/data/registry.json from a PhysioNet mirror.

Usage::

    .venv/bin/python tools/make_registry.py /work/shared/data/physionet

For nsr2db, chf2db and nsrdb the record list comes from the mirror's ``RECORDS``, the sha256 of
each record file from its ``SHA256SUMS`` (each file is re-hashed and must match), the DOI from
``DOI``, and per-record figures (beats, hours, age, sex) from reading every record. Exception:
nsrdb's ``SHA256SUMS`` predates PhysioNet's edit of the ``.hea`` headers (it lists the older
``NNNNN.hea-`` contents), so for those headers the registry records the hash of the file actually
served, i.e. the mirror's current ``.hea``; the entry's ``notes`` says so. chfdb is not in the
mirror: its record list and ``.ecg`` hashes are written here from SOURCES.md (Git LFS pointers).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "src" / "cardiotone" / "data" / "registry.json"

MIRRORED = {
    "nsr2db": {
        "title": "Normal Sinus Rhythm RR Interval Database",
        "annotator": "ecg",
        "license": "ODC-By-1.0",
        "notes": "Beat annotations from Holter recordings (no signals exist for this database).",
    },
    "chf2db": {
        "title": "Congestive Heart Failure RR Interval Database",
        "annotator": "ecg",
        "license": "ODC-By-1.0",
        "notes": "Beat annotations from Holter recordings (no signals exist for this database).",
    },
    "nsrdb": {
        "title": "MIT-BIH Normal Sinus Rhythm Database",
        "annotator": "atr",
        "license": "ODC-By-1.0 (stated by a third-party copy; not checked on PhysioNet's page)",
        "notes": (
            "Only .atr and .hea are used (signals not needed). The .hea sha256 values are those of "
            "the headers actually served (the mirror's current NNNNN.hea): the mirror's SHA256SUMS "
            "lists the older NNNNN.hea- contents, from before PhysioNet's header edit (time field "
            "format and signal descriptions ECG1/ECG2; fs, length and base time unchanged)."
        ),
    },
}

# From SOURCES.md of the shared mirror: sha256 recorded in Git LFS pointers of
# DDVats/AI-Medical-Assistant (commit 2f927a8), data/chfdb/.
CHFDB_ECG = {
    "chf01": "be4560968b344fdedceec5977ee598f8db4cd00cda43eb53182e50e63e853bc3",
    "chf02": "7530ad2e6b1786efc6008ca9a11f70e682f54e41aa4d384c1f3730a163bfef83",
    "chf03": "efa14d7e859b8bd3ce89724b3b238d362db8379d1835eea22558469eeef58714",
    "chf04": "9a172a2eb50925451af208f4555aff1f8ad36d5869110bad60f915652a35b53b",
    "chf05": "2146f57bd6f350e2c622baba5bd88fb14d6a332566ebdca5d918efef8e16b2ad",
    "chf06": "d29e077df7c9f8b37c2021b4368c9d3c2ad3bfac9d18fefa95b17b2c07ec32bc",
    "chf07": "d73603dfe69383c02267ab03e99b23eea6ca4e1e2de28c24e720a95267e88f8e",
    "chf08": "9744f7126aef6153db9bef11ea6459e36613a30458bcfbec2fa983f937dc37cf",
    "chf09": "d21f5627ac02caf5a4d11dd582a386dd3cfa792734dffdd27b5cf097e762bf8b",
    "chf10": "fa90fa1fb50547c03a2d988447eb6bc78dcab6a5ef366695740dcb8c5a9853f0",
    "chf11": "b2fd350b7be942aec3cca43ba7880ad62f98ad2e7c7e61d2e01fd5fdfb7cc93a",
    "chf12": "0d5c4ae135c9c5565f88050e9329ee9a2915e7087e2524a4a37efa0251d47f88",
    "chf13": "e1641ef3254d039865f1347d6eb7a2e9700a2842d5564ca519c42dd915070ef8",
    "chf14": "8303d2055d2ab73a5436216cb9cfb440a99273e322ed4791f89ba1360ce7e609",
    "chf15": "9c28d532d97f4747f09f38fae2c29d75838f18dd0d2be21f1f049f9c3d51245f",
}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _mirrored_entry(root: Path, db: str, spec: dict) -> dict:
    from cardiotone.cleaning import BEAT_SYMBOLS
    from cardiotone.physionet import parse_comments, read_annotations, read_header

    folder = root / db
    records = (folder / "RECORDS").read_text().split()
    sums = {}
    for line in (folder / "SHA256SUMS").read_text().splitlines():
        digest, fname = line.split(maxsplit=1)
        sums[fname.strip()] = digest
    files, stats, fs_seen = {}, {}, set()
    for rec in records:
        for ext in (spec["annotator"], "hea"):
            fname = f"{rec}.{ext}"
            actual = _sha256(folder / fname)
            if actual != sums.get(fname) and not (db == "nsrdb" and ext == "hea"):
                sys.exit(f"{db}/{fname}: sha256 {actual} differs from SHA256SUMS; stopping")
            files[fname] = actual
        fs, comments = read_header(folder / f"{rec}.hea")
        fs_seen.add(fs)
        samples, symbols = read_annotations(folder / f"{rec}.{spec['annotator']}")
        beats = samples[[s in BEAT_SYMBOLS for s in symbols]]
        who = parse_comments(comments)
        stats[rec] = {
            "beats": int(beats.size),
            "hours": round(float(beats[-1] - beats[0]) / fs / 3600.0, 3),
            "age": who["age"],
            "sex": who["sex"],
        }
    if len(fs_seen) != 1:
        sys.exit(f"{db}: records disagree on fs: {sorted(fs_seen)}")
    return {
        "title": spec["title"],
        "version": "1.0.0",
        "doi": (folder / "DOI").read_text().strip().removeprefix("doi:"),
        "license": spec["license"],
        "fs": fs_seen.pop(),
        "annotator": spec["annotator"],
        "header": True,
        "records": records,
        "files": files,
        "stats": stats,
        "notes": spec["notes"],
    }


def build(root: Path) -> dict:
    dbs = {db: _mirrored_entry(root, db, spec) for db, spec in MIRRORED.items()}
    dbs["chfdb"] = {
        "title": "BIDMC Congestive Heart Failure Database",
        "version": "1.0.0",
        "doi": "",
        "license": "not checked",
        "fs": 250.0,
        "annotator": "ecg",
        "header": False,
        "records": list(CHFDB_ECG),
        "files": {f"{rec}.ecg": h for rec, h in CHFDB_ECG.items()},
        "stats": {},
        "notes": (
            "Not in the shared mirror; downloaded on demand. Only the .ecg beat annotations are "
            "used (their sha256 from Git LFS pointers, see the mirror's SOURCES.md); no header "
            "hash is known, so headers are not read: fs 250 Hz comes from the registry and age "
            "and sex are unknown."
        ),
    }
    return {
        "schema": 1,
        "generated_by": "tools/make_registry.py",
        "databases": dbs,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mirror", type=Path, help="folder holding nsr2db/, chf2db/, nsrdb/")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    reg = build(args.mirror)
    args.out.write_text(json.dumps(reg, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
