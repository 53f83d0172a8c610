"""The functions dask runs on workers: prepare a packing, run a task.  Pure in their inputs.

Workers write nothing but their own checkpoint file (when the checkpoint directory is
reachable from the worker); results travel back to the driver, which writes the store.
"""

import os

import numpy as np

from chainshear import engine
from chainshear.engine import kinds, scene_from_dict

from .convert import result_to_dataset
from .hashing import digest
from .store import write_npz


def _single_threaded():
    # one BLAS/OpenMP thread per worker keeps dask's workers from oversubscribing; numba's own
    # threads are the engine's, given per task (pipeline/cores.py)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def _threads(share):
    """engine.run's ``threads``: the run's share of the cores (pipeline/cores.py), every core of
    this process's numba pool (``share="all"``: the sync scheduler, one task at a time), or one."""
    from chainshear.engine.threads import available

    from .cores import poller

    if share == "all":
        return available()
    return poller(share) if share else 1


def prepare_packing(scene_dict, share=None):
    """A sample's packing as arrays, FIRE on the run's current share of the cores."""
    _single_threaded()
    scene = scene_from_dict(scene_dict)
    threads = _threads(share)
    return kinds.of(scene).prepare(scene, threads=threads() if callable(threads) else threads).to_arrays()


def _load_checkpoint(path, task_hash):
    if not path or not os.path.exists(path):
        return None
    try:
        with np.load(path) as z:
            st = {k: z[k] for k in z.files}
        return st if str(st.get("task_hash")) == task_hash else None
    except Exception:  # a checkpoint is an optimisation: an unreadable one is ignored
        return None


def run_task(scene_dict, task_hash, packing_arrays=None, checkpoint_path=None, checkpoint_every=None, share=None):
    """Run one task; returns (dataset, per-particle dataset or None, resumed_from_step).
    ``share``: how many threads it may use (:func:`_threads`); the result is the same bits."""
    _single_threaded()
    scene = scene_from_dict(scene_dict)
    kind = kinds.of(scene)
    packing = kind.packing_class.from_arrays(packing_arrays) if packing_arrays is not None else None
    ckpt = _load_checkpoint(checkpoint_path, task_hash)
    writable = [checkpoint_path is not None and os.path.isdir(os.path.dirname(checkpoint_path))]

    def save(state):
        if not writable[0]:
            return
        state["task_hash"] = np.array(task_hash)
        try:
            write_npz(state, checkpoint_path)
        except OSError:  # e.g. no shared filesystem on a remote worker: run on without checkpoints
            writable[0] = False

    result = engine.run(scene, packing=packing, checkpoint=ckpt, on_checkpoint=save,
                        checkpoint_every=checkpoint_every, threads=_threads(share))
    ds, pds = result_to_dataset(result, attrs={"engine_version": engine.__version__})
    resumed = int(ckpt["step"]) if ckpt is not None else 0
    ds.attrs["resumed_from_step"] = resumed
    return ds, pds, resumed


def compiled_cold():
    """Whether numba's cache holds no compiled engine yet (a first run after an install)."""
    from chainshear.engine import compiled

    return compiled.cache_is_cold() is True


def _compile(tiny_dict, threads):
    """Run one tiny warm-up scene (in a process of the parallel warm-up: its kernels go to
    numba's on-disk cache, which the driver and the workers then load)."""
    engine.run(scene_from_dict(tiny_dict), threads=threads)
    return True


def _compile_ahead(names):
    """Compile the shared kernels ``names`` (engine.compiled.ahead) in a warm-up process."""
    from chainshear.engine import compiled

    return compiled.compile_ahead(names)


def _compile_in_parallel(jobs, cores, shared=True):
    """Compile the kernel sets of ``jobs`` [(tiny scene dict, threads)] in up to ``cores``
    processes at once (engine.compiled.lock_cache_saves makes their cache saves safe).  With
    ``shared``, first the kernels every set shares (engine.compiled.ahead), split over the
    processes, so that each set then loads them instead of compiling them itself."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from chainshear.engine import compiled

    workers = min(max(len(jobs), 2 if shared else 1), cores)
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as ex:
        if shared:
            list(ex.map(_compile_ahead, compiled.split_ahead(workers)))
        list(ex.map(_compile, *zip(*jobs)))


def warm_up(scene_dicts, log=None, threaded=(), parallel=None):
    """Compile (or load from numba's cache) every kernel specialisation the given scenes need,
    once, before fanning out -- so workers only read the cache and never race to write it.
    Each scene kind makes a tiny scene with the same force terms and the same observables
    (:attr:`engine.kinds.SceneKind.warm_up`); scenes that share one are compiled once.
    ``log``: told once, when numba starts compiling rather than loading (a first run after an
    install, or a new combination of force terms), what is compiled and about how long it takes.
    ``threaded``: the scenes (among ``scene_dicts``) that may run on several threads, whose
    kernels' threaded twins are compiled too.  ``parallel``: compile the kernel sets in
    processes of their own, one per core, at once (default: when the cache is cold and there
    is more than one set and one core: a first run after an install); the driver then loads
    them from the cache."""
    from chainshear.engine import compiled
    from chainshear.engine.threads import available

    def tiny_scenes(dicts):
        seen, out = set(), []
        for d in dicts:
            scene = scene_from_dict(d)
            tiny = kinds.of(scene).warm_up(scene)
            key = digest(tiny.to_dict())
            if key not in seen:
                seen.add(key)
                out.append((scene, tiny))
        return out

    scenes = tiny_scenes(scene_dicts)
    twins = tiny_scenes(threaded) if available() > 1 else []
    sets = compiled.kernel_sets([s for s, _ in scenes])
    twin_sets = compiled.kernel_sets([s for s, _ in twins])
    jobs = [(tiny.to_dict(), 1) for _, tiny in scenes] + [(tiny.to_dict(), 2) for _, tiny in twins]
    cores = os.cpu_count() or 1
    shared = any(kind == "sheared_packing" for kind, _ in sets | twin_sets)
    if parallel is None:
        parallel = (len(jobs) > 1 or shared) and cores > 1 and compiled_cold()

    def announce():
        if log is not None:
            extra = f" and {len(twin_sets)} threaded" if twin_sets else ""
            at_once = f", {min(len(jobs), cores)} at once" if parallel else ""
            seconds = compiled.compile_seconds(sets, twin_sets, processes=min(len(jobs), cores) if parallel else 1)
            log(f"compiling the engine for this machine now: {len(sets)} kernel set(s){extra}{at_once}, about "
                f"{seconds:.0f} s (numba caches them for later runs)")

    if parallel:
        announce()  # said once: what follows loads, or compiles a rest
        try:
            _compile_in_parallel(jobs, cores, shared)
        except Exception:  # e.g. a force term registered only in this process: compiled below, here
            pass
    with compiled.on_first_compile(announce if not parallel else (lambda: None)):
        for _, tiny in scenes:
            engine.run(tiny)
        for _, tiny in twins:
            engine.run(tiny, threads=2)