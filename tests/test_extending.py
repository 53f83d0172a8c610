"""A force term of the user's own, end to end: the sticky term of ``tests/engine/sticky.py``
(docs/extending.md's worked example), registered by this test and by nothing in ``engine/`` or
``pipeline/``, is a study axis, a scene field with its checks, a dataset coordinate, a reach the
neighbour list follows, and a refusal of the LAMMPS cross-check by its name.  (The generic term
checks run over it in ``tests/engine/test_terms.py``.)"""

import numpy as np
import pytest
import xarray as xr

from chainshear.engine import Chains, Scene, SceneError, lammps, scene_from_dict, terms
from chainshear.engine.sheared import ShearedPacking
from chainshear.pipeline import load_study, run_study
from chainshear.pipeline.crosscheck import crosscheck
from chainshear.engine.partition import FULL
from tests import references
from tests.engine import sticky
from tests.engine.lists import brute_force_pairs
from tests.pipeline.conftest import write_study

STUDY = """
name = "sticky"
[scene]
n_particles = 256
[scene.chains]
length = 16
sticky_range = 0.25
[scene.protocol]
rate = 0.1
strain = 0.3
[scene.observables]
sigma_xy = { every = 0.05 }
[sweep]
stickiness = [0.0, 0.05]
"""


@pytest.fixture
def registered():
    with sticky.registered() as term:
        yield term


def test_the_term_owns_its_scene_fields(registered):
    ch = Chains(length=16, stickiness=0.05)
    assert ch.stickiness == 0.05 and ch.sticky_range == 0.2  # its own default
    assert "stickiness" in Chains.__doc__  # documented where the table is
    with pytest.raises(SceneError, match="chains.stickiness") as err:
        scene_from_dict({"chains": {"length": 16, "stickiness": -1.0}})
    assert "must be >= 0" in str(err.value)
    with pytest.raises(SceneError, match="did you mean 'stickiness'"):
        scene_from_dict({"chains": {"length": 16, "stickyness": 0.1}})
    with pytest.raises(SceneError, match="expected a number"):
        scene_from_dict({"chains": {"length": 16, "stickiness": "yes"}})
    # at its default the field is in no dict, so no stored hash changes when the term is registered
    plain = Scene(n_particles=256, chains=Chains(length=16))
    assert "stickiness" not in plain.to_dict()["chains"]
    on = Scene(n_particles=256, chains=ch)
    assert on.to_dict()["chains"]["stickiness"] == 0.05 and scene_from_dict(on.to_dict()) == on
    # FIRE includes the term, so its fields shape the packing
    assert on.packing_dict() != plain.packing_dict()
    assert on.replace(chains=Chains(length=16, stickiness=0.05, sticky_range=0.3)).packing_dict() != on.packing_dict()


def test_unregistered_the_field_is_unknown():
    with pytest.raises(SceneError, match="unknown key"):
        scene_from_dict({"chains": {"length": 16, "stickiness": 0.05}})
    assert "stickiness" not in (Chains.__doc__ or "")


def test_the_neighbour_list_follows_the_terms_reach(registered):
    scene = Scene(n_particles=256, chains=Chains(length=16, stickiness=0.05, sticky_range=0.25))
    assert terms.reach(scene) == pytest.approx(0.25 * 2 * 1.4)
    assert terms.reach(Scene(n_particles=256, chains=Chains(length=16))) == 0.0
    sim = ShearedPacking(scene)
    nl = sim.nl
    assert nl.reach == pytest.approx(terms.reach(scene))
    # every pair within reach of the term, (1 + w)(r_i + r_j) <= r_i + r_j + reach, is listed
    nl.refresh(sim.pos, sim.rad, sim.Lx, sim.Ly, 0.0, 0.0, FULL)
    listed = {tuple(sorted(p)) for p in zip(nl.pi[: nl.npairs].tolist(), nl.pj[: nl.npairs].tolist())}
    near = {tuple(sorted(p)) for p in brute_force_pairs(sim.pos, sim.rad, sim.Lx, sim.Ly, 0.0, terms.reach(scene),
                                                       nl.excl_prev, nl.excl_next)}
    beyond_contact = {(i, j) for i, j in near if np.hypot(*(sim.pos[i] - sim.pos[j])) > sim.rad[i] + sim.rad[j]}
    assert beyond_contact and not near - listed


