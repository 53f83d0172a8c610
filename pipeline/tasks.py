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
    # kernels are serial; one numba/BLAS thread per worker keeps dask's workers from oversubscribing
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def prepare_packing(scene_dict):
    _single_threaded()
    scene = scene_from_dict(scene_dict)
    return kinds.of(scene).prepare(scene).to_arrays()


def _load_checkpoint(path, task_hash):
    if not path or not os.path.exists(path):
        return None
    try:
        with np.load(path) as z:
            st = {k: z[k] for k in z.files}
        return st if str(st.get("task_hash")) == task_hash else None
    except Exception:  # a checkpoint is an optimisation: an unreadable one is ignored
        return None


def run_task(scene_dict, task_hash, packing_arrays=None, checkpoint_path=None, checkpoint_every=None):
    """Run one task; returns (dataset, per-particle dataset or None, resumed_from_step)."""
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
                        checkpoint_every=checkpoint_every)
    ds, pds = result_to_dataset(result, attrs={"engine_version": engine.__version__})
    resumed = int(ckpt["step"]) if ckpt is not None else 0
    ds.attrs["resumed_from_step"] = resumed
    return ds, pds, resumed


def warm_up(scene_dicts, log=None):
    """Compile (or load from numba's cache) every kernel specialisation the given scenes need,
    once, in the driver, before fanning out -- so workers only read the cache and never race to
    write it.  Each scene kind makes a tiny scene with the same force terms and the same
    observables (:attr:`engine.kinds.SceneKind.warm_up`); scenes that share one are compiled once.
    ``log``: told once, when numba starts compiling rather than loading (a first run after an
    install, or a new combination of force terms), what is compiled and about how long it takes."""
    from chainshear.engine import compiled

    seen, scenes = set(), []
    for d in scene_dicts:
        scene = scene_from_dict(d)
        tiny = kinds.of(scene).warm_up(scene)
        key = digest(tiny.to_dict())
        if key not in seen:
            seen.add(key)
            scenes.append((scene, tiny))
    sets = compiled.kernel_sets([s for s, _ in scenes])

    def announce():
        if log is not None:
            log(f"compiling the engine for this machine now: {len(sets)} kernel set(s), about "
                f"{compiled.compile_seconds(sets):.0f} s (numba caches them for later runs)")

    with compiled.on_first_compile(announce):
        for _, tiny in scenes:
            engine.run(tiny)
