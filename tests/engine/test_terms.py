"""Every registered force term, checked the same way: forces against energy gradients, momentum
conservation, the virial against dE/dgamma -- across the sliding plane at offsets over the whole
period; its share of the stability bound against the integrator; and 'absent, never compiled'.

"Every registered term" includes one the engine does not ship: the sticky term of
``tests/engine/sticky.py`` (docs/extending.md's worked example), registered by this module's
fixture for the duration of its tests, and checked like the engine's own."""

import subprocess
import sys

import numpy as np
import pytest

from chainshear.engine import Chains, Numerics, Observables, Protocol, Sampling, Scene, StressSampling, dt_bound, run
from chainshear.engine import terms
from tests.engine.lists import brute_force_pairs
from chainshear.engine.space import displacement
from chainshear.engine.sheared import ShearedPacking
from chainshear.engine.terms import REGISTRY
from chainshear.engine.topology import Topology
from chainshear.engine import scene_from_dict
from tests.conftest import random_config
from tests.engine import sticky

L = 12.0


@pytest.fixture(scope="module", autouse=True)
def sticky_registered():
    """The registry, while this module's tests run: the engine's terms and the sticky one."""
    with sticky.registered():
        yield


#: the terms the generic checks below run over (the registry while the fixture holds)
TERMS = [*REGISTRY, sticky.STICKY.name]
FORCE_TERMS = [name for name, t in {**REGISTRY, sticky.STICKY.name: sticky.STICKY}.items() if t.forces is not None]


def every_term():
    """A small chain scene that declares every registered term: each term's ``example`` fields
    switch it on (and set its constants)."""
    d = {"kind": "sheared_packing", "n_particles": 256, "chains": {"count": 1, "length": 10}}
    for term in REGISTRY.values():
        for path, value in term.example.items():
            table, key = path.split(".")
            d.setdefault(table, {})[key] = value
    return scene_from_dict(d)


def test_the_scene_declares_every_registered_term():
    assert set(REGISTRY) == set(TERMS)
    assert every_term().features() == set(REGISTRY)


def _system(seed, offset):
    """40 random disks in an L x L box; particles 0..9 form a chain whose bonds are within 5 % of
    rest length and whose beads 4, 5 sit on either side of the sliding plane (so bonds and angles
    cross it at this offset)."""
    pos, rad = random_config(40, L, seed)
    rad[:10] = 1.0  # beads of the small radius: bond rest length 2
    rng = np.random.default_rng(seed + 100)

    def step():
        a = rng.uniform(-0.6, 0.6)
        return 2.0 * rng.uniform(0.95, 1.05) * np.array([np.sin(a), np.cos(a)])

    p = np.array([0.37 * L, 0.5])
    for k in range(5, 10):  # beads 5..9 upwards from just above the bottom
        pos[k] = p
        p = p + step()
    p = np.array([0.37 * L + offset, L - 1.4]) % [L, 2 * L]  # beads 4..0 downwards from the top
    for k in range(4, -1, -1):
        pos[k] = p
        p = p - step()
    pos[:, 0] %= L
    pos[:, 1] %= L
    topo = Topology.build(rad, np.array([0]), np.array([10]))
    skin = 0.5 + terms.reach(every_term())  # every pair within reach of a term, and some beyond
    pairs = np.array(brute_force_pairs(pos, rad, L, L, offset, skin, topo.excl_prev, topo.excl_next),
                     dtype=np.int32).reshape(-1, 2)
    return pos, rad, pairs, topo


def _frame(pos, rad, pairs, offset):
    return terms.pair_frame(pos, rad, L, L, offset, pairs[:, 0], pairs[:, 1])


def _params(name, topo):
    return (REGISTRY[name].params(every_term(), topo, alarms=False),)


