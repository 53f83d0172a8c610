"""Running a study: skip what the store has, fan the rest out with dask, collect, assemble.

Schedulers (``scheduler=``)::

    "local"    (default) a dask.distributed LocalCluster on this machine: one single-threaded
               worker process per core, started and stopped by the run.
    "threads"  the same with threads in this process (the kernels release the GIL).
    "sync"     no dask at all: tasks run one after another in this process (debugging).
    ADDRESS    "tcp://host:8786": an existing dask.distributed scheduler (a cluster).

Results are identical bit for bit whichever is used: every task is a pure function of its
scene and its prepared packing.
"""

import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
import traceback
import uuid

import numpy as np

from . import adaptive, claims
from .convert import assemble
from .states import Stored, TaskState
from .store import Store, write_netcdf, write_text


def _git_commit(where=None):
    """The commit of the code that runs (``where``: a directory in its work tree; default this
    package's), with ``+dirty`` appended when a tracked file differs from it (the marker
    setuptools-scm gives such a tree), so a dataset made from edited code does not name a commit
    whose code did not make it; untracked files (a venv, a results store) do not count.
    ``unknown`` outside a git work tree or without git."""
    here = where or os.path.dirname(os.path.abspath(__file__))
    try:
        out = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        commit = out.stdout.strip()
        if out.returncode != 0 or not commit:
            return "unknown"
        # exit 1: tracked files differ from HEAD (``diff`` refreshes the index's stat data first,
        # so a file only touched is not reported)
        dirty = subprocess.run(["git", "-C", here, "diff", "--quiet", "HEAD", "--"], capture_output=True,
                               timeout=10).returncode == 1
        return commit + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def stamp(commit=None):
    """What every file this package writes says of the code and machine that made it: the
    chainshear version, the git commit (``commit``, e.g. one taken when a long run began; default
    the tree's now, :func:`_git_commit`), the time, the Python version and the host.  A study's
    dataset (:func:`provenance`) and a saved bench (``chainshear bench --save``) both carry it."""
    from chainshear import engine

    return {
        "chainshear_version": engine.__version__,
        "git_commit": _git_commit() if commit is None else commit,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "python": platform.python_version(),
        "host": platform.node(),
    }


def provenance(study, scheduler):
    """A study dataset's global attributes: the study (name, file, text, hash), :func:`stamp`, the
    scheduler and the paper it reproduces."""
    return {
        "title": f"chainshear study {study.name}",
        "description": study.description,
        "study_name": study.name,
        "study_file": study.path or "",
        "study_text": study.text,
        "study_hash": study.hash,
        **stamp(),
        "scheduler": str(scheduler),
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
        # inherited by the worker processes: numba's pool may hold every core, for the tasks
        # that are given more than one as the others finish (pipeline/cores.py)
        os.environ.setdefault("NUMBA_NUM_THREADS", str(os.cpu_count() or 1))
        kw = {"host": "127.0.0.1"} if scheduler == "local" else {}  # threads talk in-process
        with dask.config.set(QUIET_CLUSTER):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=(scheduler == "local"),
                                   dashboard_address=None, silence_logs=40, **kw)
            return Client(cluster), True
    return Client(scheduler), False


#: the priority distance between two studies of one invocation (:meth:`Cluster.band`): more
#: than any study's tasks and packings
PRIORITY_BAND = 10 ** 9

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
    """{task hash: :class:`~pipeline.states.Stored`} without changing anything."""
    out = {}
    for t in study.tasks:
        if os.path.exists(store.task_path(t.hash)):
            out[t.hash] = Stored.DONE
        elif store.failure(t.hash) is not None:
            out[t.hash] = Stored.FAILED
        elif store.has_checkpoint(t.hash):
            out[t.hash] = Stored.PARTIAL
        else:
            out[t.hash] = Stored.PENDING
    return out


