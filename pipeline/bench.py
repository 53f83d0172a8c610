"""Pipeline benchmark: parallel efficiency and the pipeline's own overhead per task.

    chainshear bench --pipeline

Runs a sweep of 8 equal tasks (N = 4096, one L = W chain, about 10 s each on one core) twice
into fresh stores: once in this process one after another (``--scheduler sync``) and once on a
local dask cluster with one worker per core.  Prints the wall times, their ratio (the target on 2
cores: at most 0.55, i.e. parallel efficiency >= 90%), and the overhead per task -- the time
the driver spends outside the engine (hashing, validation, writing task files, assembling the
study dataset), as a fraction of a task.
"""

import os
import shutil
import tempfile
import time

from .runner import run_study
from .study import parse_study

STUDY = {
    "name": "bench_pipeline",
    "scene": {"n_particles": 4096, "chains": {"length": 64}, "protocol": {"rate": 0.05, "strain": 15.0},
              "observables": {"sigma_xy": {"every": 0.01}, "f_perp": {"every": 0.01}}},
    "sweep": {"seed": list(range(8))},
}


def main(strain=None):
    data = dict(STUDY)
    if strain:
        data = {**STUDY, "scene": {**STUDY["scene"], "protocol": {"rate": 0.05, "strain": strain}}}
    study = parse_study(data, where="bench")
    n = os.cpu_count() or 1
    print(f"chainshear pipeline benchmark: {len(study.tasks)} equal tasks, {n} cores\n")
    out = {}
    samples = tempfile.mkdtemp(prefix="chainshear-bench-")
    # prepare the 8 samples once (a short run on the same samples), so that both timed runs do
    # the same work -- shearing -- and the overhead is the pipeline's, not FIRE's
    short = {**data, "scene": {**data["scene"], "protocol": {"rate": 0.05, "strain": 0.01}}}
    run_study(parse_study(short, where="bench"), samples, scheduler="sync", quiet=True, plot=False,
              log=lambda *a: None)
    for sched in ("sync", "local", "threads"):
        with tempfile.TemporaryDirectory() as store:
            shutil.copytree(os.path.join(samples, "packings"), os.path.join(store, "packings"))
            t = time.perf_counter()
            summary = run_study(study, store, scheduler=sched, quiet=True, plot=False, log=lambda *a: None)
            wall = time.perf_counter() - t
            import xarray as xr

            with xr.open_dataset(summary["dataset"]) as ds:
                task_time = float(ds.wall_time.sum())
            out[sched] = (wall, task_time)
            print(f"  {sched:7s}: {wall:6.1f} s wall, {task_time:6.1f} s inside the engine "
                  f"({task_time / len(study.tasks):.1f} s per task)")
    shutil.rmtree(samples, ignore_errors=True)
    (ws, ts), (wp, _) = out["sync"], out["local"]
    ratio = wp / ws
    print(f"\nthreads / sequential wall time: {out['threads'][0] / ws:.2f}")
    per_task = ts / len(study.tasks)
    overhead = (ws - ts) / len(study.tasks)
    print(f"\nparallel / sequential wall time: {ratio:.2f} (target <= 0.55 on 2 cores; "
          f"efficiency {1 / (ratio * n):.0%})")
    print(f"pipeline overhead per task (validation, hashing, loading samples, writing task files, "
          f"assembling; sequential run): {overhead:.2f} s = {overhead / per_task:.1%} of a {per_task:.1f} s task "
          f"(target < 5%)")
    return 0
