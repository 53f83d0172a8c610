"""Running a study: skip what the store has, fan the rest out with dask, collect, assemble.

Schedulers (``scheduler=``):
    "local"    (default) a dask.distributed LocalCluster on this machine: one single-threaded
               worker process per core, started and stopped by the run.
    "threads"  the same with threads in this process (the kernels release the GIL).
    "sync"     no dask at all: tasks run one after another in this process (debugging).
    ADDRESS    "tcp://host:8786": an existing dask.distributed scheduler (a cluster).
Results are identical bit for bit whichever is used: every task is a pure function of its
scene and its prepared packing.
"""

import json
import os
import platform
import subprocess
import sys
import time
import traceback

import numpy as np

from . import adaptive, claims
from .convert import assemble
from .store import Store, write_netcdf, write_text


def _git_commit():
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        out = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance(study, scheduler):
    from chainshear import engine

    return {
        "title": f"chainshear study {study.name}",
        "description": study.description,
        "study_name": study.name,
        "study_file": study.path or "",
        "study_text": study.text,
        "study_hash": study.hash,
        "chainshear_version": engine.__version__,
        "git_commit": _git_commit(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "scheduler": str(scheduler),
        "python": platform.python_version(),
        "host": platform.node(),
        "references": "Regev & Reichhardt, Rheology and Shear Band Suppression in Particle and Chain Mixtures",
    }


class _Progress:
    def __init__(self, total, quiet, desc):
        self.quiet = quiet
        self.bar = None
        self.failed = 0
        self.running = 0
        if not quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="task", dynamic_ncols=True, file=sys.stderr)

    def update(self, done=0, running=None, failed=0):
        self.failed += failed
        if running is not None:
            self.running = running
        if self.bar is not None:
            self.bar.set_postfix_str(f"running {self.running}, failed {self.failed}")
            self.bar.update(done)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def make_client(scheduler, workers=None):
    """A dask.distributed Client for ``scheduler`` (see module docs) and whether we own it."""
    from dask.distributed import Client, LocalCluster

    if scheduler in ("local", "threads"):
        import dask

        n = workers or os.cpu_count() or 1
        os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # inherited by worker processes
        kw = {"host": "127.0.0.1"} if scheduler == "local" else {}  # threads talk in-process
        with dask.config.set(QUIET_CLUSTER):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=(scheduler == "local"),
                                   dashboard_address=None, silence_logs=40, **kw)
            return Client(cluster), True
    return Client(scheduler), False


#: dask settings of the cluster a run starts for itself (a cluster given by address keeps its
#: own).  Without a dashboard nobody reads the workers' stack profiles or the system monitor's
#: samples, and the event-loop and memory watchdogs need not wake 50 and 10 times a second.
#: Measured on an idle 2-worker LocalCluster over 20 s: 2.2 core-seconds with dask's defaults,
#: 0.3 with these, i.e. a tenth of a core handed back to the tasks for the whole run.
QUIET_CLUSTER = {
    "distributed.worker.profile.enabled": False,  # stack sampling every 10 ms, for the dashboard
    "distributed.admin.system-monitor.interval": "5s",  # CPU / memory / network samples (0.5 s)
    "distributed.admin.tick.interval": "1s",  # the "event loop was unresponsive" watchdog (20 ms)
    "distributed.worker.memory.monitor-interval": "1s",  # the nanny's memory-limit check (100 ms)
}


def study_status(study, store):
    """{task hash: "done" | "failed" | "partial" | "pending"} without changing anything."""
    out = {}
    for t in study.tasks:
        if os.path.exists(store.task_path(t.hash)):
            out[t.hash] = "done"
        elif store.failure(t.hash) is not None:
            out[t.hash] = "failed"
        elif store.has_checkpoint(t.hash):
            out[t.hash] = "partial"
        else:
            out[t.hash] = "pending"
    return out


class Cluster:
    """One dask client for every study of one invocation (``chainshear run a.toml b.toml``),
    started when a study first needs it and closed at the end: a LocalCluster takes seconds to
    start, which added up over the paper's fourteen studies.  Use as a context manager and pass
    it to :func:`run_study`; ``scheduler`` as there ("sync" never starts one)."""

    def __init__(self, scheduler="local", workers=None):
        self.scheduler, self.workers = scheduler, workers
        self._client, self._owned = None, False

    def client(self):
        if self._client is None:
            self._client, self._owned = make_client(self.scheduler, self.workers)
        return self._client

    def close(self):
        if self._client is None:
            return
        client, self._client = self._client, None
        if self._owned:
            cluster = client.cluster
            client.close()
            cluster.close()
        else:
            client.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def run_study(study, store_dir, scheduler="local", workers=None, quiet=False, retry_failed=False,
              log=print, plot=True, cluster=None):
    """Compute what is missing, assemble ``<store>/<study>.nc``; returns a summary dict.
    ``cluster``: a :class:`Cluster` to run on (its scheduler is used); else one for this study."""
    store = Store(store_dir)
    with store.lock():
        return _run_locked(study, store, scheduler, workers, quiet, retry_failed, log, plot, cluster)


