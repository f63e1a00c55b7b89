"""Pages that ``conf.py`` makes from the repository at every build (into ``_generated/``).

- ``analyses/<script>.md``: one page per ``analyses/NN_topic.py``: what the script does (its
  docstring), how to run it, and its section of ``analyses/RESULTS.md`` (links to its output
  files kept working); ``results.md``: the whole of RESULTS.md.
- ``toplevel.rst``, ``models.rst``: the names ``import cardiotone`` and ``cardiotone.models``
  give (their ``__all__``; both packages import them on first use).
- ``cli.md``: every subcommand's ``--help``, from :func:`cardiotone.cli.build_parser`.

So a new analysis or subcommand is on the site at the next build without editing the docs.

Also the two Sphinx hooks of ``conf.py``: :func:`unresolved_in_pages` (a broken code link in a
hand-written page fails the build) and :func:`escape_absolute_values` (``|x|`` in docstrings).
"""

from __future__ import annotations

import ast
import os
import re
from pathlib import Path

__all__ = ["escape_absolute_values", "unresolved_in_pages", "write_generated_pages"]


def _write(path: Path, text: str) -> None:
    """Write only when the text changed (so Sphinx rebuilds only what changed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _results_sections(results: str) -> dict[str, str]:
    """RESULTS.md split at its ``## <script stem>`` headings."""
    parts = re.split(r"^## (\S+)\s*$", results, flags=re.MULTILINE)
    return {name: body for name, body in zip(parts[1::2], parts[2::2], strict=True)}


def _relink(markdown: str, source_dir: Path, page_dir: Path) -> str:
    """Relative links and images of ``markdown`` (written for ``source_dir``) made relative to
    ``page_dir``: images stay images, a link to a file becomes a download (the file is copied
    into the site); web links and anchors are left alone."""

    def fix(match: re.Match) -> str:
        label, target = match.group(1), match.group(2)
        if re.match(r"[a-z]+:|#", target):
            return match.group(0)
        moved = os.path.relpath(source_dir / target, page_dir)
        if label.startswith("!"):
            return f"{label}({moved})"
        return f"{{download}}`{label[1:-1]} <{moved}>`"

    return re.sub(r"(!?\[[^\]]*\])\(([^)\s]+)\)", fix, markdown)


def _analysis_page(script: Path, section: str | None, page_dir: Path) -> str:
    doc = ast.get_docstring(ast.parse(script.read_text())) or ""
    lead, _, rest = doc.partition("\n\n")
    lead = " ".join(lead.split())
    number, _, topic = script.stem.partition("_")
    lines = [
        f"# {number} {topic.replace('_', ' ')}",
        "",
        lead,
        "",
        f"Script `analyses/{script.name}`; run it with `python analyses/{script.name}` (its "
        "options: `--help`), or every analysis with `make analyses`. The findings of all "
        "analyses are in [RESULTS.md](results.md).",
        "",
    ]
    if rest.strip():  # the docstring is reST: rendered as such
        rst = rest.strip().splitlines()
        escape_absolute_values(None, "module", script.stem, None, {}, rst)
        lines += ["## Method", "", "```{eval-rst}", *rst, "```", ""]
    lines += ["## Results", ""]
    if section is None:
        lines.append(
            "RESULTS.md has no section for this script yet (run it, then `make analyses`)."
        )
    else:
        body = section.strip()
        first, _, after = body.partition("\n\n")
        if " ".join(first.split()) == lead:  # the lead, already said above
            body = after
        lines.append(_relink(body, script.parent, page_dir))
    return "\n".join(lines) + "\n"


def _analysis_pages(repo: Path, out: Path) -> None:
    analyses = repo / "analyses"
    page_dir = out / "analyses"
    results = (analyses / "RESULTS.md").read_text()
    sections = _results_sections(results)
    scripts = sorted(analyses.glob("[0-9][0-9]_*.py"))
    for script in scripts:
        text = _analysis_page(script, sections.get(script.stem), page_dir)
        _write(page_dir / f"{script.stem}.md", text)
    _write(page_dir / "results.md", _relink(results, analyses, page_dir))
    toc = "\n".join(["results", *(s.stem for s in scripts)])
    _write(
        page_dir / "index.md",
        "# Analyses\n\nThe paper's claims, tested one script at a time (`analyses/NN_topic.py`), "
        "and their findings in [RESULTS.md](results.md).\n\n"
        f"```{{toctree}}\n:maxdepth: 1\n\n{toc}\n```\n",
    )


