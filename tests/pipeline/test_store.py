"""The results store: nothing moved aside is ever overwritten."""

import os

from chainshear.pipeline import Store


def test_quarantine_never_overwrites_an_earlier_corrupt_file(tmp_path):
    store = Store(str(tmp_path / "s"))
    path = store.task_path("abc")
    moved = []
    for text in ("first", "second", "third"):  # same name, within the same second
        with open(path, "w") as fh:
            fh.write(text)
        moved.append(store.quarantine(path))
    assert len(set(moved)) == 3 and not os.path.exists(path)
    assert [open(m).read() for m in moved] == ["first", "second", "third"]
    assert store.quarantine(path) is None  # nothing there: nothing moved


# -- untrustworthy files are moved aside and recomputed, never taken as data ----------------------

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import xarray as xr  # noqa: E402

from chainshear.pipeline import load_study, run_study  # noqa: E402
from tests.pipeline.conftest import write_study  # noqa: E402

STUDY = """
name = "st"
checkpoint_every = 0.05
[scene]
n_particles = 128
[scene.chains]
length = 8
[scene.protocol]
rate = 0.2
strain = 0.3
[scene.observables]
sigma_xy = { every = 0.02 }
[sweep]
seed = [0, 1]
"""


def _run(study, out):
    return run_study(study, out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)


def _sigma(out):
    with xr.open_dataset(os.path.join(out, "st.nc")) as ds:
        return ds.sigma_xy.values.copy()


@pytest.fixture
def done(tmp_path):
    st = load_study(write_study(tmp_path, STUDY, "st"))
    out = str(tmp_path / "s")
    _run(st, out)
    return st, out, _sigma(out)


def _rewrite_attrs(path, **attrs):
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    ds.attrs.update(attrs)
    os.unlink(path)
    ds.to_netcdf(path)


@pytest.mark.parametrize("attrs", [{"complete": 0}, {"task_hash": "0123456789abcdef"}])
def test_a_task_file_that_is_incomplete_or_of_another_task_is_recomputed(done, attrs):
    st, out, good = done
    store = Store(out)
    victim = store.task_path(st.tasks[0].hash)
    _rewrite_attrs(victim, **attrs)
    summary = _run(st, out)
    assert summary["computed"] == 1 and summary["skipped"] == 1
    assert len(os.listdir(os.path.join(out, "corrupt"))) == 1  # moved aside, not deleted
    assert np.array_equal(_sigma(out), good)


def test_a_corrupt_packing_file_is_moved_aside_and_prepared_again(done):
    st, out, good = done
    store = Store(out)
    h = st.tasks[0].packing_hash
    with open(store.packing_path(h), "wb") as fh:
        fh.write(b"not a packing")
    for t in st.tasks:  # force the tasks to run again, so the packing is needed
        os.unlink(store.task_path(t.hash))
    summary = _run(st, out)
    assert summary["computed"] == 2
    assert any(f.endswith(os.path.basename(store.packing_path(h))) for f in os.listdir(os.path.join(out, "corrupt")))
    assert store.load_packing(h) is not None
    assert np.array_equal(_sigma(out), good)


def test_a_checkpoint_of_another_task_is_ignored(done):
    """A checkpoint file that names another task (copied, or a hash collision of file names) is
    never continued from: the task runs from the start and gives the uninterrupted result."""
    st, out, good = done
    store = Store(out)
    a, b = st.tasks
    ck = {"pos": np.zeros((128, 2)), "vel": np.zeros((128, 2)), "step": np.array(100),
          "task_hash": np.array(a.hash)}
    np.savez(store.checkpoint_path(b.hash), **ck)
    os.unlink(store.task_path(b.hash))
    assert store.has_checkpoint(b.hash)
    _run(st, out)
    with xr.open_dataset(store.task_path(b.hash)) as ds:
        assert int(ds.attrs["resumed_from_step"]) == 0
    assert np.array_equal(_sigma(out), good)


