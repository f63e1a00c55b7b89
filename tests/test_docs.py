"""The documentation site's own code (docs/_site.py) and the README quick start against the
tutorial notebook. The site itself is built by `make docs` (Sphinx, warnings as errors)."""

from __future__ import annotations

import ast
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))

import _site  # noqa: E402


def _calls(code: str) -> list[tuple[str, tuple]]:
    """Each call in ``code``: the called name and its keyword arguments with constant values."""
    out = []
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            kw = tuple(
                sorted(
                    (k.arg, ast.literal_eval(k.value))
                    for k in node.keywords
                    if isinstance(k.value, ast.Constant)
                )
            )
            out.append((name, kw))
    return out


def test_readme_quick_start_matches_the_tutorial():
    """Every call of the README's Python quick start is made in the tutorial notebook, with the
    same keyword settings (so the two cannot drift apart)."""
    readme = (ROOT / "README.md").read_text()
    quick = readme.split("## Python quick start", 1)[1]
    code = re.search(r"```python\n(.*?)```", quick, re.DOTALL).group(1)
    notebook = json.loads((ROOT / "docs" / "tutorial.ipynb").read_text())
    cells = "\n".join("".join(c["source"]) for c in notebook["cells"] if c["cell_type"] == "code")
    tutorial = set(_calls(cells))
    missing = [c for c in _calls(code) if c[0] != "print" and c not in tutorial]
    assert not missing, f"README quick-start calls not in docs/tutorial.ipynb: {missing}"


def test_results_sections_split_at_script_headings():
    text = "# R\n\nintro\n\n## 01_a\n\nalpha\n### t\nrow\n\n## 02_b\n\nbeta\n"
    parts = _site._results_sections(text)
    assert list(parts) == ["01_a", "02_b"]
    assert "### t" in parts["01_a"] and "beta" in parts["02_b"] and "alpha" not in parts["02_b"]


def test_relink_moves_files_and_leaves_web_links(tmp_path):
    src, page = tmp_path / "analyses", tmp_path / "docs" / "_generated" / "analyses"
    md = "[t](output/a/t.csv) ![f](output/a/f.png) [w](https://x.org/a) [h](#top)"
    out = _site._relink(md, src, page)
    assert "{download}`t <../../../analyses/output/a/t.csv>`" in out
    assert "![f](../../../analyses/output/a/f.png)" in out
    assert "[w](https://x.org/a)" in out and "[h](#top)" in out


def test_generated_pages_cover_every_analysis_and_subcommand(tmp_path):
    from cardiotone.cli import build_parser

    docs = tmp_path / "docs"
    docs.mkdir()
    (tmp_path / "analyses").symlink_to(ROOT / "analyses")
    _site.write_generated_pages(docs)
    out = docs / "_generated"
    scripts = sorted(p.stem for p in (ROOT / "analyses").glob("[0-9][0-9]_*.py"))
    pages = sorted(p.stem for p in (out / "analyses").glob("[0-9][0-9]_*.md"))
    assert pages == scripts
    for name in scripts:
        text = (out / "analyses" / f"{name}.md").read_text()
        assert "[RESULTS.md](results.md)" in text
        for target in re.findall(r"<(\.\./[^>]+)>|\]\((\.\./[^)]+)\)", text):
            path = (out / "analyses" / (target[0] or target[1])).resolve()
            assert path.is_file(), f"{name}: link to a missing file {path}"
    cli = (out / "cli.md").read_text()
    sub = build_parser()._subparsers._group_actions[0].choices
    assert all(f"## {name}\n" in cli for name in sub)
    top = (out / "toplevel.rst").read_text()
    assert "   fit\n" in top and "   load_record\n" in top


@pytest.mark.parametrize(
    "line, expected",
    [
        ("the KS distance max |ECDF(u) - u|", r"the KS distance max \|ECDF(u) - u\|"),
        ("log |dx/dz| and ``a | b``", r"log \|dx/dz\| and ``a | b``"),
        ("| a line block", "| a line block"),
        ("already \\|x\\|", "already \\|x\\|"),
    ],
)
def test_absolute_values_are_escaped_outside_literals(line, expected):
    lines = [line]
    _site.escape_absolute_values(None, "function", "f", None, {}, lines)
    assert lines == [expected]


def test_literal_blocks_are_left_as_written():
    lines = ["Example::", "", "    |x| = 1", "", "after |y|"]
    _site.escape_absolute_values(None, "function", "f", None, {}, lines)
    assert lines == ["Example::", "", "    |x| = 1", "", r"after \|y\|"]
