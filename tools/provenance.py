"""Which code produced a recorded output, and whether that output is stale.

An output (an analysis folder, one benchmark module's section of ``benchmarks/results.md``)
records the code state it was made with: the commit, the git tree of ``src/`` at that commit,
and whether ``src/`` had uncommitted changes. It is fresh when no file under ``src/`` that its
scripts use has changed its code since that commit (committed or not; docstrings and comments
are not code, :func:`code_of`): the scripts' :func:`dependencies`, the closure of their
imports over the source tree. A change elsewhere in ``src/`` (a tracking module, for an
analysis that never imports it) leaves it fresh; a missing record, a record made from
uncommitted changes, or a commit git does not know makes it stale.
A stale output file (or section) carries a banner starting with :data:`STALE_MARK` that names
the code it came from and the files changed since; ``tests/test_provenance.py`` fails when a
stale output has no banner (or a fresh one has one).

Usage::

    .venv/bin/python tools/provenance.py benchmarks/results.md   # add or drop its banners
"""

from __future__ import annotations

import ast
import functools
import json
import re
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
STALE_MARK = "> **STALE OUTPUTS**"
_STAMP = re.compile(r"^<!-- code: (\{.*\}) -->$", re.MULTILINE)
# Not followed: imports by a name read at run time. ``fitresult`` rebuilds a saved fit's model
# from the class name stored in the file; the fits an analysis loads are ones it wrote, from
# model classes it imports itself (so their files are among its dependencies already).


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


def _module_file(name: str) -> Path | None:
    """The source file of module ``name`` under src/ (a package's ``__init__.py``)."""
    base = SRC.joinpath(*name.split("."))
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def _lazy_tables() -> dict[str, dict[str, str]]:
    """Per package with a ``_LAZY`` table in its ``__init__`` (``cardiotone``,
    ``cardiotone.models``): its lazily imported names -> their modules (cardiotone's lazily
    imported subpackages included)."""
    out = {}
    for init in sorted(SRC.rglob("__init__.py")):
        pkg = ".".join(init.parent.relative_to(SRC).parts)
        for node in ast.walk(_parse(init, init.stat().st_mtime_ns)):
            if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "_LAZY" for t in node.targets
            ):
                table = {k: f"{pkg}.{v}" for k, v in ast.literal_eval(node.value).items()}
                out[pkg] = out.get(pkg, {}) | table
    subpackages = ("models", "analytic", "checks", "priors")
    out.setdefault("cardiotone", {}).update({n: f"cardiotone.{n}" for n in subpackages})
    return out


