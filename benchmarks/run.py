"""Run every benchmark and print the figures beside their baselines, measured in the same run.

Each ``benchmarks/bench_*.py`` defines ``figures(quick: bool) -> list[Figure]``. This script
imports them in name order, prints one table (figure, ours, baseline, ratio, target, verdict)
with the machine's facts, and with ``--write`` stores it in ``benchmarks/results.md`` with the
code it ran (commit and src/ tree, ``tools/provenance.py``; a stale banner once a src/ file
the benchmarks use changes).

Usage: ``python benchmarks/run.py [--quick] [--write] [--only NAME ...]``
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tools"))

import provenance  # noqa: E402
from _harness import Figure, format_table  # noqa: E402


def machine_facts() -> str:
    import numpy as np

    try:
        cfg = np.show_config(mode="dicts")
        blas = cfg["Build Dependencies"]["blas"]["name"]
    except Exception:  # numpy's config layout differs between versions
        blas = "unknown"
    return (
        f"cores: {os.cpu_count()}, python {platform.python_version()}, numpy {np.__version__} "
        f"(BLAS: {blas}), {platform.machine()}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, for a smoke test")
    ap.add_argument("--write", action="store_true", help="write benchmarks/results.md")
    ap.add_argument("--only", nargs="*", default=None, help="bench module names to run")
    args = ap.parse_args(argv)
    figs: list[Figure] = []
    for path in sorted(HERE.glob("bench_*.py")):
        if args.only and path.stem not in args.only and path.stem[6:] not in args.only:
            continue
        spec = importlib.util.spec_from_file_location(path.stem, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        print(f"running {path.name} ...", file=sys.stderr, flush=True)
        figs.extend(mod.figures(quick=args.quick))
    state = provenance.code_state()
    text = f"Machine: {machine_facts()}\n\n{format_table(figs)}\n"
    print(text)
    if args.write:
        out = HERE / "results.md"
        out.write_text(
            f"# Benchmark results\n\nCode: {provenance.describe(state)}"
            f"{' (quick sizes)' if args.quick else ''}.\n{provenance.stamp_line(state)}\n\n" + text
        )
        # made from uncommitted src/ changes: stale from the start
        provenance.mark(out, state, provenance.bench_dependencies())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
