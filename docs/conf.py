"""Sphinx configuration of the sb3-rlad documentation (build: ``python -m sphinx -W --keep-going -b html docs OUT``)."""

import contextlib
import importlib
import importlib.util
import io
import os
import re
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

# Internal notes of the developers that docstrings cite: not part of the published documentation
_INTERNAL_REFERENCES = [
    re.compile(r"DESIGN\.md, (?=the paper\))"),
    re.compile(r" ?\(DESIGN\.md[^()]*\)"),
    re.compile(r"DESIGN\.md(, | section \d+(\.\d+)?)?"),
    re.compile(r"``/[^`]*/shared/[^`]*``, "),  # a path on the developers' machines
]


# The docstrings write formulas as plain text outside ``literals``: |Q| is an absolute value, not a reST
# substitution, and a lone * (a'*, (n, *shape), Q*) is a product or a superscript, not emphasis.
_LITERAL = re.compile(r"(``.+?``)", re.DOTALL)
_ABSOLUTE_VALUE = re.compile(r"\|([^|\s`]+)\|")
_LONE_STAR = re.compile(r"(?<![*\\])\*(?!\*)")


def _escape_plain_text(text: str) -> str:
    """Escape ``|x|`` and lone ``*`` in the parts of ``text`` that are not inline literals."""
    parts = _LITERAL.split(text)
    for index in range(0, len(parts), 2):
        parts[index] = _LONE_STAR.sub(r"\\*", _ABSOLUTE_VALUE.sub(r"\\|\1\\|", parts[index]))
    return "".join(parts)


def clean_docstring(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """
    ``autodoc-process-docstring``: remove citations of the developers' design notes, and escape the plain-text
    formula characters that reST would read as markup (see above). The number of lines is kept.
    """
    text = "\n".join(lines)
    for pattern in _INTERNAL_REFERENCES:
        text = pattern.sub("", text)
    lines[:] = _escape_plain_text(text).split("\n")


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


class IfImportable(SphinxDirective):
    """
    ``.. if-importable:: sb3_rlad.detectors.vae`` (a module) or ``sb3_rlad.common.offline:DivergenceError`` (a
    name in a module): parse the content only if it exists in the checkout, for pages about code that is still
    being added or moved.
    """

    required_arguments = 1
    has_content = True

    def run(self) -> list[nodes.Node]:
        if not _importable(self.arguments[0]):
            return []
        container = nodes.container()
        self.state.nested_parse(self.content, self.content_offset, container)
        return container.children


def _importable(target: str) -> bool:
    module_name, _, attribute = target.partition(":")
    try:
        if importlib.util.find_spec(module_name) is None:
            return False
    except ModuleNotFoundError:  # a parent package is missing
        return False
    return not attribute or hasattr(importlib.import_module(module_name), attribute)


def setup(app: Sphinx) -> dict[str, Any]:
    app.connect("autodoc-process-docstring", clean_docstring)
    app.add_directive("cli-help", CliHelp)
    app.add_directive("if-importable", IfImportable)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
