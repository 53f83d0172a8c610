"""The documentation cannot drift from the code.

The Sphinx site builds with warnings as errors (which executes the tutorial notebook); every
``python`` block of the user guide runs, against a store holding the demo study; every complete
study file shown in the user guide (a ``toml`` block starting with ``name =``) validates.  The
build needs the docs extra: CI installs it and fails without it (``tests/references.py``); a
local run without it skips the build.  Blocks that cannot run in seconds (a cluster) are written
as ``{code-block}`` directives, which this test leaves alone.
"""

import glob
import os
import re
import shutil
import subprocess
import sys
import tomllib

import pytest

from chainshear.pipeline import load_study, parse_study, run_study
from tests import references

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")
GUIDE = sorted(glob.glob(os.path.join(DOCS, "guide", "*.md")))
FENCE = re.compile(r"^```(\w+)\s*\n(.*?)^```\s*$", re.S | re.M)


def _blocks(path, lang):
    with open(path) as f:
        return [body for kind, body in FENCE.findall(f.read()) if kind == lang]


def _studies(path):
    return [b for b in _blocks(path, "toml") if b.lstrip().startswith("name =")]


WITH_PYTHON = [os.path.basename(p) for p in GUIDE if _blocks(p, "python")]
WITH_STUDIES = [os.path.basename(p) for p in GUIDE if _studies(p)]


def test_the_user_guide_has_pages_and_runnable_blocks():
    assert len(GUIDE) >= 4
    assert sum(len(_blocks(p, "python")) for p in GUIDE) >= 4
    assert WITH_STUDIES


@pytest.fixture(scope="module")
def demo_store(tmp_path_factory):
    """A working directory as a user has it after the README's demo: studies/ and results/."""
    work = tmp_path_factory.mktemp("docs-user")
    shutil.copytree(os.path.join(ROOT, "studies"), work / "studies")
    run_study(load_study(str(work / "studies" / "demo.toml")), str(work / "results"), scheduler="sync",
              quiet=True, plot=False)
    return work


def _run_blocks(where, blocks):
    namespace = {"__name__": "docs_" + re.sub(r"\W", "_", where)}
    for k, code in enumerate(blocks):
        try:
            exec(compile(code, f"{where}, python block {k + 1}", "exec"), namespace)
        except Exception as err:
            raise AssertionError(f"{where}, python block {k + 1} fails:\n{code}") from err


@pytest.mark.parametrize("page", WITH_PYTHON)
def test_every_python_block_of_the_user_guide_runs(page, demo_store, monkeypatch):
    monkeypatch.chdir(demo_store)
    _run_blocks(f"docs/guide/{page}", _blocks(os.path.join(DOCS, "guide", page), "python"))


def test_the_readme_python_blocks_run_after_its_demo(demo_store, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(demo_store)
    blocks = _blocks(os.path.join(ROOT, "README.md"), "python")
    assert len(blocks) >= 2
    _run_blocks("README.md", blocks)


def test_the_readme_study_file_validates():
    (text,) = _studies(os.path.join(ROOT, "README.md"))
    study = parse_study(tomllib.loads(text), where="README.md", text=text)
    assert len(study.tasks) == 12


def test_the_readme_stays_the_front_door():
    with open(os.path.join(ROOT, "README.md")) as f:
        lines = f.read().splitlines()
    assert len(lines) <= 300
    with open(os.path.join(ROOT, ".ci", "run")) as f:
        ci = f.read()
    # .ci/run installs and tests exactly as the README's test command says
    assert '.venv/bin/pip install ".[test,docs]"' in "\n".join(lines) and '.ci/venv/bin/pip install --quiet ".[test,docs]"' in ci
    assert ".venv/bin/python -m pytest -q -p no:cacheprovider" in "\n".join(lines)


@pytest.mark.parametrize("page", WITH_STUDIES)
def test_every_study_file_in_the_user_guide_validates(page):
    for text in _studies(os.path.join(DOCS, "guide", page)):
        parse_study(tomllib.loads(text), where=f"docs/guide/{page}", text=text)


def test_the_docs_build_without_warnings(tmp_path):
    for name, what in (("sphinx", "Sphinx"), ("myst_nb", "MyST-NB"), ("pydata_sphinx_theme", "the pydata theme"),
                       ("ipykernel", "ipykernel")):
        references.module(name, what, 'pip install ".[docs]"')
    out = tmp_path / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", DOCS, str(out)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=900)
    assert proc.returncode == 0, f"sphinx-build failed:\n{proc.stderr[-6000:]}"
    assert (out / "tutorial.html").exists() and (out / "api.html").exists()
    tutorial = (out / "tutorial.html").read_text()
    assert "standard errors -&gt;" in tutorial or "standard errors ->" in tutorial   # the claim cell ran
    api = (out / "api.html").read_text()
    assert "chainshear.engine.run" in api and "chainshear.pipeline.run_study" in api