def test_every_pair_within_reach_stays_listed_while_the_packing_shears(registered):
    """The staleness test keeps the reach's margin too: at every check of a sheared run (band
    moving, offset wrapping, the list rebuilt in parts) every pair closer than r_i + r_j +
    reach is in the list."""
    from chainshear.engine import Numerics, Protocol, prepare

    scene = Scene(n_particles=512, chains=Chains(count=1, length=22, stickiness=0.02, sticky_range=0.5),
                  protocol=Protocol(rate=0.2, strain=2.0), numerics=Numerics(skin=0.5))
    reach = terms.reach(scene)
    sim = ShearedPacking(scene, prepare(scene))
    sim.ready()
    for _ in range(25):
        sim.advance(97)
        nl = sim.nl
        listed = {tuple(sorted(p)) for p in zip(nl.pi[: nl.npairs].tolist(), nl.pj[: nl.npairs].tolist())}
        near = brute_force_pairs(sim.pos, sim.rad, sim.Lx, sim.Ly, sim.offset(), reach, nl.excl_prev, nl.excl_next)
        assert {tuple(sorted(p)) for p in near} <= listed
    assert sim.n_builds + sim.n_cross_builds > 2  # the list was rebuilt along the way


def test_a_study_sweeps_it_into_a_dataset(registered, tmp_path):
    st = load_study(write_study(tmp_path, STUDY, "sticky"))
    run_study(st, str(tmp_path / "store"), scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    with xr.open_dataset(tmp_path / "store" / "sticky.nc") as ds:
        assert list(ds.stickiness.values) == [0.0, 0.05]
        assert ds.stickiness.attrs["long_name"] == "bead-monomer attraction e / k_g"
        assert (ds.task_status == 1).all()
        s = ds.sigma_xy.values
        assert np.all(np.isfinite(s)) and not np.array_equal(s[0], s[1])  # the attraction changes the stress
    # the stickiness-0 task is the task of the scene without the term
    plain = [t for t in st.tasks if t.coords["stickiness"] == 0.0][0].build_scene()
    assert "stickiness" not in plain.to_dict()["chains"]


def test_the_lammps_cross_check_refuses_it_by_name(registered, tmp_path):
    scene = Scene(n_particles=256, chains=Chains(length=16, stickiness=0.05))
    with pytest.raises(lammps.NotExpressible, match="force term 'sticky'") as err:
        lammps.check_expressible(scene)
    assert "chains.stickiness" in str(err.value)
    references.lammps()  # the study-level refusal comes after crosscheck's check that LAMMPS runs
    st = load_study(write_study(tmp_path, STUDY, "sticky"))
    with pytest.raises(lammps.NotExpressible, match="force term 'sticky'"):
        crosscheck(st, {"stickiness": 0.05}, str(tmp_path), log=lambda *a: None)


def test_a_cache_naming_a_term_this_process_cannot_import_still_loads(tmp_path):
    """The sticky term's specialisations of the engine's cached kernels name its params class
    (tests.engine.sticky.StickyParams) in numba's cache index; a process that cannot import
    ``tests`` (another folder, the docs build) must still load and run the engine, with that
    index taken as empty (engine.compiled.tolerate_foreign_entries), not fail."""
    import os
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    body = ("import numpy as np\n"
            "from chainshear.engine import Chains, Scene, terms\n"
            "from chainshear.engine.topology import Topology\n"
            "{register}"
            "scene = Scene(n_particles=64, chains=Chains(length=4{extra}))\n"
            "pos = np.array([[0.0, 0.0], [1.9, 0.0], [4.0, 0.0], [6.0, 0.0], [1.9, 2.2]]); rad = np.ones(5)\n"
            "topo = Topology.build(rad, np.array([0]), np.array([4]))\n"
            "_, params = terms.assemble(scene, topo)\n"
            "fr = terms.pair_frame(pos, rad, 20.0, 20.0, 0.0, np.array([0, 1, 0]), np.array([4, 4, 1]))\n"
            "f = np.zeros_like(pos); terms.compute_forces(params, fr, f); print(sorted(scene.features()), f[4])\n")
    with_term = body.format(register="from tests.engine import sticky\nsticky.register(sticky.STICKY)\n",
                            extra=", stickiness=0.05")
    first = subprocess.run([sys.executable, "-c", with_term], cwd=root, env=env, capture_output=True, text=True,
                           timeout=300)
    assert first.returncode == 0 and "sticky" in first.stdout, first.stderr
    elsewhere = subprocess.run([sys.executable, "-c", body.format(register="", extra="")], cwd=tmp_path,
                               env={**env, "PYTHONPATH": ""}, capture_output=True, text=True, timeout=300)
    assert elsewhere.returncode == 0, elsewhere.stderr
    assert "sticky" not in elsewhere.stdout