def _run_locked(study, store, scheduler, workers, quiet, retry_failed, log, plot, cluster=None):
    t0 = time.perf_counter()
    datasets, status = {}, {}
    for t in study.tasks:
        ds = store.load_done(t.hash)  # corrupt or truncated files are moved aside here
        if ds is not None:
            datasets[t.hash] = ds
            status[t.hash] = 1
            _note_run(store, t)  # a store written before the index existed learns its tasks here
        elif store.failure(t.hash) is not None and not retry_failed:
            status[t.hash] = -1
    summary = {"computed": 0, "cut": 0, "failed": [], "skipped": 0, "tasks": len(study.tasks)}
    own = cluster is None
    cluster = cluster or Cluster(scheduler, workers)
    scheduler = cluster.scheduler
    compute = _Compute(study, store, cluster, quiet, datasets, status, summary, log)
    try:
        if study.accuracy is None:
            tasks = study.tasks
            todo = [t for t in tasks if t.hash not in status]
            _announce(study, log, todo, tasks, status)
            compute(todo)
        else:
            tasks, points = _rounds(study, compute, datasets, status, log)
    finally:
        if own:
            cluster.close()
    view = study
    if study.accuracy is not None:
        view = adaptive.view(study, points)
        planned = {t.hash for t in tasks}
        status = {h: (v if h in planned else 2) for h, v in status.items()}
        status.update({t.hash: 2 for t in view.tasks if t.hash not in planned})
        summary["accuracy"] = points
    summary["tasks"] = len(tasks)
    summary["skipped"] = sum(1 for t in tasks if status.get(t.hash) == 1) - summary["computed"] - summary["cut"]
    for t in tasks:
        if status.get(t.hash) == -1 and t.hash not in [f["hash"] for f in summary["failed"]]:
            rec = store.failure(t.hash) or {}
            summary["failed"].append({"hash": t.hash, "coords": t.coords, "error": rec.get("error", "?"),
                                      "earlier": True})
    prov = provenance(study, scheduler)
    worked = summary["computed"] or summary["cut"] or summary["failed"]
    prov["run_elapsed_s"] = time.perf_counter() - t0 if worked else _previous_elapsed(store, study)
    used = {t.hash: datasets[t.hash] for t in view.tasks if status.get(t.hash) == 1}
    ds = assemble(view, used, status, prov)
    if study.accuracy is not None:
        for name, var in adaptive.dataset_variables(view, points).items():
            ds[name] = var
        ds.attrs["accuracy_targets"] = study.accuracy.to_json()
        ds.attrs["accuracy_rule"] = adaptive.RULE
    particles = _assemble_particles(view, store, status)
    if study.claims:
        summary["claims"] = claims.evaluate(study.claims, ds, particles, study.deterministic)
        ds = ds.assign({k: v for k, v in claims.dataset_variables(summary["claims"]).items() if k != "claim"})
        ds = ds.assign_coords(claim=claims.dataset_variables(summary["claims"])["claim"])
    hist = f"chainshear {prov.get('chainshear_version', '?')}: study {study.name} assembled from its task files"
    write_netcdf(ds, store.study_path(study.name), history=hist)  # titled by provenance / particles
    if particles is not None:
        write_netcdf(particles, store.study_path(study.name, particles=True), history=hist)
    if study.text:
        write_text(study.text, os.path.join(store.root, f"{study.name}.toml"))
    summary["dataset"] = store.study_path(study.name)
    summary["elapsed"] = time.perf_counter() - t0
    if plot and study.plots and used:
        from .plots import FigureError, plot_study

        try:
            summary["figures"] = plot_study(study, store.root, log=log)
        except FigureError as err:  # the data are written already; the figures are reported, not lost
            summary["figures"] = err.written
            summary["figure_error"] = str(err)
    return summary


def _announce(study, log, todo, tasks, status, prefix=""):
    n_done = sum(1 for t in tasks if status.get(t.hash) == 1)
    n_failed = sum(1 for t in tasks if status.get(t.hash) == -1)
    if not todo:
        log(f"{study.name}: {prefix}nothing to compute, {n_done} of {len(tasks)} tasks already in the store"
            + (f" ({n_failed} failed; --retry-failed reruns them)" if n_failed else ""))
    else:
        log(f"{study.name}: {prefix}{len(todo)} task(s) to run, {n_done} already in the store"
            + (f", {n_failed} failed earlier (skipped; --retry-failed reruns them)" if n_failed else ""))


