"""Options no other test exercises on their own: the kinetic stress, the affine drive."""

import numpy as np

from chainshear.engine import Chains, Observables, ProfileSampling, Protocol, Sampling, Scene, StressSampling, prepare, run


def test_the_kinetic_stress_adds_minus_the_momentum_flux():
    """sigma_xy(kinetic) - sigma_xy(configurational) = -(1/A) sum m v_x v_y, with the half-step
    velocities recorded in the snapshots at the same strains (observing does not perturb)."""
    base = Scene(n_particles=256, chains=Chains(count=1, length=12), protocol=Protocol(rate=0.1, strain=0.3))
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
    """Affine: damping against rate (y - Ly/2) gives a linear flow profile through the bulk with
    that slope.  Boundary: the images drag the rows at the sliding plane and the centre rests."""
    y, v, Ly = _profile("affine")
    centre = (y > 0.2 * Ly) & (y < 0.8 * Ly)
    slope = np.polyfit(y[centre], v[centre], 1)[0]
    assert 0.7 * 0.05 < slope < 1.3 * 0.05
    y, vb, Ly = _profile("boundary")
    mid = (y > 0.35 * Ly) & (y < 0.65 * Ly)
    assert np.abs(vb[mid]).max() < 0.25 * np.abs(vb).max()
    assert np.abs(np.polyfit(y[centre], vb[centre], 1)[0]) < 0.5 * slope
