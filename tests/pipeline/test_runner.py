"""Running studies: schedulers agree bit for bit, killed sweeps resume, the store stays sound."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from chainshear.pipeline import Store, load_study, run_study
from chainshear.pipeline.convert import assemble
from tests import references
from tests.pipeline.conftest import ACCURACY_STUDY, SMALL, cli, write_study


def _values(path):
    with xr.open_dataset(path) as ds:
        return {v: ds[v].values.copy() for v in ds.data_vars if v not in ("wall_time", "core_time")}


def _same(a, b):
    assert set(a) == set(b)
    for k in a:
        if a[k].dtype.kind in "fc":
            assert np.array_equal(a[k], b[k], equal_nan=True), k
        else:
            assert np.array_equal(a[k], b[k]), k


def test_sync_threads_and_local_cluster_give_identical_datasets(small_study, tmp_path):
    st = load_study(small_study)
    results = {}
    for sched in ("sync", "threads", "local"):
        out = tmp_path / sched
        run_study(st, str(out), scheduler=sched, workers=2, quiet=True, plot=False, log=lambda *a: None)
        results[sched] = _values(out / "small.nc")
    _same(results["sync"], results["threads"])
    _same(results["sync"], results["local"])
    # the packings the workers prepared are in the store (one per chain length: rates share them)
    st_packings = {t.packing_hash for t in st.tasks}
    for sched in ("threads", "local"):
        assert all(Store(str(tmp_path / sched)).load_packing(h) is not None for h in st_packings), sched
    ds = xr.open_dataset(tmp_path / "local" / "small.nc")
    assert ds.sigma_xy.dims == ("chain_length", "rate", "strain")
    assert ds.sigma_xy.attrs["units"] and ds.sigma_xy.attrs["long_name"]
    assert int(ds.attrs["complete"]) == 1 and ds.attrs["study_text"].strip().startswith('name = "small"')
    assert (ds.task_status == 1).all()


def test_distributed_cluster_on_loopback_matches(small_study, tmp_path):
    from dask.distributed import LocalCluster

    st = load_study(small_study)
    run_study(st, str(tmp_path / "a"), scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      silence_logs=40) as cluster:
        run_study(st, str(tmp_path / "b"), scheduler=cluster.scheduler_address, quiet=True, plot=False,
                  log=lambda *a: None)
    _same(_values(tmp_path / "a" / "small.nc"), _values(tmp_path / "b" / "small.nc"))


def test_the_runs_own_cluster_silences_the_dashboard_monitors_and_a_given_one_keeps_its_own():
    """The LocalCluster a run starts takes runner.QUIET_CLUSTER (no stack profiler, slow
    watchdogs) in its workers; the caller's dask configuration is left as it was."""
    import dask

    from chainshear.pipeline.runner import QUIET_CLUSTER, make_client

    before = {k: dask.config.get(k) for k in QUIET_CLUSTER}
    client, owned = make_client("local", 1)
    try:
        assert owned
        seen = client.run(lambda: {k: __import__("dask").config.get(k) for k in QUIET_CLUSTER})
        assert list(seen.values()) == [QUIET_CLUSTER]
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    assert {k: dask.config.get(k) for k in QUIET_CLUSTER} == before
    assert before["distributed.worker.profile.enabled"] is True  # dask's default, untouched


