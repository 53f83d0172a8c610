"""Sphinx configuration of the chainshear documentation.

Built the way the PyData projects (xarray, dask, numba) build theirs: Sphinx, pages in MyST
Markdown, the pydata theme, the API reference from the docstrings (autodoc/autosummary), and the
tutorial as a MyST text notebook that MyST-NB executes at build time.  The test suite builds it
with warnings as errors (``tests/test_docs.py``), so the docs cannot drift from the code.

    pip install ".[docs]"
    sphinx-build -W -b html docs docs/_build/html
"""

import chainshear.engine

project = "chainshear"
author = "the chainshear developers"
copyright = "2026, the chainshear developers"
release = chainshear.engine.__version__
version = release

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "_ext"))

extensions = [
    "chainshear_tables",          # reference tables generated from the registries
    "myst_nb",                     # MyST Markdown pages and executed text notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",         # the few numpy-style sections in docstrings
    "sphinx.ext.viewcode",
]

source_suffix = {".md": "myst-nb", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "**.ipynb_checkpoints", "jupyter_execute"]
root_doc = "index"

myst_enable_extensions = ["colon_fence", "dollarmath", "deflist"]
myst_heading_anchors = 3

# the tutorial runs a real study: execute it at every build, stop on any error in a cell
nb_execution_mode = "force"
nb_execution_raise_on_error = True
nb_execution_timeout = 600
nb_execution_in_temp = True
nb_merge_streams = True

autosummary_generate = True
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_typehints = "none"
napoleon_numpy_docstring = True
napoleon_google_docstring = False

html_theme = "pydata_sphinx_theme"
html_title = f"chainshear {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_static_path = []
html_show_sourcelink = False


# -- the docstrings' own style ---------------------------------------------------------------
# chainshear's docstrings list fields and arguments as aligned plain-text tables
# ("name      what it is, with units" and continuation lines indented under it), readable in
# a terminal and in ``help()``.  For Sphinx each such table becomes a definition list, and the
# characters reST would read as markup in plain prose (|x|, a lone *) are escaped.  Literal
# blocks (after "::") are left as they are.
import re  # noqa: E402

_ENTRY = re.compile(r"^(\s*)([A-Za-z_][\w.\[\]]*(?:\([\w, ]*\))?)\s{2,}(\S.*)$")


def _indent(line):
    return len(line) - len(line.lstrip())


def _escape(line):
    parts = line.split("``")
    for k in range(0, len(parts), 2):  # outside ``literals``
        p = parts[k].replace("|", "\\|")
        if p.count("*") % 2 == 1 or re.search(r"\*\w", p) and not re.search(r"\*\w[^*]*\w\*", p):
            p = p.replace("*", "\\*")
        parts[k] = p
    return "``".join(parts)


def _docstring_tables(app, what, name, obj, options, lines):
    out, i, literal = [], 0, None
    while i < len(lines):
        line = lines[i]
        if literal is not None:
            if line.strip() and _indent(line) <= literal:
                literal = None
            else:
                out.append(line)
                i += 1
                continue
        m = _ENTRY.match(line)
        if m and not line.rstrip().endswith("::"):
            base = len(m.group(1))
            if out and out[-1].strip() and not getattr(_docstring_tables, "_in_list", False):
                out.append("")
            body = [m.group(3)]
            i += 1
            while i < len(lines) and lines[i].strip() and _indent(lines[i]) > base:
                body.append(lines[i].strip())
                i += 1
            out.append(" " * base + m.group(2))
            out += [" " * (base + 4) + _escape(b) for b in body]
            _docstring_tables._in_list = True
            if i < len(lines) and lines[i].strip() and not _ENTRY.match(lines[i]):
                out.append("")
                _docstring_tables._in_list = False
            continue
        _docstring_tables._in_list = False
        out.append(_escape(line))
        if line.rstrip().endswith("::"):
            literal = _indent(line)
        i += 1
    lines[:] = out


def setup(app):
    app.connect("autodoc-process-docstring", _docstring_tables)