def test_a_second_lock_is_refused_naming_the_holder_and_is_locked_says_so(tmp_path):
    """flock locks belong to an open file: a second Store on the same directory, even in this
    process, is refused while the first holds it, with the holder's pid in the message; the
    lock is released on exit; a store that never had a run is not locked."""
    from chainshear.pipeline.store import StoreBusy

    root = str(tmp_path / "s")
    assert not Store(root).is_locked()
    with Store(root).lock():
        assert Store(root).is_locked()
        with pytest.raises(StoreBusy) as err:
            with Store(root).lock():
                pass
        assert f"pid {os.getpid()} since" in str(err.value) and "--out DIR" in str(err.value)
    assert not Store(root).is_locked()
    with Store(root).lock():  # free again
        pass


def test_the_trajectory_index_is_read_back_and_a_damaged_one_is_moved_aside(tmp_path):
    store = Store(str(tmp_path / "s"))
    assert store.runs_of("k") == {}
    store.note_run("k", "a" * 16, 2.0)
    store.note_run("k", "b" * 16, 1.0)
    store.note_run("k", "a" * 16, 2.0)  # again: unchanged
    assert store.runs_of("k") == {"a" * 16: 2.0, "b" * 16: 1.0}
    for bad in ("{not json", '{"tasks": 3}', '{"other": {}}', '{"tasks": {"x": "far"}}'):
        with open(store.trajectory_path("k"), "w") as fh:
            fh.write(bad)
        assert store.runs_of("k") == {}, bad
        assert not os.path.exists(store.trajectory_path("k"))
    assert len(os.listdir(os.path.join(store.root, "corrupt"))) == 4


def test_a_failure_record_round_trips_and_a_damaged_one_reads_as_none(tmp_path):
    store = Store(str(tmp_path / "s"))
    assert store.failure("c" * 16) is None
    store.record_failure("c" * 16, "InstabilityError: boom", {"seed": 1})
    rec = store.failure("c" * 16)
    assert rec["error"] == "InstabilityError: boom" and rec["coords"] == {"seed": 1}
    with open(store.failed_path("c" * 16), "w") as fh:
        fh.write("{truncated")
    assert store.failure("c" * 16) is None


def _tiny(h=None):
    ds = xr.Dataset({"sigma_xy": ("strain", np.array([0.0, 1.0]))}, coords={"strain": [0.0, 0.1]})
    if h is not None:
        ds.attrs.update({"task_hash": h, "complete": 1})
    return ds


@pytest.mark.parametrize("attrs", [{"task_hash": "c" * 16}, {"task_hash": "c" * 16, "complete": 0},
                                   {"task_hash": "c" * 16, "complete": 2},
                                   {"task_hash": "0" * 16, "complete": 1}, {"task_hash": "f" * 16, "complete": 1}])
def test_only_a_complete_file_of_this_very_task_is_loaded(tmp_path, attrs):
    """From store.py's mutation survivors: a file without ``complete`` is not complete, and a file
    of another task is refused whether its hash sorts before or after this one's."""
    from chainshear.pipeline.store import write_netcdf

    store = Store(str(tmp_path / "s"))
    h = "c" * 16
    ds = _tiny()
    ds.attrs.update(attrs)
    os.makedirs(os.path.dirname(store.task_path(h)), exist_ok=True)
    write_netcdf(ds, store.task_path(h))
    assert store.load_task(h) is None and not os.path.exists(store.task_path(h))
    assert len(os.listdir(os.path.join(store.root, "corrupt"))) == 1


def test_saving_a_task_clears_its_checkpoint_and_failure_and_the_file_loads(tmp_path):
    store = Store(str(tmp_path / "s"))
    h = "d" * 16
    os.makedirs(os.path.dirname(store.checkpoint_path(h)), exist_ok=True)
    open(store.checkpoint_path(h), "w").close()
    store.record_failure(h, "boom", {})
    store.save_task(h, _tiny())
    assert not os.path.exists(store.checkpoint_path(h)) and store.failure(h) is None
    back = store.load_done(h)
    assert back is not None and back.attrs["task_hash"] == h and float(back.sigma_xy[1]) == 1.0