class Cluster:
    """One dask client for every study of one invocation (``chainshear run a.toml b.toml``),
    started when a study first needs it and closed at the end: a LocalCluster takes seconds to
    start, which added up over the paper's fourteen studies.  Use as a context manager and pass
    it to :func:`run_study`; ``scheduler`` as there ("sync" never starts one)."""

    def __init__(self, scheduler="local", workers=None):
        self.scheduler, self.workers = scheduler, workers
        self._client, self._owned = None, False
        self._starting = None  # (thread, [client, owned] or [exception]) while started early
        self.ahead = {}      # task hash -> its run's future, submitted ahead of its study (look_ahead)
        self.packings = {}   # packing hash -> the future of its arrays (prepared or scattered)
        self.saved = set()   # packing hashes whose arrays are in the store
        self._bands = {}     # study name -> the base of its tasks' priorities
        self._share = None   # the invocation's pipeline.cores.Share
        self._live = {}      # run future key -> future, of every run not yet collected

    def band(self, name):
        """The base of the dask priorities of study ``name``'s tasks: every task of an earlier
        study of the invocation (in the order they were first seen) runs before any of a later
        one, whenever it was submitted (an accuracy study's later rounds too)."""
        return self._bands.setdefault(name, -len(self._bands) * PRIORITY_BAND)

    def share(self, enabled):
        """The invocation's :class:`~pipeline.cores.Share` of the cores (one for every study: the
        running tasks of all of them divide the cores); enabled from the first batch with a
        task that may share on."""
        from .cores import Share, machine_cores

        if self._share is None or (enabled and self._share.name is None):
            client = self.client()
            cores = machine_cores() if self.scheduler in ("local", "threads") else sum(client.nthreads().values())
            if self._share is not None:
                self._share.close()
            self._share = Share(client, cores, enabled=enabled)
        return self._share

    def watch(self, key, future):
        """Count ``future`` (a run) among the unfinished runs the share divides the cores by."""
        self._live[key] = future

    def collected(self, key):
        self._live.pop(key, None)

    def publish(self):
        """Tell the running tasks their share, from the runs of every study not yet finished."""
        if self._share is not None:
            self._share.publish(sum(1 for f in self._live.values() if not f.done()))

    def take(self, task_hash):
        """The future of a run submitted ahead (removed from the pool), or None."""
        return self.ahead.pop(task_hash, None)

    def drop(self, task_hash):
        """Forget a run submitted ahead that its study does not need after all (cut from a
        longer run stored since); dask cancels it once no one holds its future."""
        f = self.ahead.pop(task_hash, None)
        if f is not None:
            self.collected(f.key)
            f.release()

    def start_early(self):
        """Start the client in a background thread (while the driver waits on something else:
        the warm-up's compiling processes); :meth:`client` then waits for it.  Nothing for the
        sync scheduler, or once started."""
        import threading

        if self.scheduler == "sync" or self._client is not None or self._starting is not None:
            return
        out = []

        def start():
            try:
                out.extend(make_client(self.scheduler, self.workers))
            except BaseException as err:  # re-raised by client(), in the driver's thread
                out.append(err)

        thread = threading.Thread(target=start, name="chainshear-cluster", daemon=True)
        thread.start()
        self._starting = (thread, out)

    def client(self):
        if self._client is None and self._starting is not None:
            thread, out = self._starting
            thread.join()
            self._starting = None
            if len(out) == 1:
                raise out[0]
            self._client, self._owned = out
        if self._client is None:
            self._client, self._owned = make_client(self.scheduler, self.workers)
        return self._client

    def close(self):
        if self._starting is not None:
            try:
                self.client()
            except Exception:
                pass
        if self._client is None:
            return
        for f in self.ahead.values():  # runs of a study the invocation did not reach (an error)
            f.release()
        self.ahead, self.packings, self._live = {}, {}, {}
        if self._share is not None:
            self._share.close()
            self._share = None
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


