"""Options no other test exercises on their own: the kinetic stress, the affine drive."""

import numpy as np
import pytest

from chainshear.engine import (Chains, Observables, ProfileSampling, Protocol, Sampling, Scene, ShearedPacking,
                               StressSampling, prepare, run)
from chainshear.engine.observe import SHEARED


def _stress(model, kinetic):
    return float(SHEARED["sigma_xy"].measure(model, StressSampling(every=0.01, kinetic=kinetic), {})["sigma_xy"])


@pytest.mark.parametrize("drive", ["boundary", "affine"])
def test_the_kinetic_stress_of_a_uniform_drift_is_minus_n_m_vx_vy_over_the_area(drive):
    """An independent reference: every particle drifting at (vx, vy) carries x-momentum N m vx
    across horizontal lines at the rate vy, so the kinetic stress is -N m vx vy / (Lx Ly),
    whatever the configuration (the test's own closed form, a non-unit mass so that a dropped m
    shows, signs that a dropped minus shows).  The stress is taken in the lab frame under both
    drives (the scene's documented choice)."""
    scene = Scene(n_particles=256, mass=2.5, drive=drive, protocol=Protocol(rate=0.05, strain=0.1))
    model = ShearedPacking(scene)
    model.nl.refresh(model.pos, model.rad, model.Lx, model.Ly, 0.0, 0.0, 2)
    conf = _stress(model, kinetic=False)
    model.vel[:, 0], model.vel[:, 1] = 0.3, -0.7
    kin = _stress(model, kinetic=True)
    expected = -256 * 2.5 * 0.3 * -0.7 / (model.Lx * model.Ly)
    assert kin - conf == pytest.approx(expected, rel=1e-12)
    assert _stress(model, kinetic=False) == conf  # the configurational part does not see velocities


@pytest.mark.parametrize("drive", ["boundary", "affine"])
def test_the_kinetic_stress_adds_minus_the_momentum_flux(drive):
    """In whole runs under both drives: sigma_xy(kinetic) - sigma_xy(configurational) equals
    -(1/A) sum m v_x v_y of the half-step velocities the snapshots record at the same strains
    (observing does not perturb the run)."""
    base = Scene(n_particles=256, chains=Chains(count=1, length=12), protocol=Protocol(rate=0.1, strain=0.3),
                 drive=drive)
    pk = prepare(base)
    at = (0.1, 0.2, 0.3)
    conf = run(base.replace(observables=Observables(sigma_xy=StressSampling(at=at), snapshot=Sampling(at=at))),
               packing=pk)
    kin = run(base.replace(observables=Observables(sigma_xy=StressSampling(at=at, kinetic=True))), packing=pk)
    area = conf.box[0] * conf.box[1]
    flux = -(base.mass * conf.vx * conf.vy).sum(axis=1) / area
    assert np.abs(flux).max() > 0
    np.testing.assert_allclose(kin.sigma_xy - conf.sigma_xy, flux, rtol=1e-10, atol=1e-14)


def _profile(drive):
    scene = Scene(n_particles=1024, drive=drive, protocol=Protocol(rate=0.05, strain=0.5),
                  observables=Observables(sigma_xy=None, velocity_profile=ProfileSampling(every=0.05, bins=16)))
    res = run(scene)
    v = res.v_x[len(res.v_x) // 2:].mean(axis=0)  # mean over the second half of the run
    y = res.coords["y"][0]
    return y, v, res.box[1]


def test_the_affine_drive_shears_the_whole_box_and_the_boundary_drive_a_band():
    """Affine: damping against u = rate (y - Ly/2) gives that very profile: over the whole box
    (seeds 0-2 measured: slope 0.98-1.02 of the rate, centre within 0.3 % of rate Ly, every slab
    within 2.6 % of rate Ly of u), so a wrong slope, a profile centred elsewhere (y - Ly, or y) or
    a sign error fails.  Boundary: the images drag the rows at the sliding plane and the centre
    rests."""
    rate = 0.05
    y, v, Ly = _profile("affine")
    slope, centre_v = np.polyfit(y - 0.5 * Ly, v, 1)
    assert slope == pytest.approx(rate, rel=0.05)
    assert abs(centre_v) < 0.01 * rate * Ly
    assert np.abs(v - rate * (y - 0.5 * Ly)).max() < 0.05 * rate * Ly
    centre = (y > 0.2 * Ly) & (y < 0.8 * Ly)
    y, vb, Ly = _profile("boundary")
    mid = (y > 0.35 * Ly) & (y < 0.65 * Ly)
    assert np.abs(vb[mid]).max() < 0.25 * np.abs(vb).max()
    assert np.abs(np.polyfit(y[centre], vb[centre], 1)[0]) < 0.5 * slope
