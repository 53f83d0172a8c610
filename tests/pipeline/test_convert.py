"""From engine results to datasets (pipeline/convert.py): coordinates, what is left out, what a
cut refuses, and the counts an assembled dataset carries."""

import numpy as np
import tomllib

from chainshear import engine
from chainshear.engine import Observables, Protocol, Sampling, Scene, StressSampling
from chainshear.pipeline import parse_study
from chainshear.pipeline.convert import assemble, cut, result_to_dataset
from chainshear.pipeline.states import TaskState


def test_a_cyclic_run_carries_its_strain_beside_the_accumulated_strain_of_every_cadence():
    """Cyclic runs are sampled along the accumulated |strain| (strain_path); each sample
    dimension carries the signed strain too: ``strain`` on the main one, ``<dim>_strain`` on an
    observable's own cadence."""
    scene = Scene(n_particles=64, protocol=Protocol(kind="cyclic", rate=0.5, amplitude=0.1, cycles=1),
                  observables=Observables(sigma_xy=StressSampling(every=0.02), energy=Sampling(every=0.05)))
    ds, _ = result_to_dataset(engine.run(scene))

    def wave(path):  # 0 -> +A -> -A -> 0, A = 0.1
        return np.where(path < 0.1, path, np.where(path < 0.3, 0.2 - path, path - 0.4))

    assert ds.strain.dims == ("strain_path",)
    assert np.allclose(ds.strain.values, wave(ds.strain_path.values), atol=1e-9)
    assert ds.potential_energy.dims == ("energy_strain_path",)
    assert np.allclose(ds.energy_strain_path_strain.values, wave(ds.energy_strain_path.values), atol=1e-9)
    assert ds.strain.attrs["long_name"] == "shear strain"


def test_an_observable_that_records_nothing_does_not_stop_the_ones_after_it():
    """A chain-free scene records no f_perp (a chain observable); the snapshot, declared after
    it, still goes to the per-particle dataset."""
    scene = Scene(n_particles=64, protocol=Protocol(rate=0.5, strain=0.1),
                  observables=Observables(sigma_xy=StressSampling(every=0.05), f_perp=Sampling(every=0.05),
                                          snapshot=Sampling(at=(0.0, 0.1))))
    ds, pds = result_to_dataset(engine.run(scene))
    assert "f_perp" not in ds and "sigma_xy" in ds
    assert pds is not None and {"x", "y", "vx", "vy"} <= set(pds.data_vars)


def test_a_run_with_per_particle_data_is_not_cut_and_one_without_is():
    obs = dict(sigma_xy=StressSampling(every=0.05))
    long = Scene(n_particles=64, protocol=Protocol(rate=0.5, strain=0.2), observables=Observables(**obs))
    short = long.replace(protocol=Protocol(rate=0.5, strain=0.1))
    ds, _ = result_to_dataset(engine.run(long))
    got = cut(ds, short, engine.prefix_samples(short, long))
    direct, _ = result_to_dataset(engine.run(short))
    assert got is not None and np.array_equal(got.sigma_xy.values, direct.sigma_xy.values)
    snap = Sampling(at=(0.0,))
    long_p = long.replace(observables=Observables(snapshot=snap, **obs))
    short_p = short.replace(observables=Observables(snapshot=snap, **obs))
    ds_p, _ = result_to_dataset(engine.run(long_p))
    assert cut(ds_p, short_p, engine.prefix_samples(short_p, long_p)) is None  # its particles are in another file


def test_an_assembled_dataset_counts_its_done_and_failed_tasks():
    """Two done, one failed, two missing, one not needed: every count is of its own state (no
    two states give the same count, so a count of the wrong ones shows)."""
    text = ('[scene]\nn_particles = 64\n[scene.protocol]\nrate = 0.5\nstrain = 0.1\n'
            '[scene.observables]\nsigma_xy = { every = 0.05 }\n[sweep]\nseed = [0, 1, 2, 3, 4, 5]\n')
    st = parse_study(tomllib.loads(text), where="s.toml", text=text, default_name="s")
    t = st.tasks
    done = {x.hash: result_to_dataset(engine.run(x.build_scene()))[0] for x in t[:2]}
    states = [TaskState.DONE, TaskState.DONE, TaskState.FAILED, TaskState.MISSING, TaskState.MISSING,
              TaskState.NOT_NEEDED]
    ds = assemble(st, done, {x.hash: s for x, s in zip(t, states)}, {})
    assert (ds.attrs["n_tasks"], ds.attrs["n_done"], ds.attrs["n_failed"], ds.attrs["complete"]) == (6, 2, 1, 0)
    assert list(ds.task_status.values) == [1, 1, -1, 0, 0, 2]
    assert np.isnan(ds.sigma_xy.sel(seed=2).values).all() and np.isfinite(ds.sigma_xy.sel(seed=0).values).all()
    finished = assemble(st, done, {x.hash: s for x, s in zip(t, [1, 1, 2, 2, 2, 2])}, {})
    assert finished.attrs["complete"] == 1  # done or not needed: complete


def test_the_callers_attributes_reach_the_dataset_and_no_variables_attributes_do():
    """The task's dataset carries what the caller gives (the engine version) and the run's own
    attributes; a variable's units and long name stay on the variable (a loop variable once
    shadowed the caller's ``attrs``: the engine version was lost and the last variable's units
    became the dataset's)."""
    scene = Scene(n_particles=64, protocol=Protocol(rate=0.5, strain=0.1),
                  observables=Observables(sigma_xy=StressSampling(every=0.05), energy=Sampling(every=0.05)))
    ds, _ = result_to_dataset(engine.run(scene), attrs={"engine_version": "x.y"})
    assert ds.attrs["engine_version"] == "x.y" and "units" not in ds.attrs and "long_name" not in ds.attrs
    assert ds.kinetic_energy.attrs["units"] == "energy"


def test_no_cut_when_the_longer_run_laid_a_variable_on_another_sample_dimension():
    """The longer run recorded energy at its own cadence (beside a finer sigma_xy: dimension
    energy_strain); the shorter records energy alone (dimension strain). Their samples agree, but
    the layouts do not: no cut (the task is computed instead)."""
    long = Scene(n_particles=64, protocol=Protocol(rate=0.5, strain=0.2),
                 observables=Observables(sigma_xy=StressSampling(every=0.02), energy=Sampling(every=0.05)))
    short = long.replace(protocol=Protocol(rate=0.5, strain=0.1), observables=Observables(sigma_xy=None,
                                                                                          energy=Sampling(every=0.05)))
    plan = engine.prefix_samples(short, long)
    assert plan is not None  # the same samples ...
    ds, _ = result_to_dataset(engine.run(long))
    assert ds.potential_energy.dims == ("energy_strain",)
    assert cut(ds, short, plan) is None  # ... on another dimension