def _rounds(study, compute, datasets, status, log):
    """Run an accuracy study's rounds (pipeline/adaptive.py) until every point is met, at its
    maximum or failed; returns (every task the rounds asked for, the points as they ended)."""
    cache = {}  # each task's measured quantities, kept across the passes
    k = 0
    while True:
        failed = {h for h, v in status.items() if v == -1}
        points, todo = adaptive.replay(study, datasets, failed, cache)  # a failed seed stops its point
        tasks = adaptive.planned_tasks(points)
        if todo or k == 0:
            at = len({t.index[:-1] for t in todo})
            _announce(study, log, todo, tasks, status, prefix=f"pass {k + 1}, seeds for {at} of {len(points)} point(s): ")
        if not todo:
            return tasks, points
        compute(todo, desc=f"{study.name} pass {k + 1}")
        k += 1


class _Compute:
    """Computes lists of tasks into the store: warm-up, packings, then sync or dask on the
    :class:`Cluster` (one client for every call: the rounds of an accuracy study, the studies of
    one invocation)."""

    def __init__(self, study, store, cluster, quiet, datasets, status, summary, log=print):
        self.study, self.store, self.cluster, self.quiet, self.log = study, store, cluster, quiet, log
        self.datasets, self.status, self.summary = datasets, status, summary

    def __call__(self, todo, desc=None):
        todo = [t for t in todo if not _cut_from_longer(self.store, t, self.datasets, self.status, self.summary)]
        # a task that is the first part of another one in this batch waits for it, then is cut
        # from it (computed after all only if that run failed)
        todo, later = _defer_prefixes(todo)
        self._compute(todo, desc)
        later = [t for t in later if not _cut_from_longer(self.store, t, self.datasets, self.status, self.summary)]
        self._compute(later, desc)

    def _compute(self, todo, desc):
        from . import tasks as T

        if not todo:
            return
        T.warm_up([t.scene for t in todo], log=None if self.quiet else self.log)
        # the costliest first (by the cost estimate), so that no long task starts last while the
        # other workers wait; the order changes no result
        todo = sorted(todo, key=lambda t: -(t.cost[1] + t.cost[2]))
        # packings: one per distinct sample, prepared once, reused by every task on it
        needed = {}
        for t in todo:
            if t.packing_hash is not None and t.packing_hash not in needed:
                needed[t.packing_hash] = t
        packings = {}
        for h in needed:
            arrays = self.store.load_packing(h)
            if arrays is not None:
                packings[h] = arrays
        args = (self.study, self.store, todo, needed, packings, self.datasets, self.status, self.summary, self.quiet)
        if self.cluster.scheduler == "sync":
            _run_sync(*args, desc=desc)
        else:
            _run_dask(*args, self.cluster.client(), desc=desc)


def _previous_elapsed(store, study):
    """Wall time of the last run that computed something (kept across runs that did not)."""
    import xarray as xr

    try:
        with xr.open_dataset(store.study_path(study.name)) as old:
            return float(old.attrs.get("run_elapsed_s", np.nan))
    except Exception:
        return np.nan


def _assemble_particles(study, store, status):
    parts = {}
    for t in study.tasks:
        if status.get(t.hash) == 1:
            p = store.load_particles(t.hash)
            if p is not None:
                parts[t.hash] = p
    if not parts:
        return None
    ds = assemble(study, parts, status, {"title": f"chainshear study {study.name}: per-particle data"})
    return ds


def _record(store, t, ds, pds, datasets, status, summary, how="computed"):
    store.save_task(t.hash, ds, pds)
    datasets[t.hash] = ds
    status[t.hash] = 1
    summary[how] += 1
    _note_run(store, t)


def _note_run(store, t):
    """Index a stored task under its trajectory (``<store>/trajectories``), so that a shorter
    run of it is cut, not computed."""
    key, extent = t.trajectory
    if key is not None:
        store.note_run(key, t.hash, extent)


def _defer_prefixes(todo):
    """(the tasks to compute, those to cut afterwards): a task whose run is the first part of
    another task's in ``todo`` (:func:`engine.prefix_samples`) waits for it.  Within a
    trajectory the longest runs are kept, so nothing waits for a task that waits itself."""
    from chainshear.engine import prefix_samples, scene_from_dict

    groups = {}
    for t in todo:
        key, extent = t.trajectory
        if key is not None:
            groups.setdefault(key, []).append((extent, t))
    deferred = set()
    for members in groups.values():
        if len(members) < 2:
            continue
        kept = []
        for extent, t in sorted(members, key=lambda m: (-m[0], m[1].hash)):
            scene = scene_from_dict(t.scene)
            if any(prefix_samples(scene, other) is not None for other in kept):
                deferred.add(t.hash)
            else:
                kept.append(scene)
    return [t for t in todo if t.hash not in deferred], [t for t in todo if t.hash in deferred]


