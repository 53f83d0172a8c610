"""Hard cases stay numerically stable and correct; bad numerics are refused before running."""

import numpy as np
import pytest

from chainshear.engine import (Chains, InstabilityError, Numerics, Observables, Packing, Protocol, Relax, Sampling, Scene,
                    SceneError, StressSampling, dt_bound, prepare, run)
from tests.engine.lists import brute_force_pairs
from chainshear.engine import ShearedPacking, terms


def test_bound_matches_lammps_measurements():
    """Field notes: LAMMPS is stable to ~0.045 (no chain), ~0.0175 (k_c=10), ~0.0125 (k_c=20)."""
    assert dt_bound(Scene()) < 0.045
    for kc, measured in [(10, 0.0175), (20, 0.0125)]:
        b = dt_bound(Scene(chains=Chains(count=1, length=16, stiffness=kc)))
        assert 0.9 * measured < b < 1.05 * measured


def test_dt_above_bound_is_refused_with_the_bound_in_the_message():
    ok = Scene(chains=Chains(count=1, length=16, stiffness=20))
    limit = 0.9 * dt_bound(ok)
    with pytest.raises(SceneError) as err:
        ok.replace(numerics=Numerics(dt=0.02))
    assert "numerics.dt" in str(err.value) and f"{limit:.4g}" in str(err.value)


def test_override_runs_and_blow_up_is_detected_never_returned():
    scene = Scene(n_particles=256, numerics=Numerics(dt=0.2, allow_unstable_dt=True),
                  protocol=Protocol(rate=0.05, strain=1.0))
    with pytest.raises(InstabilityError) as err:
        run(scene)
    e = err.value
    assert e.step >= 0 and e.suggested_dt < 0.2 and "numerics.dt" in str(e)


@pytest.mark.parametrize("kc", [20.0, 100.0])
def test_stiffest_chains_at_default_dt(kc):
    """k_c = 20 and 100 at the default dt (0.9 of the bound at k_c = 100): finite, the chain stays
    a chain (every bond's strain below 1.5 / k_c at strain 0.75: the band's tension, ~600 force
    units here, stretches a bond by T / (k_c k_g r0), measured 5.1% at k_c = 20), f_perp a proper
    fraction and the stress bounded."""
    scene = Scene(n_particles=1024, chains=Chains(count=1, length=32, stiffness=kc),
                  protocol=Protocol(rate=0.05, strain=1.0),
                  observables=Observables(sigma_xy=StressSampling(every=0.05), f_perp=Sampling(every=0.05),
                                          snapshot=Sampling(at=(0.75,))))
    res = run(scene)
    assert np.all(np.isfinite(res.sigma_xy)) and np.all((res.f_perp >= 0) & (res.f_perp <= 1))
    assert np.abs(res.sigma_xy).max() < 50
    from chainshear.engine.space import displacement, wrapped_offset

    Lx, Ly = res.box
    off = wrapped_offset(0.75, Lx, Ly)
    x, y = res.x[0], res.y[0]
    r = np.array([np.hypot(*displacement(x[i], y[i], x[i + 1], y[i + 1], Lx, Ly, off)) for i in range(31)])
    assert np.abs(r / 2.0 - 1.0).max() < 1.5 / kc


def test_highest_rate_is_stable():
    res = run(Scene(n_particles=512, protocol=Protocol(rate=0.5, strain=2.0)))
    assert np.all(np.isfinite(res.sigma_xy)) and res.sigma_xy[-20:].mean() > 0


def test_very_large_strain_statistics_are_stationary():
    """gamma = 50: the offset wraps 50 times and nothing drifts.

    The second strain unit is not a steady-state reference in this model: the stress keeps
    rising for ~5-10 strain units while the band broadens (measured: unit means 1.9, 2.8, 3.2
    ... 3.9 at gamma = 5).  So the last strain unit is compared with the steady state after
    gamma = 10, and the pressure, which is stationary from the start, with the second unit."""
    scene = Scene(n_particles=512, protocol=Protocol(rate=0.2, strain=50.0),
                  observables=Observables(sigma_xy=StressSampling(every=0.02), pressure=Sampling(every=0.02)))
    res = run(scene)
    g, s, p = res.strain, res.sigma_xy, res.pressure
    assert np.all(np.isfinite(s)) and g[-1] == pytest.approx(50.0)
    units = np.array([s[(g >= a) & (g < a + 1)].mean() for a in range(10, 49)])
    last = s[g >= 49]
    assert abs(last.mean() - units.mean()) < 3 * units.std() + 0.1
    ref = s[(g >= 25) & (g < 26)]
    assert 0.4 < last.std() / ref.std() < 2.5
    p2, p50 = p[(g >= 1) & (g < 2)].mean(), p[g >= 49].mean()
    assert abs(p50 - p2) < 0.01 * p2


