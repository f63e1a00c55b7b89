"""Shared timing helpers for the benchmark scripts."""

from __future__ import annotations

import time
from dataclasses import dataclass


@dataclass(frozen=True)
class Figure:
    """One benchmark figure: our time against a baseline measured in the same run.

    ``target`` is a human-readable statement; ``passed`` says whether it was met (None when
    the figure has no target). ``ours_s``/``baseline_s`` are seconds (``baseline_s`` may be
    None for absolute targets); ``note`` carries extra figures (ESS/s, peak RSS, ...).
    """

    name: str
    ours_s: float
    baseline: str | None
    baseline_s: float | None
    target: str
    passed: bool | None
    note: str = ""

    @property
    def ratio(self) -> float | None:
        return None if self.baseline_s is None else self.baseline_s / self.ours_s


def best_time(fn, *, repeat: int = 5, number: int = 1) -> float:
    """Best wall time of ``number`` calls of ``fn`` over ``repeat`` repetitions (seconds/call),
    after one untimed warm-up call (caches, imports, first-touch allocations)."""
    fn()
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def compare_times(ours, baseline, *, repeat: int) -> tuple[float, float]:
    """(ours, baseline) seconds per call, both by the same protocol: one warm-up call, then
    the best of ``repeat`` timed calls. Every figure with a baseline is timed this way."""
    return best_time(ours, repeat=repeat), best_time(baseline, repeat=repeat)


def _fmt_s(s: float | None) -> str:
    if s is None:
        return "-"
    if s < 1e-3:
        return f"{s * 1e6:.1f} us"
    if s < 1:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def format_table(figs: list[Figure]) -> str:
    """A Markdown table of the figures."""
    rows = [
        "| figure | ours | baseline | baseline time | ratio | target | verdict | note |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for f in figs:
        ratio = "-" if f.ratio is None else f"{f.ratio:,.1f}x"
        verdict = {True: "pass", False: "falls short", None: "-"}[f.passed]
        rows.append(
            f"| {f.name} | {_fmt_s(f.ours_s)} | {f.baseline or '-'} | {_fmt_s(f.baseline_s)} "
            f"| {ratio} | {f.target} | {verdict} | {f.note} |"
        )
    return "\n".join(rows)
