"""LAMMPS as the reference (runs whenever the lammps extra is installed; the test extra installs
it, so CI runs these): forces and sigma_xy of the same packing at Lees-Edwards offsets over the
whole period agree to round-off; sheared from rest, the two engines' sigma(gamma) agree over the
deterministic window and their difference shrinks with dt."""

import dataclasses

import numpy as np
import pytest

from chainshear.engine import (Chains, Numerics, Observables, Protocol, Scene, ShearedPacking, StressSampling,
                               prepare, run, terms)
from tests import references

lammps = references.lammps()  # CI fails without it; a local run without the extra skips this module

FRACTIONS = [0.0, 1e-6, 0.25, 0.5 - 1e-3, 0.5, 0.5 + 1e-3, 0.75, 1.0 - 1e-3]
SCENES = {
    "no_chain": Scene(n_particles=256, seed=1),
    "one_chain": Scene(n_particles=256, chains=Chains(count=1, length=12), seed=2),
    "two_chains": Scene(n_particles=400, chains=Chains(count=2, length=10, stiffness=5.0), seed=3),
    "bonded_contacts": Scene(n_particles=256, chains=Chains(count=1, length=12, bonded_contacts=True), seed=4),
    "bending": Scene(n_particles=256, chains=Chains(count=1, length=12, bending=0.3), seed=5),
}


@pytest.fixture(scope="module")
def packings():
    out = {}
    for name, scene in SCENES.items():
        pk = prepare(scene)
        if name == "bending":
            # kink every angle by ~0.1 rad: LAMMPS' angle_style harmonic clamps sin(theta) at
            # 0.001, which is not round-off for a nearly straight chain
            pos = pk.pos.copy()
            pos[:12, 0] += 0.1 * (-1.0) ** np.arange(12)
            pk = dataclasses.replace(pk, pos=pos % pk.box[0])
        out[name] = pk
    return out


def _sheared(pk, offset):
    """The packing sheared affinely to the strain whose offset is ``offset``: x -> x + gamma y,
    folded back into the box.  Every bond then stays short, also the ones across the sliding
    plane (imposing a large offset on the packing as it rests would stretch those to ~offset,
    where a bond's image is ambiguous: LAMMPS then takes another image than the nearest)."""
    Lx, Ly = pk.box
    pos = pk.pos.copy()
    pos[:, 0] = (pos[:, 0] + offset / Ly * pos[:, 1]) % Lx
    return dataclasses.replace(pk, pos=pos)


def _chainshear(scene, pk, offset):
    m = ShearedPacking(scene, pk)
    m.nl.invalidate()
    m.nl.refresh(m.pos, m.rad, m.Lx, m.Ly, offset, offset / m.Ly, 2)
    fr = terms.Frame(m.pos, m.rad, m.Lx, m.Ly, offset, m.nl.pi, m.nl.pj, m.nl.pc, m.nl.npairs)
    f = np.zeros_like(m.pos)
    terms.compute_forces(m.params_without_alarms(), fr, f)
    w = terms.virial(m.params, fr)
    area = m.Lx * m.Ly
    return f, -w[2] / area, (w[0] + w[1]) / (2 * area)


@pytest.mark.parametrize("frac", FRACTIONS)
@pytest.mark.parametrize("name", list(SCENES))
def test_forces_and_stress_agree_with_lammps_to_round_off(packings, name, frac):
    scene = SCENES[name]
    offset = frac * packings[name].box[0]
    pk = _sheared(packings[name], offset)
    f, sxy, p = _chainshear(scene, pk, offset)
    with lammps.LammpsRun(scene, pk, offset=offset) as lr:
        assert -0.5 * pk.box[0] <= lr.offset < 0.5 * pk.box[0]  # written as the flipped box past Lx/2
        fl, sl, pl = lr.forces(), lr.sigma_xy(), lr.pressure()
    # forces are sums of contact forces of order k_g x overlap that nearly cancel at rest, so
    # round-off is measured on the scale of one contact force, k_g x (a small-disk radius)
    scale = scene.contact_stiffness
    assert np.abs(f - fl).max() < 1e-10 * scale
    # not a comparison of zeros: at rest (offset 0) the net forces are FIRE's residuals, below
    # relax.ftol = 1e-3 (measured 1e-4 ... 5e-4), still a thousand times the tolerance above
    assert np.abs(f).max() > 1e3 * 1e-10 * scale
    assert sxy == pytest.approx(sl, rel=1e-10, abs=1e-10 * abs(p))
    assert p == pytest.approx(pl, rel=1e-10)


