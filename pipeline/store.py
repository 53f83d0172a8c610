"""The results store: one directory, one file per task, atomic writes, a lock.

Layout (shared by every study run into the same store, so identical tasks are computed once)::

    <store>/tasks/<hash>.nc            one complete task result (netCDF4)
    <store>/tasks/<hash>.particles.nc  its per-particle data (snapshots), if any
    <store>/packings/<hash>.npz        prepared samples, reused by every run on that sample
    <store>/checkpoints/<hash>.npz     state of an unfinished task (deleted when it finishes)
    <store>/failed/<hash>.json         why a task failed (kept until it succeeds)
    <store>/trajectories/<key>.json    the stored tasks of one trajectory (a scene but its length
                                       and observables) and where each ends: a shorter task of
                                       it is cut from a longer one instead of computed
    <store>/corrupt/                   unreadable files moved aside, never deleted
    <store>/<study>.nc                 the assembled study dataset (+ <study>_particles.nc)
    <store>/<study>.toml               the study file as last run

Every write (figures too) goes to a temporary file in the same directory, is flushed to disk
and then renamed over the target (``os.replace``), so a killed run leaves only complete files
under their names; the temporary file a kill interrupted is removed by the next run, when it
takes the store (:meth:`Store.sweep`).  A task
file is trusted only if it opens, says ``complete = 1`` and carries the expected hash;
anything else is moved to ``corrupt/`` and the task is recomputed.  Only the driver process
writes task and study files; workers write nothing but their own checkpoints.
"""

import contextlib
import fcntl
import json
import os
import shutil
import socket
import tempfile
import time

import numpy as np
import xarray as xr

from .cf import to_cf


class StoreBusy(RuntimeError):
    pass


def _fsync_dir(path):
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _file_mode():
    """The permissions a plain ``open(path, "w")`` gives a new file: 0o666 less the umask (read
    once, at import: setting the umask to read it is process-wide, so not done while threads
    may be creating files)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


#: what :func:`atomic_write` gives every file it writes (``tempfile.mkstemp`` creates 0o600)
FILE_MODE = _file_mode()


#: how every temporary file of :func:`atomic_write` is named: ``.tmp-<host>-<pid>-<random><ext>``
#: (the writer named, so that :meth:`Store.sweep` can tell a live write from one a kill left)
TEMP_PREFIX = ".tmp-"
#: a temporary file written on another host is taken as left by a kill once this old [s]
FOREIGN_TEMP_AGE = 3600.0


def _writer():
    """This process as a temporary file names its writer: ``<host>-<pid>``."""
    return f"{socket.gethostname()}-{os.getpid()}"


def _left_by_a_kill(path, name):
    """Whether the temporary file ``name`` (at ``path``) is one no live process is writing: its
    writer's process is gone (written on this host), or it is older than
    :data:`FOREIGN_TEMP_AGE` (another host's), or it does not name its writer (written before
    the temporary files named it)."""
    writer, sep, _ = name[len(TEMP_PREFIX):].rpartition("-")  # after it: <random><ext>
    host, sep2, pid = writer.rpartition("-")
    if not (sep and sep2 and pid.isdigit()):
        return True
    if host != socket.gethostname():
        try:
            return time.time() - os.stat(path).st_mtime > FOREIGN_TEMP_AGE
        except OSError:
            return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except OSError:  # alive, another user's
        return False
    return False


def atomic_write(path, writer, new=False):
    """Call ``writer(tmp_path)`` then move the finished file onto ``path`` atomically, with the
    permissions a plain write would give it (:data:`FILE_MODE`: a store shared by a group stays
    readable by it).  ``new``: only if nothing is at ``path`` (the file is linked there, which
    fails with FileExistsError and leaves the file there as it was), so that two writers given
    one new name cannot replace each other's file (:func:`atomic_create`)."""
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=f"{TEMP_PREFIX}{_writer()}-", suffix=os.path.splitext(path)[1])
    os.close(fd)
    try:
        writer(tmp)
        os.chmod(tmp, FILE_MODE)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        if new:
            os.link(tmp, path)  # atomic, and refuses an existing path
            os.unlink(tmp)
        else:
            os.replace(tmp, path)
        _fsync_dir(d)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_create(path, writer):
    """:func:`atomic_write` of a file that must not exist yet (FileExistsError if it does)."""
    atomic_write(path, writer, new=True)