@pytest.mark.parametrize("stored", ["0" * 16, "f" * 16])
def test_a_packing_file_of_another_packing_is_refused(tmp_path, stored):
    store = Store(str(tmp_path / "s"))
    h = "8" * 16
    store.save_packing(stored, {"pos": np.zeros((2, 2))})
    os.replace(store.packing_path(stored), store.packing_path(h))  # the right name, another packing inside
    assert store.load_packing(h) is None and not os.path.exists(store.packing_path(h))
    store.save_packing(h, {"pos": np.ones((2, 2))})
    assert (store.load_packing(h)["pos"] == 1).all()


# -- from the second mutation run of pipeline/store.py (docs/measured/mutation.md) ---------------

def test_the_lock_file_names_its_holder_while_held_and_is_emptied_on_release(tmp_path):
    root = str(tmp_path / "s")
    path = os.path.join(root, ".lock")
    with open(os.path.join(Store(root).root, ".lock"), "w") as fh:
        fh.write("pid 1 since long ago, a stale record")  # a record left by a killed run
    with Store(root).lock():
        with open(path) as fh:
            held = fh.read()
        assert held.startswith(f"pid {os.getpid()} since ") and "stale" not in held
    with open(path) as fh:
        assert fh.read() == ""


def test_quarantined_files_get_numbered_names_beside_the_first(tmp_path, monkeypatch):
    from chainshear.pipeline import store as store_module

    monkeypatch.setattr(store_module.time, "strftime", lambda fmt, *a: "20261217T000000")
    store = Store(str(tmp_path / "s"))
    path = store.task_path("abc")
    names = []
    for _ in range(4):
        with open(path, "w") as fh:
            fh.write("x")
        names.append(os.path.basename(store.quarantine(path)))
    stem = "20261217T000000-abc.nc"
    assert names == [stem, f"{stem}.1", f"{stem}.2", f"{stem}.3"]


def test_syncing_a_directory_tolerates_what_the_file_system_refuses(tmp_path, monkeypatch):
    from chainshear.pipeline import store as store_module

    store_module._fsync_dir(str(tmp_path / "no such directory"))  # cannot be opened: nothing to sync

    def refuse(fd):
        raise OSError("fsync not supported here")

    monkeypatch.setattr(store_module.os, "fsync", refuse)
    store_module._fsync_dir(str(tmp_path))  # a file system that cannot fsync a directory
    assert not any(n.startswith(".tmp-") for n in os.listdir(tmp_path))