@dataclasses.dataclass
class Run:
    """One study's run, in the order its data take: the study (parsed) -> :func:`plan` (what
    the store holds) -> :func:`compute` (what is cut from longer runs, what runs, in rounds for
    an accuracy study) -> :func:`assemble_dataset` (the study's dataset, its claims decided) ->
    :func:`write` -> :func:`draw`.  Each step reads and fills this object;
    :meth:`summary` is what :func:`run_study` returns."""

    study: object
    store: object
    cluster: object
    quiet: bool = False
    log: object = print
    datasets: dict = dataclasses.field(default_factory=dict)  # task hash -> its dataset
    state: dict = dataclasses.field(default_factory=dict)     # task hash -> TaskState
    computed: int = 0
    cut: int = 0
    failures: list = dataclasses.field(default_factory=list)  # {"hash", "coords", "error"[, "earlier"]}
    tasks: list = None       # the tasks of the dataset (an accuracy study: those its rounds asked for)
    view: object = None      # the study as its dataset shows it (an accuracy study: seeds cut)
    points: list = None      # an accuracy study's sweep points as its rounds ended
    verdicts: list = None    # its claims, decided
    dataset: object = None
    particles: object = None
    figures: list = None
    figure_error: str = None
    started: float = dataclasses.field(default_factory=time.perf_counter)

    def done(self, t):
        return self.state.get(t.hash) == TaskState.DONE

    def summary(self):
        tasks = self.tasks if self.tasks is not None else self.study.tasks
        out = {"computed": self.computed, "cut": self.cut, "failed": self.failures, "tasks": len(tasks),
               "skipped": sum(1 for t in tasks if self.done(t)) - self.computed - self.cut,
               "dataset": self.store.study_path(self.study.name), "elapsed": time.perf_counter() - self.started}
        if self.points is not None:
            out["accuracy"] = self.points
        if self.verdicts:
            out["claims"] = self.verdicts
        if self.figures is not None:
            out["figures"] = self.figures
        if self.figure_error:
            out["figure_error"] = self.figure_error
        return out


def run_study(study, store_dir, scheduler="local", workers=None, quiet=False, retry_failed=False,
              log=print, plot=True, cluster=None):
    """Compute what is missing, assemble ``<store>/<study>.nc``; returns a summary dict.
    ``cluster``: a :class:`Cluster` to run on (its scheduler is used); else one for this study."""
    store = Store(store_dir)
    own = cluster is None
    cluster = cluster or Cluster(scheduler, workers)
    with store.lock() as swept:
        if swept and not quiet:
            log(f"removed {len(swept)} temporary file(s) that a killed run left in {store.root} "
                f"(never results: those appear only whole): {', '.join(os.path.relpath(p, store.root) for p in swept)}")
        run = Run(study, store, cluster, quiet, log)
        plan(run, retry_failed)
        try:
            compute(run)
        finally:
            if own:
                cluster.close()
        assemble_dataset(run)
        write(run)
        if plot:
            draw(run)
        return run.summary()


def plan(run, retry_failed=False):
    """What the store holds of the study: each task's dataset (corrupt or truncated files are
    moved aside), and its failures (rerun with ``retry_failed``)."""
    for t in run.study.tasks:
        ds = run.store.load_done(t.hash)
        if ds is not None:
            run.datasets[t.hash] = ds
            run.state[t.hash] = TaskState.DONE
            _note_run(run.store, t)  # a store written before the index existed learns its tasks here
        elif run.store.failure(t.hash) is not None and not retry_failed:
            run.state[t.hash] = TaskState.FAILED


def compute(run):
    """Compute what is not stored (cut from longer runs where possible); an accuracy study in
    rounds.  Fills ``run.tasks``, ``run.view`` (and ``run.points``); failures are recorded."""
    study, go = run.study, _Compute(run)
    if study.accuracy is None:
        run.tasks, run.view = study.tasks, study
        todo = [t for t in study.tasks if t.hash not in run.state]
        _announce(study, run.log, todo, study.tasks, run.state)
        go(todo)
    else:
        run.tasks, run.points = _rounds(study, go, run.datasets, run.state, run.log)
        run.view = adaptive.view(study, run.points)
        planned = {t.hash for t in run.tasks}
        for t in run.view.tasks:
            if t.hash not in planned:
                run.state[t.hash] = TaskState.NOT_NEEDED
    reported = {f["hash"] for f in run.failures}
    for t in run.tasks:
        if run.state.get(t.hash) == TaskState.FAILED and t.hash not in reported:
            rec = run.store.failure(t.hash) or {}
            run.failures.append({"hash": t.hash, "coords": t.coords, "error": rec.get("error", "?"), "earlier": True})