def save_figure(fig, path, **kwargs):
    """``fig.savefig`` into ``path`` atomically (the format from its extension; ``kwargs``
    passed on): a run killed while drawing leaves the figure before it, or none, never half a
    file."""
    fmt = os.path.splitext(path)[1].lstrip(".") or None
    atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, **kwargs))


def write_netcdf(ds, path, history=None, title=None):
    """Write ``ds`` atomically as CF-1.8 netCDF (see :mod:`pipeline.cf`).

    The write runs under dask's synchronous scheduler: with a dask.distributed client open (a
    run), xarray would otherwise guard every access to the file with a cluster-wide lock, two
    round trips to the scheduler each, ~50 per file: 0.1 s of a task file's 0.14 s, and CPU taken
    from the workers on a small machine.  The datasets written here hold numpy arrays, written by
    this process alone, so a local lock is the right one."""
    import dask

    ds, encoding = to_cf(ds, history, title)

    def write(tmp):
        with dask.config.set(scheduler="synchronous"):
            ds.to_netcdf(tmp, engine="netcdf4", encoding=encoding)

    atomic_write(path, write)


def write_npz(arrays, path):
    def w(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    atomic_write(path, w)


def write_text(text, path):
    def w(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)

    atomic_write(path, w)


#: the store's directories (the layout above)
STORE_DIRS = ("tasks", "packings", "checkpoints", "failed", "corrupt", "trajectories")


class Store:
    def __init__(self, root):
        self.root = os.path.abspath(root)
        for sub in STORE_DIRS:
            os.makedirs(os.path.join(self.root, sub), exist_ok=True)
        self._lock_fh = None

    # -- paths ------------------------------------------------------------------------------------
    def task_path(self, h):
        return os.path.join(self.root, "tasks", f"{h}.nc")

    def particles_path(self, h):
        return os.path.join(self.root, "tasks", f"{h}.particles.nc")

    def packing_path(self, h):
        return os.path.join(self.root, "packings", f"{h}.npz")

    def checkpoint_path(self, h):
        return os.path.join(self.root, "checkpoints", f"{h}.npz")

    def failed_path(self, h):
        return os.path.join(self.root, "failed", f"{h}.json")

    def study_path(self, name, particles=False):
        return os.path.join(self.root, f"{name}_particles.nc" if particles else f"{name}.nc")

    # -- lock -------------------------------------------------------------------------------------
    @contextlib.contextmanager
    def lock(self):
        """Exclusive use of the store by one ``run``; a second one is refused, not queued.  Yields
        the temporary files a killed process had left, removed once it holds the store
        (:meth:`sweep`)."""
        path = os.path.join(self.root, ".lock")
        fh = open(path, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            who = fh.read().strip() or "another process"
            fh.close()
            raise StoreBusy(f"the store {self.root} is in use by a running chainshear ({who}). Fix: wait for "
                            "it to finish, or give this run another store with --out DIR") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} since {time.strftime('%Y-%m-%d %H:%M:%S')}")
        fh.flush()
        try:
            yield self.sweep()
        finally:
            fh.seek(0)
            fh.truncate()
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()

    def sweep(self):
        """Remove the temporary files (``.tmp-*``) that a process killed inside
        :func:`atomic_write` left beside the file it was writing (between creating it and
        renaming it onto its target): never a result, which only ever appears whole under its
        own name.  Only those no live process is writing (:func:`_left_by_a_kill`: ``plot``,
        ``report`` and ``export`` write into a store without its lock).  Called by :meth:`lock`
        once it holds the store.  Returns the paths removed."""
        gone = []
        for sub in ("", *STORE_DIRS, "figures"):
            d = os.path.join(self.root, sub)
            with contextlib.suppress(OSError):
                for name in sorted(os.listdir(d)):
                    path = os.path.join(d, name)
                    if name.startswith(TEMP_PREFIX) and _left_by_a_kill(path, name):
                        with contextlib.suppress(OSError):
                            os.unlink(path)
                            gone.append(path)
        return gone

    def is_locked(self):
        path = os.path.join(self.root, ".lock")
        if not os.path.exists(path):
            return False
        with open(path, "a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                return True
            fcntl.flock(fh, fcntl.LOCK_UN)
        return False

    # -- tasks ------------------------------------------------------------------------------------
    def quarantine(self, path):
        """Move an untrustworthy file to ``corrupt/`` (never deleting or overwriting anything there)."""
        if not os.path.exists(path):
            return None
        stem = os.path.join(self.root, "corrupt", f"{time.strftime('%Y%m%dT%H%M%S')}-{os.path.basename(path)}")
        dest, k = stem, 1
        while os.path.exists(dest):
            dest, k = f"{stem}.{k}", k + 1
        shutil.move(path, dest)
        return dest

    def _load_verified(self, path, h):
        """The dataset at ``path`` loaded into memory if it is complete and belongs to task ``h``;
        otherwise it is quarantined and None returned.  None too when there is no file."""
        if not os.path.exists(path):
            return None
        try:
            with xr.open_dataset(path, engine="netcdf4") as ds:
                ok = int(ds.attrs.get("complete", 0)) == 1 and ds.attrs.get("task_hash") == h
                ds = ds.load() if ok else None
        except Exception:  # truncated, not netCDF, ... : never loaded as data
            ds, ok = None, False
        if not ok:
            self.quarantine(path)
        return ds

    def load_task(self, h):
        """The task's dataset (loaded into memory), or None if absent or not trustworthy."""
        return self._load_verified(self.task_path(h), h)

    def load_particles(self, h):
        """The task's per-particle companion dataset, or None if absent or not trustworthy."""
        return self._load_verified(self.particles_path(h), h)

    def load_done(self, h):
        """The dataset of a finished task, or None when the task must be (re)computed: its file is
        missing or untrustworthy, or so is the per-particle file it was saved with (then both
        are moved aside, so that the recomputed pair is whole)."""
        ds = self.load_task(h)
        if ds is not None and int(ds.attrs.get("has_particles", 0)) == 1 and self.load_particles(h) is None:
            self.quarantine(self.task_path(h))
            return None
        return ds

    def save_task(self, h, ds, particles=None):
        ds.attrs["has_particles"] = int(particles is not None)
        if particles is not None:
            particles.attrs.update({"task_hash": h, "complete": 1})
            write_netcdf(particles, self.particles_path(h), title=f"chainshear task {h}: per-particle data")
        ds.attrs.update({"task_hash": h, "complete": 1})
        write_netcdf(ds, self.task_path(h), title=f"chainshear task {h}")  # last: the task counts as done only when this exists
        for p in (self.checkpoint_path(h), self.failed_path(h)):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(p)

    def record_failure(self, h, error, coords):
        write_text(json.dumps({"hash": h, "coords": coords, "error": error,
                               "time": time.strftime("%Y-%m-%d %H:%M:%S")}, indent=1, default=str),
                   self.failed_path(h))

    def failure(self, h):
        try:
            with open(self.failed_path(h)) as fh:
                return json.load(fh)
        except (OSError, ValueError):
            return None

    def has_checkpoint(self, h):
        return os.path.exists(self.checkpoint_path(h))

    # -- trajectories -----------------------------------------------------------------------------
    def trajectory_path(self, key):
        return os.path.join(self.root, "trajectories", f"{key}.json")

    def runs_of(self, key):
        """{task hash: extent} of the stored tasks on trajectory ``key`` (an index only: each
        entry is checked against its task file before use; an unreadable index is moved aside
        and counts as empty)."""
        path = self.trajectory_path(key)
        if not os.path.exists(path):
            return {}
        try:
            with open(path) as fh:
                runs = json.load(fh)["tasks"]
            return {str(h): float(x) for h, x in runs.items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            self.quarantine(path)
            return {}

    def note_run(self, key, h, extent):
        """Add task ``h`` ending at ``extent`` to trajectory ``key``'s index (atomically)."""
        runs = self.runs_of(key)
        if runs.get(h) == float(extent):
            return
        runs[h] = float(extent)
        write_text(json.dumps({"tasks": runs}, indent=1, sort_keys=True), self.trajectory_path(key))

    # -- packings ---------------------------------------------------------------------------------
    def load_packing(self, h):
        path = self.packing_path(h)
        if not os.path.exists(path):
            return None
        try:
            with np.load(path) as z:
                arrays = {k: z[k] for k in z.files}
            if str(arrays.get("packing_hash")) != h:
                raise ValueError("hash mismatch")
            return arrays
        except Exception:
            self.quarantine(path)
            return None

    def save_packing(self, h, arrays):
        arrays = dict(arrays)
        arrays["packing_hash"] = np.array(h)
        write_npz(arrays, self.packing_path(h))