OFFSETS = [0.0, 1e-3, L / 3, 0.5 * L - 1e-3, 0.5 * L, 0.5 * L + 1e-3, L - 1e-3]


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("name", FORCE_TERMS)
def test_forces_are_minus_the_energy_gradient(name, offset):
    pos, rad, pairs, topo = _system(3, offset)
    p = _params(name, topo)
    f = np.zeros_like(pos)
    terms.compute_forces(p, _frame(pos, rad, pairs, offset), f)
    h = 1e-6
    num = np.zeros_like(pos)
    for i in range(pos.shape[0]):
        for a in range(2):
            q = pos.copy()
            q[i, a] += h
            ep = terms.potential_energy(p, _frame(q, rad, pairs, offset))
            q[i, a] -= 2 * h
            em = terms.potential_energy(p, _frame(q, rad, pairs, offset))
            num[i, a] = -(ep - em) / (2 * h)
    assert np.abs(f).max() > 0, "the term exerts no force on this configuration: the check would be empty"
    assert np.abs(f - num).max() < 1e-5 * max(1.0, np.abs(f).max())
    assert np.abs(f.sum(axis=0)).max() < 1e-9 * np.abs(f).sum()  # momentum conservation


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("name", FORCE_TERMS)
def test_virial_is_the_energy_derivative_under_affine_shear(name, offset):
    pos, rad, pairs, topo = _system(5, offset)
    p = _params(name, topo)
    w = terms.virial(p, _frame(pos, rad, pairs, offset))
    assert w[2] == pytest.approx(w[3], rel=1e-10, abs=1e-9)  # symmetric: no net torque

    def energy_at(dg):
        q = pos.copy()
        q[:, 0] += dg * q[:, 1]  # x -> x + dgamma y, and the images slide by dgamma Ly
        return terms.potential_energy(p, _frame(q, rad, pairs, offset + dg * L))

    h = 1e-7
    dEdg = (energy_at(h) - energy_at(-h)) / (2 * h)
    assert abs(w[2]) > 1e-3
    assert -w[2] == pytest.approx(dEdg, rel=1e-5, abs=1e-8)  # sigma_xy A = -W_xy = dE/dgamma


def test_a_broken_bond_adds_nothing_and_frees_its_beads():
    pos, rad, pairs, topo = _system(3, 0.0)
    brk = REGISTRY["bond_breaking"].params(every_term(), topo)
    # bond lengths as laid are within 5 % of rest, except the one we stretch now
    pos[7:] += 0.3 * (pos[7] - pos[6])  # bond 6-7 stretched by 30 %, the rest of the chain moved along
    p = REGISTRY["bond_breaking"].params_class(brk.bi, brk.bj, brk.rest, 1.2, brk.alive, brk.excl_prev,
                                               brk.excl_next)
    pos %= L
    fr = _frame(pos, rad, pairs, 0.0)
    r = np.array([np.hypot(*displacement(*pos[i], *pos[j], L, L, 0.0)) for i, j in zip(topo.bi, topo.bj)])
    expect = r > 1.2 * topo.rest
    changes = terms.update_topology((p,), fr)
    assert changes == expect.sum() >= 1
    assert np.array_equal(topo.alive == 0, expect)
    assert terms.update_topology((p,), fr) == 0  # permanent: nothing breaks twice
    for b in np.flatnonzero(expect):
        i, j = topo.bi[b], topo.bj[b]
        assert topo.excl_next[i] == -1 and topo.excl_prev[j] == -1
    # the bond and the angles on a broken bond add no force, energy or virial: the broken chain
    # is exactly two chains, 0..6 and 7..9
    assert np.flatnonzero(expect).tolist() == [6]
    split = Topology.build(rad, np.array([0, 7]), np.array([7, 3]))
    out = []
    for t in (topo, split):
        both = (REGISTRY["bonds"].params(every_term(), t), REGISTRY["bending"].params(every_term(), t))
        f = np.zeros_like(pos)
        terms.compute_forces(both, fr, f)
        out.append((f, terms.potential_energy(both, fr), terms.virial(both, fr)))
    assert np.array_equal(out[0][0], out[1][0]) and out[0][1:] == out[1][1:]