def _cut_from_longer(store, t, datasets, status, summary):
    """Record task ``t`` cut from a stored longer run of its trajectory, when there is one whose
    first samples are exactly ``t``'s (:func:`engine.prefix_samples`); returns whether it was.
    The shortest such run is used (the least to read).  Cutting is exact -- the variables are
    those computing ``t`` would write, bit for bit -- and takes milliseconds; the dataset says
    where it came from (``cut_from_task``)."""
    from chainshear.engine import prefix_samples, scene_from_dict

    from .convert import cut

    t0 = time.perf_counter()
    key, extent = t.trajectory
    if key is None:
        return False
    scene = None
    for h, end in sorted(store.runs_of(key).items(), key=lambda kv: (kv[1], kv[0])):
        if h == t.hash or end < extent:
            continue
        scene = scene or scene_from_dict(t.scene)
        src = datasets.get(h)
        if src is None:
            src = store.load_done(h)  # None for a task file deleted since it was indexed
        try:
            long = scene_from_dict(json.loads(src.attrs["scene_json"])) if src is not None else None
        except Exception:  # a scene this version cannot read: not a source
            continue
        plan = prefix_samples(scene, long) if long is not None else None
        ds = cut(src, scene, plan) if plan is not None else None
        if ds is None:
            continue
        ds.attrs["wall_time"] = time.perf_counter() - t0
        _record(store, t, ds, None, datasets, status, summary, how="cut")
        return True
    return False


def _fail(store, t, err, status, summary):
    text = "".join(traceback.format_exception_only(type(err), err)).strip()
    store.record_failure(t.hash, text, t.coords)
    status[t.hash] = -1
    summary["failed"].append({"hash": t.hash, "coords": t.coords, "error": text})


def _run_sync(study, store, todo, needed, packings, datasets, status, summary, quiet, desc=None):
    from . import tasks as T

    prog = _Progress(len(todo), quiet, desc or study.name)
    try:
        for t in todo:
            prog.update(running=1)
            try:
                arrays = None
                if t.packing_hash is not None:
                    if t.packing_hash not in packings:
                        packings[t.packing_hash] = T.prepare_packing(needed[t.packing_hash].scene)
                        store.save_packing(t.packing_hash, packings[t.packing_hash])
                    arrays = packings[t.packing_hash]
                ds, pds, _ = T.run_task(t.scene, t.hash, arrays, store.checkpoint_path(t.hash), study.checkpoint_every)
                _record(store, t, ds, pds, datasets, status, summary)
                prog.update(done=1, running=0)
            except Exception as err:  # recorded, the others go on
                _fail(store, t, err, status, summary)
                prog.update(done=1, running=0, failed=1)
    finally:
        prog.close()


def _run_dask(study, store, todo, needed, packings, datasets, status, summary, quiet, client, desc=None):
    from dask.distributed import as_completed

    from . import tasks as T

    prog = _Progress(len(todo), quiet, desc or study.name)
    try:
        pk_futures = {}
        for h, t in needed.items():
            if h in packings:
                # a list of one: scattering a dict would use its keys ("pos", ...) as cluster-wide
                # names, and every packing would overwrite the others
                pk_futures[h] = client.scatter([packings[h]], hash=False)[0]
            else:
                # ahead of every run (the runs wait for them), in the order of the runs needing them
                pk_futures[h] = client.submit(T.prepare_packing, t.scene, key=f"prepare-{h}", pure=False,
                                              priority=len(todo) + len(needed) - len(pk_futures))
        run_futures = {}
        for rank, t in enumerate(todo):  # todo comes costliest first; dask runs higher priorities first
            pk = pk_futures.get(t.packing_hash) if t.packing_hash else None
            f = client.submit(T.run_task, t.scene, t.hash, pk, store.checkpoint_path(t.hash), study.checkpoint_every,
                              key=f"run-{t.hash}", pure=False, priority=len(todo) - rank)
            run_futures[f.key] = (f, t)
        saved_pk = set(packings)
        watch = as_completed([f for f, _ in run_futures.values()] +
                             [f for h, f in pk_futures.items() if h not in saved_pk])
        remaining = len(run_futures)
        for fut in watch:
            key = fut.key
            if isinstance(key, str) and key.startswith("prepare-"):
                h = key[len("prepare-"):]
                if fut.status == "finished":
                    store.save_packing(h, fut.result())
                continue
            f, t = run_futures[key]
            remaining -= 1
            try:
                ds, pds, _ = fut.result()
                _record(store, t, ds, pds, datasets, status, summary)
                prog.update(done=1, running=min(remaining, len(client.nthreads())))
            except Exception as err:
                _fail(store, t, err, status, summary)
                prog.update(done=1, running=min(remaining, len(client.nthreads())), failed=1)
            fut.release()
    finally:
        prog.close()