def test_a_write_that_fails_leaves_no_temporary_file_and_the_old_file_whole(tmp_path):
    from chainshear.pipeline.store import atomic_write

    target = tmp_path / "kept.txt"
    target.write_text("old")

    def broken(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(str(target), broken)
    assert target.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["kept.txt"]


def test_a_task_saved_with_particles_needs_them_back(tmp_path):
    """A task saved with its per-particle file counts as done only while that file is whole; a
    task saved without one never asks for it."""
    store = Store(str(tmp_path / "s"))
    with_p, without = "a" * 16, "b" * 16
    store.save_task(with_p, _tiny(), particles=_tiny())
    store.save_task(without, _tiny())
    assert store.load_particles(with_p) is not None and store.load_particles(with_p).attrs["complete"] == 1
    assert store.load_done(with_p) is not None and store.load_done(without) is not None
    os.unlink(store.particles_path(with_p))
    assert store.load_done(with_p) is None and not os.path.exists(store.task_path(with_p))
    assert store.load_done(without) is not None


@pytest.mark.parametrize("content", [b"", b"not a netCDF file", b"\x89HDF\r\n\x1a\n" + b"\0" * 64],
                         ids=["empty", "text", "truncated HDF5"])
def test_a_task_file_that_does_not_open_is_moved_aside_not_loaded(tmp_path, content):
    store = Store(str(tmp_path / "s"))
    h = "e" * 16
    os.makedirs(os.path.dirname(store.task_path(h)), exist_ok=True)
    with open(store.task_path(h), "wb") as fh:
        fh.write(content)
    assert store.load_done(h) is None and not os.path.exists(store.task_path(h))
    (moved,) = os.listdir(os.path.join(store.root, "corrupt"))
    with open(os.path.join(store.root, "corrupt", moved), "rb") as fh:
        assert fh.read() == content  # moved, never rewritten


def test_a_task_file_that_does_not_say_whether_it_has_particles_needs_none(tmp_path):
    """Task files written before ``has_particles`` existed load as they are (no per-particle
    file is asked for), instead of being moved aside and recomputed."""
    from chainshear.pipeline.store import write_netcdf

    store = Store(str(tmp_path / "s"))
    h = "9" * 16
    os.makedirs(os.path.dirname(store.task_path(h)), exist_ok=True)
    write_netcdf(_tiny(h), store.task_path(h))
    back = store.load_done(h)
    assert back is not None and "has_particles" not in back.attrs and os.path.exists(store.task_path(h))



def test_a_file_written_atomically_gets_the_permissions_a_plain_write_gives(tmp_path):
    """A store shared by a group stays readable by it: atomic_write's temporary file (0o600
    from ``tempfile.mkstemp``) ends with the umask's mode, as ``open(path, "w")`` would give."""
    from chainshear.pipeline.store import FILE_MODE, atomic_write

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    path = tmp_path / "sub" / "task.nc"
    atomic_write(str(path), lambda tmp: open(tmp, "w").write("x"))
    assert FILE_MODE == os.stat(plain).st_mode & 0o777
    assert os.stat(path).st_mode & 0o777 == FILE_MODE  # 0o644 under the usual umask, not 0o600


def test_atomic_create_never_replaces_a_file_and_leaves_no_temporary_behind(tmp_path):
    """``store.atomic_create``: a new file appears whole; over an existing one it raises
    FileExistsError and the file there stays as it was."""
    import pytest

    from chainshear.pipeline.store import FILE_MODE, atomic_create

    path = tmp_path / "a.json"
    atomic_create(str(path), lambda tmp: open(tmp, "w").write("first"))
    assert path.read_text() == "first" and (path.stat().st_mode & 0o777) == FILE_MODE
    with pytest.raises(FileExistsError):
        atomic_create(str(path), lambda tmp: open(tmp, "w").write("second"))
    assert path.read_text() == "first"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


_KILLED_WRITE = """
import os, signal, sys
from chainshear.pipeline.store import atomic_write

def killed(tmp):
    with open(tmp, "w") as fh:
        fh.write("half a result")
        fh.flush()
    os.kill(os.getpid(), signal.SIGKILL)  # killed between writing the temporary file and renaming it

atomic_write(sys.argv[1], killed)
"""


def test_a_write_killed_midway_leaves_the_old_file_whole_and_the_next_run_removes_its_temporary(tmp_path):
    """SIGKILL inside ``atomic_write`` (no handler runs): the target keeps its old content and
    the half-written temporary file stays beside it -- until the next run takes the store
    (``Store.lock`` sweeps ``.tmp-*`` files), which removes it and nothing else."""
    import signal
    import subprocess
    import sys

    store = Store(str(tmp_path / "s"))
    target = store.task_path("abc")
    with open(target, "w") as fh:
        fh.write("the old result")
    keep = [os.path.join(store.root, "st.toml"), os.path.join(store.root, "tasks", "tmp-not-ours.nc")]
    for path in keep:
        with open(path, "w") as fh:
            fh.write("kept")
    proc = subprocess.run([sys.executable, "-c", _KILLED_WRITE, target], capture_output=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    left = [n for n in os.listdir(os.path.dirname(target)) if n.startswith(".tmp-")]
    assert len(left) == 1 and open(target).read() == "the old result"
    stray = os.path.join(store.root, "figures", ".tmp-x.png")  # a figure's, and one at the top
    os.makedirs(os.path.dirname(stray))
    for path in (stray, os.path.join(store.root, ".tmp-y.nc")):
        with open(path, "w") as fh:
            fh.write("half")
    with Store(store.root).lock():
        pass
    for d in ("", "tasks", "figures"):
        assert not [n for n in os.listdir(os.path.join(store.root, d)) if n.startswith(".tmp-")], d
    assert open(target).read() == "the old result" and all(open(p).read() == "kept" for p in keep)


def test_a_run_refused_the_store_removes_nothing(tmp_path):
    """The sweep runs only once the lock is held: a second run, refused while the first holds
    the store, leaves the first run's temporary files (writes that may be under way) alone."""
    from chainshear.pipeline.store import StoreBusy

    root = str(tmp_path / "s")
    with Store(root).lock():
        live = os.path.join(root, "checkpoints", ".tmp-live.npz")  # a worker of the first run, writing
        with open(live, "w") as fh:
            fh.write("being written")
        with pytest.raises(StoreBusy):
            with Store(root).lock():
                pass
        assert os.path.exists(live)


def test_a_study_run_says_which_temporary_files_it_removed(done):
    st, out, good = done
    stray = os.path.join(out, "tasks", ".tmp-abcd.nc")
    with open(stray, "w") as fh:
        fh.write("half")
    said = []
    run_study(st, out, scheduler="sync", plot=False, log=lambda *a: said.append(" ".join(map(str, a))))
    assert not os.path.exists(stray)
    assert any("removed 1 temporary file" in s and os.path.join("tasks", ".tmp-abcd.nc") in s for s in said), said
    assert np.array_equal(_sigma(out), good)


def test_a_figure_that_fails_to_draw_leaves_the_old_figure_whole_and_no_temporary_file(tmp_path):
    """Figures are written as every other file is (``store.save_figure``): a failure while
    drawing keeps the figure before it, and the format follows the name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from chainshear.pipeline.store import save_figure

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    png, pdf = str(tmp_path / "f.png"), str(tmp_path / "f.pdf")
    save_figure(fig, png, dpi=50)
    save_figure(fig, pdf)
    assert open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n" and open(pdf, "rb").read(5) == b"%PDF-"
    before = open(png, "rb").read()

    def broken(path, **kwargs):
        with open(path, "wb") as fh:
            fh.write(b"half a figure")
        raise RuntimeError("the renderer failed")

    fig.savefig = broken
    with pytest.raises(RuntimeError):
        save_figure(fig, png, dpi=50)
    assert open(png, "rb").read() == before
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".tmp-")]
    plt.close(fig)


def test_the_sweep_keeps_what_a_live_process_is_writing(tmp_path):
    """``plot``, ``report`` and ``export`` write into a store without its lock, so a run taking
    the store removes only temporary files no live process is writing: this process's is kept,
    a finished process's removed; another host's is kept while fresh and removed once older
    than ``FOREIGN_TEMP_AGE``; one that names no writer (written before they did) is removed."""
    import socket
    import subprocess
    import sys
    import time

    from chainshear.pipeline.store import FOREIGN_TEMP_AGE, TEMP_PREFIX

    store = Store(str(tmp_path / "s"))
    host = socket.gethostname()
    gone_pid = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True).stdout.strip()  # a process that has finished
    names = {"live": f"{TEMP_PREFIX}{host}-{os.getpid()}-abc123.nc", "dead": f"{TEMP_PREFIX}{host}-{gone_pid}-def456.nc",
             "foreign fresh": f"{TEMP_PREFIX}node-07.cluster-4242-ghi789.npz",
             "foreign old": f"{TEMP_PREFIX}node-07.cluster-4243-jkl012.npz", "unnamed": f"{TEMP_PREFIX}mno345.nc"}
    paths = {k: os.path.join(store.root, "tasks", v) for k, v in names.items()}
    for path in paths.values():
        with open(path, "w") as fh:
            fh.write("part")
    old = time.time() - FOREIGN_TEMP_AGE - 60
    os.utime(paths["foreign old"], (old, old))
    assert sorted(store.sweep()) == sorted(paths[k] for k in ("dead", "foreign old", "unnamed"))
    assert all(os.path.exists(paths[k]) for k in ("live", "foreign fresh"))