def test_breaking_has_no_force_energy_or_virial_of_its_own():
    pos, rad, pairs, topo = _system(3, 0.0)
    p = _params("bond_breaking", topo)
    fr = _frame(pos, rad, pairs, 0.0)
    f = np.ones_like(pos)
    assert terms.compute_forces(p, fr, f) == 0 and np.all(f == 0)
    assert terms.potential_energy(p, fr) == 0.0 and terms.virial(p, fr) == (0.0, 0.0, 0.0, 0.0)
    assert REGISTRY["bond_breaking"].stiffness(every_term()) == {}


def test_bending_share_of_the_bound_is_the_zigzag_mode_of_a_long_chain():
    """Leap-frog on a straight 64-bead chain with bending alone: a small zigzag perturbation stays
    bounded at dt = 0.97 x 2/omega_bend and grows at 1.03 x, with omega_bend^2 = 2 x (the term's
    stiffness) / m = 16 kappa_b / (b^2 m)."""
    n = 64
    rad = np.ones(n)
    topo = Topology.build(rad, np.array([0]), np.array([n]))
    scene = Scene(n_particles=256, chains=Chains(count=1, length=16, bending=1.0))  # sets kappa_b only
    k = REGISTRY["bending"].stiffness(scene)["bead"]
    omega = np.sqrt(2.0 * k / scene.mass)
    p = (REGISTRY["bending"].params(scene, topo),)
    Lbox = 4.0 * n

    def growth(factor):
        dt = factor * 2.0 / omega
        pos = np.stack([10.0 + 2.0 * np.arange(n), np.full(n, 0.5 * Lbox)], axis=1)
        pos[:, 1] += 1e-7 * (-1.0) ** np.arange(n)
        vel = np.zeros_like(pos)
        f = np.zeros_like(pos)
        empty = np.zeros(0, dtype=np.int32)
        for _ in range(3000):
            terms.compute_forces(p, terms.pair_frame(pos, rad, Lbox, Lbox, 0.0, empty, empty), f)
            vel += dt * f / scene.mass
            pos += dt * vel
        return np.abs(pos[:, 1] - 0.5 * Lbox).max() / 1e-7

    assert growth(0.97) < 10
    assert growth(1.03) > 1e6


def test_bound_sums_every_declared_term():
    kg = 300.0
    base = Scene(n_particles=1024, chains=Chains(count=1, length=32, stiffness=10.0))
    bent = base.replace(chains=Chains(count=1, length=32, stiffness=10.0, bending=0.5))
    w2 = 2.0 * ((6 - 2) * kg + 2 * 10.0 * kg + 8 * 0.5 * kg)
    assert dt_bound(bent) == pytest.approx(2.0 / np.sqrt(w2), rel=1e-12)
    assert dt_bound(bent) < dt_bound(base)
    # breaking only removes stiffness
    assert dt_bound(base.replace(chains=Chains(count=1, length=32, break_strain=0.3))) == dt_bound(base)


def test_stiffest_bending_at_its_default_dt_limit_stays_stable():
    """bending = 10 (a bead 160x stiffer sideways than a contact) at 0.9 of the bound: the whole
    sheared run stays finite and the chain stays a chain."""
    ch = Chains(count=1, length=32, bending=10.0)
    probe = Scene(n_particles=1024, chains=ch)
    dt = 0.9 * dt_bound(probe)
    scene = probe.replace(numerics=Numerics(dt=dt), protocol=Protocol(rate=0.05, strain=1.0),
                          observables=Observables(sigma_xy=StressSampling(every=0.05), f_perp=Sampling(every=0.05)))
    res = run(scene)
    assert np.all(np.isfinite(res.sigma_xy)) and np.all((res.f_perp > 0) & (res.f_perp <= 1))