def test_packings_from_the_store_reach_the_right_tasks_on_a_cluster(tmp_path):
    """Two studies share samples: the second loads them from the store and scatters them to the
    workers.  Every task must get its own sample (a scattered dict once mixed them up)."""
    first = write_study(tmp_path, SMALL.replace("rate = [0.1, 0.2]", "rate = [0.1]"), "first")
    second = write_study(tmp_path, SMALL.replace('name = "small"', 'name = "second"')
                         .replace("rate = [0.1, 0.2]", "rate = [0.2, 0.3]"), "second")
    for sched in ("sync", "local"):
        out = str(tmp_path / sched)
        run_study(load_study(first), out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
        run_study(load_study(second), out, scheduler=sched, workers=2, quiet=True, plot=False, log=lambda *a: None)
    _same(_values(tmp_path / "sync" / "second.nc"), _values(tmp_path / "local" / "second.nc"))
    ds = xr.open_dataset(tmp_path / "local" / "second.nc")
    assert np.isfinite(ds.sigma_xy).all()


def test_second_run_computes_nothing_and_says_so_in_one_line(small_study, tmp_path):
    out = str(tmp_path / "s")
    r1 = cli("run", small_study, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot")
    assert r1.returncode == 0, r1.stderr
    mt = {f: os.path.getmtime(os.path.join(out, "tasks", f)) for f in os.listdir(os.path.join(out, "tasks"))}
    r2 = cli("run", small_study, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot")
    assert r2.returncode == 0
    assert r2.stdout.strip().count("\n") == 0 and "nothing to compute" in r2.stdout
    assert {f: os.path.getmtime(os.path.join(out, "tasks", f)) for f in mt} == mt


def test_changing_one_parameter_reruns_only_affected_tasks(small_study, tmp_path):
    out = str(tmp_path / "s")
    st = load_study(small_study)
    run_study(st, out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    changed = write_study(tmp_path, SMALL.replace("rate = [0.1, 0.2]", "rate = [0.1, 0.3]"), "small")
    summary = run_study(load_study(changed), out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    assert summary["computed"] == 2 and summary["skipped"] == 2


def test_corrupt_task_file_is_recomputed_never_loaded(small_study, tmp_path):
    out = str(tmp_path / "s")
    st = load_study(small_study)
    run_study(st, out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    good = _values(os.path.join(out, "small.nc"))
    victim = Store(out).task_path(st.tasks[1].hash)
    with open(victim, "r+b") as fh:
        fh.truncate(os.path.getsize(victim) // 3)
    summary = run_study(st, out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    assert summary["computed"] == 1
    assert os.listdir(os.path.join(out, "corrupt"))  # moved aside, not deleted
    _same(good, _values(os.path.join(out, "small.nc")))


@pytest.mark.parametrize("scheduler", ["sync", "local"])
def test_failed_task_is_recorded_and_the_others_finish(tmp_path, scheduler):
    """The task that blows up raises in the driver (sync) or on a dask worker process (local)."""
    path = write_study(tmp_path, """
        name = "f"
        [scene]
        n_particles = 128
        [scene.protocol]
        strain = 0.3
        [scene.numerics]
        allow_unstable_dt = true
        [sweep]
        dt = [0.005, 0.3]
        """, "f")
    out = str(tmp_path / "s")
    r = cli("run", path, "--out", out, "--scheduler", scheduler, "--quiet", "--no-plot")
    assert r.returncode == 1
    assert "FAILED" in r.stderr and "dt=0.3" in r.stderr and "unstable" in r.stderr
    ds = xr.open_dataset(os.path.join(out, "f.nc"))
    assert ds.task_status.values.tolist() == [1, -1]
    assert np.isnan(ds.sigma_xy.sel(dt=0.3)).all() and np.isfinite(ds.sigma_xy.sel(dt=0.005)).all()
    st = cli("status", path, "--out", out)
    assert "1 done" in st.stdout and "1 failed" in st.stdout and "unstable" in st.stdout
    again = cli("run", path, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot")
    assert "nothing to compute" in again.stdout  # failures are not silently retried
    retry = cli("run", path, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot", "--retry-failed")
    assert retry.returncode == 1 and "computed 0" in retry.stdout


def test_missing_tasks_are_nan_and_flagged(small_study, tmp_path):
    st = load_study(small_study)
    out = str(tmp_path / "s")
    run_study(st, out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    store = Store(out)
    have = {t.hash: store.load_task(t.hash) for t in st.tasks[:3]}
    ds = assemble(st, have, {h: 1 for h in have}, {})
    assert ds.task_status.values.ravel().tolist() == [1, 1, 1, 0]
    assert np.isnan(ds.sigma_xy.isel(chain_length=1, rate=1)).all()
    assert int(ds.attrs["complete"]) == 0


def test_two_runs_on_one_store_do_not_both_write(small_study, tmp_path):
    out = str(tmp_path / "s")
    store = Store(out)
    with store.lock():
        r = cli("run", small_study, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot")
    assert r.returncode == 3 and "in use" in r.stderr
    assert not os.listdir(os.path.join(out, "tasks"))


SLOW = """
name = "slow"
checkpoint_every = 0.25
[scene]
n_particles = 512
[scene.protocol]
rate = 0.05
strain = {strain}
[scene.observables]
sigma_xy = {{ every = 0.05 }}
[sweep]
seed = [0, 1, 2, 3]
"""


def _start(path, out, *extra):
    env = dict(os.environ)
    return subprocess.Popen([sys.executable, "-m", "chainshear.pipeline.cli", "run", path, "--out", out, "--quiet",
                             "--no-plot", *extra], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)


def _wait_for(cond, timeout=240):
    t0 = time.time()
    while not cond():
        if time.time() - t0 > timeout:
            raise TimeoutError
        time.sleep(0.05)


def test_sigkill_mid_sweep_then_resume_equals_uninterrupted(tmp_path):
    path = write_study(tmp_path, SLOW.format(strain=1.5), "slow")
    ref = str(tmp_path / "ref")
    assert cli("run", path, "--out", ref, "--scheduler", "sync", "--quiet", "--no-plot").returncode == 0
    out = str(tmp_path / "killed")
    proc = _start(path, out, "--scheduler", "local", "--workers", "1")
    tasks_dir = os.path.join(out, "tasks")
    _wait_for(lambda: os.path.isdir(tasks_dir) and len([f for f in os.listdir(tasks_dir) if f.endswith(".nc")]) >= 1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = {f: os.path.getmtime(os.path.join(tasks_dir, f)) for f in os.listdir(tasks_dir)}
    for f in done:
        if f.endswith(".nc") and not f.startswith(".tmp"):
            xr.open_dataset(os.path.join(tasks_dir, f)).close()  # every task file is complete
    r = cli("run", path, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot")
    assert r.returncode == 0, r.stderr
    n_done = len([f for f in done if f.endswith(".nc") and not f.startswith(".tmp")])
    assert f"computed {4 - n_done}," in r.stdout
    for f, m in done.items():
        if f.endswith(".nc") and not f.startswith(".tmp"):
            assert os.path.getmtime(os.path.join(tasks_dir, f)) == m  # completed tasks were not rerun
    finished = sorted(f for f in os.listdir(tasks_dir) if f.endswith(".nc") and not f.startswith(".tmp"))
    assert len(finished) == 4  # a stray temporary from the kill is never taken for a task
    _same(_values(os.path.join(ref, "slow.nc")), _values(os.path.join(out, "slow.nc")))


def test_task_killed_mid_run_continues_from_its_checkpoint_bitwise(tmp_path):
    """The kill lands right after the first checkpoint (strain 0.25) of a run to strain 30: the
    remaining 99% of the task (~100000 steps, seconds) cannot finish in the polling interval
    (50 ms), so the test never depends on the machine's speed -- and it asserts, not skips."""
    text = SLOW.format(strain=30.0).replace("seed = [0, 1, 2, 3]", "seed = [7]").replace("every = 0.05", "every = 0.5")
    path = write_study(tmp_path, text, "slow")
    ref = str(tmp_path / "ref")
    assert cli("run", path, "--out", ref, "--scheduler", "sync", "--quiet", "--no-plot").returncode == 0
    out = str(tmp_path / "killed")
    proc = _start(path, out, "--scheduler", "sync")
    ck = os.path.join(out, "checkpoints")
    _wait_for(lambda: os.path.isdir(ck) and any(f.endswith(".npz") and not f.startswith(".tmp")
                                               for f in os.listdir(ck)))
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not os.listdir(os.path.join(out, "tasks")), "the task finished before the kill"
    st = cli("status", path, "--out", out)
    assert "1 partial" in st.stdout
    r = cli("run", path, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot")
    assert r.returncode == 0, r.stderr
    with xr.open_dataset(os.path.join(out, "tasks", os.listdir(os.path.join(out, "tasks"))[0])) as ds:
        assert int(ds.attrs["resumed_from_step"]) > 0
    _same(_values(os.path.join(ref, "slow.nc")), _values(os.path.join(out, "slow.nc")))


def test_snapshots_go_to_a_companion_file_and_export_to_extxyz(tmp_path):
    from chainshear.engine.interop import read_extxyz

    path = write_study(tmp_path, """
        name = "snap"
        [scene]
        n_particles = 128
        [scene.chains]
        length = 10
        [scene.protocol]
        strain = 0.2
        [scene.observables]
        snapshot = { at = [0.0, 0.1, 0.2] }
        [sweep]
        seed = [0, 1]
        """, "snap")
    out = str(tmp_path / "s")
    assert cli("run", path, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot").returncode == 0
    p = xr.open_dataset(os.path.join(out, "snap_particles.nc"))
    assert p.x.dims == ("seed", "snapshot_strain", "particle") and p.x.attrs["reduced_units"] == "length"
    assert (p.chain_id.isel(seed=0) >= 0).sum() == 10
    r = cli("export", path, "--out", out, "--sel", "seed=1", "--file", str(tmp_path / "a.xyz"))
    assert r.returncode == 0, r.stderr
    frames = read_extxyz(str(tmp_path / "a.xyz"))
    assert len(frames) == 3 and frames[2]["pos"].shape == (128, 2)
    assert np.allclose(frames[2]["pos"][:, 0], p.x.sel(seed=1).isel(snapshot_strain=2).values)
    bad = cli("export", path, "--out", out)
    assert bad.returncode == 2 and "seed" in bad.stderr


@pytest.mark.parametrize("protocol", ["steady", "cyclic"])
def test_exported_frames_carry_the_lees_edwards_cell_read_by_ase(tmp_path, capsys, protocol):
    """Every frame's cell is (Lx, 0, 0), (offset, Ly, 0) with offset = strain * Ly mod Lx (signed
    strain for cyclic runs), read back by ASE's extended-XYZ reader, an implementation no one
    here wrote; positions, radii and chain ids come through unchanged."""
    ase_io = references.module("ase.io", "ASE (the extended-XYZ reader)", "pip install ase (in the test extra)")
    from chainshear.pipeline.cli import main

    proto = ("strain = 0.6" if protocol == "steady" else 'kind = "cyclic"\namplitude = 0.3\ncycles = 1')
    path = write_study(tmp_path, f"""
        name = "le"
        [scene]
        n_particles = 128
        [scene.chains]
        length = 10
        [scene.protocol]
        rate = 0.2
        {proto}
        [scene.observables]
        snapshot = {{ at = [0.0, 0.25, 0.6, 1.0] }}
        """.replace("at = [0.0, 0.25, 0.6, 1.0]", "at = [0.0, 0.25, 0.6]" if protocol == "steady" else
                    "at = [0.0, 0.25, 0.6, 1.0]"), "le")
    out = str(tmp_path / "s")
    assert main(["run", path, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot"]) == 0
    assert main(["export", path, "--out", out, "--file", str(tmp_path / "le.xyz")]) == 0
    frames = ase_io.read(str(tmp_path / "le.xyz"), index=":", format="extxyz")
    p = xr.open_dataset(os.path.join(out, "le_particles.nc")).load()
    dim = [d for d in p.dims if d.startswith("snapshot_")][0]
    signed = p[f"{dim}_strain"].values if f"{dim}_strain" in p.coords else p[dim].values
    assert len(frames) == len(signed) and np.ptp(signed) > 0
    Lx, Ly = float(p.box_x), float(p.box_y)
    for k, atoms in enumerate(frames):
        cell = atoms.cell.array
        offset = (signed[k] * Ly) % Lx
        np.testing.assert_allclose(cell[0], [Lx, 0, 0])
        np.testing.assert_allclose(cell[1], [offset, Ly, 0], atol=1e-9)
        np.testing.assert_allclose(atoms.positions[:, 0], p.x.isel({dim: k}).values)
        np.testing.assert_allclose(atoms.get_array("radius"), p.radius.values)
        assert (atoms.get_array("chain") >= 0).sum() == 10
        assert atoms.info["strain"] == pytest.approx(signed[k])
    if protocol == "cyclic":
        assert signed.min() < 0 or np.any(np.diff(signed) < 0)  # the signed strain went back
    assert any(f.cell.array[1, 0] > 0 for f in frames)  # a sheared frame is tilted


def test_pulled_chain_study_over_drag_laws_matches_the_engine_and_plots(tmp_path):
    """A pulled-chain study with a string-valued axis: labelled dataset, values equal to a direct
    engine run, and its figures (the beads plot in the driven bead's frame) drawn."""
    from chainshear.engine import PulledChainScene, run

    path = write_study(tmp_path, """
        name = "pull"
        kind = "pulled_chain"
        [scene]
        duration = 300.0
        [scene.observables]
        force = { every = 5.0 }
        configuration = { at = [0.0, 150.0, 300.0] }
        [sweep]
        drag_law = ["projected", "horizontal"]
        chain_length = [5, 8]
        [[plot]]
        name = "F"
        y = "F_tot"
        hue = "chain_length"
        sel = { drag_law = "horizontal" }
        [[plot]]
        name = "beads"
        style = "beads"
        frame = "driven"
        sel = { drag_law = "projected", chain_length = 8 }
        """, "pull")
    out = tmp_path / "p"
    run_study(load_study(path), str(out), scheduler="sync", quiet=True, log=lambda *a: None)
    ds = xr.open_dataset(out / "pull.nc")
    assert ds.F_tot.dims == ("drag_law", "chain_length", "pull_time")
    assert list(ds.drag_law.values) == ["projected", "horizontal"] and ds.F_tot.attrs["reduced_units"] == "force"
    direct = run(PulledChainScene(length=8, drag_law="horizontal", duration=300.0,
                                  observables={"force": {"every": 5.0}, "configuration": {"at": [0.0, 150.0, 300.0]}}))
    assert np.array_equal(ds.F_tot.sel(drag_law="horizontal", chain_length=8).values, direct.F_tot)
    assert ds.bead_x.sel(drag_law="horizontal", chain_length=8).dims[-1] == "bead"
    assert (out / "figures" / "pull-F.png").exists() and (out / "figures" / "pull-beads.png").exists()


def test_corrupt_particle_file_recomputes_its_task_and_nothing_is_lost(tmp_path):
    path = write_study(tmp_path, """
        name = "snap2"
        [scene]
        n_particles = 128
        [scene.protocol]
        strain = 0.1
        [scene.observables]
        snapshot = { at = [0.0, 0.1] }
        [sweep]
        seed = [0, 1]
        """, "snap2")
    out = str(tmp_path / "s")
    st = load_study(path)
    run_study(st, out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    ref = _values(os.path.join(out, "snap2_particles.nc"))
    store = Store(out)
    victim = store.particles_path(st.tasks[0].hash)
    with open(victim, "r+b") as fh:
        fh.truncate(os.path.getsize(victim) // 2)
    summary = run_study(st, out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    assert summary["computed"] == 1
    moved = os.listdir(os.path.join(out, "corrupt"))
    assert len(moved) == 2 and any("particles" in m for m in moved)  # the pair, moved aside
    _same(ref, _values(os.path.join(out, "snap2_particles.nc")))


def test_a_worker_killed_mid_task_on_a_distributed_cluster_is_retried_to_the_same_result(tmp_path):
    """SIGKILL one worker process of a LocalCluster while it runs a task (once its first
    checkpoint exists): the nanny restarts it, the scheduler runs the task again (continuing from
    the checkpoint on the shared filesystem) and the dataset equals an uninterrupted sync run."""
    import threading

    from dask.distributed import Client, LocalCluster

    text = SLOW.format(strain=20.0).replace("seed = [0, 1, 2, 3]", "seed = [3, 4]").replace("every = 0.05", "every = 0.5")
    st = load_study(write_study(tmp_path, text, "slow"))
    run_study(st, str(tmp_path / "ref"), scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    out = str(tmp_path / "killed")
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      silence_logs=50) as cluster, Client(cluster) as client:
        pids = client.run(os.getpid)  # worker address -> process id
        box = {}
        runner = threading.Thread(target=lambda: box.setdefault("summary", run_study(
            st, out, scheduler=cluster.scheduler_address, quiet=True, plot=False, log=lambda *a: None)))
        runner.start()
        ck = os.path.join(out, "checkpoints")

        def checkpointed():
            return [f for f in os.listdir(ck) if f.endswith(".npz") and not f.startswith(".tmp")] \
                if os.path.isdir(ck) else []

        _wait_for(checkpointed)
        h = checkpointed()[0].split(".")[0]
        # kill the worker that runs the task whose checkpoint exists (the other may still be
        # preparing its packing, and a task without a checkpoint would restart from step 0)
        where = [addr for addr, keys in client.processing().items() if f"run-{h}" in keys]
        assert where, "the checkpointed task is not running on any worker"
        os.kill(pids[where[0]], signal.SIGKILL)
        runner.join(timeout=300)
        assert not runner.is_alive()
    summary = box["summary"]
    assert summary["computed"] == 2 and not summary["failed"]
    resumed = []
    for f in os.listdir(os.path.join(out, "tasks")):
        with xr.open_dataset(os.path.join(out, "tasks", f)) as ds:
            resumed.append(int(ds.attrs["resumed_from_step"]))
    assert max(resumed) > 0, "no task was continued: the kill did not land mid-task"
    _same(_values(os.path.join(str(tmp_path / "ref"), "slow.nc")), _values(os.path.join(out, "slow.nc")))


LONG = """
name = "long"
[scene]
n_particles = 128
[scene.protocol]
rate = 0.1
strain = 0.6
[scene.observables]
sigma_xy = { every = 0.05 }
f_perp = { every = 0.05 }
chain_com = { every = 0.1 }
velocity_profile = { every = 0.1, bins = 4 }
[sweep]
chain_length = [0, 10]
seed = [0, 1]
"""
SHORT = """
name = "short"
[scene]
n_particles = 128
[scene.protocol]
rate = 0.1
strain = 0.3
[scene.observables]
sigma_xy = { every = 0.05 }
velocity_profile = { every = 0.1, bins = 4 }
f_perp = { every = 0.05 }
[sweep]
chain_length = [0, 10]
seed = [0, 1, 2]
"""


def test_a_shorter_study_is_cut_from_stored_longer_runs_bitwise(tmp_path):
    """Tasks whose runs are the first part of stored ones are cut, not computed: the study
    dataset equals the one computed from scratch in every variable (wall times aside), and
    each cut task says where it came from.  Seed 2 has no longer run: it is computed."""
    long = load_study(write_study(tmp_path, LONG, "long"))
    short = load_study(write_study(tmp_path, SHORT, "short"))
    quiet = {"quiet": True, "plot": False, "log": lambda *a: None}
    run_study(long, str(tmp_path / "a"), scheduler="sync", **quiet)
    summary = run_study(short, str(tmp_path / "a"), scheduler="sync", **quiet)
    assert (summary["cut"], summary["computed"], summary["skipped"]) == (4, 2, 0)
    alone = run_study(short, str(tmp_path / "b"), scheduler="sync", **quiet)
    assert (alone["cut"], alone["computed"]) == (0, 6)
    cut_values, alone_values = _values(tmp_path / "a" / "short.nc"), _values(tmp_path / "b" / "short.nc")
    sources = cut_values.pop("cut_from_task")  # the one variable that says how a task was made
    assert (sources != "").sum() == 4 and (alone_values.pop("cut_from_task") == "").all()
    _same(cut_values, alone_values)
    store = Store(str(tmp_path / "a"))
    sources = {t.hash for t in long.tasks}
    for t in short.tasks:
        with xr.open_dataset(store.task_path(t.hash)) as ds:
            if t.coords["seed"] < 2:
                assert ds.attrs["cut_from_task"] in sources and int(ds.attrs["n_builds"]) == -1
                assert ds.attrs["n_steps"] == 600 and ds.sizes["strain"] == 7
            else:
                assert "cut_from_task" not in ds.attrs
    # the index is in the store: a later invocation cuts too; and a damaged index costs only
    # the cut (it is moved aside, the tasks are computed)
    for t in short.tasks:
        os.unlink(store.task_path(t.hash))
    assert run_study(short, str(tmp_path / "a"), scheduler="sync", **quiet)["cut"] == 4
    for t in short.tasks:
        os.unlink(store.task_path(t.hash))
    for name in os.listdir(tmp_path / "a" / "trajectories"):
        (tmp_path / "a" / "trajectories" / name).write_text("{not json")
    again = run_study(short, str(tmp_path / "a"), scheduler="sync", **quiet)
    assert (again["cut"], again["computed"]) == (0, 6)
    assert any(n.endswith(".json") for n in os.listdir(tmp_path / "a" / "corrupt"))
    _same(_values(tmp_path / "a" / "short.nc"), _values(tmp_path / "b" / "short.nc"))  # all computed now
    # an index naming task files deleted since: nothing to cut from, everything computed.
    # (Loading the long study indexes its tasks again, as for a store older than the index.)
    assert run_study(long, str(tmp_path / "a"), scheduler="sync", **quiet)["computed"] == 0
    assert sum(len(store.runs_of(k)) for k in (n[:-5] for n in os.listdir(tmp_path / "a" / "trajectories"))) == 10
    for t in short.tasks + long.tasks:
        os.unlink(store.task_path(t.hash))
    stale = run_study(short, str(tmp_path / "a"), scheduler="sync", **quiet)
    assert (stale["cut"], stale["computed"]) == (0, 6)


def test_a_run_of_the_same_length_that_observes_less_is_cut_from_the_stored_one(tmp_path):
    """A stored run as long as the task's, of the same trajectory but observing more (another
    task), is a source too: the task is cut from it, bit for bit, not computed."""
    quiet = {"quiet": True, "plot": False, "log": lambda *a: None}
    same = LONG.replace('name = "long"', 'name = "same"').replace("chain_com = { every = 0.1 }\n", "")
    run_study(load_study(write_study(tmp_path, LONG, "long")), str(tmp_path / "a"), scheduler="sync", **quiet)
    summary = run_study(load_study(write_study(tmp_path, same, "same")), str(tmp_path / "a"), scheduler="sync", **quiet)
    assert (summary["cut"], summary["computed"]) == (4, 0)
    alone = run_study(load_study(write_study(tmp_path, same, "same")), str(tmp_path / "b"), scheduler="sync", **quiet)
    a, b = _values(tmp_path / "a" / "same.nc"), _values(tmp_path / "b" / "same.nc")
    a.pop("cut_from_task"), b.pop("cut_from_task")
    _same(a, b)


def test_nothing_is_cut_across_a_change_of_the_preparation(tmp_path, monkeypatch):
    """The trajectory key names the packing: after a new preparation algorithm
    (engine.packing.PREPARATION, the kind's preparation version in its identity) the shorter runs get new packings,
    so they must be computed, not cut from the longer runs stored on the old packings.  With the
    old preparation the same store cuts them (the control)."""
    import dataclasses

    from chainshear.engine import kinds

    quiet = {"quiet": True, "plot": False, "log": lambda *a: None}
    run_study(load_study(write_study(tmp_path, LONG, "long")), str(tmp_path / "a"), scheduler="sync", **quiet)
    control = run_study(load_study(write_study(tmp_path, SHORT, "short")), str(tmp_path / "c"),
                        scheduler="sync", **quiet)
    assert control["cut"] == 0  # another store: nothing to cut from
    kind = kinds.get("sheared_packing")  # the kind names its preparation's version
    monkeypatch.setitem(kinds.KINDS, kind.name, dataclasses.replace(kind, preparation=kind.preparation + 1))
    short = load_study(write_study(tmp_path, SHORT, "short"))
    summary = run_study(short, str(tmp_path / "a"), scheduler="sync", **quiet)
    assert (summary["cut"], summary["computed"]) == (0, 6)
    monkeypatch.undo()
    same = run_study(load_study(write_study(tmp_path, SHORT, "short")), str(tmp_path / "a"), scheduler="sync", **quiet)
    assert (same["cut"], same["computed"]) == (4, 2)   # the old preparation's runs are still cut


STRAINS = """
name = "strains"
[scene]
n_particles = 128
[scene.protocol]
rate = 0.1
[scene.observables]
sigma_xy = { every = 0.05 }
f_perp = { every = 0.05 }
[sweep]
final_strain = [0.2, 0.5, 0.3]
chain_length = [0, 10]
"""


@pytest.mark.parametrize("scheduler", ["sync", "threads"])
def test_a_sweep_over_the_final_strain_computes_only_the_longest_runs(tmp_path, scheduler):
    """Within one study the shorter runs wait for the longest of their trajectory and are cut
    from it; each equals the same task computed alone, in every variable."""
    study = load_study(write_study(tmp_path, STRAINS, "strains"))
    quiet = {"quiet": True, "plot": False, "log": lambda *a: None}
    summary = run_study(study, str(tmp_path / "a"), scheduler=scheduler, workers=2, **quiet)
    assert (summary["computed"], summary["cut"]) == (2, 4)
    a = _values(tmp_path / "a" / "strains.nc")
    assert (a.pop("cut_from_task") != "").sum() == 4
    with xr.open_dataset(tmp_path / "a" / "strains.nc") as ds:
        cut_ds = ds.load()
    for g in (0.2, 0.3):  # each shorter strain alone, computed from scratch in its own store
        one = load_study(write_study(tmp_path, STRAINS.replace("[0.2, 0.5, 0.3]", f"[{g}]").replace(
            'name = "strains"', 'name = "one"'), "one"))
        alone = run_study(one, str(tmp_path / f"b{g}"), scheduler="sync", **quiet)
        assert (alone["computed"], alone["cut"]) == (2, 0)
        with xr.open_dataset(tmp_path / f"b{g}" / "one.nc") as ds:
            ref = ds.sel(final_strain=g).load()
        got = cut_ds.sel(final_strain=g)
        for name in ("sigma_xy", "f_perp", "time", "n_steps", "task_status", "task_hash"):
            want = ref[name]
            have = got[name].sel(strain=ref.strain) if "strain" in got[name].dims else got[name]
            assert np.array_equal(have.values, want.values) if want.dtype.kind not in "fc" else \
                np.array_equal(have.values, want.values, equal_nan=True), (g, name)
        beyond = got.sigma_xy.sel(strain=slice(g + 0.01, None))
        assert beyond.size and bool(np.isnan(beyond).all())  # the study's axis runs to 0.5: NaN after g
        assert (got.cut_from_task != "").all() and (ref.cut_from_task == "").all()


def test_the_share_of_the_cores_grows_as_tasks_finish():
    """pipeline/cores.py: one thread per task while the tasks outnumber the cores, then an equal
    share of them; a study of one task takes every core."""
    from chainshear.pipeline.cores import threads_per_task

    assert [threads_per_task(2, r) for r in (5, 2, 1, 0)] == [1, 1, 2, 2]
    assert [threads_per_task(16, r) for r in (40, 16, 5, 3, 1)] == [1, 1, 3, 5, 16]


def test_a_long_task_alone_runs_on_every_core_with_the_bits_of_one(tmp_path, monkeypatch):
    """A study whose one task is long enough to share (here: the threshold lowered) runs it on
    the local cluster's cores (its core time is about twice its wall time) and gives the bits
    of the same task on one thread (the sync scheduler with sharing off)."""
    from chainshear.pipeline import cores

    if cores.machine_cores() < 2:
        pytest.skip("one core")
    path = tmp_path / "one.toml"
    path.write_text('name = "one"\n[scene]\nn_particles = 4096\n[scene.protocol]\nrate = 0.05\nstrain = 0.6\n'
                    '[scene.observables]\nsigma_xy = {every = 0.05}\n[sweep]\nseed = [0]\n')
    st = load_study(str(path))
    monkeypatch.setattr(cores, "THREADED_AFTER", 0.0)
    run_study(st, str(tmp_path / "shared"), scheduler="local", workers=1, quiet=True)
    monkeypatch.setattr(cores, "THREADED_AFTER", float("inf"))
    run_study(st, str(tmp_path / "alone"), scheduler="sync", quiet=True)
    with xr.open_dataset(tmp_path / "shared" / "one.nc") as a, xr.open_dataset(tmp_path / "alone" / "one.nc") as b:
        assert a.sigma_xy.values.tobytes() == b.sigma_xy.values.tobytes()
        assert float(a.core_time.sum()) > 1.6 * float(a.wall_time.sum()), "the task did not run on two threads"
        assert float(b.core_time.sum()) == pytest.approx(float(b.wall_time.sum()), rel=0.05)


def test_two_final_strains_of_one_trajectory_compute_one_run_and_say_how_long_it_took(tmp_path):
    """The smallest group of runs of one trajectory (two final strains) computes the longer and
    cuts the shorter; the dataset's run_elapsed_s is this invocation's wall time."""
    import time

    study = load_study(write_study(tmp_path, STRAINS.replace("[0.2, 0.5, 0.3]", "[0.2, 0.5]"), "strains"))
    t0 = time.perf_counter()
    summary = run_study(study, str(tmp_path / "a"), scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    wall = time.perf_counter() - t0
    assert (summary["computed"], summary["cut"]) == (2, 2)
    with xr.open_dataset(tmp_path / "a" / "strains.nc") as ds:
        assert 0.0 < float(ds.attrs["run_elapsed_s"]) <= wall


def test_a_cluster_started_early_is_the_one_the_run_gets():
    """``Cluster.start_early`` brings the client up in a thread; ``client()`` waits for it and
    returns it (and raises, in the caller's thread, what starting raised)."""
    from chainshear.pipeline import runner

    with runner.Cluster("threads", workers=1) as cluster:
        cluster.start_early()
        first = cluster.client()
        assert first is cluster.client() and len(first.nthreads()) == 1

    class Boom(Exception):
        pass

    def fail(*a):
        raise Boom("no cluster")

    cluster = runner.Cluster("local")
    real, runner.make_client = runner.make_client, fail
    try:
        cluster.start_early()
        with pytest.raises(Boom):
            cluster.client()
    finally:
        runner.make_client = real


def test_a_plotted_study_whose_every_task_failed_draws_nothing_and_keeps_its_record(tmp_path):
    """Nothing done, so no figure is drawn (a figure of no data would fail): the run ends with its
    failures recorded, no figure and no figure error."""
    path = write_study(tmp_path, """
        name = "none"
        [scene]
        n_particles = 128
        [scene.protocol]
        strain = 0.3
        [scene.numerics]
        allow_unstable_dt = true
        dt = 0.3
        [[plot]]
        y = "sigma_xy"
        """, "none")
    summary = run_study(load_study(path), str(tmp_path / "s"), scheduler="sync", quiet=True, log=lambda *a: None)
    assert len(summary["failed"]) == 1 and summary["computed"] == 0
    assert "figures" not in summary and "figure_error" not in summary  # not even tried
    assert not os.path.exists(tmp_path / "s" / "figures" / "none-lines0.png")


def test_a_preparation_that_fails_on_a_cluster_fails_its_tasks_not_the_run(tmp_path):
    """FIRE given one iteration cannot converge: on a dask cluster the preparation's future ends
    in error; its tasks are recorded as failed and the run finishes (nothing saved as a packing)."""
    path = write_study(tmp_path, """
        name = "unprepared"
        [scene]
        n_particles = 128
        [scene.protocol]
        strain = 0.1
        [scene.relax]
        max_steps = 1
        [sweep]
        rate = [0.1, 0.2]
        """, "unprepared")
    st = load_study(path)
    summary = run_study(st, str(tmp_path / "s"), scheduler="threads", workers=2, quiet=True, plot=False,
                        log=lambda *a: None)
    assert len(summary["failed"]) == 2 and summary["computed"] == 0
    assert Store(str(tmp_path / "s")).load_packing(st.tasks[0].packing_hash) is None


def test_the_progress_keeps_the_running_count_it_is_given():
    from chainshear.pipeline.runner import _Progress

    p = _Progress(4, quiet=True, desc="d")
    p.update(done=1, running=3)
    p.update(done=1, failed=1)
    assert (p.running, p.failed) == (3, 1)


ACC = ACCURACY_STUDY.format(strain=0.5, lo=2, hi=4, rel=0.001)


def test_several_studies_run_as_one_queue_with_the_bits_of_each_alone(tmp_path):
    """runner.look_ahead: with several studies, every study's first runs are submitted before
    the first study is collected (a run two studies share, once), each study then takes its
    own from the pool, and every dataset has the bits of its study run alone (sync); an
    accuracy study's later rounds are submitted by its own rounds."""
    from chainshear.pipeline import runner

    other = SMALL.replace('name = "small"', 'name = "other"').replace("rate = [0.1, 0.2]", "rate = [0.2, 0.3]")
    studies = [load_study(write_study(tmp_path, text, name))
               for text, name in ((SMALL, "small"), (ACC, "acc"), (other, "other"))]
    small, acc, oth = studies
    shared = {t.hash for t in small.tasks} & {t.hash for t in oth.tasks}
    assert len(shared) == 2  # rate 0.2 at both chain lengths
    quiet = {"quiet": True, "plot": False, "log": lambda *a: None}
    with runner.Cluster("local", workers=2) as cluster:
        n = runner.look_ahead(studies, str(tmp_path / "q"), cluster, quiet=True)
        first_round = 2 * 2  # min_seeds at both stiffnesses
        assert n == len(small.tasks) + first_round + len(oth.tasks) - len(shared) == len(cluster.ahead)
        assert cluster.band("small") > cluster.band("acc") > cluster.band("other")
        summaries = [run_study(st, str(tmp_path / "q"), cluster=cluster, **quiet) for st in studies]
        assert not cluster.ahead  # every run submitted ahead was taken by its study
    assert [s["computed"] for s in summaries] == [4, len(summaries[1]["accuracy"]) and summaries[1]["computed"], 2]
    assert summaries[1]["computed"] > first_round  # the target (0.1 %) asked for further rounds
    for st in studies:
        run_study(st, str(tmp_path / st.name), scheduler="sync", **quiet)
        _same(_values(tmp_path / "q" / f"{st.name}.nc"), _values(tmp_path / st.name / f"{st.name}.nc"))


def test_looking_ahead_leaves_stored_failed_and_cuttable_runs_to_their_studies(tmp_path):
    """Nothing stored, nothing that failed before, and no run that its study may cut from a
    longer one (in the store or in the invocation) is submitted ahead; the sync scheduler and a
    single study submit nothing ahead."""
    from chainshear.pipeline import runner

    small = load_study(write_study(tmp_path, SMALL, "small"))
    strains = load_study(write_study(tmp_path, STRAINS, "strains"))
    store = Store(str(tmp_path / "q"))
    run_study(small, store.root, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    os.remove(store.task_path(small.tasks[1].hash))
    store.record_failure(small.tasks[1].hash, "boom", small.tasks[1].coords)
    os.remove(store.task_path(small.tasks[2].hash))
    with runner.Cluster("threads", workers=2) as cluster:
        runner.look_ahead([small, strains], store.root, cluster, quiet=True)
        # of the strains study only the longest chain run: the chain-free runs observe sigma_xy
        # alone (no f_perp without a chain), so they are cut from small's stored runs at rate 0.1,
        # and its shorter chain runs from its longest; small's missing run is the first part of
        # that longest run, but small runs first and computes it, as it would alone
        longest = {t.hash for t in strains.tasks if t.coords["final_strain"] == 0.5 and t.coords["chain_length"]}
        assert set(cluster.ahead) == {small.tasks[2].hash} | longest
        got = [run_study(st, store.root, cluster=cluster, quiet=True, plot=False, log=lambda *a: None)
               for st in (small, strains)]
        assert not cluster.ahead
    assert [(s["computed"], s["cut"], len(s["failed"])) for s in got] == [(1, 0, 1), (1, 5, 0)]
    assert runner.look_ahead([small], store.root, runner.Cluster("threads"), quiet=True) == 0
    assert runner.look_ahead([small, strains], store.root, runner.Cluster("sync"), quiet=True) == 0


def test_git_commit_names_an_edited_tree_dirty_and_ignores_untracked_files(tmp_path):
    """A dataset's ``git_commit``: HEAD's hash, with ``+dirty`` when tracked code differs from it."""
    from chainshear.pipeline.runner import _git_commit

    repo = str(tmp_path)
    git = ["git", "-C", repo, "-c", "user.name=t", "-c", "user.email=t@t", "-c", "commit.gpgsign=false"]
    if subprocess.run(["git", "--version"], capture_output=True).returncode != 0:
        pytest.skip("git is not installed")
    subprocess.run(git + ["init", "-q"], check=True)
    (tmp_path / "code.py").write_text("x = 1\n")
    subprocess.run(git + ["add", "code.py"], check=True)
    subprocess.run(git + ["commit", "-qm", "first"], check=True)
    head = subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    assert _git_commit(repo) == head
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "demo.nc").write_text("untracked")
    assert _git_commit(repo) == head  # an untracked store or venv is not an edit
    (tmp_path / "code.py").write_text("x = 2\n")
    assert _git_commit(repo) == head + "+dirty"
    (tmp_path / "code.py").write_text("x = 1\n")
    assert _git_commit(repo) == head  # the same bits again: clean, even though the file was touched
    assert _git_commit(str(tmp_path / "results")) == head  # from a directory inside the tree
    outside = tmp_path.parent / (tmp_path.name + "-outside")
    outside.mkdir()
    if subprocess.run(["git", "-C", str(outside), "rev-parse", "HEAD"], capture_output=True).returncode != 0:
        assert _git_commit(str(outside)) == "unknown"  # (unless the temporary directory is in a checkout)


def test_a_dataset_and_a_saved_bench_carry_one_stamp(small_study, monkeypatch):
    """``stamp``: the code and machine a file names, one set of fields for a study's dataset
    (``provenance``) and a saved bench; a commit taken earlier (a bench's, at its start) is kept,
    else the tree's now."""
    from chainshear.pipeline import runner

    monkeypatch.setattr(runner, "_git_commit", lambda where=None: "b" * 40)
    now = runner.stamp()
    assert set(now) == {"chainshear_version", "git_commit", "created", "python", "host"}
    assert now["git_commit"] == "b" * 40 and runner.stamp("a" * 40)["git_commit"] == "a" * 40
    prov = runner.provenance(load_study(small_study), "sync")
    assert {k: prov[k] for k in now if k != "created"} == {k: v for k, v in now.items() if k != "created"}
    assert prov["study_name"] and prov["scheduler"] == "sync" and prov["references"]