def _cli_page(out: Path) -> None:
    import argparse

    from cardiotone.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    os.environ["COLUMNS"] = "100"  # fixed width, whatever the terminal
    lines = [
        "# Command line",
        "",
        "`cardiotone COMMAND ...`: errors print one line `cardiotone: error: ...` and exit with "
        "status 2 (`--debug` shows the traceback). Each subcommand's `--help`:",
        "",
    ]
    for name, p in sub.choices.items():
        lines += [f"## {name}", "", "```text", p.format_help().rstrip(), "```", ""]
    _write(out / "cli.md", "\n".join(lines))


def _namespace_page(out: Path, package: str, page: str, intro: str) -> None:
    """The names a lazy package gives (its ``__all__``), each documented on its own page."""
    from importlib import import_module

    names = [n for n in import_module(package).__all__ if not n.startswith("__")]
    title = f"The ``{package}`` namespace"
    lines = [
        title,
        "=" * len(title),
        "",
        f".. currentmodule:: {package}",
        "",
        intro,
        "",
        ".. autosummary::",
        "   :toctree: api",
        "",
        *(f"   {n}" for n in names),
        "",
    ]
    _write(out / page, "\n".join(lines))


def _toplevel_page(out: Path) -> None:
    """``import cardiotone`` gives these names (``cardiotone.__all__``); ``cardiotone.models``
    gives the models (its ``__all__``, imported on first use)."""
    _namespace_page(
        out,
        "cardiotone",
        "toplevel.rst",
        "``import cardiotone`` gives the entry points below (the heavier ones are imported on\n"
        "first use). Each is defined in one of the modules of the :doc:`package <api/cardiotone>`.",
    )
    _namespace_page(
        out,
        "cardiotone.models",
        "models.rst",
        "``from cardiotone.models import ...`` gives the models below, each imported on first\n"
        "use from its module in :doc:`cardiotone.models <api/cardiotone.models>`.",
    )


def write_generated_pages(docs: Path) -> None:
    """Write the analysis pages, the top-level API and the command-line page under
    ``docs/_generated``."""
    out = docs / "_generated"
    _analysis_pages(docs.parent, out)
    _toplevel_page(out)
    _cli_page(out)


# -- Sphinx hooks ------------------------------------------------------------------------------


_PAGES = ("index", "maths", "tutorial")  # written by hand: every link in them must resolve


def unresolved_in_pages(app, env, node, contnode):
    """A reference written in a hand-written page that finds no target is a build warning."""
    if node.get("refdoc") in _PAGES and node.get("refdomain") == "py":
        from sphinx.util import logging

        logging.getLogger("cardiotone.docs").warning(
            "%s reference target not found: %s", node["reftype"], node["reftarget"], location=node
        )


_PIPE = re.compile(r"(?<!\\)\|")


def _escape_pipes(text: str) -> str:
    parts = text.split("``")  # odd parts are inline literals: left as written
    return "``".join(p if k % 2 else _PIPE.sub(r"\\|", p) for k, p in enumerate(parts))


def escape_absolute_values(app, what, name, obj, options, lines):
    """Docstrings write |x| for an absolute value, which reST reads as a substitution: escape
    "|" outside literals, and leave lines that start with one (line blocks, tables)."""
    literal = None  # indentation of the line that opened a literal block ("::")
    for k, line in enumerate(lines):
        body = line.lstrip()
        indent = len(line) - len(body)
        if literal is not None and body and indent <= literal:
            literal = None
        if literal is None and "|" in body and not body.startswith(("|", "+")):
            lines[k] = line[:indent] + _escape_pipes(body)
        if literal is None and body.endswith("::"):
            literal = indent