@pytest.mark.parametrize("absent", ["bending", "bond_breaking"])
def test_a_term_the_scene_does_not_declare_is_never_compiled(absent):
    others = {"bending": "break_strain=0.5", "bond_breaking": "bending=0.2"}[absent]
    module = {"bending": "bending", "bond_breaking": "breaking"}[absent]
    kernel = {"bending": "forces", "bond_breaking": "topology"}[absent]
    code = ("from chainshear.engine import Scene, Chains, Protocol, run\n"
            f"from chainshear.engine.terms import {module}\n"
            f"s = Scene(n_particles=64, chains=Chains(length=6, {others}), protocol=Protocol(rate=0.5, strain=0.02))\n"
            "run(s)\n"
            f"print(sorted(s.features()), len({module}.{kernel}.signatures))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    feats, n = out.stdout.strip().splitlines()[-1].rsplit(" ", 1)
    assert absent not in feats and n == "0"


# -- bond breaking in whole runs -------------------------------------------------------------------

BREAK_OBS = Observables(sigma_xy=StressSampling(every=0.01), broken_bonds=Sampling(every=0.01),
                        f_perp=Sampling(every=0.05))


def _max_bond_strain(sim):
    """The largest strain |r| / r0 - 1 of the intact bonds, from the positions (minimum image
    under the current Lees-Edwards offset)."""
    t, off = sim.topology, sim.offset()
    worst = -1.0
    for b in np.flatnonzero(t.alive):
        i, j = t.bi[b], t.bj[b]
        dx, dy = displacement(sim.pos[i, 0], sim.pos[i, 1], sim.pos[j, 0], sim.pos[j, 1], sim.Lx, sim.Ly, off)
        worst = max(worst, np.hypot(dx, dy) / t.rest[b] - 1.0)
    return worst


@pytest.mark.parametrize("break_strain", [0.02, 0.05])
def test_bonds_break_exactly_when_stretched_past_the_scene_threshold(break_strain):
    """The rule and the mapping from ``chains.break_strain`` to the threshold, in a whole run of
    the scene (no hand-built parameters): stepping one step at a time, a step breaks a bond if
    and only if, at its start, some intact bond was stretched beyond break_strain, and then the
    bonds it breaks are exactly those; a bond once broken stays broken."""
    scene = Scene(n_particles=1024, chains=Chains(count=1, length=32, break_strain=break_strain),
                  protocol=Protocol(rate=0.05, strain=1.0))
    sim = ShearedPacking(scene)
    assert REGISTRY["bond_breaking"].params(scene, sim.topology).limit == 1.0 + break_strain
    broke_at = []
    for step in range(2500):
        t = sim.topology
        off = sim.offset()
        over = set()
        for b in np.flatnonzero(t.alive):
            i, j = t.bi[b], t.bj[b]
            dx, dy = displacement(sim.pos[i, 0], sim.pos[i, 1], sim.pos[j, 0], sim.pos[j, 1], sim.Lx, sim.Ly, off)
            if np.hypot(dx, dy) > (1.0 + break_strain) * t.rest[b]:
                over.add(int(b))
        alive_before = t.alive.copy()
        sim.advance(1)
        newly = set(np.flatnonzero((alive_before == 1) & (t.alive == 0)).tolist())
        assert newly == over, (step, newly, over)
        assert np.all(t.alive <= alive_before)  # permanent
        if newly:
            broke_at.append(step)
    assert broke_at, "no bond broke: the threshold was never reached and the test says nothing"
    assert _max_bond_strain(sim) <= break_strain * 1.5  # what is left intact is not far past it


@pytest.fixture(scope="module")
def breaking_runs():
    base = Scene(n_particles=1024, chains=Chains(count=1, length=32), protocol=Protocol(rate=0.05, strain=1.0),
                 observables=BREAK_OBS)
    from chainshear.engine import prepare

    pk = prepare(base)
    intact = run(base, packing=pk)
    brk = base.replace(chains=Chains(count=1, length=32, break_strain=0.02))
    broken = run(brk, packing=pk)
    return base, brk, pk, intact, broken


def test_breaking_threshold_shares_the_packing_and_changes_nothing_until_a_bond_breaks(breaking_runs):
    base, brk, pk, intact, broken = breaking_runs
    assert brk.packing_dict() == base.packing_dict()
    n = broken.broken_bonds[:, 0]
    assert np.all(np.diff(n) >= 0) and n[-1] >= 1, "no bond broke: the test would be empty"
    first = int(np.argmax(n > 0))
    assert first > 0
    # bitwise equal up to the sample before the first break (the test itself adds no arithmetic)
    assert np.array_equal(intact.sigma_xy[:first], broken.sigma_xy[:first])
    assert not np.array_equal(intact.sigma_xy, broken.sigma_xy)
    assert "broken_bonds" not in intact.data or intact.broken_bonds.size == 0  # needs the term


def test_a_run_continued_across_breaks_is_bitwise_the_uninterrupted_one(breaking_runs):
    """The broken bonds travel with the checkpoint: continuing from one taken before the first
    break and from one taken after it both give the uninterrupted run bit for bit."""
    base, brk, pk, intact, broken = breaking_runs
    saved = []
    run(brk, packing=pk, on_checkpoint=saved.append, checkpoint_every=0.02)
    has_broken = [bool((st["term_bond_breaking_alive"] == 0).any()) for st in saved]
    assert any(has_broken) and not all(has_broken), "the checkpoints do not straddle a break"
    for k in (has_broken.index(True) - 1, has_broken.index(True)):
        cont = run(brk, packing=pk, checkpoint=saved[k])
        for var in broken.data:
            assert np.array_equal(broken.data[var], cont.data[var], equal_nan=True), (k, var)


def test_freed_beads_meet_as_disks_and_the_list_stays_complete():
    scene = Scene(n_particles=1024, chains=Chains(count=1, length=32, break_strain=0.02),
                  protocol=Protocol(rate=0.05, strain=1.0))
    sim = ShearedPacking(scene)
    sim.advance(4000)
    topo = sim.topology
    assert (topo.alive == 0).sum() >= 1
    broken = np.flatnonzero(topo.alive == 0)
    assert np.all(topo.excl_next[topo.bi[broken]] == -1) and np.all(topo.excl_prev[topo.bj[broken]] == -1)
    sim.ready()
    off = sim.offset()
    nl = sim.nl
    pi, pj, _ = nl.pairs()
    listed = {(min(a, b), max(a, b)) for a, b in zip(pi.tolist(), pj.tolist())}
    near = set(brute_force_pairs(sim.pos, sim.rad, sim.Lx, sim.Ly, off, 0.0, topo.excl_prev, topo.excl_next))
    assert near <= listed
    # the freed pairs are candidates of the list again (they are no longer excluded)
    freed = {(int(topo.bi[b]), int(topo.bj[b])) for b in broken}
    everything = set(brute_force_pairs(sim.pos, sim.rad, sim.Lx, sim.Ly, off, 1e6, topo.excl_prev, topo.excl_next))
    assert freed <= everything


def test_a_term_fire_leaves_out_cannot_declare_a_field_that_shapes_the_packing():
    """One fact, stated once: a term's fields shape the packing exactly when FIRE includes the
    term (``in_relax``); a term that FIRE leaves out and declares a packing field is refused."""
    from chainshear.engine.fields import Declared
    from chainshear.engine.terms.base import Term, register

    class Rule(Term):
        name = "rule_for_this_test"
        in_relax = False
        fields = {"chains": (Declared("rule_threshold", float, 0.0, "a test's field", packing=True),)}

    with pytest.raises(ValueError, match="shape the packing"):
        register(Rule())
    assert "rule_for_this_test" not in REGISTRY and "rule_threshold" not in Chains.declared
    assert Chains.declared["break_strain"].packing is False and Chains.declared["bending"].packing is True
