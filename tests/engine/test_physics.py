"""The paper's headline physics at reduced cost (full-size checks live in the studies)."""

import numpy as np

from chainshear.engine import Chains, Observables, Protocol, Sampling, Scene, StressSampling, prepare, run


def test_chain_free_stress_reaches_about_two_by_strain_two():
    """Paper: the chain-free N = 4096 system at rate 5e-2 has sigma near 2.0 at large strain."""
    s = Scene(n_particles=4096, protocol=Protocol(rate=0.05, strain=2.0))
    res = run(s)
    late = res.sigma_xy[res.strain >= 1.5]
    assert 1.4 < late.mean() < 2.6


def test_perpendicular_chain_across_the_band_gives_an_overshoot():
    base = Scene(n_particles=1024, protocol=Protocol(rate=0.05, strain=2.0),
                 observables=Observables(sigma_xy=StressSampling(every=0.02), f_perp=Sampling(every=0.02)))
    free = run(base)
    chain = run(base.replace(chains=Chains(count=1, length=32)))
    i = int(np.argmax(chain.sigma_xy))
    assert chain.sigma_xy[i] > 1.3 * free.sigma_xy[chain.strain <= 1.0].max()
    assert 0.2 < chain.strain[i] < 1.2
    # the chain aligns with the flow after the peak
    assert chain.f_perp[-1, 0] < 0.6 < chain.f_perp[0, 0]


def test_chain_centred_in_the_box_changes_little():
    base = Scene(n_particles=1024, protocol=Protocol(rate=0.05, strain=1.0))
    free = run(base)
    centred = run(base.replace(chains=Chains(count=1, length=32, y_center=0.5)))
    crossing = run(base.replace(chains=Chains(count=1, length=32)))
    assert centred.sigma_xy.max() < crossing.sigma_xy.max()
    assert abs(centred.sigma_xy.max() - free.sigma_xy.max()) < 0.5 * (crossing.sigma_xy.max() - free.sigma_xy.max())


def _image_unfold(p, q, Lx, Ly, offset):
    """q's image nearest to p by brute force over the Lees-Edwards lattice (images at
    (q_x + k_y offset + k_x Lx, q_y + k_y Ly)), no engine code."""
    best = None
    for ky in (-1, 0, 1):
        for kx in (-2, -1, 0, 1, 2):
            x, y = q[0] + ky * offset + kx * Lx, q[1] + ky * Ly
            d = (x - p[0]) ** 2 + (y - p[1]) ** 2
            if best is None or d < best[0]:
                best = (d, x, y)
    return np.array(best[1:])


def test_chain_centre_across_the_sliding_plane_against_a_brute_force_unfolding():
    """The recorded chain centre of a chain crossing the sliding plane, sheared so that the offset
    is far from 0, equals the centre of the chain unfolded bead by bead over the image lattice,
    folded back into the box (y into [0, Ly), x shifted by the offset for each fold, then mod Lx)."""
    from chainshear.engine import ShearedPacking

    scene = Scene(n_particles=1024, chains=Chains(count=1, length=32), protocol=Protocol(rate=0.05, strain=0.4),
                  observables=Observables(sigma_xy=None, chain_com=Sampling(at=(0.4,)), snapshot=Sampling(at=(0.4,))))
    res = run(scene)
    sim = ShearedPacking(scene)
    Lx, Ly = res.box
    offset = (0.4 * Ly) % Lx
    assert 0.1 * Lx < offset < 0.9 * Lx
    pos = np.stack([res.x[0], res.y[0]], axis=1)
    start, n = int(sim.topology.chain_start[0]), int(sim.topology.chain_len[0])
    chain = [pos[start]]
    for i in range(start + 1, start + n):
        chain.append(_image_unfold(chain[-1], pos[i], Lx, Ly, offset))
    cx, cy = np.mean(chain, axis=0)
    k = np.floor(cy / Ly)
    cy -= k * Ly
    cx = (cx - k * offset) % Lx
    spans = max(p[1] for p in chain) - min(p[1] for p in chain)
    assert spans > 0.5 * Ly  # the chain does reach across the box, so folds matter
    np.testing.assert_allclose([res.chain_x[0, 0], res.chain_y[0, 0]], [cx, cy], atol=1e-9)