def assemble_dataset(run):
    """The study's dataset (and its per-particle one) from the tasks done, with the accuracy
    rounds' variables and the claims decided on it."""
    study, view = run.study, run.view
    prov = provenance(study, run.cluster.scheduler)
    worked = run.computed or run.cut or run.failures
    prov["run_elapsed_s"] = time.perf_counter() - run.started if worked else _previous_elapsed(run.store, study)
    used = {t.hash: run.datasets[t.hash] for t in view.tasks if run.done(t)}
    ds = assemble(view, used, run.state, prov)
    if study.accuracy is not None:
        for name, var in adaptive.dataset_variables(view, run.points).items():
            ds[name] = var
        ds.attrs["accuracy_targets"] = study.accuracy.to_json()
        ds.attrs["accuracy_rule"] = adaptive.RULE
    run.particles = _assemble_particles(view, run.store, run.state)
    if study.claims:
        run.verdicts = claims.evaluate(study.claims, ds, run.particles, study.deterministic)
        variables = claims.dataset_variables(run.verdicts)
        ds = ds.assign_coords(claim=variables.pop("claim")).assign(variables)
    run.dataset = ds


def write(run):
    """The datasets and the study file into the store (atomically: see :mod:`pipeline.store`)."""
    study = run.study
    hist = f"chainshear {run.dataset.attrs.get('chainshear_version', '?')}: study {study.name} assembled from its task files"
    write_netcdf(run.dataset, run.store.study_path(study.name), history=hist)
    if run.particles is not None:
        write_netcdf(run.particles, run.store.study_path(study.name, particles=True), history=hist)
    if study.text:
        write_text(study.text, os.path.join(run.store.root, f"{study.name}.toml"))


def draw(run):
    """The study's figures from its dataset, when it has figures and data; a figure that fails
    is reported (the data are written already)."""
    if not run.study.plots or not any(run.done(t) for t in run.view.tasks):
        return
    from .plots import FigureError, plot_study

    try:
        run.figures = plot_study(run.study, run.store.root, log=run.log)
    except FigureError as err:
        run.figures = err.written
        run.figure_error = str(err)


def _announce(study, log, todo, tasks, state, prefix=""):
    n_done = sum(1 for t in tasks if state.get(t.hash) == TaskState.DONE)
    n_failed = sum(1 for t in tasks if state.get(t.hash) == TaskState.FAILED)
    if not todo:
        log(f"{study.name}: {prefix}nothing to compute, {n_done} of {len(tasks)} tasks already in the store"
            + (f" ({n_failed} failed; --retry-failed reruns them)" if n_failed else ""))
    else:
        log(f"{study.name}: {prefix}{len(todo)} task(s) to run, {n_done} already in the store"
            + (f", {n_failed} failed earlier (skipped; --retry-failed reruns them)" if n_failed else ""))


def _rounds(study, compute, datasets, state, log):
    """Run an accuracy study's rounds (pipeline/adaptive.py) until every point is met, at its
    maximum or failed; returns (every task the rounds asked for, the points as they ended)."""
    cache = {}  # each task's measured quantities, kept across the passes
    k = 0
    while True:
        failed = {h for h, v in state.items() if v == TaskState.FAILED}
        points, todo = adaptive.replay(study, datasets, failed, cache)  # a failed seed stops its point
        tasks = adaptive.planned_tasks(points)
        if todo or k == 0:
            at = len({t.index[:-1] for t in todo})
            _announce(study, log, todo, tasks, state, prefix=f"pass {k + 1}, seeds for {at} of {len(points)} point(s): ")
        if not todo:
            return tasks, points
        compute(todo, desc=f"{study.name} pass {k + 1}")
        k += 1


