"""Threads: the engine's kernels on several cores, with the same bits on any number of them.

A kernel that threads may share is written once, with ``numba.prange`` over units of work that
the scene fixes (blocks of neighbour pairs, chunks of particles; never the thread count), and
compiled twice: as itself on one thread (``prange`` is then ``range``) and, by :func:`threaded`,
with numba's ``parallel=True``.  Both run the same units, and every sum over units in unit
order, so both give the same bits whatever the number of threads.

    threaded(fn, name)     the parallel twin of the kernel source ``fn`` (``wrapper=False``:
                           callable from kernels only; ``**twins``: the twins it calls)
    members(n), unit(who, s, n, team), clear(flags, n), claim(flags, u)
                           in a kernel source: a loop of n units handed out as claimed
                           (below; ``TWINS``: the threaded forms of members, clear, claim)
    check(threads)         refuse a thread count numba cannot give (before a run starts)
    using(threads)         a context manager: numba's thread count for kernels called inside

Units are handed out as they are claimed, not split once.  numba's ``prange`` gives each thread
a fixed share of a loop's units, and a barrier ends the loop, so a thread whose core runs slower
for a moment (on a shared VM, or beside another process) holds the others idle: sampled on the
development VM, the threads of a two-thread run stood idle 13-25 % of the time while the other
summed its share of the force blocks (docs/measured/threads.md, "2026-12-22").  A loop written as

    clear(flags, n)                   # no unit claimed yet
    team = members(n)                 # up to n members on threads, one on one thread
    for who in prange(team):
        for s in range(n):
            u = unit(who, s, n, team)   # from its own share on, then the others'
            if claim(flags, u):         # no other member has taken unit u
                work(u)

does each unit once, by whichever member claims it first (an atomic exchange).  ``prange``
gives each thread a contiguous run of members, so a thread starts on the units of its own share
(the ones a plain ``prange`` over the units would give it) and, once through them, takes what
the others have not reached.  Each unit's work is the same whoever does it, so the bits are
the same as in unit order, on any number of threads.  On one thread ``members(n)`` is 1 and
``clear`` and ``claim`` touch no memory: the loop is the plain loop over the units.  (No
thread count is read inside a kernel: numba's ``get_num_threads`` there keeps it from caching.)

numba sizes its thread pool once per process, from ``NUMBA_NUM_THREADS`` (default: the
machine's cores); a run may use up to that many.  The threading layer is numba's choice (OpenMP
where libgomp is found, else its own work queue).
"""

import contextlib
import types

import numba
from numba import njit
from numba.core import cgutils
from numba.core import types as nbtypes
from numba.extending import intrinsic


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


@njit(cache=True, nogil=True, inline="always")
def members(n):
    """The members sharing a loop of ``n`` units: one, in a one-thread kernel."""
    return 1


@njit(cache=True, nogil=True, inline="always")
def unit(who, s, n, team):
    """The unit member ``who`` of ``team`` looks at in its ``s``-th try: from the first of its
    share (``who * n // team``) on, around the ``n`` units."""
    u = who * n // team + s
    return u if u < n else u - n


@njit(cache=True, nogil=True, inline="always")
def clear(flags, n):
    """No unit of ``flags[:n]`` claimed: nothing to do in a one-thread kernel, which never reads
    them."""
    pass


@njit(cache=True, nogil=True, inline="always")
def claim(flags, u):
    """Whether this member does unit ``u``: always, in a one-thread kernel (``flags`` unread)."""
    return True


def _is_flags(flags):
    return isinstance(flags, nbtypes.Array) and flags.ndim == 1 and flags.dtype == nbtypes.int64


def _flag_pointer(context, builder, signature, args):
    """The address of ``flags[u]`` for an intrinsic's first two arguments (flags, u)."""
    aryty = signature.args[0]
    ary = context.make_array(aryty)(context, builder, args[0])
    idx = context.cast(builder, args[1], signature.args[1], nbtypes.intp)
    return cgutils.get_item_pointer(context, builder, aryty, ary, [idx])


@intrinsic
def _swap(typingctx, flags, u, value):
    """``flags[u] = value`` as one atomic exchange; returns the value it replaced.  ``flags`` a
    1-d int64 array, ``u`` an index inside it (unchecked)."""
    if not _is_flags(flags):
        return None

    def codegen(context, builder, signature, args):
        val = context.cast(builder, args[2], signature.args[2], nbtypes.int64)
        return builder.atomic_rmw("xchg", _flag_pointer(context, builder, signature, args), val, "monotonic")

    return nbtypes.int64(flags, u, value), codegen


@intrinsic
def _peek(typingctx, flags, u):
    """``flags[u]``, read as one atomic load (another thread may be writing it)."""
    if not _is_flags(flags):
        return None

    def codegen(context, builder, signature, args):
        return builder.load_atomic(_flag_pointer(context, builder, signature, args), "monotonic", 8)

    return nbtypes.int64(flags, u), codegen


#: the most members a loop of units has on threads: one per unit up to this many (each member
#: reads every unit's flag, so a loop of many small units would spend its time reading them).
#: A loop then keeps at most this many threads busy; raise it for a machine with more.
MAX_MEMBERS = 64


@njit(cache=True, nogil=True, inline="always")
def members_threaded(n):
    """The members sharing a loop of ``n`` units on threads: one per unit, at most
    ``MAX_MEMBERS`` (each then starting at its own share of the units)."""
    return min(n, MAX_MEMBERS)


@njit(cache=True, nogil=True)
def clear_threaded(flags, n):
    """No unit of ``flags[:n]`` claimed (a plain loop: in a ``parallel=True`` kernel an array
    expression would be a parallel loop of its own).  Outside ``prange``."""
    for u in range(n):
        flags[u] = 0


@njit(cache=True, nogil=True, inline="always")
def claim_threaded(flags, u):
    """Whether this member takes unit ``u``: True for the one member whose exchange finds
    ``flags[u]`` still 0 (set every flag to 0 before the loop, outside ``prange``); a flag
    already set is only read."""
    return _peek(flags, u) == 0 and _swap(flags, u, 1) == 0


#: the threaded forms of :func:`members`, :func:`clear` and :func:`claim`, for :func:`threaded`'s ``twins``
TWINS = {"members": members_threaded, "clear": clear_threaded, "claim": claim_threaded}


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
