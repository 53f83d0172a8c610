"""What a first run compiles: the engine's kernel sets and numba's on-disk cache of them.

numba compiles each kernel for the argument types it is called with and caches the machine code
beside the source (``cache=True``).  A *kernel set* is what one combination of declared force
terms compiles: the time loop and FIRE are typed by the terms' params (the drive and the
neighbour list have one type for every scene), so a chain-free scene and a scene with a chain are two sets, while scenes that
differ only in numbers share one.  Observables add small kernels of their own.

    cache_is_cold()              True when numba's cache holds no compiled engine yet (first
                                 run after an install), False when it does, None if unknown
    kernel_sets(scenes)          the distinct kernel sets some scenes need
    compile_seconds(sets, threaded, processes)  about how long compiling those sets (and the
                                 threaded twins of some) takes, on one core or in processes at once
    ahead()                      the kernels every sheared-packing kernel set shares (the
                                 neighbour list's, the leap-frog and FIRE helpers), each with
                                 the argument types its callers pass: compiled first, they are
                                 loaded by every set instead of compiled by each
    split_ahead(parts)           ahead()'s names in ``parts`` groups of about equal work
    compile_ahead(names)         compile (or load) those kernels in this process
    on_first_compile(callback)   a context manager: ``callback()`` once, as soon as numba starts
                                 compiling (not loading) any kernel inside it
    tolerate_foreign_entries()   let a cache index that names a class this process cannot
                                 import count as empty instead of failing (installed when the
                                 engine is imported; see its docstring)
    lock_cache_saves()           make numba's cache saves safe for processes compiling at once
                                 (installed when the engine is imported)

Nothing here runs a simulation; the pipeline's warm-up uses it to say what it is doing.
"""

import contextlib
import os
import pickle

#: compile seconds from an empty cache on one core of the development machine (2-core AMD EPYC
#: VM, numba 0.68; docs/measured/first-run.md, 2026-12-18), only for the estimate printed before
#: a first run: the sheared packing's first kernel set ~17 s, of which the kernels every set
#: shares (:func:`ahead`: the neighbour list's, the leap-frog and FIRE helpers) ~5 s; each
#: further set ~6 s (its time loop, FIRE, force terms and observables); the pulled chain's
#: single kernel ~3 s
SECONDS_FIRST_SET = {"sheared_packing": 17.0, "pulled_chain": 3.0}
SECONDS_SHARED = {"sheared_packing": 5.0, "pulled_chain": 0.0}
SECONDS_FURTHER_SET = {"sheared_packing": 6.0, "pulled_chain": 3.0}
#: starting a process of the parallel warm-up (Python, numba and the engine imported)
SECONDS_PROCESS = 1.0
#: each kernel set's threaded twins (engine.threads; numba parallel=True): ~10.6 s for the first
#: sheared-packing set on the development machine, 2026-12-18; 11.0 s on 2026-12-19 with the
#: threaded bulk search among them (6.4 s without it, the same hour); 12.2-13.2 s later that day
#: with the threaded plane search too (the one-thread set 16.9-17.4 s in the same runs, as
#: SECONDS_FIRST_SET says; the pulled chain has none); ~3.5 s more on 2026-12-22 with the
#: threaded bulk staleness test (a first threaded run after the one-thread set: 22.7-23.5 s
#: before, 26.6 s after, the same hour)
SECONDS_THREADED_SET = {"sheared_packing": 16.0, "pulled_chain": 0.0}


def _patch_cache_file(method, wrap):
    """Replace numba's private ``IndexDataCacheFile.<method>`` by ``wrap(original)``, once;
    False (nothing changed) where numba has no such method."""
    try:
        from numba.core.caching import IndexDataCacheFile
    except ImportError:
        return False
    original = getattr(IndexDataCacheFile, method, None)
    if original is None:
        return False
    if getattr(original, "chainshear_patch", False):
        return True
    patched = wrap(original)
    patched.chainshear_patch = True
    setattr(IndexDataCacheFile, method, patched)
    return True


def tolerate_foreign_entries():
    """Make numba treat an on-disk cache index it cannot unpickle as empty (a cold cache, which it
    then rebuilds and rewrites) instead of raising.  Why: the engine's cached kernels (the time
    loop, FIRE, the force sums) are specialised on the params classes of the declared force
    terms, and numba keeps every specialisation of a function in one index, pickled with its
    argument types.  A term registered from a module of the user's own (``tests/engine/sticky.py``
    in the test suite) puts its class into those indexes; a later process that cannot import
    that module (another folder, the docs build) would otherwise fail to load *any* cached
    engine kernel with ``ModuleNotFoundError``.  Patches numba's private
    ``IndexDataCacheFile._load_index`` (numba 0.58 ... 0.68); returns False, changing nothing,
    where it is absent."""

    def wrap(original):
        def _load_index(self):
            try:
                return original(self)
            except (ImportError, AttributeError, EOFError, pickle.UnpicklingError):
                return {}
        return _load_index

    return _patch_cache_file("_load_index", wrap)


