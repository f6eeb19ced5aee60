"""Sphinx configuration of the ismo documentation (build: python -m sphinx -W -b html docs OUT)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

project = "ismo"
author = "the ismo authors"
copyright = "the ismo authors"  # noqa: A001 - Sphinx's name

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "figures/*.md", "**/.ipynb_checkpoints"]

myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
# "ref.python": ambiguous short names such as ``nv`` in napoleon-parsed types.
suppress_warnings = ["myst.header", "ref.python"]

napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_mock_imports: list[str] = []

html_theme = "alabaster"
html_title = "ismo"


def _escape_bars(app, what, name, obj, options, lines):  # noqa: ANN001, ARG001
    """Escape |x| (absolute values in docstrings), which reST would read as substitutions."""
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        if "|" in line and not stripped.startswith(("|", "+")):
            lines[i] = line.replace("|", r"\|")


def setup(app):  # noqa: ANN001, ANN201
    """Register the docstring hook."""
    app.connect("autodoc-process-docstring", _escape_bars)
