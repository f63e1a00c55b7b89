"""The cohort table as one self-contained HTML page (``cohort.html`` of
:func:`cardiotone.cohort.fit_cohort`): each record links to its report."""

from __future__ import annotations

import html
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .fitresult import HDI_PROB

__all__ = ["cohort_page"]

_TRACK_NOTE = ("segment_ks_inside: share of 1000-interval segments with the KS distance of the "
               "one-step PIT inside its 95% band; sigma_*: walk sd per beat (log units, "
               "empirical Bayes); track_s: tracking wall time.")  # fmt: skip


def cohort_page(table, settings: Mapping[str, Any], out: Path, track: bool = False) -> str:
    """A self-contained HTML page of the cohort table; each record links to its report."""
    shown = table.copy()

    def link(row) -> str:
        name = html.escape(str(row["record"]))
        folder = row["folder"]
        if row["status"] == "failed" or not isinstance(folder, str):
            return name
        href = html.escape(Path(os.path.relpath(folder, out), "report.html").as_posix())
        return f'<a href="{href}">{name}</a>'

    shown["record"] = [link(r) for _, r in table.iterrows()]
    shown["error"] = [html.escape(str(e)) if isinstance(e, str) else "" for e in table["error"]]
    shown = shown.drop(columns="folder")
    counts = ", ".join(f"{k} {v}" for k, v in table["status"].value_counts().items())
    body = shown.to_html(index=False, escape=False, na_rep="", float_format=lambda x: f"{x:.4g}")
    return (
        "<!doctype html>\n<html><head><meta charset='utf-8'><title>cardiotone cohort</title>"
        "<style>body{font-family:sans-serif}table{border-collapse:collapse;font-size:12px}"
        "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}</style></head><body>\n"
        f"<h1>cardiotone cohort: {len(table)} records</h1>\n"
        f"<p>{html.escape(counts)}. Settings: {html.escape(json.dumps(dict(settings)))}. "
        + (_TRACK_NOTE if track else f"Medians and {HDI_PROB:.0%} HDIs; LOO is PSIS-LOO.")
        + "</p>\n"
        f"{body}\n</body></html>\n"
    )
