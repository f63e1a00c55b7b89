"""Sphinx configuration of the cardiotone site (``make docs`` builds it into _build/html)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _site import escape_absolute_values, unresolved_in_pages, write_generated_pages  # noqa: E402

import cardiotone  # noqa: E402

project = "cardiotone"
author = "cardiotone developers"
copyright = "cardiotone developers"
release = version = cardiotone.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.viewcode",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax copied into the site: the maths render offline
    "numpydoc",
    "myst_nb",
]

# -- sources -----------------------------------------------------------------------------------
exclude_patterns = ["_build", "**.ipynb_checkpoints", "README.md"]
templates_path = ["_templates"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"

# The API reference: every public module of the package, found by walking it (autosummary
# :recursive:), so a new module appears without editing the docs. Only names in a module's
# __all__ are documented.
autosummary_generate = True
autosummary_ignore_module_all = False
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
numpydoc_xref_param_type = False

# References in docstrings that do not resolve are shown as plain code (no intersphinx: the
# build needs no network); those written in the site's own pages must resolve (see setup).
nitpicky = False
suppress_warnings = ["ref.citation"]  # a References entry need not be cited in the text

# -- MyST and notebooks --------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
nb_execution_mode = "force"  # the tutorial is run at every build: it cannot go stale
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

# -- output --------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"cardiotone {release}"
html_static_path: list[str] = []
html_show_sourcelink = False

# Pages made from the repository at every build: one per analysis (with its part of
# analyses/RESULTS.md), the top-level API and the command-line reference.
write_generated_pages(HERE)


def setup(app):
    app.connect("missing-reference", unresolved_in_pages)
    app.connect("autodoc-process-docstring", escape_absolute_values, priority=400)
