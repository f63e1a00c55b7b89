"""Which code produced a recorded output, and whether that output is stale.

An output (an analysis folder, ``benchmarks/results.md``) records the code state it was made
with: the commit, the git tree of ``src/`` at that commit, and whether ``src/`` had uncommitted
changes. It is fresh when the recorded ``src/`` tree is the one checked out now, with no
uncommitted changes then; any change under ``src/`` since (a commit, a merge, a squash) makes
it stale, and so does a missing record. A stale output file carries a banner starting with
:data:`STALE_MARK` that names the code it came from; ``tests/test_provenance.py`` fails when a
stale output has no banner (or a fresh one has one).

Usage::

    .venv/bin/python tools/provenance.py benchmarks/results.md   # add or drop its banner
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STALE_MARK = "> **STALE OUTPUTS**"
_STAMP = re.compile(r"^<!-- code: (\{.*\}) -->$", re.MULTILINE)


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True)
    except OSError:
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def code_state() -> dict:
    """The checked-out code: ``commit``, ``src_tree`` (git tree id of ``src/`` at HEAD) and
    ``src_dirty`` (uncommitted changes under ``src/``); None values outside a git checkout."""
    status = _git("status", "--porcelain", "--", "src")
    return {
        "commit": _git("rev-parse", "HEAD"),
        "src_tree": _git("rev-parse", "HEAD:src"),
        "src_dirty": None if status is None else bool(status),
    }


def is_fresh(recorded: dict | None, current: dict) -> bool:
    """True when ``recorded`` was made from exactly the ``src/`` checked out in ``current``."""
    return bool(
        recorded
        and recorded.get("src_tree")
        and recorded.get("src_dirty") is False
        and recorded["src_tree"] == current["src_tree"]
    )


def describe(recorded: dict | None) -> str:
    """'git <short commit>' (with '+ uncommitted src/ changes'), or 'no recorded code'."""
    if not recorded or not recorded.get("commit"):
        return "no recorded code commit"
    text = f"git {recorded['commit'][:10]}"
    return text + (" + uncommitted src/ changes" if recorded.get("src_dirty") else "")


def stamp_line(state: dict) -> str:
    """The machine-readable line that records ``state`` in a Markdown output."""
    return f"<!-- code: {json.dumps(state, sort_keys=True)} -->"


def read_stamp(text: str) -> dict | None:
    match = _STAMP.search(text)
    return json.loads(match.group(1)) if match else None


def banner(stale: dict[str, dict | None], current: dict) -> str:
    """The stale banner for outputs ``{name: recorded state}``: which code made each, and
    that ``src/`` has changed since."""
    made = "; ".join(f"{name}: {describe(rec)}" for name, rec in stale.items())
    now = describe(current)
    return (
        f"{STALE_MARK} -- made by code older than the current src/ ({now}): {made}. Their "
        "numbers may not be what this code gives; rerun to refresh them."
    )


def mark(path: Path, current: dict | None = None) -> bool:
    """Add (or drop) the stale banner of a Markdown output with one stamp line, right under
    its title; returns whether it is stale."""
    current = code_state() if current is None else current
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith(STALE_MARK)]
    text = "\n".join(lines)
    recorded = read_stamp(text)
    stale = not is_fresh(recorded, current)
    if stale:
        lines.insert(1, "")
        lines.insert(2, banner({path.name: recorded}, current))
    text = re.sub(r"\n{3,}", "\n\n", "\n".join(lines)) + "\n"
    path.write_text(text)
    return stale


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(f"{arg}: {'stale (banner added)' if mark(Path(arg)) else 'fresh'}")