class _Compute:
    """Computes lists of tasks of a :class:`Run` into its store: warm-up, packings, then sync
    or dask on its :class:`Cluster` (one client for every call: the rounds of an accuracy study,
    the studies of one invocation)."""

    def __init__(self, run):
        self.run = run

    def __call__(self, todo, desc=None):
        run = self.run
        todo = [t for t in todo if not _cut(run, t)]
        # a task that is the first part of another one in this batch waits for it, then is cut
        # from it (computed after all only if that run failed)
        todo, later = _defer_prefixes(todo)
        self._compute(todo, desc)
        later = [t for t in later if not _cut_from_longer(run, t)]
        self._compute(later, desc)

    def _compute(self, todo, desc):
        from .cores import may_share
        from .tasks import compiled_cold, warm_up

        run = self.run
        if not todo:
            return
        # the tasks that may take more than one thread (the threads scheduler: none, see cores.py)
        sharing = {t.hash for t in todo if may_share(t)} if run.cluster.scheduler != "threads" else set()
        if run.cluster.scheduler != "sync" and compiled_cold():
            run.cluster.start_early()  # the cluster comes up while the warm-up's processes compile
        warm_up([t.scene for t in todo], log=None if run.quiet else run.log,
                threaded=[t.scene for t in todo if t.hash in sharing])
        todo = _costliest_first(todo)
        if run.cluster.scheduler == "sync":
            _run_sync(run, todo, sharing, desc=desc)
        else:
            _run_dask(run, todo, sharing, desc=desc)


def _costliest_first(todo):
    """The costliest first (by the cost estimate), so that no long task starts last while the
    other workers wait; the order changes no result."""
    return sorted(todo, key=lambda t: -(t.cost[1] + t.cost[2]))


def _cut(run, t):
    """Whether ``t`` was cut from a stored longer run (:func:`_cut_from_longer`); a run of it
    submitted ahead is then dropped."""
    if _cut_from_longer(run, t):
        run.cluster.drop(t.hash)
        return True
    return False


def look_ahead(studies, store_dir, cluster, retry_failed=False, log=print, quiet=False):
    """Submit, before the first of several studies runs, the runs every one of them computes
    first (an accuracy study: its first round), so that no core waits at the end of one study
    while the driver assembles it and starts the next: the cluster works through the whole
    invocation as one queue, study by study (:meth:`Cluster.band`), and each study takes its
    runs' futures from :attr:`Cluster.ahead` instead of submitting them again.  The results are
    recorded by each study, in order, exactly as without looking ahead (the same store, the
    same bits: a run is a pure function of its scene and packing).  Left to their studies: a
    run that may be cut from a longer one (a stored run of its trajectory, or another run of
    the invocation), a stored or failed one, an accuracy study's later rounds.  Nothing for the
    sync scheduler or a single study.  Returns how many runs were submitted."""
    if cluster.scheduler == "sync" or len(studies) < 2:
        return 0
    from .cores import may_share
    from .tasks import compiled_cold, warm_up

    from chainshear.engine import prefix_samples, scene_from_dict

    store = Store(store_dir)
    batch, seen, earlier = [], set(), {}  # earlier: trajectory key -> scenes of the runs in batch
    for st in studies:
        # as the study would: its runs that are the first part of another of its own wait; and
        # as it would find the store: cut from a stored run or from one of an earlier study
        todo, _ = _defer_prefixes([t for t in _first_runs(st, store, retry_failed) if t.hash not in seen])
        for t in todo:
            key = t.trajectory[0]
            scene = scene_from_dict(t.scene)
            if key is not None and any(prefix_samples(scene, other) is not None for other in earlier.get(key, ())):
                continue
            if next(_longer_runs(store, t, {}, store.load_task), None) is not None:
                continue
            seen.add(t.hash)
            batch.append((st, t))
            if key is not None:
                earlier.setdefault(key, []).append(scene)
    if not batch:
        return 0
    sharing = {t.hash for _, t in batch if may_share(t)} if cluster.scheduler != "threads" else set()
    if compiled_cold():
        cluster.start_early()  # the cluster comes up while the warm-up's processes compile
    warm_up([t.scene for _, t in batch], log=None if quiet else log,
            threaded=[t.scene for _, t in batch if t.hash in sharing])
    for st in studies:
        todo = _costliest_first([t for s, t in batch if s is st])
        for f, t in _submit(cluster, store, st, todo, sharing):
            cluster.ahead[t.hash] = f
    return len(batch)


