"""Sphinx configuration of the cropnav-gym documentation site (MyST Markdown pages, the API
reference from the docstrings).

Build it with the ``docs`` extra installed:
    python -m sphinx -W --keep-going -b html docs docs/_build/html
``tests/test_sphinx.py`` runs the same build, warnings as errors.
"""

import importlib.metadata
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's package, installed or not

project = "cropnav-gym"
author = "cropnav-gym contributors"
try:
    release = importlib.metadata.version("cropnav-gym")
except importlib.metadata.PackageNotFoundError:
    release = "unreleased"
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
]

# Markdown pages; the generated API stubs land in api/ (ignored by git).
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]

# Headings get GitHub's anchors, so `page.md#a-heading` links work on GitHub and here alike.
myst_heading_anchors = 4
myst_enable_extensions = ["dollarmath"]
# Links to files outside docs/ (README.md, CHANGELOG.md, training/, agents/) are not pages of
# the site; tests/test_sphinx.py checks every relative link of README.md and docs/ itself.
suppress_warnings = ["myst.xref_missing"]

# The API reference: one page per module, found recursively from the package, so that a module
# that moves needs no edit here (docs/api.md).
autosummary_generate = True
autosummary_imported_members = False
# A package documents what it defines; what it re-exports (its __all__) is documented once, in
# the module that defines it.
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
# gymnasium's own step/reset docstrings are not the envs' to document (nor valid reST).
autodoc_inherit_docstrings = False
autodoc_typehints = "description"
autodoc_member_order = "bysource"
# The ray extra lives in a venv of its own; its modules are documented without importing Ray.
autodoc_mock_imports = ["ray"]
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# Type names in signatures that do not resolve (numpy's, casadi's, gymnasium's) are not errors:
# the site has no intersphinx inventories (CI reaches package registries only).
nitpicky = False


def markdown_blocks_as_text(app, what, name, obj, options, lines: list[str]) -> None:
    """Show a docstring's Markdown tables and headings as they read in the source.

    The envs' docstrings follow Gymnasium's env template, in Markdown (``## Observation Space``
    and pipe tables), which reST would misread; a table becomes a literal block, a heading a
    rubric.
    """
    out: list[str] = []
    in_table = False
    for line in lines:
        is_row = line.lstrip().startswith("|")
        if is_row and not in_table:
            if out and out[-1].strip():
                out.append("")
            out += ["::", ""]
        elif in_table and not is_row and line.strip():
            out.append("")
        in_table = is_row
        heading = re.match(r"^#{1,6} (.+)$", line)
        if heading:
            out.append(f".. rubric:: {heading[1]}")
        else:
            out.append(f"    {line}" if is_row else line)
    lines[:] = out


def setup(app) -> None:
    """Register the docstring hook."""
    app.connect("autodoc-process-docstring", markdown_blocks_as_text)


html_theme = "furo"
html_title = f"cropnav-gym {release}"
html_static_path: list[str] = []
