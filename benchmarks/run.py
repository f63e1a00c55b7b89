"""Run every benchmark and print the figures beside their baselines, measured in the same run.

Each ``benchmarks/bench_*.py`` defines ``figures(quick: bool) -> list[Figure]``. This script
imports them in name order and prints one table per module (figure, ours, baseline, ratio,
target, verdict) with the machine's facts. With ``--write`` each module's table replaces that
module's section of ``benchmarks/results.md`` (the other sections stay as they were), stamped
with the code it ran (commit and src/ tree, ``tools/provenance.py``): a section gets a stale
banner once a src/ file its module uses changes. So the modules can be refreshed one run at a
time (``--only``), as the whole set takes over two hours on two cores.

Usage: ``python benchmarks/run.py [--quick] [--write] [--only NAME ...]``
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
from datetime import UTC, datetime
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
        f", load average {os.getloadavg()[1]:.1f} (5 min, at the end of the run)"
    )


HEAD = """# Benchmark results

One section per benchmark module (`benchmarks/bench_*.py`), each written by its own run of
`python benchmarks/run.py --write --only NAME` (`make bench` runs them all), with the machine,
the date and the code it ran. Figures in one section were measured in the same run, each beside
its baseline; figures in different sections may come from different runs. A section whose code
has changed since carries a STALE banner (`tools/provenance.py`).
"""


def write_section(out: Path, name: str, figs: list[Figure], state: dict, quick: bool) -> None:
    """Replace (or add) module ``name``'s section of ``out`` with ``figs``, atomically; keep
    the others as they are, in module-name order."""
    _, sections = provenance.split_sections(out.read_text()) if out.exists() else ("", {})
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    sections[name] = (
        f"## {name}\n\n{provenance.stamp_line(state)}\n\n"
        f"Run {when}, code {provenance.describe(state)}{' (quick sizes)' if quick else ''}. "
        f"Machine: {machine_facts()}.\n\n{format_table(figs)}\n"
    )
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text(HEAD + "\n" + "\n".join(sections[k] for k in sorted(sections)))
    tmp.replace(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, for a smoke test")
    ap.add_argument("--write", action="store_true", help="write the modules' sections")
    ap.add_argument("--only", nargs="*", default=None, help="bench module names to run")
    ap.add_argument("--out", type=Path, default=HERE / "results.md", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    print(f"Machine: {machine_facts()}\n")
    start = provenance.code_state()
    for path in sorted(HERE.glob("bench_*.py")):
        if args.only and path.stem not in args.only and path.stem[6:] not in args.only:
            continue
        spec = importlib.util.spec_from_file_location(path.stem, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        print(f"running {path.name} ...", file=sys.stderr, flush=True)
        figs = mod.figures(quick=args.quick)
        print(f"## {path.stem}\n\n{format_table(figs)}\n", flush=True)
        if args.write:  # written module by module: a killed run keeps what it finished
            now = provenance.code_state()  # src/ edited during the run: not what it ran
            same = all(now[k] == start[k] for k in ("src_tree", "src_dirty"))
            state = start if same else dict(start, src_dirty=True)
            write_section(args.out, path.stem, figs, state, args.quick)
            provenance.mark_sections(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
