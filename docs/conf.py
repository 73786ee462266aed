"""Sphinx configuration of the sb3-rlad documentation (build: ``python -m sphinx -W --keep-going -b html docs OUT``)."""

import contextlib
import importlib
import io
import os
import shlex
import sys
from pathlib import Path
from typing import Any

from docutils import nodes
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

ROOT = Path(__file__).resolve().parent.parent
# Document the checkout being built, not whatever copy of the package is installed
sys.path.insert(0, str(ROOT))
# Scoring and training code runs at import time nowhere, but keep torch quiet and small
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sb3_rlad  # noqa: E402

# -- Project information

project = "sb3-rlad"
author = "sb3-rlad contributors"
copyright = "sb3-rlad contributors"
version = release = sb3_rlad.__version__

# -- General configuration

# No sphinx.ext.viewcode: the source is in the repository, and its pages would double the build time
extensions = ["sphinx.ext.autodoc"]
try:
    import sphinx_rtd_theme  # noqa: F401

    extensions.append("sphinx_rtd_theme")
    html_theme = "sphinx_rtd_theme"
except ImportError:
    html_theme = "alabaster"

templates_path: list[str] = []
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
root_doc = "index"
language = "en"
# Cross-references to SB3, PyTorch or Gymnasium classes cannot resolve without their (remote) inventories
nitpicky = False
# No math extension: mathjax loads a remote script and imgmath needs LaTeX, so formulas are literal blocks
highlight_language = "python"
pygments_style = "sphinx"
default_role = "literal"
# Primes (a', s') are notation, not apostrophes to curl
smartquotes = False

# -- Autodoc: the docstrings use reST ``:param:`` fields

autoclass_content = "class"
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
autodoc_default_options: dict[str, Any] = {
    "members": True,
    "show-inheritance": True,
}

# -- HTML output: everything local, nothing fetched by the browser

html_title = f"sb3-rlad {release}"
html_static_path = ["_static"]
html_css_files = ["custom.css"]
html_show_sourcelink = False
html_copy_source = False
html_theme_options: dict[str, Any] = {"navigation_depth": 3} if html_theme == "sphinx_rtd_theme" else {}


class CliHelp(SphinxDirective):
    """
    ``.. cli-help:: sb3_rlad.train [ARG ...]``: the ``--help`` text of a command line, as a literal block,
    taken from the module's ``main(argv)`` at build time so that it never drifts from the code.
    """

    required_arguments = 1
    final_argument_whitespace = True
    has_content = False

    def run(self) -> list[nodes.Node]:
        module_name, *argv = shlex.split(self.arguments[0])
        main = importlib.import_module(module_name).main
        output = io.StringIO()
        columns = os.environ.get("COLUMNS")
        os.environ["COLUMNS"] = "100"
        try:
            with contextlib.redirect_stdout(output):
                main([*argv, "--help"])
        except SystemExit:
            pass
        finally:
            if columns is None:
                del os.environ["COLUMNS"]
            else:
                os.environ["COLUMNS"] = columns
        text = output.getvalue().rstrip()
        if not text:
            raise self.error(f"{module_name} {' '.join(argv)} --help printed nothing")
        block = nodes.literal_block(text, text)
        block["language"] = "text"
        return [block]


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("cli-help", CliHelp)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
