"""Threads: the engine's kernels on several cores, with the same bits on any number of them.

A kernel that threads may share is written once, with ``numba.prange`` over units of work that
the scene fixes (blocks of neighbour pairs, chunks of particles; never the thread count), and
compiled twice: as itself on one thread (``prange`` is then ``range``) and, by :func:`threaded`,
with numba's ``parallel=True``.  Both run the same units, and every sum over units in unit
order, so both give the same bits whatever the number of threads.

    threaded(fn, name)     the parallel twin of the kernel source ``fn`` (``wrapper=False``:
                           callable from kernels only; ``**twins``: the twins it calls)
    check(threads)         refuse a thread count numba cannot give (before a run starts)
    using(threads)         a context manager: numba's thread count for kernels called inside

numba sizes its thread pool once per process, from ``NUMBA_NUM_THREADS`` (default: the
machine's cores); a run may use up to that many.  The threading layer is numba's choice (OpenMP
where libgomp is found, else its own work queue).
"""

import contextlib
import types

import numba
from numba import njit


def threaded(fn, name, *, wrapper=True, loops=True, **twins):
    """``fn`` (a kernel's Python source function) compiled with ``parallel=True`` under its own
    ``name``, so that numba caches it apart from the one-thread kernel of the same source.
    ``twins`` maps global names ``fn`` calls to the threaded twins it should call instead (a
    helper that has parallel loops of its own).  ``wrapper=False``: no CPython wrapper, for a
    kernel only other kernels call (as the neighbour list's; engine.partition).
    ``loops=False``: ``fn`` has no parallel loop of its own, it only calls twins that do
    (compiled without ``parallel=True``, which would find nothing to do and warn)."""
    glob = dict(fn.__globals__, **twins) if twins else fn.__globals__
    twin = types.FunctionType(fn.__code__, glob, name, fn.__defaults__, fn.__closure__)
    twin.__qualname__ = name
    twin.__module__ = fn.__module__
    twin.__doc__ = fn.__doc__
    return njit(cache=True, nogil=True, parallel=loops, no_cpython_wrapper=not wrapper)(twin)


def available():
    """The most threads one run may use in this process (numba's pool size)."""
    return int(numba.config.NUMBA_NUM_THREADS)


def check(threads):
    """``threads``, or ValueError naming the value and the fix when it cannot be given."""
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads = {threads!r}: must be a whole number >= 1 (1 runs on one core)")
    if threads > available():
        raise ValueError(f"threads = {threads}: more than numba's pool of {available()} threads in this "
                         f"process (NUMBA_NUM_THREADS, default the machine's cores); use threads <= {available()}, "
                         f"or set NUMBA_NUM_THREADS={threads} before Python starts")
    return threads


@contextlib.contextmanager
def using(threads):
    """Run the kernels called inside on ``threads`` threads (numba's count is per calling
    thread; the previous count is restored on exit)."""
    check(threads)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(before)
