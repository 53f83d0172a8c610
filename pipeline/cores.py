"""Cores: how many threads each running task may use, so that no core idles in a sweep's tail.

A run gives the same bits on any number of threads (``chainshear.engine.threads``), so a task
may change its thread count between two samples.  While more tasks remain than the machine
has cores, each runs on one thread; as the last ones are left, each takes an equal share of
the cores from its next sample on, and a study of one task runs it on every core:

    threads per task = max(1, cores // min(cores, run tasks not yet finished))

The driver publishes that number (:class:`Share`, a dask ``Variable`` named per run) whenever a
task finishes; each task polls it (:func:`poller`), at most once a second, between samples, and
never takes more than numba's pool in its process.  Packings are prepared on the share current
when their preparation starts.  Only tasks estimated at ``THREADED_AFTER`` core-seconds or more
share (:func:`may_share`): a shorter one stays on one thread, and its kernels' threaded twins
are never compiled.

Schedulers: "local" (worker processes, one task each) shares; "sync" runs one task at a time
in the driver, on every core; "threads" keeps one thread per task (its tasks are threads of
one process, and numba's work-queue threading layer, the one found where no OpenMP runtime is,
cannot launch parallel kernels from two threads at once).  On a cluster given by address the
share assumes the workers' threads are cores of one pool; a worker never takes more threads
than its own machine's numba pool.
"""

import os
import time
import uuid

#: seconds between two polls of the share by a running task
POLL_SECONDS = 1.0
#: estimated core-seconds (run and preparation) from which a task may run on several threads:
#: below, the threaded twins of its kernels (~10 s to compile once per machine and set of force
#: terms, engine.compiled) would cost more than sharing could save, and a study of short tasks
#: (the README's demo) compiles none of them
THREADED_AFTER = 30.0


def may_share(task):
    """Whether a task (a study task, with its ``cost`` estimate) may run on several threads."""
    return machine_cores() > 1 and task.cost[1] + task.cost[2] >= THREADED_AFTER


def machine_cores():
    """This machine's cores (the default number of local workers)."""
    return os.cpu_count() or 1


def threads_per_task(cores, remaining):
    """Threads each of ``remaining`` unfinished tasks may use on ``cores`` cores."""
    return max(1, cores // max(1, min(cores, remaining)))


class Share:
    """The driver's side: publishes :func:`threads_per_task` for the run tasks still to finish.
    ``name`` is what the tasks poll (None: no sharing, every task on one thread)."""

    def __init__(self, client, cores, enabled=True):
        from dask.distributed import Variable

        self.cores = max(1, int(cores))
        self.name = f"chainshear-threads-{uuid.uuid4().hex[:12]}" if enabled else None
        self._var = Variable(self.name, client=client) if enabled else None
        self.current = None

    def publish(self, remaining):
        """Tell the running tasks how many threads each may use with ``remaining`` left."""
        k = threads_per_task(self.cores, remaining)
        if self._var is not None and k != self.current:
            self._var.set(k)
            self.current = k
        return k

    def close(self):
        if self._var is not None:
            self._var.delete()
            self._var = None


def poller(name, every=POLL_SECONDS):
    """The task's side: a callable for ``engine.run(threads=...)`` returning the published share
    (read at most every ``every`` seconds; 1 until it is first read, or when ``name`` is None
    or the scheduler cannot be reached), capped by numba's pool in this process."""
    from chainshear.engine.threads import available

    state = {"at": -float("inf"), "k": 1}

    def threads():
        now = time.monotonic()
        if name is not None and now - state["at"] >= every:
            state["at"] = now
            try:
                from dask.distributed import Variable, get_client

                state["k"] = int(Variable(name, client=get_client()).get(timeout=1))
            except Exception:  # no client, no value yet, a timeout: keep the last share
                pass
        return max(1, min(state["k"], available()))

    return threads