def lock_cache_saves():
    """Serialise numba's cache saves across processes with an exclusive file lock per function's
    index (``<index>.lock`` beside it), so that processes compiling kernel sets at the same time
    (the pipeline's parallel warm-up) cannot lose each other's entries or give two entries one
    data file: numba's ``IndexDataCacheFile.save`` reads the index, adds the entry and writes it
    back with no lock of its own.  Patches that private method (numba 0.58 ... 0.68); returns
    False, changing nothing, where it is absent or the platform has no ``fcntl``."""
    try:
        import fcntl
    except ImportError:
        return False

    def wrap(original):
        def save(self, key, data):
            try:
                fh = open(self._index_path + ".lock", "a")
            except OSError:  # a read-only cache location: numba's own save handles (or reports) it
                return original(self, key, data)
            with fh:
                fcntl.flock(fh, fcntl.LOCK_EX)
                try:
                    return original(self, key, data)
                finally:
                    fcntl.flock(fh, fcntl.LOCK_UN)
        return save

    return _patch_cache_file("save", wrap)


def ahead():
    """[(name, kernel, numba argument types)] of the kernels every kernel set of the sheared
    packing calls with the same types, whatever its force terms: the neighbour list's
    (:func:`engine.partition.ahead`), the time loop's and FIRE's helpers.  They are ~40 % of a
    set's compile; compiled once, ahead and spread over processes (the pipeline's parallel
    warm-up), every set's time loop and FIRE then load them from numba's cache.  (The pulled
    chain has no neighbour list and shares none of them.)"""
    from . import integrate, packing, partition

    return partition.ahead() + integrate.ahead() + packing.ahead()


def split_ahead(parts):
    """:func:`ahead`'s names in ``parts`` lists of about equal compile work, each kernel's
    work taken as the length of its bytecode (a greedy split, largest first; deterministic)."""
    parts = max(1, int(parts))
    work = sorted(((len(kernel.py_func.__code__.co_code), name) for name, kernel, _ in ahead()), reverse=True)
    groups, load = [[] for _ in range(parts)], [0] * parts
    for size, name in work:
        g = load.index(min(load))
        groups[g].append(name)
        load[g] += size
    return [g for g in groups if g]


def compile_ahead(names=None):
    """Compile, or load from numba's cache, the kernels of :func:`ahead` named in ``names``
    (None: all) for the argument types listed there, in this process; returns their names."""
    done = []
    for name, kernel, types in ahead():
        if names is None or name in names:
            kernel.compile(types)
            done.append(name)
    return done


def _probe():
    """The dispatcher whose cache entry stands for the whole engine: the time loop."""
    from .integrate import time_loop

    return time_loop


def cache_is_cold():
    """Whether numba's on-disk cache holds no compiled time loop for this engine's source yet.

    Reads the index file numba keeps for :func:`engine.integrate.time_loop` (its location is
    numba's choice: ``__pycache__`` beside the source, or ``NUMBA_CACHE_DIR``).  None when numba
    does not say where it caches (a numba whose internals changed): the caller then announces
    nothing in advance and relies on :func:`on_first_compile`."""
    try:
        cache = _probe()._cache
        path = cache._cache_file._index_path
    except AttributeError:
        return None
    return not os.path.exists(path)


def kernel_sets(scenes):
    """The distinct kernel sets ``scenes`` (engine scene objects) need: (kind, force terms) for
    each."""
    return {(s.kind, tuple(sorted(s.features())) if hasattr(s, "features") else ()) for s in scenes}


def compile_seconds(sets, threaded=(), processes=1):
    """Estimated seconds to compile ``sets`` (from :func:`kernel_sets`) from an empty cache, and
    the threaded twins of the ``threaded`` sets: on one core, the first set of a kind brings
    the kernels every set of that kind shares; in ``processes`` > 1 processes at once (as the
    pipeline's parallel warm-up does), first the shared kernels split over the processes, then
    one set per process, and the wall time is the sets' sum over the processes, at least the
    longest."""
    if processes > 1:
        kinds = {kind for kind, _ in sets} | {kind for kind, _ in threaded}
        shared = sum(SECONDS_SHARED.get(kind, 0.0) for kind in kinds)

        def rest(kind):
            return SECONDS_FIRST_SET.get(kind, 20.0) - SECONDS_SHARED.get(kind, 0.0)

        jobs = [rest(kind) for kind, _ in sets]
        jobs += [rest(kind) + SECONDS_THREADED_SET.get(kind, 10.0) for kind, _ in threaded]
        return SECONDS_PROCESS + shared / processes + max(max(jobs, default=0.0), sum(jobs) / processes)
    total, seen = 0.0, set()
    for kind, _ in sorted(sets, key=repr):
        table = SECONDS_FURTHER_SET if kind in seen else SECONDS_FIRST_SET
        total += table.get(kind, 20.0)
        seen.add(kind)
    return total + sum(SECONDS_THREADED_SET.get(kind, 10.0) for kind, _ in threaded)


@contextlib.contextmanager
def on_first_compile(callback):
    """Call ``callback()`` once, when numba first compiles a kernel (a cache miss) inside the
    block; loading kernels from the cache calls nothing."""
    from numba.core import event

    fired = [False]

    class _Listener(event.Listener):
        def on_start(self, ev):
            if not fired[0]:
                fired[0] = True
                callback()

        def on_end(self, ev):
            pass

    listener = _Listener()
    event.register("numba:compile", listener)
    try:
        yield
    finally:
        event.unregister("numba:compile", listener)