def test_random_overlaps_at_full_density_are_stable():
    """Random disks at phi = 1.1624 overlap heavily (some centres almost coincide).

    Preparation relaxes them to a proper packing; and integrating the unrelaxed state directly
    at the default dt (with the overlap alarm widened, as the start is not a blow-up) stays
    finite while the energy drains away."""
    scene = Scene(n_particles=512, protocol=Protocol(rate=0.05, strain=0.2),
                  numerics=Numerics(max_overlap=1.0))
    pk = prepare(scene)
    pairs = brute_force_pairs(pk.pos, pk.rad, *pk.box, 0.0, 0.0, None, None)
    ov = max(pk.rad[i] + pk.rad[j] - np.hypot(*(pk.pos[i] - pk.pos[j] - np.round((pk.pos[i] - pk.pos[j]) / pk.box)
                                                 * pk.box)) for i, j in pairs)
    assert ov < 0.8 and pk.max_force < scene.relax.ftol
    L = scene.box_length
    rng = np.random.default_rng(3)
    rad = np.where(np.arange(512) < 256, 1.0, 1.4)
    raw = Packing(pos=rng.uniform(0, L, (512, 2)), rad=rad, box=(L, L), chain_start=np.zeros(0, np.int64),
                  chain_len=np.zeros(0, np.int64))
    sim = ShearedPacking(scene, raw)
    def energy():
        sim.ready()
        return terms.potential_energy(sim.params, sim.frame())

    e0 = energy()
    sim.advance(2000)
    assert np.all(np.isfinite(sim.pos)) and energy() < 0.2 * e0


def test_near_jamming():
    res = run(Scene(n_particles=512, phi=0.85, protocol=Protocol(rate=0.05, strain=1.0)))
    assert np.all(np.isfinite(res.sigma_xy))
    assert abs(res.sigma_xy).max() < 1.0  # barely jammed: far weaker than at phi = 1.1624


def test_box_too_small_for_cutoff_is_refused():
    with pytest.raises(SceneError) as err:
        Scene(n_particles=24)
    assert "n_particles" in str(err.value) and "cut-off" in str(err.value)


def test_nve_energy_is_conserved():
    """eta = 0, no shear: leap-frog keeps E bounded with no drift over 1e5 steps.

    Tolerances are set by the kinetic energy (what the dynamics exchanges), not by the total:
    at phi = 1.16 the total is ~5000 of static overlap energy against a kinetic energy of ~75, so
    a tolerance on the total would let a drift of 10% of the kinetic energy pass.  Measured over
    four velocity draws, with the list's fast-particle zoning on and off (different round-off, so
    different chaotic trajectories): max |E - E0| 0.11-0.32 (<= 0.45% of <K>), the difference
    between the means of the first and last 10 samples 0.008-0.23 (<= 0.3% of <K>), of either
    sign and not shrinking as dt^2 -- it wanders, it does not drift.  (Before the zoning this
    test asserted 0.1% on the one trajectory it ran, 0.008; the same code gives 0.12 for another
    draw.)  Every contact being listed is asserted step by step in test_partition.py."""
    scene = Scene(n_particles=128, damping=0.0, protocol=Protocol(rate=1e-9, strain=1e-9),
                  observables=Observables(sigma_xy=None))
    pk = prepare(scene)
    sim = ShearedPacking(scene, pk)
    sim.drive = sim.drive._replace(protocol=0, rate=0.0)  # no shear at all
    rng = np.random.default_rng(0)
    sim.vel[:] = rng.normal(0, 0.3, sim.vel.shape)
    sim.vel -= sim.vel.mean(axis=0)
    from chainshear.engine.observe import kinetic

    def energy():
        sim.ready()
        # kinetic energy at integer steps from the half-step velocities' neighbours
        v_prev = sim.vel.copy()
        f = sim.forces()
        v_now = v_prev + 0.5 * scene.numerics.dt * f / scene.mass
        return kinetic(v_now, 1.0)[0], terms.potential_energy(sim.params, sim.frame())

    k0, u0 = energy()
    es, ks = [], []
    for _ in range(50):
        sim.advance(2000)
        k, u = energy()
        es.append(k + u)
        ks.append(k)
    es = np.array(es)
    kmean = float(np.mean(ks))
    assert sim.step == 100_000
    assert np.ptp(ks) > 0.1 * kmean  # energy really is exchanged between kinetic and potential
    assert np.abs(es - (k0 + u0)).max() < 1e-2 * kmean
    assert abs(es[-10:].mean() - es[:10].mean()) < 5e-3 * kmean


