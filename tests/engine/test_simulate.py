"""Determinism, continuation from checkpoints, skin independence, and 'only what is declared'."""

import numpy as np
import pytest

from chainshear.engine import (Numerics, Observables, ProfileSampling, Protocol, Sampling, Scene,
                               StressSampling, run)

ALL_OBS = Observables(sigma_xy=StressSampling(every=0.05), pressure=Sampling(every=0.05),
                      energy=Sampling(every=0.1), velocity_profile=ProfileSampling(every=0.1, bins=16),
                      f_perp=Sampling(every=0.05), chain_com=Sampling(every=0.05), snapshot=Sampling(at=(0.0, 0.2)))


def test_same_seed_is_bitwise_identical(chain_scene):
    a = run(chain_scene)
    b = run(chain_scene)
    for var in a.data:
        assert np.array_equal(a.data[var], b.data[var], equal_nan=True), var
    c = run(chain_scene.replace(seed=1))
    assert not np.array_equal(a.sigma_xy, c.sigma_xy)


def test_continued_run_equals_uninterrupted(chain_scene, chain_packing):
    scene = chain_scene.replace(observables=ALL_OBS)
    full = run(scene, packing=chain_packing)
    saved = []
    run(scene, packing=chain_packing, on_checkpoint=saved.append, checkpoint_every=0.13)
    assert len(saved) >= 3
    cont = run(scene, packing=chain_packing, checkpoint=saved[1])
    for var in full.data:
        assert np.array_equal(full.data[var], cont.data[var], equal_nan=True), var
    # checkpointing itself does not perturb the run
    with_ckpt = run(scene, packing=chain_packing, on_checkpoint=lambda s: None, checkpoint_every=0.07)
    assert np.array_equal(full.sigma_xy, with_ckpt.sigma_xy)


def test_a_run_resumed_from_any_checkpoint_rebuilds_its_list_at_the_same_steps(chain_scene, chain_packing):
    """Resumed from each of nine checkpoints of a run with many list rebuilds (a small skin), the
    run is the uninterrupted one bit for bit and rebuilds its neighbour list as often: the
    checkpoint carries what decides when the list is tested and rebuilt (its margins, its
    reference positions), not only the particles."""
    scene = chain_scene.replace(protocol=Protocol(rate=0.05, strain=1.0), numerics=Numerics(skin=0.4),
                                observables=Observables(sigma_xy=StressSampling(every=0.01)))
    full = run(scene, packing=chain_packing)
    saved = []
    run(scene, packing=chain_packing, on_checkpoint=saved.append, checkpoint_every=0.1)
    assert len(saved) == 9 and full.n_builds > 20
    for k, st in enumerate(saved):
        cont = run(scene, packing=chain_packing, checkpoint=st)
        assert cont.n_builds == full.n_builds, k
        assert np.array_equal(full.sigma_xy, cont.sigma_xy), k


def test_observing_does_not_perturb_the_trajectory(chain_scene, chain_packing):
    plain = run(chain_scene, packing=chain_packing)
    many = run(chain_scene.replace(observables=ALL_OBS), packing=chain_packing)
    common = np.isin(plain.samples["sigma_xy"]["step"], many.samples["sigma_xy"]["step"])
    sel = np.isin(many.samples["sigma_xy"]["step"], plain.samples["sigma_xy"]["step"])
    assert np.array_equal(plain.sigma_xy[common], many.sigma_xy[sel])


@pytest.mark.parametrize("skin", [0.4, 2.0])
def test_results_do_not_depend_on_skin(chain_scene, chain_packing, skin):
    """Only the summation order changes, so results agree to round-off over the early steps."""
    base = chain_scene.replace(protocol=Protocol(rate=0.05, strain=0.05),
                               observables=Observables(sigma_xy=StressSampling(every=0.005)))
    a = run(base, packing=chain_packing)
    b = run(base.replace(numerics=Numerics(skin=skin)), packing=chain_packing)
    assert np.allclose(a.sigma_xy, b.sigma_xy, rtol=1e-8, atol=1e-10)