def _dotted(node) -> list[str] | None:
    """``a.b.c`` of an attribute chain rooted at a name, as ["a", "b", "c"]."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    return [node.id, *reversed(parts)] if isinstance(node, ast.Name) else None


def _resolve(dotted: str, lazy: dict[str, dict[str, str]]) -> str:
    """A dotted name with lazily imported names replaced by their modules, step by step
    (``cardiotone.models.HistoryRates`` -> ``cardiotone.models.history``)."""
    parts = dotted.split(".")
    name = parts[0]
    for part in parts[1:]:
        name = lazy.get(name, {}).get(part, f"{name}.{part}")
    return name


@functools.lru_cache(maxsize=1024)
def _parse(path: Path, mtime_ns: int) -> ast.Module:
    """The syntax tree of ``path`` (cached per file version: one parse per report)."""
    return ast.parse(path.read_text())


def _imports(path: Path, module: str | None, lazy: dict[str, dict[str, str]]) -> set[str]:
    """Dotted names ``path`` imports anywhere (function bodies included): absolute and
    relative imports, submodules named in ``from pkg import name``, and lazily imported
    names (:func:`_lazy_tables`) reached as ``from pkg import name`` or ``<alias>.name``."""
    tree = _parse(path, path.stat().st_mtime_ns)
    package = None
    if module is not None:
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names, aliases = set(), {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                names.add(a.name)
                if a.asname:
                    aliases[a.asname] = a.name
                else:
                    aliases[a.name.split(".")[0]] = a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if package is None:
                    continue
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module
            names.add(base)
            for a in node.names:
                full = _resolve(f"{base}.{a.name}", lazy)
                names.add(full)
                aliases[a.asname or a.name] = full
    for node in ast.walk(tree):
        dotted = _dotted(node) if isinstance(node, ast.Attribute) else None
        if dotted and dotted[0] in aliases and aliases[dotted[0]].startswith("cardiotone"):
            full = ".".join([aliases[dotted[0]], *dotted[1:]])
            if any(full.startswith(pkg + ".") or full == pkg for pkg in lazy):
                names.add(_resolve(full, lazy))
    return names


def run_after(path: Path) -> str | None:
    """The stem a script declares with a module-level ``RUN_AFTER = "<stem>"`` line: the
    script in its folder whose outputs (or code, loaded by path) it uses; None without one."""
    for line in Path(path).read_text().splitlines():
        if line.startswith("RUN_AFTER = "):
            return line.split("=", 1)[1].strip().strip("\"'")
    return None


def dependencies(scripts: Iterable[Path]) -> set[str]:
    """The files under src/ (repo-relative posix paths) that ``scripts`` use: the closure of
    their imports over the source tree, following the scripts' own helper modules in their
    folder (``_common``, ``_harness``), the script named by their ``RUN_AFTER`` (:func:`run_after`:
    its outputs are made by its code) and every package ``__init__`` on the way (a file under
    src/ given as a script counts with its imports). Static, so it over-counts a little (an
    import in a branch never taken), never under-counts a static import."""
    lazy = _lazy_tables()
    todo = [(Path(p).resolve(), None) for p in scripts]
    for i, (path, _) in enumerate(todo):  # a source file given as a script: its own name
        if path.is_relative_to(SRC):
            name = ".".join(path.relative_to(SRC).with_suffix("").parts)
            todo[i] = (path, name.removesuffix(".__init__"))
    seen_files: set[Path] = set()
    out: set[str] = set()
    while todo:
        path, module = todo.pop()
        if path in seen_files:
            continue
        seen_files.add(path)
        if path.is_relative_to(SRC):
            out.add(path.relative_to(REPO).as_posix())
        found = _imports(path, module, lazy)
        before = run_after(path) if module is None and path.suffix == ".py" else None
        if before is not None and (path.parent / f"{before}.py").is_file():
            todo.append((path.parent / f"{before}.py", None))
        for name in found:
            parts = name.split(".")
            if parts[0] != "cardiotone":
                local = path.parent / f"{name}.py"
                if module is None and local.is_file():
                    todo.append((local, None))
                continue
            for i in range(1, len(parts) + 1):
                sub = ".".join(parts[:i])
                f = _module_file(sub)
                if f is not None:
                    out.add(f.relative_to(REPO).as_posix())
                    todo.append((f, sub))
    return out


def code_of(text: str | None) -> str | None:
    """What a Python source does, without what it says: its syntax tree with every module,
    class and function docstring removed (comments and layout never reach the tree); None
    for a missing file, the text itself for one that does not parse. Nothing under src/
    reads a docstring at run time, so two sources with the same code give the same
    outputs."""
    if text is None:
        return None
    try:
        tree = ast.parse(text)
    except SyntaxError:
        return text
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


def _code_changed(commit: str, path: str) -> bool:
    """Whether ``path``'s code (:func:`code_of`; any change for a file that is not Python)
    differs between ``commit`` and the working tree."""
    old = _git("show", f"{commit}:{path}")
    f = REPO / path
    new = f.read_text() if f.is_file() else None
    if not path.endswith(".py"):
        return old != (None if new is None else new.strip())
    return code_of(old) != code_of(new)


def changed_since(commit: str | None) -> set[str] | None:
    """Files under src/ whose code differs between ``commit`` and the working tree (committed
    or not, untracked included; a change to docstrings or comments alone does not count,
    :func:`code_of`); None when git does not know the commit."""
    if not commit:
        return None
    diff = _git("diff", "--name-only", commit, "--", "src")
    if diff is None:
        return None
    untracked = _git("ls-files", "--others", "--exclude-standard", "--", "src") or ""
    files = {ln for ln in (diff + "\n" + untracked).splitlines() if ln}
    return {f for f in files if _code_changed(commit, f)}


def staleness(recorded: dict | None, current: dict, deps: set[str] | None = None) -> str | None:
    """None when ``recorded`` is current, else why not. Current: made from committed code
    (``src_dirty`` False) and either the same ``src/`` tree as ``current`` (clean) or, given
    ``deps``, no file of ``deps`` changed since the recorded commit."""
    if not recorded or not recorded.get("src_tree"):
        return "no recorded code"
    if recorded.get("src_dirty") is not False:
        return "made from uncommitted src/ changes"
    if recorded["src_tree"] == current.get("src_tree") and current.get("src_dirty") is False:
        return None
    if deps is None:
        return "src/ changed since"
    changed = changed_since(recorded.get("commit"))
    if changed is None:
        return "its commit is unknown to git"
    hit = sorted(changed & deps)
    if not hit:
        return None
    shown = ", ".join(h.removeprefix("src/cardiotone/") for h in hit[:4])
    return f"changed since: {shown}" + (f" and {len(hit) - 4} more" if len(hit) > 4 else "")


def is_fresh(recorded: dict | None, current: dict, deps: set[str] | None = None) -> bool:
    """True when ``recorded`` is current (:func:`staleness`)."""
    return staleness(recorded, current, deps) is None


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


def banner(stale: dict[str, tuple[dict | None, str]], current: dict) -> str:
    """The stale banner for outputs ``{name: (recorded state, reason)}``: which code made
    each and why it is stale (:func:`staleness`)."""
    made = "; ".join(
        f"{name}: {describe(rec)}" + (f" ({why})" if rec and rec.get("commit") else "")
        for name, (rec, why) in stale.items()
    )
    now = describe(current)
    return (
        f"{STALE_MARK} -- made by code older than the src/ they use (now {now}): {made}. "
        "Their numbers may not be what this code gives; rerun to refresh them."
    )


def _mark_lines(lines: list[str], name: str, current: dict, deps: set[str] | None) -> bool:
    """Drop any stale banner from ``lines`` (a title line, then the body with one stamp) and
    add a fresh one under the title when the stamp is stale; returns whether it is."""
    lines[:] = [ln for ln in lines if not ln.startswith(STALE_MARK)]
    recorded = read_stamp("\n".join(lines))
    why = staleness(recorded, current, deps)
    if why is not None:
        lines[1:1] = ["", banner({name: (recorded, why)}, current)]
    return why is not None


def mark(path: Path, current: dict | None = None, deps: set[str] | None = None) -> bool:
    """Add (or drop) the stale banner of a Markdown output with one stamp line, right under
    its title; returns whether it is stale. ``deps``: the src/ files its code uses
    (:func:`dependencies`); None counts every change under src/."""
    current = code_state() if current is None else current
    lines = path.read_text().splitlines()
    stale = _mark_lines(lines, path.name, current, deps)
    path.write_text(re.sub(r"\n{3,}", "\n\n", "\n".join(lines)) + "\n")
    return stale


def split_sections(text: str) -> tuple[str, dict[str, str]]:
    """``text``'s head (before the first ``## `` heading) and its sections by heading name
    (each section's text starts with its heading line)."""
    parts = re.split(r"^(?=## )", text, flags=re.MULTILINE)
    head, sections = parts[0], {}
    for part in parts[1:]:
        sections[part.splitlines()[0][3:].strip()] = part
    return head, sections


def mark_sections(path: Path, current: dict | None = None, deps_of=None) -> dict[str, bool]:
    """:func:`mark` for each ``## name`` section of ``path`` on its own (each with its own
    stamp, made by its own run); ``deps_of(name)`` gives the src/ files a section's code
    uses (default :func:`bench_dependencies` of module ``name``). Returns
    ``{name: stale}``."""
    current = code_state() if current is None else current
    deps_of = bench_dependencies if deps_of is None else deps_of
    head, sections = split_sections(path.read_text())
    stale, out = {}, [head.rstrip("\n") + "\n"]
    for name, body in sections.items():
        lines = body.rstrip("\n").splitlines()
        stale[name] = _mark_lines(lines, name, current, deps_of(name))
        out.append(re.sub(r"\n{3,}", "\n\n", "\n".join(lines)) + "\n")
    path.write_text("\n".join(out))
    return stale


def bench_dependencies(module: str | None = None) -> set[str]:
    """The src/ files benchmark ``module`` (``bench_fit``; None: every benchmark) uses,
    with the shared ``benchmarks/_harness.py`` and ``run.py``."""
    bench = REPO / "benchmarks"
    files = sorted(bench.glob("*.py")) if module is None else [bench / f"{module}.py"]
    return dependencies(files + [bench / "_harness.py", bench / "run.py"])


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        path = Path(arg).resolve()
        if path.parent == REPO / "benchmarks":
            for name, stale in mark_sections(path).items():
                print(f"{arg} {name}: {'stale (banner added)' if stale else 'fresh'}")
        else:
            print(f"{arg}: {'stale (banner added)' if mark(path) else 'fresh'}")
