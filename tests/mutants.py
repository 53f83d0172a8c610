"""Mutation testing of the pure-Python pipeline with cosmic-ray, on demand (not in CI).

cosmic-ray mutates one module at a time (operators: comparisons, arithmetic, boolean and unary
operators, numbers, break/continue, exceptions, ...) and runs the tests that cover that module
for each mutant; a mutant the tests do not fail *survives*.  Each survivor is either killed by a
new test or listed in docs/measured/mutation.md as equivalent (no behaviour changes), with why.

The run happens in a fresh copy of the tree (cosmic-ray edits the files it mutates), importing
the copy as ``chainshear`` (see tests/breakages.py), with one numba cache for the whole run (the
engine is not mutated).  Needs ``pip install cosmic-ray``.

    python -m tests.mutants hashing cf store      # these modules; a markdown summary
    python -m tests.mutants --list                 # the modules and their tests
    python -m tests.mutants claims --sample 120    # a seeded random sample of its mutants
"""

import argparse
import json
import os
import shlex
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import time

from tests.breakages import copy_tree, tree_env

#: module of pipeline/ -> the tests that cover it (short, so that a mutant's run is short)
MODULES = {
    "hashing": ["tests/pipeline/test_hashing.py", "tests/test_regression.py::test_demo_task_hashes_are_unchanged"],
    "cf": ["tests/pipeline/test_cf.py"],
    "store": ["tests/pipeline/test_store.py"],
    # the runs whose datasets convert builds and checks (every CF check, missing and failed tasks,
    # cuts, the pulled chain, snapshots, an extension's axis): ~30 s, against ~120 s for all of
    # test_runner.py
    "convert": ["tests/pipeline/test_convert.py", "tests/pipeline/test_cf.py", "tests/pipeline/test_runner.py",
                "tests/test_extending.py", "tests/test_regression.py", "-k",
                "convert or cf or calendar or reduced_units or checker or to_cf or missing_tasks or cut_from "
                "or same_length or pulled_chain_study or snapshots_go or final_strain or preparation or sweeps_it "
                "or demo_task_hashes or cyclic_run or records_nothing or per_particle or counts_its or callers"],
    "study": ["tests/pipeline/test_study.py"],
    # the claims' rounds are adaptive's too; the synthetic-dataset tests of both decide in seconds
    "adaptive": ["tests/pipeline/test_adaptive.py", "tests/pipeline/test_claims.py",
                 "-k", "not sigkill and not exits_2 and not runs_and_reports"],
    # the sync-scheduler runs of test_runner.py, one of each dask scheduler, an accuracy study's
    # rounds and the sharing of the cores (the distributed and kill tests are left out: minutes
    # each, and they test dask more than the runner)
    "runner": ["tests/pipeline/test_runner.py", "tests/pipeline/test_adaptive.py", "-k",
               "identical_datasets or second_run or changing_one or corrupt_task or failed_task or missing_tasks or "
               "two_runs or cut_from or same_length or final_strain or share or long_task or preparation or "
               "snapshots_go or accuracy_study_records or two_final_strains or started_early or every_task_failed or "
               "fails_on_a_cluster or running_count"],
    # the synthetic-dataset tests decide in milliseconds; the whole runs (kill, CLI) are left out
    "claims": ["tests/pipeline/test_claims.py", "-k", "not sigkill and not exits_2 and not runs_and_reports"],
}

CONFIG = """[cosmic-ray]
module-path = "pipeline/{module}.py"
timeout = {timeout}
excluded-modules = []
test-command = "{python} -m pytest -x -q -p no:cacheprovider {tests}"

[cosmic-ray.distributor]
name = "local"
"""


def _outcome(value):
    """'killed', 'survived' or 'incompetent' whatever spelling the cosmic-ray version stores."""
    return str(value).split(".")[-1].lower()


def _survivors(db):
    """[(job id, operator, occurrence, diff)] of the mutants that survived, from cosmic-ray's
    session database."""
    out = subprocess.run([sys.executable, "-m", "cosmic_ray.cli", "dump", db], capture_output=True, text=True)
    rows = []
    for line in out.stdout.splitlines():
        job, result = json.loads(line)
        if result and _outcome(result.get("test_outcome")) == "survived":
            m = job["mutations"][0]
            rows.append((job["job_id"], m["operator_name"], m["occurrence"], result.get("diff", "")))
    return rows


def _counts(db):
    with sqlite3.connect(db) as con:
        try:
            rows = con.execute("select test_outcome, count(*) from work_results group by test_outcome").fetchall()
        except sqlite3.Error:
            return {}
    out = {}
    for k, v in rows:
        out[_outcome(k)] = out.get(_outcome(k), 0) + v
    return out


