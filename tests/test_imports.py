"""The architecture the folder listing promises: no import circles, engine/ knows nothing of the
pipeline, dask or files, and the installed names cannot collide with other packages."""

import ast
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = {"engine": "chainshear.engine", "pipeline": "chainshear.pipeline"}


def _modules():
    """{module name: source path} of every module of engine/ and pipeline/."""
    out = {}
    for folder, name in PACKAGES.items():
        for dirpath, _, files in os.walk(os.path.join(ROOT, folder)):
            for f in files:
                if not f.endswith(".py"):
                    continue
                rel = os.path.relpath(os.path.join(dirpath, f), os.path.join(ROOT, folder))
                parts = rel[:-3].split(os.sep)
                if parts[-1] == "__init__":
                    parts = parts[:-1]
                out[".".join([name] + parts)] = os.path.join(dirpath, f)
    return out


def _imports(mod, path, known):
    """Project modules that ``mod`` imports anywhere in its file (module level or inside
    functions): each ``from X import y`` counts as X.y when that is a module, else as X."""
    tree = ast.parse(open(path).read())
    package = mod if path.endswith("__init__.py") else mod.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name in known:
                    out.add(a.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module or ""
            for a in node.names:
                full = f"{src}.{a.name}"
                if full in known:
                    out.add(full)
                elif src in known:
                    out.add(src)
    out.discard(mod)
    return out


def _graph():
    mods = _modules()
    return {m: _imports(m, p, mods) for m, p in mods.items()}


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_walker_sees_the_imports():
    g = _graph()
    assert "chainshear.engine.terms.base" in g["chainshear.engine.terms.contacts"]
    assert "chainshear.engine.kinds" in g["chainshear.pipeline.study"]
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": set()}) == [["a", "b"]]


def test_no_import_circles_in_engine_or_pipeline():
    assert _cycles(_graph()) == []


def test_engine_knows_nothing_of_the_pipeline_dask_or_files():
    for mod, path in _modules().items():
        if not mod.startswith("chainshear.engine"):
            continue
        tree = ast.parse(open(path).read())
        names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {(n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and not n.level}
        assert not names & {"dask", "distributed", "xarray", "netCDF4", "pipeline"}, mod
        assert "chainshear.pipeline" not in {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}, mod


def test_installed_names_do_not_claim_engine_or_pipeline(tmp_path):
    """From a directory outside the project, chainshear.engine imports and a bare ``engine``
    does not: the distribution installs under its own namespace."""
    code = ("import importlib.util as u, chainshear.engine, chainshear.pipeline\n"
            "print(u.find_spec('engine') is None, u.find_spec('pipeline') is None)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"}, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True"]


@pytest.mark.parametrize("name", ["chainshear.engine", "chainshear.pipeline"])
def test_packages_import_on_their_own(name):
    out = subprocess.run([sys.executable, "-c", f"import {name}"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_the_source_tree_imported_as_a_top_level_package_is_refused(package):
    """Python started in the repository finds engine/ and pipeline/ as top-level packages; that
    import would compile and cache kernels under the wrong module names, which later fail to
    load.  It raises an ImportError that says to install the package instead."""
    r = subprocess.run([sys.executable, "-c", f"import {package}"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode != 0 and "ImportError" in r.stderr
    assert "pip install -e ." in r.stderr and f"chainshear.{package}" in r.stderr


def test_parsing_a_study_imports_no_plotting_library():
    """Validating a study (every scene built, every [[plot]] table checked) needs the plot styles'
    declarations, not matplotlib: it is imported when a figure is drawn."""
    code = ("import sys\nfrom chainshear.pipeline import load_study\n"
            "load_study('studies/fig1_chain_length.toml')\nload_study('studies/accuracy_cost.toml')\n"
            "print('matplotlib' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_no_pipeline_function_is_longer_than_sixty_lines():
    """The pipeline reads like its data's path: small steps (issue 26)."""
    long = []
    for mod, path in _modules().items():
        if not mod.startswith("chainshear.pipeline"):
            continue
        for node in ast.walk(ast.parse(open(path).read())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 60:
                long.append(f"{mod}.{node.name}: {node.end_lineno - node.lineno + 1} lines")
    assert not long, long


def test_the_scene_describes_and_imports_no_preparation_stability_or_force_term():
    """engine/scene.py describes a run: the checks that need placement, FIRE, the stability bound
    or the force terms are its kind's (engine/sheared.py: SceneKind.check), and the force terms
    and observables declare their fields into its tables (engine.fields.declare), so the
    description sits below the algorithms in the import layers."""
    deps = _graph()["chainshear.engine.scene"]
    algorithms = {f"chainshear.engine.{m}" for m in ("packing", "stability", "terms", "terms.base", "partition",
                                                      "integrate", "simulate", "topology", "sheared", "observe")}
    assert not deps & algorithms, sorted(deps & algorithms)
    assert "chainshear.engine.scene" in _graph()["chainshear.engine.packing"]  # the layers run that way