def test_chain_free_scene_compiles_without_bond_code():
    """In a fresh interpreter, a chain-free run assembles only the contact term, and the bond
    kernels are never compiled (numba specialised ``integrate.time_loop`` on the tuple of declared terms)."""
    import subprocess
    import sys

    code = ("from chainshear.engine import Scene, Protocol, run, ShearedPacking, prepare\n"
            "from chainshear.engine.terms import bonds\n"
            "s = Scene(n_particles=64, protocol=Protocol(rate=0.5, strain=0.01))\n"
            "m = ShearedPacking(s)\n"
            "run(s)\n"
            "print([t.name for t in m.terms], len(bonds.forces.signatures), len(bonds.virial.signatures))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    names, nf, nv = out.stdout.strip().splitlines()[-1].split(" ")
    assert names == "['contacts']" and nf == "0" and nv == "0"


def test_only_declared_observables_are_recorded(small_scene):
    res = run(small_scene)
    assert set(res.samples) == {"sigma_xy"}
    assert "f_perp" not in res.samples  # no chain: chain observables are not even scheduled
    res2 = run(small_scene.replace(observables=Observables(sigma_xy=None, energy=Sampling(every=0.25))))
    assert set(res2.samples) == {"energy"}
    assert res2.kinetic_energy.shape == (3,)


def test_sample_grid_is_in_strain_units(chain_scene, chain_packing):
    res = run(chain_scene.replace(observables=Observables(sigma_xy=StressSampling(every=0.1),
                                                          snapshot=Sampling(at=(0.25,)))), packing=chain_packing)
    assert res.samples["sigma_xy"]["strain"] == pytest.approx([0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert res.samples["snapshot"]["strain"] == pytest.approx([0.25])
    assert res.x.shape == (1, 1024)


def test_a_ramped_run_samples_at_its_nominal_strains(small_scene):
    """With a ramp the strain is no longer rate x time, but samples are still taken at the step
    nearest each nominal strain (the datasets' grid stays the same as without a ramp), and the
    run ends when the final strain is reached: ramp / (rate dt) steps later."""
    from chainshear.engine import kinds

    obs = Observables(sigma_xy=StressSampling(every=0.05))
    plain = small_scene.replace(observables=obs)
    ramped = plain.replace(protocol=Protocol(rate=0.05, strain=0.5, ramp=0.1))
    a, b = run(plain), run(ramped)
    per_step = 0.05 * ramped.numerics.dt
    assert b.n_steps == a.n_steps + round(0.1 / per_step)
    assert np.array_equal(a.samples["sigma_xy"]["strain"], b.samples["sigma_xy"]["strain"])
    model = kinds.of(ramped).model(ramped, None)
    for step, nominal in zip(b.samples["sigma_xy"]["step"], b.samples["sigma_xy"]["strain"]):
        # the strain at the sample's step is within half a step's strain of the nominal one
        assert abs(model.strain_at(int(step)) - nominal) <= 0.5 * per_step + 1e-12
    assert b.samples["sigma_xy"]["step"][1] > a.samples["sigma_xy"]["step"][1]  # strain 0.05 comes later
    assert np.isfinite(b.sigma_xy).all()


def test_a_ramp_starts_a_fast_boundary_that_from_rest_blows_up():
    """The hard case a ramp is for: a boundary that starts at rate x Ly = 64 length units per
    time (N = 1024 at rate 1) drives the sliding plane's images through the resting packing,
    and the overlap alarm stops the run (such a scene is refused unless
    ``numerics.max_start_stop`` is raised: tests/engine/test_scene.py); the same scene with its
    rate ramped up over a strain of 0.2 runs, and its stress is finite throughout."""
    from chainshear.engine import InstabilityError

    scene = Scene(n_particles=1024, protocol=Protocol(rate=1.0, strain=0.6),
                  numerics=Numerics(dt=0.002, max_start_stop=3.0),  # past the refusal, to show why it is there
                  observables=Observables(sigma_xy=StressSampling(every=0.05)))
    with pytest.raises(InstabilityError):
        run(scene)
    res = run(scene.replace(protocol=Protocol(rate=1.0, strain=0.6, ramp=0.2)))
    assert np.isfinite(res.sigma_xy).all() and res.sigma_xy.size == 13


def test_cyclic_protocol_reverses_the_stress(small_scene):
    scene = small_scene.replace(protocol=Protocol(kind="cyclic", rate=0.1, amplitude=0.25, cycles=1),
                                observables=Observables(sigma_xy=StressSampling(every=0.05)))
    res = run(scene)
    g = res.samples["sigma_xy"]["strain"]
    assert g.max() == pytest.approx(0.25) and g.min() == pytest.approx(-0.25)
    s = res.sigma_xy
    assert s[np.argmax(g)] > 0 > s[np.argmin(g)]


def test_velocity_profile_shows_boundary_driven_shear():
    scene = Scene(n_particles=1024, protocol=Protocol(rate=0.05, strain=0.3),
                  observables=Observables(sigma_xy=None, velocity_profile=ProfileSampling(at=(0.3,), bins=16)))
    res = run(scene)
    v = res.v_x[0]
    Ly = res.box[1]
    # images above move at +rate*Ly: the top slab is dragged forward, the bottom one backward,
    # the centre of the box is nearly at rest (damping against the lab frame)
    assert v[-1] > 0.2 * 0.05 * Ly / 2 and v[0] < -0.2 * 0.05 * Ly / 2
    assert abs(v[7]) + abs(v[8]) < 0.5 * (v[-1] - v[0])


def _all_observables_scene(chain_scene, protocol):
    """The chain scene with every force term (bending, bond breaking) and every observable on.
    Bonds break at 2 % strain: the first breaks by strain path 0.04, 2-3 by the end of both
    protocols' longer runs (measured), so the runs compared below include breaks."""
    import dataclasses

    from chainshear.engine import Sampling

    chains = dataclasses.replace(chain_scene.chains, bending=0.05, break_strain=0.02)
    obs = dataclasses.replace(ALL_OBS, broken_bonds=Sampling(every=0.05))
    return chain_scene.replace(chains=chains, protocol=protocol, observables=obs)


@pytest.mark.parametrize("kind", ["steady", "cyclic", "ramped"])
def test_a_shorter_run_is_the_bitwise_first_part_of_a_longer_one(chain_scene, kind):
    """What lets the pipeline cut a task from a stored longer run of the same scene: every
    variable of every observable, and the sample grid, equal the longer run's first samples."""
    from chainshear.engine import prefix_samples, prepare

    if kind == "steady":
        long = _all_observables_scene(chain_scene, Protocol(rate=0.05, strain=0.5))
        short = long.replace(protocol=Protocol(rate=0.05, strain=0.23))
    elif kind == "ramped":
        long = _all_observables_scene(chain_scene, Protocol(rate=0.05, strain=0.5, ramp=0.1))
        short = long.replace(protocol=Protocol(rate=0.05, strain=0.23, ramp=0.1))
    else:
        long = _all_observables_scene(chain_scene, Protocol(kind="cyclic", rate=0.1, amplitude=0.05, cycles=3))
        short = long.replace(protocol=Protocol(kind="cyclic", rate=0.1, amplitude=0.05, cycles=1))
    pk = prepare(long)
    a, b = run(long, packing=pk), run(short, packing=pk)
    plan = prefix_samples(short, long)
    assert plan is not None
    samples, n_steps = plan
    assert n_steps == b.n_steps < a.n_steps
    assert set(samples) == set(b.samples) == set(a.samples)  # every observable is on
    for obs, steps in samples.items():
        assert np.array_equal(steps, b.samples[obs]["step"]), obs  # the plan is the run's
        n = steps.size
        assert 0 < n < a.samples[obs]["step"].size or obs == "snapshot", obs
        for key in ("step", "time", "strain", "strain_path"):
            assert np.array_equal(b.samples[obs][key], a.samples[obs][key][:n]), (obs, key)
    for var in b.data:
        n = samples[b.meta[var][0]].size
        assert b.data[var].shape[0] == n
        assert np.array_equal(b.data[var], a.data[var][:n], equal_nan=True), var
    assert np.isfinite(b.sigma_xy).all()
    # bonds broke inside the shorter run, and more or as many by the end of the longer one
    assert b.broken_bonds[-1].sum() >= 1 and a.broken_bonds[-1].sum() >= b.broken_bonds[-1].sum()


def test_prefix_samples_refuses_runs_that_are_not_the_first_part(chain_scene):
    """Another rate, seed, step or drive; an observable the longer run lacks or samples
    otherwise; a 'shorter' run that is longer; another kind of run."""
    from chainshear.engine import PulledChainScene, prefix_samples

    obs = Observables(sigma_xy=StressSampling(every=0.01), f_perp=Sampling(every=0.01))
    long = chain_scene.replace(protocol=Protocol(rate=0.05, strain=2.0), observables=obs)
    short = long.replace(protocol=Protocol(rate=0.05, strain=1.0))
    assert prefix_samples(short, long) is not None
    assert prefix_samples(long, short) is None
    assert prefix_samples(short.replace(protocol=Protocol(rate=0.01, strain=1.0)), long) is None
    assert prefix_samples(short.replace(seed=1), long) is None
    assert prefix_samples(short.replace(numerics=Numerics(dt=0.004)), long) is None
    assert prefix_samples(short.replace(drive="affine"), long) is None
    assert prefix_samples(short.replace(observables=Observables(sigma_xy=StressSampling(every=0.02))), long) is None
    assert prefix_samples(short.replace(observables=Observables(
        sigma_xy=StressSampling(every=0.01, kinetic=True))), long) is None
    assert prefix_samples(short.replace(observables=Observables(pressure=Sampling(every=0.01))), long) is None
    # an extra sample beyond the shorter run's end moves no sample of it: still a prefix
    extra = long.replace(observables=Observables(sigma_xy=StressSampling(every=0.01, at=(1.5,)), f_perp=Sampling(every=0.01)))
    assert prefix_samples(short, extra) is not None
    pulled = PulledChainScene()
    assert prefix_samples(pulled, pulled) is None  # the pulled chain declares no trajectory
    # with nothing observed, only the lengths tell them apart: the longer run is not a prefix
    blind = Observables(sigma_xy=None)
    assert prefix_samples(long.replace(observables=blind), short.replace(observables=blind)) is None
    assert prefix_samples(short.replace(observables=blind), long.replace(observables=blind)) is not None


def test_core_time_counts_the_time_spent_measuring(small_scene, monkeypatch):
    """A run's core time is its stretches' wall time x threads, each stretch with the samples
    measured at its end (the datasets' idle-core share divides by it): here each of the 11
    samples takes 50 ms more than usual, and all of it is in the core time of a one-thread run."""
    import dataclasses
    import time

    from chainshear.engine import kinds

    scene = small_scene.replace(protocol=Protocol(rate=0.05, strain=0.1),
                                observables=Observables(sigma_xy=StressSampling(every=0.01)))
    catalogue = kinds.of(scene).catalogue
    obs = catalogue["sigma_xy"]

    def slow(model, spec, shared):
        time.sleep(0.05)
        return obs.measure(model, spec, shared)

    from chainshear.engine import prepare

    packing = prepare(scene)
    usual = run(scene, packing=packing)
    monkeypatch.setitem(catalogue.items, "sigma_xy", dataclasses.replace(obs, measure=slow))
    res = run(scene, packing=packing)
    assert res.sigma_xy.size == 11 and np.array_equal(res.sigma_xy, usual.sigma_xy)
    assert res.core_time - usual.core_time >= 0.9 * 11 * 0.05