def _sample(db, n, seed):
    """Keep a random sample of ``n`` of the session's mutants (seeded: the same sample each time);
    the score is then an estimate, with the binomial spread sqrt(p (1 - p) / n)."""
    import random

    with sqlite3.connect(db) as con:
        jobs = sorted(j for (j,) in con.execute("select job_id from work_items"))
        if n >= len(jobs):
            return len(jobs)
        drop = sorted(set(jobs) - set(random.Random(seed).sample(jobs, n)))
        con.executemany("delete from mutation_specs where job_id = ?", [(j,) for j in drop])
        con.executemany("delete from work_items where job_id = ?", [(j,) for j in drop])
    return len(jobs)


def run_module(module, tree, timeout, sample=None, seed=0):
    env = tree_env(tree)
    cfg = os.path.join(tree, f"cr-{module}.toml")
    db = os.path.join(tree, f"cr-{module}.sqlite")
    with open(cfg, "w") as f:
        f.write(CONFIG.format(module=module, timeout=timeout, python=sys.executable, tests=shlex.join(MODULES[module])))
    t0 = time.perf_counter()
    cr = [sys.executable, "-m", "cosmic_ray.cli"]
    subprocess.run(cr + ["init", cfg, db], cwd=tree, env=env, check=True, capture_output=True)
    if sample:
        print(f"{module}: a sample of {sample} of its {_sample(db, sample, seed)} mutants (seed {seed})", flush=True)
    base = subprocess.run(cr + ["baseline", cfg], cwd=tree, env=env, capture_output=True, text=True)
    if base.returncode != 0:
        raise RuntimeError(f"{module}: the tests fail on the unmutated module:\n{base.stdout[-2000:]}{base.stderr[-2000:]}")
    subprocess.run(cr + ["exec", cfg, db], cwd=tree, env=env, check=True, capture_output=True)
    return _counts(db), _survivors(db), time.perf_counter() - t0


def recheck(db, module, tree):
    """Run the module's tests (as they are now) against each mutant that survived in an earlier
    session ``db``: [(job id, operator, occurrence, killed now)].  For killing survivors with new
    tests without rerunning every mutant."""
    env = tree_env(tree)
    path = os.path.join(tree, "pipeline", f"{module}.py")
    with open(path) as f:
        original = f.read()
    out = []
    for job, op, occ, _ in _survivors(db):
        subprocess.run([sys.executable, "-m", "cosmic_ray.cli", "apply", f"pipeline/{module}.py", op, str(occ)],
                       cwd=tree, env=env, check=True, capture_output=True)
        try:
            proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *MODULES[module]],
                                  cwd=tree, env=env, capture_output=True, text=True, timeout=600)
            killed = proc.returncode != 0
        except subprocess.TimeoutExpired:
            killed = True
        finally:
            with open(path, "w") as f:
                f.write(original)
        out.append((job, op, occ, killed))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("modules", nargs="*", default=list(MODULES))
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant's test run")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--sample", type=int, default=None, metavar="N",
                    help="run a seeded random sample of N of each module's mutants (an estimated score)")
    ap.add_argument("--seed", type=int, default=0, help="the sample's seed")
    ap.add_argument("--keep", metavar="DIR", help="copy each module's cosmic-ray session database here (for --recheck)")
    ap.add_argument("--recheck", metavar="DB", help="a cosmic-ray session of one module (give that module): rerun "
                    "the tests as they are now against its survivors only")
    args = ap.parse_args(argv)
    if args.recheck:
        (module,) = args.modules
        with tempfile.TemporaryDirectory(prefix="mutants-") as tree:
            copy_tree(tree)
            rows = recheck(os.path.abspath(args.recheck), module, tree)
        for job, op, occ, killed in rows:
            print(f"{job[:8]} {op} #{occ}: {'killed now' if killed else 'survives'}")
        print(f"{sum(r[3] for r in rows)} of {len(rows)} survivors killed by the tests as they are now")
        return 0
    if args.list:
        for m, tests in MODULES.items():
            print(f"{m}: {' '.join(tests)}")
        return 0
    with tempfile.TemporaryDirectory(prefix="mutants-") as tree:
        copy_tree(tree)
        total = {"killed": 0, "survived": 0}
        for module in args.modules:
            counts, survivors, secs = run_module(module, tree, args.timeout, args.sample, args.seed)
            if args.keep:
                os.makedirs(args.keep, exist_ok=True)
                shutil.copy2(os.path.join(tree, f"cr-{module}.sqlite"), args.keep)
            killed, survived = counts.get("killed", 0), counts.get("survived", 0)
            total["killed"] += killed
            total["survived"] += survived
            n = sum(counts.values())
            print(f"\n## pipeline/{module}.py: {killed} of {n} mutants killed ({100 * killed / max(n, 1):.0f} %), "
                  f"{survived} survived, {secs / 60:.1f} min\n", flush=True)
            print(f"outcomes: {counts}")
            for job, op, occ, diff in survivors:
                print(f"\n### survivor {job[:8]}: {op} #{occ}\n```diff\n{diff.strip()}\n```")
        n = total["killed"] + total["survived"]
        print(f"\nscore: {total['killed']} of {n} killed ({100 * total['killed'] / max(n, 1):.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
