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
