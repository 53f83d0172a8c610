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
                           (below; ``TWINS``: the threaded forms of these and the next)
    taken(flags, u), finish(flags, u), finished(flags, u)
                           the same loop where a unit waits for others (below)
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

A unit that must wait for others (an odd force block for the two even blocks beside it, which
write the same particles) is skipped until they are done, and the member passes over the units
again while any it skipped is left:

    clear(flags, n)
    team = members(n)
    for who in prange(team):
        left = True
        while left:
            left = False
            for s in range(n):
                u = order(unit(who, s, n, team))   # an order in which a unit follows those it waits on
                if taken(flags, u):                # another member has it
                    continue
                if not all(finished(flags, w) for w in waits_on(u)):
                    left = True                    # come back to it
                    continue
                if claim(flags, u):
                    work(u)
                    finish(flags, u)               # its writes seen by whoever finds it finished

The waits replace a barrier between groups of units (the colours): a member that is through
its share goes on with any unit whose inputs are ready instead of waiting for the slowest unit
of a group.  ``finish`` stores with release order and ``finished`` loads with acquire order, so
a unit's writes are seen by the units that wait on it.  No member waits on a unit nobody can
start: a claimed unit's member is at work on it, and the units with no waits are always ready.
On one thread ``taken`` is False and ``finished`` True, and ``order`` must list each unit after
those it waits on: the one pass is the plain loop in that order, the order the bits follow.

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


@njit(cache=True, nogil=True, inline="always")
def taken(flags, u):
    """Whether another member has claimed unit ``u``: never, in a one-thread kernel."""
    return False


@njit(cache=True, nogil=True, inline="always")
def finish(flags, u):
    """Mark unit ``u`` done, for the units that wait on it: nothing to do in a one-thread kernel."""
    pass


@njit(cache=True, nogil=True, inline="always")
def finished(flags, u):
    """Whether unit ``u`` is done: always, in a one-thread kernel, which does the units in an
    order where a unit comes after those it waits on."""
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


@intrinsic
def _publish(typingctx, flags, u, value):
    """``flags[u] = value`` as one atomic store with release order: every write this thread
    made before it is seen by a thread whose :func:`_acquire` reads ``value``."""
    if not _is_flags(flags):
        return None

    def codegen(context, builder, signature, args):
        val = context.cast(builder, args[2], signature.args[2], nbtypes.int64)
        builder.store_atomic(val, _flag_pointer(context, builder, signature, args), "release", 8)
        return context.get_dummy_value()

    return nbtypes.none(flags, u, value), codegen


@intrinsic
def _acquire(typingctx, flags, u):
    """``flags[u]``, read as one atomic load with acquire order (see :func:`_publish`)."""
    if not _is_flags(flags):
        return None

    def codegen(context, builder, signature, args):
        return builder.load_atomic(_flag_pointer(context, builder, signature, args), "acquire", 8)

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


@njit(cache=True, nogil=True, inline="always")
def taken_threaded(flags, u):
    """Whether some member has claimed unit ``u`` (it may still be at work on it)."""
    return _peek(flags, u) != 0


@njit(cache=True, nogil=True, inline="always")
def finish_threaded(flags, u):
    """Unit ``u`` done: its writes are seen by any member that then finds it :func:`finished`."""
    _publish(flags, u, 2)


@njit(cache=True, nogil=True, inline="always")
def finished_threaded(flags, u):
    """Whether unit ``u`` is done, and its writes seen by this member."""
    return _acquire(flags, u) == 2


#: the threaded forms of :func:`members`, :func:`clear`, :func:`claim`, :func:`taken`,
#: :func:`finish` and :func:`finished`, for :func:`threaded`'s ``twins``
TWINS = {"members": members_threaded, "clear": clear_threaded, "claim": claim_threaded, "taken": taken_threaded,
         "finish": finish_threaded, "finished": finished_threaded}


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