def _first_runs(study, store, retry_failed):
    """The tasks ``study`` computes first, from what the store holds (read only: nothing moved)."""
    def stored(h):
        return os.path.exists(store.task_path(h))

    def failed(h):
        return not retry_failed and store.failure(h) is not None

    if study.accuracy is None:
        return [t for t in study.tasks if not stored(t.hash) and not failed(t.hash)]
    results = {}
    for t in study.tasks:
        ds = store.load_task(t.hash) if stored(t.hash) else None
        if ds is not None:
            results[t.hash] = ds
    _, todo = adaptive.replay(study, results, {t.hash for t in study.tasks if failed(t.hash)})
    return todo


def _previous_elapsed(store, study):
    """Wall time of the last run that computed something (kept across runs that did not)."""
    import xarray as xr

    try:
        with xr.open_dataset(store.study_path(study.name)) as old:
            return float(old.attrs.get("run_elapsed_s", np.nan))
    except Exception:
        return np.nan


def _assemble_particles(study, store, state):
    parts = {}
    for t in study.tasks:
        if state.get(t.hash) == TaskState.DONE:
            p = store.load_particles(t.hash)
            if p is not None:
                parts[t.hash] = p
    if not parts:
        return None
    ds = assemble(study, parts, state, {"title": f"chainshear study {study.name}: per-particle data"})
    return ds


def _record(run, t, ds, pds, how="computed"):
    run.store.save_task(t.hash, ds, pds)
    run.datasets[t.hash] = ds
    run.state[t.hash] = TaskState.DONE
    setattr(run, how, getattr(run, how) + 1)
    _note_run(run.store, t)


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


def _cut_from_longer(run, t):
    """Record task ``t`` cut from a stored longer run of its trajectory, when there is one whose
    first samples are exactly ``t``'s (:func:`engine.prefix_samples`); returns whether it was.
    The shortest such run is used (the least to read).  Cutting is exact -- the variables are
    those computing ``t`` would write, bit for bit -- and takes milliseconds; the dataset says
    where it came from (``cut_from_task``)."""
    from .convert import cut

    t0 = time.perf_counter()
    for src, scene, plan in _longer_runs(run.store, t, run.datasets, run.store.load_done):
        ds = cut(src, scene, plan)
        if ds is None:
            continue
        ds.attrs["wall_time"] = ds.attrs["core_time"] = time.perf_counter() - t0
        _record(run, t, ds, None, how="cut")
        return True
    return False


def _longer_runs(store, t, datasets, load):
    """(dataset, t's scene, plan) of each stored run of ``t``'s trajectory whose first samples
    are exactly ``t``'s (:func:`engine.prefix_samples`), the shortest first; ``datasets``: those
    at hand by hash, ``load`` reads the others (None: unusable)."""
    from chainshear.engine import prefix_samples, scene_from_dict

    key, extent = t.trajectory
    if key is None:
        return
    scene = None
    for h, end in sorted(store.runs_of(key).items(), key=lambda kv: (kv[1], kv[0])):
        if h == t.hash or end < extent:
            continue
        scene = scene or scene_from_dict(t.scene)
        src = datasets.get(h)
        if src is None:
            src = load(h)  # None for a task file deleted since it was indexed
        try:
            long = scene_from_dict(json.loads(src.attrs["scene_json"])) if src is not None else None
        except Exception:  # a scene this version cannot read: not a source
            continue
        plan = prefix_samples(scene, long) if long is not None else None
        if plan is not None:
            yield src, scene, plan


def _fail(run, t, err):
    text = "".join(traceback.format_exception_only(type(err), err)).strip()
    run.store.record_failure(t.hash, text, t.coords)
    run.state[t.hash] = TaskState.FAILED
    run.failures.append({"hash": t.hash, "coords": t.coords, "error": text})