def test_the_writer_always_writes_lammps_canonical_tilt():
    for off, tilt in [(0.0, 0.0), (10.0, 10.0), (15.9, 15.9), (16.1, -15.9), (31.9, -0.1), (32.0, 0.0)]:
        assert lammps.canonical_tilt(off, 32.0) == pytest.approx(tilt)


@pytest.fixture(scope="module")
def dynamics():
    base = Scene(n_particles=256, chains=Chains(count=1, length=16), protocol=Protocol(rate=0.05, strain=0.1),
                 observables=Observables(sigma_xy=StressSampling(every=0.005)), seed=7)
    pk = prepare(base)
    out = {}
    for dt in (0.005, 0.0025):
        s = base.replace(numerics=Numerics(dt=dt))
        ours = run(s, packing=pk)
        with lammps.LammpsRun(s, pk) as lr:
            strain, theirs = lr.shear(every=0.005)
        assert np.allclose(strain, ours.strain)
        out[dt] = (ours.strain, ours.sigma_xy, theirs)
    return out


def test_sheared_from_rest_the_stress_curves_agree_in_the_deterministic_window(dynamics):
    for dt, (g, ours, theirs) in dynamics.items():
        window = g <= 0.05
        scale = np.abs(theirs[window]).max()
        assert scale > 1.0
        assert np.abs(ours - theirs)[window].max() < 0.02 * scale, dt


def test_the_difference_shrinks_with_dt(dynamics):
    """The integrators differ at O(dt) (leap-frog from v(-dt/2) = 0 with mid-step damping
    against velocity Verlet with fix viscous): halving dt halves the difference.  Measured over
    gamma <= 0.02, where it halves exactly (ratio 0.49-0.50 for seeds 1, 2, 3, 7, also from 0.0025
    to 0.00125); by gamma = 0.05 some packings' trajectories have begun to diverge chaotically,
    which no dt removes (ratio 0.5-0.82 over gamma <= 0.05 for the same seeds)."""
    d = {}
    for dt, (g, ours, theirs) in dynamics.items():
        d[dt] = np.abs(ours - theirs)[g <= 0.02].max()
    assert d[0.0025] < 0.6 * d[0.005]


@pytest.mark.parametrize("field, scene", [
    ("drive", Scene(n_particles=256, drive="affine")),
    ("protocol.kind", Scene(n_particles=256, protocol=Protocol(kind="cyclic"))),
    ("protocol.ramp", Scene(n_particles=256, protocol=Protocol(rate=0.05, strain=1.0, ramp=0.05))),
    ("chains.break_strain", Scene(n_particles=256, chains=Chains(count=1, length=12, break_strain=0.2))),
])
def test_options_lammps_cannot_express_are_refused(field, scene):
    with pytest.raises(lammps.NotExpressible) as err:
        lammps.check_expressible(scene)
    assert err.value.field == field and "Fix:" in str(err.value)


def test_the_pulled_chain_is_refused():
    from chainshear.engine import PulledChainScene

    with pytest.raises(lammps.NotExpressible):
        lammps.check_expressible(PulledChainScene())


def test_a_force_term_without_a_lammps_form_is_refused_by_its_name():
    """A term registered from outside engine/terms/ (the attractive "sticky" term of
    tests/engine/sticky.py) that says nothing of LAMMPS is refused, by name, before LAMMPS would
    run a model without it; the built-in terms each write their own styles."""
    from chainshear.engine import terms as T
    from tests.engine import sticky

    with sticky.registered():
        scene = Scene(n_particles=256, chains=Chains(count=1, length=16, stickiness=0.05))
        with pytest.raises(lammps.NotExpressible) as err:
            lammps.check_expressible(scene)
        assert "force term 'sticky'" in str(err.value) and "chains.stickiness" in str(err.value)
        assert "lammps()" in str(err.value)
        lammps.check_expressible(scene.replace(chains=Chains(count=1, length=16)))  # switched off: expressible
    assert set(T.REGISTRY) == {"contacts", "bonds", "bending", "bond_breaking"}
    with pytest.raises(lammps.NotExpressible, match="force term 'bond_breaking'"):
        lammps.check_expressible(Scene(n_particles=256, chains=Chains(count=1, length=16, break_strain=0.3)))
