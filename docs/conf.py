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

extensions = [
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