def _run_sync(run, todo, sharing, desc=None):
    """One task after another in this process; those in ``sharing`` on every core."""
    from .tasks import prepare_packing, run_task

    study, store = run.study, run.store
    packings = {}  # one per distinct sample, prepared once, reused by every task on it
    prog = _Progress(len(todo), run.quiet, desc or study.name)
    try:
        for t in todo:
            prog.update(running=1)
            try:
                arrays = None
                h = t.packing_hash
                if h is not None:
                    if h not in packings:
                        packings[h] = store.load_packing(h)
                    if packings[h] is None:
                        packings[h] = prepare_packing(t.scene, share="all" if t.hash in sharing else None)
                        store.save_packing(h, packings[h])
                    arrays = packings[h]
                ds, pds, _ = run_task(t.scene, t.hash, arrays, store.checkpoint_path(t.hash), study.checkpoint_every,
                                      share="all" if t.hash in sharing else None)
                _record(run, t, ds, pds)
                prog.update(done=1, running=0)
            except Exception as err:  # recorded, the others go on
                _fail(run, t, err)
                prog.update(done=1, running=0, failed=1)
    finally:
        prog.close()


def _submit(cluster, store, study, todo, sharing):
    """The runs of ``todo`` (in its order: dask starts them in it, after any earlier study's)
    on the cluster, each after its packing (prepared once per distinct sample, or scattered from
    the store, and kept for every later task on it); [(future, task)].  A run submitted ahead
    (:func:`look_ahead`) is taken, not submitted again.  ``sharing``: the hashes of the runs that
    poll their share of the cores."""
    from .tasks import prepare_packing, run_task

    client = cluster.client()
    share = cluster.share(bool(sharing))
    base, n = cluster.band(study.name), len(todo)
    out = []
    for rank, t in enumerate(todo):
        f = cluster.take(t.hash)
        if f is None:
            name = share.name if t.hash in sharing else None
            pk = None
            h = t.packing_hash
            if h is not None:
                pk = cluster.packings.get(h)
                if pk is None or pk.status in ("error", "cancelled"):
                    arrays = store.load_packing(h)
                    if arrays is not None:
                        # a list of one: scattering a dict would use its keys ("pos", ...) as
                        # cluster-wide names, and every packing would overwrite the others
                        pk = client.scatter([arrays], hash=False)[0]
                        cluster.saved.add(h)
                    else:  # before every run (the runs wait for their packings)
                        pk = client.submit(prepare_packing, t.scene, name, key=f"prepare-{h}-{uuid.uuid4().hex[:8]}",
                                           pure=False, priority=base + 2 * n - rank)
                    cluster.packings[h] = pk
            f = client.submit(run_task, t.scene, t.hash, pk, store.checkpoint_path(t.hash), study.checkpoint_every,
                              name, key=f"run-{t.hash}", pure=False, priority=base + n - rank)
            cluster.watch(f.key, f)
        out.append((f, t))
    return out


def _run_dask(run, todo, sharing, desc=None):
    """The tasks on the run's dask cluster (those submitted ahead are taken from it); those in
    ``sharing`` poll their share of the cores.  Each packing is saved to the store when ready."""
    from dask.distributed import as_completed

    cluster, store = run.cluster, run.store
    prog = _Progress(len(todo), run.quiet, desc or run.study.name)
    try:
        runs = {f.key: (f, t) for f, t in _submit(cluster, store, run.study, todo, sharing)}
        cluster.publish()
        packings = {}  # future key -> (packing hash, future): those not in the store yet
        for _, t in runs.values():
            h = t.packing_hash
            if h is not None and h not in cluster.saved:
                pk = cluster.packings[h]
                packings[pk.key] = (h, pk)
        watch = as_completed([f for f, _ in runs.values()] + [pk for _, pk in packings.values()])
        remaining = len(runs)
        workers = len(cluster.client().nthreads())
        for fut in watch:
            if fut.key in packings:
                h = packings[fut.key][0]
                if fut.status == "finished" and h not in cluster.saved:
                    store.save_packing(h, fut.result())
                    cluster.saved.add(h)
                continue
            f, t = runs[fut.key]
            remaining -= 1
            cluster.collected(fut.key)
            cluster.publish()
            try:
                ds, pds, _ = fut.result()
                _record(run, t, ds, pds)
                prog.update(done=1, running=min(remaining, workers))
            except Exception as err:
                _fail(run, t, err)
                prog.update(done=1, running=min(remaining, workers), failed=1)
            fut.release()
    finally:
        prog.close()