def test_several_chains_and_the_longest_chain():
    W = 32
    scene = Scene(n_particles=1024, chains=Chains(count=2, length=W), protocol=Protocol(rate=0.05, strain=0.5),
                  observables=Observables(sigma_xy=StressSampling(every=0.05), f_perp=Sampling(every=0.05)))
    res = run(scene)
    assert res.f_perp.shape[1] == 2 and np.all(np.isfinite(res.f_perp))
    longest = scene.replace(chains=Chains(count=1, length=2 * W))
    pk = prepare(longest)
    assert pk.helix  # 2W beads are twice the box height: laid as a helix
    res = run(longest, packing=pk)
    assert res.f_perp[0, 0] > 0.95  # nearly perpendicular at gamma = 0 (0.992 as laid, ~0.978 relaxed)
    assert np.all(np.isfinite(res.sigma_xy))


def test_chain_crossing_the_sliding_plane_keeps_its_bonds(chain_scene, chain_packing):
    """Default placement crosses the Lees-Edwards boundary; bonds stay near rest length at
    strains whose offset is far from zero (at strain 1 the offset of a square box is 0 again)."""
    sim = ShearedPacking(chain_scene, chain_packing)
    ys = chain_packing.pos[:32, 1]
    assert ys.min() < 2.0 and ys.max() > chain_packing.box[1] - 2.0  # beads on both sides
    from chainshear.engine.space import displacement

    for steps in (1000, 1000, 1000):  # strains 0.25, 0.5, 0.75
        sim.advance(steps)
        off = sim.offset_at(sim.step)
        assert 0.2 * sim.Lx < off < 0.8 * sim.Lx
        lengths = [np.hypot(*displacement(*sim.pos[i], *sim.pos[i + 1], sim.Lx, sim.Ly, off)) for i in range(31)]
        assert 1.5 < min(lengths) and max(lengths) < 2.5


@pytest.mark.parametrize("length, kc, expected", [(0, 10.0, 0.02), (64, 10.0, 0.01), (64, 20.0, 0.00738),
                                                  (64, 2.5, 0.0163)])
def test_dt_fraction_sets_dt_from_the_scenes_own_bound(length, kc, expected):
    """numerics.dt_fraction = 0.6: dt = 0.6 x the stability bound, rounded down to three
    significant digits; the built scene carries only the plain dt, so it is the same scene (the
    same dict, the same task hash) as one given that dt directly."""
    chains = Chains(count=1, length=length, stiffness=kc)
    scene = Scene(n_particles=4096, chains=chains, numerics=Numerics(dt_fraction=0.6))
    assert scene.numerics.dt == expected
    assert expected <= 0.6 * dt_bound(scene) < expected * 1.002
    assert "dt_fraction" not in scene.to_dict()["numerics"]
    direct = Scene(n_particles=4096, chains=chains, numerics=Numerics(dt=expected))
    assert scene.to_dict() == direct.to_dict()
    assert Scene.from_dict(scene.to_dict()) == scene


def test_dt_fraction_follows_every_field_that_sets_the_bound():
    """The bound comes from the declared terms: stiffer contacts or bending shorten the step."""
    base = Scene(numerics=Numerics(dt_fraction=0.5))
    stiff = Scene(contact_stiffness=1200.0, numerics=Numerics(dt_fraction=0.5))
    assert stiff.numerics.dt == pytest.approx(base.numerics.dt / 2, rel=1e-2)  # to the rounding
    bent = Scene(chains=Chains(count=1, length=16, bending=5.0), numerics=Numerics(dt_fraction=0.5))
    plain = Scene(chains=Chains(count=1, length=16), numerics=Numerics(dt_fraction=0.5))
    assert bent.numerics.dt < plain.numerics.dt


@pytest.mark.parametrize("numerics, problem", [
    (dict(dt=0.01, dt_fraction=0.6), "not both"),
    (dict(dt_fraction=-0.1), "must be in [0, 1]"),
    (dict(dt_fraction=1.5), "must be in [0, 1]"),
    (dict(dt_fraction=0.95), "dt_safety"),
])
def test_bad_dt_fraction_is_refused_naming_the_field(numerics, problem):
    with pytest.raises(SceneError) as err:
        Scene.from_dict({"numerics": numerics})
    assert "numerics.dt_fraction" in str(err.value) and problem in str(err.value)


def test_dt_fraction_above_the_safety_limit_runs_only_with_the_override():
    scene = Scene(numerics=Numerics(dt_fraction=0.95, allow_unstable_dt=True))
    assert scene.numerics.dt > 0.9 * dt_bound(scene)
